#!/usr/bin/env python3
"""scipy baselines for `chaomask simulate sync` (numpy + scipy only, one core).

Master-slave pair of the piecewise-linear jerk oscillator (6 states):

    x1' = x2, x2' = x3, x3' = f(x1) + b x2 + c x3
    y1' = y2, y2' = y3, y3' = f(y1) + b y2 + c y3 + beta (y2 - x2)
    f(x) = a x + u1 (x < 0),  f(x) = u0 (x >= 0)

Default key a = -5.8, b = -1, c = -47/80.6, u1 = 0.7, u0 = -0.7; beta = -10.

Modes:

  (default)      scipy.integrate.odeint (LSODA) with a plain-Python rhs that
                 tests the sign of x1, y1 at every call (steps straddle the
                 switch); only the odeint call is timed, median of --repeat.
  --reference    solve_ivp DOP853 (rtol = atol = 1e-13 unless overridden) with
                 terminal events at x1 = 0 and y1 = 0: the integration restarts
                 at every crossing with the mode flipped explicitly and the
                 crossing coordinate set to exactly 0, so no step straddles
                 the switch.
  --compare      reads the JSON written by the modes above plus chaomask's
                 JSON, sync.csv and (optionally) a hyperfine JSON, prints the
                 table and exits 1 if a criterion fails.

Output of the integrating modes (JSON on stdout): seconds_median, seconds_all,
final state [x1 x2 x3 y1 y2 y3], final |E|, sync_time (last time on the output
grid with |E| >= --threshold), nfev, and samples at --at times (x1, y1, |E|).
"""
import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import json
import math
import sys
import time

import numpy as np
from scipy.integrate import odeint, solve_ivp

A, B, C, U1, U0 = -5.8, -1.0, -47.0 / 80.6, 0.7, -0.7
BETA = -10.0


def vec3(s):
    v = [float(p) for p in s.split(",")]
    if len(v) != 3:
        raise argparse.ArgumentTypeError("need three comma-separated numbers")
    return v


def floats(s):
    return [float(p) for p in s.split(",") if p.strip()]


def rhs_odeint(s, t):
    x1, x2, x3, y1, y2, y3 = s
    fx = A * x1 + U1 if x1 < 0.0 else U0
    fy = A * y1 + U1 if y1 < 0.0 else U0
    return [x2, x3, fx + B * x2 + C * x3,
            y2, y3, fy + B * y2 + C * y3 + BETA * (y2 - x2)]


def grid(T, h):
    n = int(round(T / h))
    if abs(n * h - T) > 1e-9 * max(1.0, T):
        sys.exit("--duration must be a multiple of --h")
    return np.arange(n + 1) * h


def summarise(t, Y, args, seconds, nfev, extra=None):
    E = Y[:, 3:6] - Y[:, 0:3]
    en = np.sqrt(np.sum(E * E, axis=1))
    above = np.nonzero(en >= args.threshold)[0]
    sync_time = float(t[above[-1]]) if len(above) else 0.0
    samples = []
    for ts in args.at:
        k = int(round(ts / args.h))
        if 0 <= k < len(t):
            samples.append(dict(t=float(t[k]), x1=float(Y[k, 0]), y1=float(Y[k, 3]),
                                e_norm=float(en[k])))
    out = dict(
        seconds_median=float(np.median(seconds)),
        seconds_all=[float(s) for s in seconds],
        duration=float(t[-1]), h=args.h, rtol=args.rtol, atol=args.atol,
        final_state=[float(v) for v in Y[-1]],
        final_error=float(en[-1]),
        sync_time=sync_time,
        threshold=args.threshold,
        nfev=nfev,
        samples=samples,
    )
    if extra:
        out.update(extra)
    return out


def run_odeint(args):
    t = grid(args.duration, args.h)
    s0 = np.array(args.x0 + args.y0)
    seconds = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        Y, info = odeint(rhs_odeint, s0, t, rtol=args.rtol, atol=args.atol,
                         mxstep=10**7, full_output=True)
        seconds.append(time.perf_counter() - t0)
    if info.get("message", "").lower().startswith("integration successful") is False:
        sys.exit("odeint: " + str(info.get("message")))
    nfev = int(info["nfe"][-1]) if "nfe" in info else None
    steps = int(info["nst"][-1]) if "nst" in info else None
    return summarise(t, Y, args, seconds, nfev,
                     dict(method="scipy.integrate.odeint (LSODA)", steps=steps))


def run_reference(args):
    t_grid = grid(args.duration, args.h)
    T = float(t_grid[-1])
    s0 = np.array(args.x0 + args.y0, dtype=float)
    seconds = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        Y, nfev, crossings = _reference_once(s0, t_grid, T, args.rtol, args.atol)
        seconds.append(time.perf_counter() - t0)
    return summarise(t_grid, Y, args, seconds, nfev,
                     dict(method="solve_ivp DOP853, events at x1 = 0, y1 = 0 (restart)",
                          crossings=crossings))


def _reference_once(s0, t_grid, T, rtol, atol):
    # mode flags: True = the x >= 0 branch (f = u0)
    mode = [bool(s0[0] >= 0.0), bool(s0[3] >= 0.0)]

    def rhs(t, s):
        x1, x2, x3, y1, y2, y3 = s
        fx = U0 if mode[0] else A * x1 + U1
        fy = U0 if mode[1] else A * y1 + U1
        return [x2, x3, fx + B * x2 + C * x3,
                y2, y3, fy + B * y2 + C * y3 + BETA * (y2 - x2)]

    def ev_x(t, s):
        return s[0]

    def ev_y(t, s):
        return s[3]

    ev_x.terminal = ev_y.terminal = True
    Y = np.empty((len(t_grid), 6))
    k = 0                       # next grid index to fill
    t, s = 0.0, s0.copy()
    nfev, crossings = 0, 0
    while t < T:
        # watch only the crossing that leaves the current mode; starting on
        # the plane (g = 0) in the other direction then triggers nothing
        ev_x.direction = -1.0 if mode[0] else 1.0
        ev_y.direction = -1.0 if mode[1] else 1.0
        te = t_grid[k:]
        sol = solve_ivp(rhs, (t, T), s, method="DOP853", rtol=rtol, atol=atol,
                        t_eval=te, events=(ev_x, ev_y))
        if sol.status < 0:
            raise RuntimeError("solve_ivp: " + sol.message)
        nfev += sol.nfev
        if len(sol.t):          # no grid point in a short segment: ys stays []
            m = sol.y.shape[1]
            Y[k:k + m] = sol.y.T
            k += m
        if sol.status == 1:
            # the earliest terminal event ended the segment
            hit = [(e[0], i) for i, e in enumerate(sol.t_events) if len(e)]
            te_, i = min(hit)
            s = sol.y_events[i][0].copy()
            s[3 * i] = 0.0
            mode[i] = not mode[i]
            # near synchrony x1 and y1 cross within ~1e-14 of each other: the
            # other coordinate may already sit just past the plane, where an
            # event watching g <= 0 -> g >= 0 would never fire; flip it too
            j = 1 - i
            if (s[3 * j] < 0.0) == mode[j] and s[3 * j] != 0.0:
                mode[j] = not mode[j]
                crossings += 1
            t = float(te_)
            crossings += 1
            # any grid point exactly at the event time was already written
        else:
            t = T
    if k != len(t_grid):
        raise RuntimeError(f"reference filled {k} of {len(t_grid)} grid points")
    return Y, nfev, crossings


# ---------------------------------------------------------------- compare ----

def read_sync_csv(path):
    rows = []
    header = None
    with open(path) as fh:
        for line in fh:
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            if header is None:
                header = line.split(",")
                continue
            rows.append([float(v) for v in line.split(",")])
    data = np.array(rows)
    return {name: data[:, i] for i, name in enumerate(header)}


def compare(args):
    cm = json.load(open(args.chaomask_json))
    od = json.load(open(args.odeint_json))
    ref = json.load(open(args.reference_json))
    chk = json.load(open(args.check_json)) if args.check_json else None
    csv = read_sync_csv(args.chaomask_csv)
    h = cm.get("h", 0.01)

    if args.hyperfine_json:
        hf = json.load(open(args.hyperfine_json))["results"][0]
        cm_sec, cm_note = float(hf["median"]), f"hyperfine, {len(hf['times'])} runs"
        cm_note += f"; CPU user+sys mean {(hf['user'] + hf['system']) * 1e3:.1f} ms"
        if len(json.load(open(args.hyperfine_json))["results"]) > 1:
            fl = json.load(open(args.hyperfine_json))["results"][1]
            cm_note += (f"; fixed cost (same command, --duration 0.01): median "
                        f"{fl['median'] * 1e3:.1f} ms, CPU {(fl['user'] + fl['system']) * 1e3:.1f} ms")
    else:
        cm_sec, cm_note = args.chaomask_seconds, "shell loop"
    if cm_sec is None:
        sys.exit("no chaomask timing given")
    # The side-by-side figure: chaomask's integration alone (median of
    # --repeat in-process runs, error trace on the same output grid, no
    # files), against the odeint call alone. The end-to-end CLI time above
    # is reported beside it.
    e2e_sec, e2e_note = cm_sec, cm_note
    if cm.get("integrate_s"):
        cm_sec = float(cm["integrate_s"])
        cm_note = (f"integration alone, median of {cm.get('repeat')} in-process runs "
                   f"(simulate sync --repeat), trace on the same h = {h} grid, no files")

    # chaomask's own samples from sync.csv (10 significant digits)
    def cm_sample(ts):
        k = int(np.argmin(np.abs(csv["T"] - ts)))
        if abs(csv["T"][k] - ts) > 0.5 * h:
            sys.exit(f"sync.csv has no row at T = {ts}")
        return dict(t=float(csv["T"][k]), x1=float(csv["x1"][k]), y1=float(csv["y1"][k]),
                    e_norm=float(csv["e_norm"][k]))

    times = [s["t"] for s in ref["samples"]]
    rs = {round(s["t"], 9): s for s in ref["samples"]}

    def errs(samples):
        d = {round(s["t"], 9): s for s in samples}
        out = {}
        for ts in times:
            s, r = d[round(ts, 9)], rs[round(ts, 9)]
            out[ts] = dict(x1=abs(s["x1"] - r["x1"]), y1=abs(s["y1"] - r["y1"]),
                           e_norm=s["e_norm"], e_ref=r["e_norm"])
        return out

    e_cm = errs([cm_sample(ts) for ts in times])
    e_od = errs(od["samples"])
    e_ck = errs(chk["samples"]) if chk else None

    # chaomask reports the first grid time after which |E| stays below the
    # threshold; the python side the last grid time with |E| >= threshold.
    en = csv["e_norm"]
    above = np.nonzero(en >= cm.get("threshold", 1e-6))[0]
    cm_last_above = float(csv["T"][above[-1]]) if len(above) else 0.0

    ratio = od["seconds_median"] / cm_sec
    tshow = [ts for ts in times if ts in args.table_times] or times
    col = lambda s: f"{s:>12}"
    hdr = ("method", "median s", "odeint/x") + tuple(f"|dx1| T={ts:g}" for ts in tshow) \
        + ("sync time", "final |E|")
    w = [30, 10, 9] + [13] * len(tshow) + [10, 10]
    line = lambda cells: "  ".join(str(c).rjust(wi) if i else str(c).ljust(wi)
                                   for i, (c, wi) in enumerate(zip(cells, w)))
    print(line(hdr))
    print(line(["-" * wi for wi in w]))

    def row(name, sec, e, sync, fin):
        return line([name, f"{sec:.4g}", f"{od['seconds_median'] / sec:.1f}"]
                    + [f"{e[ts]['x1']:.2e}" for ts in tshow]
                    + [f"{sync:.2f}", f"{fin:.2e}"])

    print(row("chaomask simulate sync", cm_sec, e_cm, cm_last_above, cm["final_error"]))
    print(row(f"scipy odeint rtol={od['rtol']:g}", od["seconds_median"], e_od,
              od["sync_time"], od["final_error"]))
    if chk:
        print(row(f"DOP853+events rtol={chk['rtol']:g}", chk["seconds_median"], e_ck,
                  chk["sync_time"], chk["final_error"]))
    print(line([f"DOP853+events rtol={ref['rtol']:g} (ref)", f"{ref['seconds_median']:.4g}",
                f"{od['seconds_median'] / ref['seconds_median']:.1f}"]
               + ["0"] * len(tshow) + [f"{ref['sync_time']:.2f}", f"{ref['final_error']:.2e}"]))
    print()
    print(f"chaomask time: {cm_sec * 1e3:.3f} ms median ({cm_note})")
    print(f"chaomask end to end: {e2e_sec * 1e3:.2f} ms median ({e2e_note}): process start, "
          f"integration, writing sync.csv + 2 SVG + 2 PNG; odeint call / that = "
          f"{od['seconds_median'] / e2e_sec:.1f}x")
    print(f"odeint time: {od['seconds_median']:.3f} s median of {len(od['seconds_all'])} "
          f"(odeint call only), nfev {od['nfev']}, steps {od.get('steps')}")
    print(f"reference: {ref['crossings']} crossings located, nfev {ref['nfev']}")
    print(f"chaomask sync_time_rc (JSON, first time staying below): {cm['sync_time_rc']}; "
          f"last grid time with |E| >= threshold: {cm_last_above:.2f}")
    print()
    print("per sample time: |x1 - x1_ref|, |y1 - y1_ref|, |E| (|E| reference)")
    for ts in times:
        parts = [f"T={ts:g}:"]
        for name, e in (("chaomask", e_cm), ("odeint", e_od)) + ((("dop853-chk", e_ck),) if chk else ()):
            parts.append(f"{name} {e[ts]['x1']:.2e} {e[ts]['y1']:.2e} {e[ts]['e_norm']:.2e}")
        parts.append(f"(ref |E| {e_cm[ts]['e_ref']:.2e})")
        print("  " + " | ".join(parts))
    print("note: sync.csv holds 10 significant digits, so chaomask's x1/y1 error cannot show "
          "below ~5e-10 * |x1|; the dop853-chk row (looser tolerance) indicates the reference's own error.")

    fails = []
    if ratio < args.min_ratio:
        fails.append(f"speed ratio {ratio:.1f} < {args.min_ratio:g}")
    for ts in tshow:
        floor = 5e-10 * max(1.0, abs(rs[round(ts, 9)]["x1"]))  # CSV rounding
        if chk:
            floor = max(floor, e_ck[ts]["x1"])
        if e_cm[ts]["x1"] > max(e_od[ts]["x1"], floor):
            fails.append(f"chaomask |dx1| at T={ts:g} ({e_cm[ts]['x1']:.2e}) > odeint's "
                         f"({e_od[ts]['x1']:.2e}) and above the floor {floor:.1e}")
    if cm["final_error"] > max(od["final_error"], 1e-12):
        fails.append(f"chaomask final |E| {cm['final_error']:.2e} > odeint's {od['final_error']:.2e}")
    print()
    print(f"speed ratio odeint / chaomask: {ratio:.1f}x (criterion >= {args.min_ratio:g}x)")
    if fails:
        print("FAIL: " + "; ".join(fails))
        return 1
    print("PASS: chaomask >= %gx faster and at least as accurate as odeint" % args.min_ratio)
    return 0


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--x0", type=vec3, default=[0.1, 0.0, 0.0])
    p.add_argument("--y0", type=vec3, default=[0.0, 0.0, 0.0])
    p.add_argument("--duration", type=float, default=300.0)
    p.add_argument("--rtol", type=float, default=None)
    p.add_argument("--atol", type=float, default=None)
    p.add_argument("--h", type=float, default=0.01, help="output grid step")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--threshold", type=float, default=1e-6)
    p.add_argument("--at", type=floats, default=[10.0, 50.0, 100.0],
                   help="sample times (the end is always added)")
    p.add_argument("--reference", action="store_true")
    p.add_argument("--compare", action="store_true")
    p.add_argument("--chaomask-json")
    p.add_argument("--chaomask-csv")
    p.add_argument("--odeint-json")
    p.add_argument("--reference-json")
    p.add_argument("--check-json", help="a second, looser reference (error estimate)")
    p.add_argument("--hyperfine-json")
    p.add_argument("--chaomask-seconds", type=float)
    p.add_argument("--table-times", type=floats, default=[10.0, 50.0, 100.0])
    p.add_argument("--min-ratio", type=float, default=100.0)
    args = p.parse_args()

    if args.compare:
        sys.exit(compare(args))
    if args.repeat < 1:
        sys.exit("--repeat must be >= 1")
    if args.duration not in args.at:
        args.at = args.at + [args.duration]
    if args.reference:
        args.rtol = 1e-13 if args.rtol is None else args.rtol
        args.atol = 1e-13 if args.atol is None else args.atol
        out = run_reference(args)
    else:
        args.rtol = 1e-9 if args.rtol is None else args.rtol
        args.atol = 1e-12 if args.atol is None else args.atol
        out = run_odeint(args)
    out["x0"], out["y0"] = args.x0, args.y0
    json.dump(out, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
