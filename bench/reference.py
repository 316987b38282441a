#!/usr/bin/env python3
"""Independent reference computations for the piecewise-linear jerk oscillator
(Mistry, Dash, Tallur):

    x1' = x2,  x2' = x3,  x3' = f(x1) + b x2 + c x3,
    f(x) = a x + u1 (x < 0),   f(x) = u0 (x >= 0).

numpy + scipy only, single core.  Usage:

    python3 bench/reference.py check        # expm/brentq integrator vs DOP853 (events)
    python3 bench/reference.py lyap         # QR Lyapunov spectrum at the paper point
    python3 bench/reference.py orbit        # period-4 orbit: Newton on P^4, Floquet multipliers
    python3 bench/reference.py map          # lambda1 grid over (a, c) -> bench/out/lyap_map.csv
    python3 bench/reference.py candidates   # robust chaotic points near the paper circuit (needs map)
    python3 bench/reference.py windows      # longer multi-start re-test of the nearest windows
    python3 bench/reference.py fd           # two-trajectory finite-difference lambda1 (needs candidates)
    python3 bench/reference.py psd          # x2 spectral peak (Welch) (needs candidates)
    python3 bench/reference.py all          # everything above, in order

Every subcommand prints its figures and writes bench/out/<name>.json.

Integrator ("exact"): inside a mode the system is affine, z' = M z with the
augmented state z = (x1, x2, x3, 1), so z(t) = expm(M t) z(0) exactly.  A piece
of at most K*h = 2 time units is scanned on a grid of step h with precomputed
expm(M k h); a sign change of x1 (or an extremum of x1 between grid points that
pokes through x1 = 0, found by brentq on x2) brackets the first crossing, which
brentq then locates on t -> [expm(M t) z(0)]_1 to machine precision.  At the
crossing x1 is set to exactly 0 and the mode switches; tangent vectors are
mapped by the saltation matrix S = I + (F+ - F-) e1^T / x2.
"""
import os
import sys

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import json
import math
import time

import numpy as np
from scipy.linalg import expm
from scipy.optimize import brentq
from scipy.integrate import solve_ivp
from scipy.signal import welch

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "out")

PAPER = dict(a=-5.8, b=-1.0, c=-0.66, u1=0.7, u0=-0.7)
R1_K, R_K = 10.0, 47.0          # kOhm: a = -R2/R1, c = -R/Rv
R2_PAPER, RV_PAPER = 58.0, 71.1
X0 = np.array([0.1, 0.0, 0.0])
L, R = 0, 1                     # mode index: L = {x1 < 0}, R = {x1 >= 0}
DIVERGE = 1e4                   # |x| above this counts as divergence


class Diverged(Exception):
    pass


def mode_of(x):
    if x[0] > 0.0:
        return R
    if x[0] < 0.0:
        return L
    # on the switching plane: the side the flow moves into (x1' = x2)
    if x[1] > 0.0 or (x[1] == 0.0 and x[2] >= 0.0):
        return R
    return L


class Jerk:
    def __init__(self, a=PAPER["a"], c=PAPER["c"], b=PAPER["b"], u1=PAPER["u1"],
                 u0=PAPER["u0"], h=0.025, K=80):
        self.a, self.b, self.c, self.u1, self.u0 = a, b, c, u1, u0
        self.A = [np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [a, b, c]]),
                  np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, b, c]])]
        self.g = [np.array([0.0, 0.0, u1]), np.array([0.0, 0.0, u0])]
        self.M = []
        for A, g in zip(self.A, self.g):
            M = np.zeros((4, 4))
            M[:3, :3] = A
            M[:3, 3] = g
            self.M.append(M)
        self.h, self.K = h, K
        self.tk = h * np.arange(1, K + 1)
        # rows x1, x2 of expm(M k h), k = 1..K
        self.P = [expm(M[None] * self.tk[:, None, None])[:, :2, :] for M in self.M]
        self.stats = dict(crossings=0, grazing=0, tiny=0)

    # -- vector field, saltation ------------------------------------------------
    def f(self, x1, m):
        return self.a * x1 + self.u1 if m == L else self.u0

    def rhs(self, m, x):
        return self.A[m] @ x + self.g[m]

    def saltation(self, m_old, x):
        """S = I + (F_new - F_old) e1^T / x2 at a crossing of x1 = 0 leaving mode m_old."""
        d = (self.u0 - self.u1) if m_old == L else (self.u1 - self.u0)
        S = np.eye(3)
        S[2, 0] = d / x[1]
        return S

    # -- exact piecewise flow -------------------------------------------------------
    def _step(self, z, m, tmax, at_boundary):
        """First crossing of x1 = 0 within (0, tmax] from augmented state z in mode m.
        Returns (tau, crossed)."""
        s = 1.0 if m == R else -1.0
        h = self.h
        n = min(self.K, int(math.ceil(tmax / h - 1e-9)))
        Y = self.P[m][:n] @ z
        y = np.empty(n + 1)
        v = np.empty(n + 1)
        y[0], v[0] = s * z[0], s * z[1]
        y[1:], v[1:] = s * Y[:, 0], s * Y[:, 1]
        tg = np.concatenate(([0.0], self.tk[:n]))
        M = self.M[m]

        def yfun(t):
            return s * (expm(M * t) @ z)[0]

        neg = np.flatnonzero(y[1:] < 0.0)
        kc = neg[0] + 1 if neg.size else None
        last = kc if kc is not None else n
        lo = hi = None
        # extremum of y between grid points that dips below 0 (double crossing in one step)
        cand = np.flatnonzero((v[:last] < 0.0) & (v[1:last + 1] >= 0.0))
        for j0 in cand:
            j = j0 + 1
            if min(y[j - 1], y[j]) > 0.05:
                continue
            if v[j] == 0.0:
                te = tg[j]
            else:
                te = brentq(lambda t: s * (expm(M * t) @ z)[1], tg[j - 1], tg[j],
                            xtol=1e-15, rtol=8.9e-16, maxiter=200)
            if yfun(te) < 0.0:
                lo, hi = tg[j - 1], te
                if j != kc:
                    self.stats["grazing"] += 1
                break
        if lo is None and kc is not None:
            lo, hi = tg[kc - 1], tg[kc]
        if lo is None:
            return tmax, False
        if lo >= tmax:
            return tmax, False
        if lo == 0.0 and at_boundary and y[0] == 0.0:
            # started on x1 = 0 moving into the region: move lo off the boundary
            lo = min(1e-9, 0.5 * hi)
            if yfun(lo) <= 0.0:
                self.stats["tiny"] += 1     # excursion shorter than 1e-9: cross back at once
                return lo, True
        tau = brentq(yfun, lo, hi, xtol=1e-15, rtol=8.9e-16, maxiter=200)
        if tau > tmax:
            return tmax, False
        return tau, True

    def pieces(self, x0, T):
        """Exact trajectory over [0, T] as pieces of <= K h time units, each ending at T,
        at a crossing, or at the piece limit.  Yields (m, tau, Phi, crossed, x_end, S)
        with Phi = d x_end / d x_start within the mode (before saltation) and S the
        saltation matrix (None if not crossed).  x_end has x1 = 0 exactly at crossings."""
        z = np.append(np.asarray(x0, float), 1.0)
        m = mode_of(z)
        at_b = z[0] == 0.0
        t = 0.0
        pmax = self.K * self.h
        while T - t > 1e-12:
            tm = min(pmax, T - t)
            tau, crossed = self._step(z, m, tm, at_b)
            E = expm(self.M[m] * tau)
            zn = E @ z
            zn[3] = 1.0
            if not np.all(np.abs(zn[:3]) < DIVERGE):
                raise Diverged()
            S = None
            if crossed:
                zn[0] = 0.0
                S = self.saltation(m, zn[:3])
                self.stats["crossings"] += 1
                m_new = 1 - m
            else:
                m_new = m
            t += tau
            yield m, tau, E[:3, :3], crossed, zn[:3].copy(), S
            z, m, at_b = zn, m_new, crossed

    # -- DOP853 with terminal events (independent check) ----------------------------
    def pieces_ivp(self, x0, T, tangent=True, rtol=1e-12, atol=1e-12):
        x = np.asarray(x0, float).copy()
        m = mode_of(x)
        t = 0.0
        while T - t > 1e-12:
            tm = min(2.0, T - t)
            A, g = self.A[m], self.g[m]
            if tangent:
                y0 = np.concatenate((x, np.eye(3).ravel()))

                def fun(_t, y, A=A, g=g):
                    return np.concatenate((A @ y[:3] + g, (A @ y[3:].reshape(3, 3)).ravel()))
            else:
                y0 = x

                def fun(_t, y, A=A, g=g):
                    return A @ y + g

            def ev(_t, y):
                return y[0]
            ev.terminal = True
            ev.direction = -1.0 if m == R else 1.0
            sol = solve_ivp(fun, (0.0, tm), y0, method="DOP853", rtol=rtol, atol=atol,
                            events=ev)
            if sol.status == 1 and len(sol.t_events[0]):
                tau, yend, crossed = sol.t_events[0][0], sol.y_events[0][0].copy(), True
            else:
                tau, yend, crossed = tm, sol.y[:, -1].copy(), False
            xn = yend[:3].copy()
            if not np.all(np.abs(xn) < DIVERGE):
                raise Diverged()
            Phi = yend[3:].reshape(3, 3) if tangent else None
            S = None
            if crossed:
                xn[0] = 0.0
                S = self.saltation(m, xn)
                m_new = 1 - m
            else:
                m_new = m
            t += tau
            yield m, tau, Phi, crossed, xn, S
            x, m = xn, m_new

    # -- conveniences -------------------------------------------------------------------
    def advance(self, x0, T):
        x = np.asarray(x0, float)
        for _m, _tau, _P, _c, xn, _S in self.pieces(x, T):
            x = xn
        return x

    def crossings(self, x0, T, ivp=False):
        """List of (t, mode_left, x at crossing) over [0, T]."""
        gen = self.pieces_ivp(x0, T, tangent=False) if ivp else self.pieces(x0, T)
        t, out = 0.0, []
        for m, tau, _P, crossed, xn, _S in gen:
            t += tau
            if crossed:
                out.append((t, m, xn))
        return out


# ------------------------------------------------------------------------------------------
def lyapunov(sysm, x0, T_trans, T_avg, ivp=False):
    """QR (Benettin / Shimada-Nagashima) Lyapunov spectrum.  Returns dict with the
    spectrum, the spectrum after the first half of the averaging, and the final state."""
    gen = (lambda x, T: sysm.pieces_ivp(x, T)) if ivp else (lambda x, T: sysm.pieces(x, T))
    Q = np.eye(3)
    x = np.asarray(x0, float)
    for _m, _tau, Phi, crossed, xn, S in gen(x, T_trans):
        Q = Phi @ Q
        if crossed:
            Q = S @ Q
        Q, _ = np.linalg.qr(Q)
        x = xn
    sums = np.zeros(3)
    half = None
    t = 0.0
    for _m, tau, Phi, crossed, xn, S in gen(x, T_avg):
        Q = Phi @ Q
        if crossed:
            Q = S @ Q
        Q, Rm = np.linalg.qr(Q)
        sums += np.log(np.abs(np.diag(Rm)))
        t += tau
        if half is None and t >= 0.5 * T_avg:
            half = sums / t
        x = xn
    lam = np.sort(sums / t)[::-1]
    return dict(lam=lam, half=np.sort(half)[::-1], x=x, T=t)


def ky_dim(lam):
    lam = np.sort(np.asarray(lam))[::-1]
    cs = np.cumsum(lam)
    if cs[0] < 0:
        return 0.0
    j = int(np.max(np.flatnonzero(cs >= 0)))
    if j == len(lam) - 1:
        return float(len(lam))
    return float(j + 1 + cs[j] / abs(lam[j + 1]))


def lam1_robust(sysm, T_trans, T_avg, starts=3, seed=12345):
    """lambda1 from (0.1,0,0); on divergence retry from perturbed starts."""
    rng = np.random.default_rng(seed)
    for k in range(starts):
        x0 = X0 if k == 0 else X0 + rng.uniform(-0.05, 0.05, 3)
        try:
            r = lyapunov(sysm, x0, T_trans, T_avg)
            return r["lam"], k
        except Diverged:
            continue
    return np.full(3, np.nan), starts


def lyap_fd(sysm, x0, T_trans, T_avg, d0=1e-8, dt=1.0, seed=1):
    """Two-trajectory finite-difference largest exponent with the exact integrator."""
    rng = np.random.default_rng(seed)
    x = sysm.advance(x0, T_trans)
    v = rng.normal(size=3)
    y = x + d0 * v / np.linalg.norm(v)
    n = int(round(T_avg / dt))
    acc = 0.0
    for _ in range(n):
        x = sysm.advance(x, dt)
        y = sysm.advance(y, dt)
        d = y - x
        nd = np.linalg.norm(d)
        acc += math.log(nd / d0)
        y = x + d * (d0 / nd)
    return acc / (n * dt)


# ------------------------------------------------------------------------------------------
def return_map(sysm, yv, nret=4):
    """Poincare map P^nret on the section x1 = 0, x2 > 0 (coordinates (x2, x3)).
    Returns image, Jacobian DP (2x2), return times, monodromy matrix (3x3, with saltations)."""
    x = np.array([0.0, yv[0], yv[1]])
    Mono = np.eye(3)
    t, tlast, times = 0.0, 0.0, []
    for m, tau, Phi, crossed, xn, S in sysm.pieces(x, np.inf):
        Mono = Phi @ Mono
        t += tau
        if crossed:
            Mono = S @ Mono
            if m == L:          # L -> R crossing: x2 > 0, back on the section
                times.append(t - tlast)
                tlast = t
                if len(times) == nret:
                    x = xn
                    break
    F = sysm.rhs(R, x)
    Proj = np.eye(3) - np.outer(F, np.array([1.0, 0.0, 0.0])) / F[0]
    DP = (Proj @ Mono)[1:, 1:]
    return x[1:].copy(), DP, np.array(times), Mono


def find_orbit(sysm, y0, nret=4, tol=1e-13, itmax=30):
    y = np.asarray(y0, float)
    hist = []
    for it in range(itmax):
        Py, DP, times, Mono = return_map(sysm, y, nret)
        res = Py - y
        hist.append(float(np.linalg.norm(res)))
        if np.linalg.norm(res) < tol:
            break
        y = y - np.linalg.solve(DP - np.eye(2), res)
    return y, Py, DP, times, Mono, hist


# ------------------------------------------------------------------------------------------
def E_values(lo, hi):
    E24 = [10, 11, 12, 13, 15, 16, 18, 20, 22, 24, 27, 30, 33, 36, 39, 43, 47, 51, 56, 62,
           68, 75, 82, 91]
    E96 = [100, 102, 105, 107, 110, 113, 115, 118, 121, 124, 127, 130, 133, 137, 140, 143,
           147, 150, 154, 158, 162, 165, 169, 174, 178, 182, 187, 191, 196, 200, 205, 210,
           215, 221, 226, 232, 237, 243, 249, 255, 261, 267, 274, 280, 287, 294, 301, 309,
           316, 324, 332, 340, 348, 357, 365, 374, 383, 392, 402, 412, 422, 432, 442, 453,
           464, 475, 487, 499, 511, 523, 536, 549, 562, 576, 590, 604, 619, 634, 649, 665,
           681, 698, 715, 732, 750, 768, 787, 806, 825, 845, 866, 887, 909, 931, 953, 976]
    vals = {}
    for v in E24:
        vals.setdefault(round(float(v), 4), "E24")      # kOhm, decade 10k..91k
    for v in E96:
        vals.setdefault(round(v / 10.0, 4), "E96")
    return {v: s for v, s in sorted(vals.items()) if lo <= v <= hi}


def save(name, obj):
    os.makedirs(OUT, exist_ok=True)
    with open(os.path.join(OUT, name + ".json"), "w") as fh:
        json.dump(obj, fh, indent=1, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))


def load(name):
    with open(os.path.join(OUT, name + ".json")) as fh:
        return json.load(fh)


def fmt(v, d=5):
    return "[" + ", ".join(f"{x:+.{d}f}" for x in v) + "]"


# ------------------------------------------------------------------------------------------
def cmd_check():
    t0 = time.time()
    res = {}
    for label, c in (("paper c=-0.66", -0.66), ("c=-0.63", -0.63)):
        s = Jerk(c=c)
        T = 300.0
        ce = s.crossings(X0, T)
        ci = s.crossings(X0, T, ivp=True)
        n = min(len(ce), len(ci))
        dt = np.array([abs(ce[k][0] - ci[k][0]) for k in range(n)])
        dx = np.array([np.max(np.abs(ce[k][2] - ci[k][2])) for k in range(n)])
        modes_ok = all(ce[k][1] == ci[k][1] for k in range(n))
        bad = np.flatnonzero((dt > 1e-6) | (dx > 1e-6))
        t_agree = ce[bad[0]][0] if bad.size else T
        first50 = float(max(dt[:50].max(), dx[:50].max()))
        # local check: restart DOP853 from every exact crossing, compare the next crossing
        loc = 0.0
        for k in range(len(ce) - 1):
            tt = 0.0
            for _m, tau, _P, crossed, xn, _S in s.pieces_ivp(ce[k][2], np.inf, tangent=False):
                tt += tau
                if crossed:
                    break
            loc = max(loc, abs(ce[k][0] + tt - ce[k + 1][0]), float(np.max(np.abs(xn - ce[k + 1][2]))))
        res[label] = dict(n_expm=len(ce), n_ivp=len(ci), modes_ok=modes_ok,
                          max_dev_first50=first50, agree_1e6_until=t_agree,
                          max_dt_all=float(dt.max()), max_dx_all=float(dx.max()), max_local=loc)
        print(f"[check] {label}: crossings expm {len(ce)}, DOP853 {len(ci)} in [0,{T:g}], "
              f"mode sequence equal: {modes_ok}")
        print(f"        max |dt|,|dx| over first 50 crossings: {first50:.2e}; "
              f"agreement to 1e-6 until t = {t_agree:.1f}; max over all: dt {dt.max():.2e}, dx {dx.max():.2e}")
        print(f"        one-crossing-to-the-next (DOP853 restarted at each exact crossing): max dev {loc:.2e}")
    # Lyapunov spectrum with both integrators, paper point and c = -0.63
    for label, c, Ta in (("paper c=-0.66", -0.66, 5000.0), ("c=-0.63", -0.63, 10000.0)):
        s = Jerk(c=c)
        Tt = 500.0
        t1 = time.time()
        le = lyapunov(s, X0, Tt, Ta)
        t2 = time.time()
        li = lyapunov(s, X0, Tt, Ta, ivp=True)
        t3 = time.time()
        res[label].update(lam_expm=le["lam"], lam_ivp=li["lam"], secs_expm=t2 - t1,
                          secs_ivp=t3 - t2, T_trans=Tt, T_avg=Ta)
        print(f"[check] {label} QR spectrum (transient {Tt:g}, avg {Ta:g}): expm {fmt(le['lam'])}"
              f" ({t2 - t1:.1f}s)   DOP853 {fmt(li['lam'])} ({t3 - t2:.1f}s)")
    res["secs"] = time.time() - t0
    save("check", res)


def cmd_lyap():
    t0 = time.time()
    s = Jerk()
    r = lyapunov(s, X0, 500.0, 5000.0)
    lam = r["lam"]
    out = dict(a=s.a, c=s.c, T_trans=500.0, T_avg=5000.0, lam=lam, lam_half=r["half"],
               sum=float(lam.sum()), ky=ky_dim(lam), stats=s.stats, secs=time.time() - t0)
    # longer run for the 3-decimal claim
    r2 = lyapunov(s, X0, 500.0, 20000.0)
    out.update(lam_20000=r2["lam"])
    out["secs"] = time.time() - t0
    print(f"[lyap] paper point a={s.a} c={s.c}: transient 500, avg 5000: lambda = {fmt(lam, 5)}"
          f"  sum = {lam.sum():+.6f} (c = {s.c})")
    print(f"       after 2500: {fmt(r['half'], 5)};  avg 20000: {fmt(r2['lam'], 5)}")
    print(f"       crossings {s.stats['crossings']}, grazing brackets {s.stats['grazing']}, "
          f"tiny {s.stats['tiny']}; {out['secs']:.1f}s")
    save("lyap", out)


def cmd_orbit():
    t0 = time.time()
    s = Jerk()
    # settle, then take the next section point as the Newton guess
    x = s.advance(X0, 400.0)
    cr = s.crossings(x, 40.0)
    xs = next(c[2] for c in cr if c[1] == L)
    y, Py, DP, times, Mono, hist = find_orbit(s, xs[1:], 4)
    T = float(times.sum())
    mu = np.linalg.eigvals(Mono)
    mu = mu[np.argsort(-np.abs(mu))]
    muP = np.linalg.eigvals(DP)
    fexp = np.log(np.abs(mu)) / T
    # the 4 section points
    pts, yy = [y.copy()], y.copy()
    for k in range(3):
        yy, _, _, _ = return_map(s, yy, 1)
        pts.append(yy.copy())
    # P^1 consistency: period from 1-return times
    print(f"[orbit] Newton residuals: {', '.join(f'{h:.1e}' for h in hist)}")
    print("[orbit] section points (x1=0, x2>0): (x2, x3)")
    for k, p in enumerate(pts):
        print(f"        p{k}: x2 = {p[0]:.10f}  x3 = {p[1]:+.10f}")
    print("[orbit] return times: " + ", ".join(f"{t:.10f}" for t in times) + f";  period T = {T:.10f}")
    print("[orbit] Floquet multipliers (monodromy, with saltation): "
          + ", ".join(f"{m.real:+.10f}{m.imag:+.10f}j" for m in mu))
    print(f"        |mu| = {fmt(np.abs(mu), 10)};  det = {np.prod(mu).real:.6e} vs exp(cT) = {math.exp(s.c * T):.6e}")
    print("        DP^4 eigenvalues: " + ", ".join(f"{m.real:+.10f}{m.imag:+.10f}j" for m in muP))
    print(f"        Floquet exponents ln|mu|/T = {fmt(fexp, 6)}  sum = {fexp.sum():+.6f}")
    out = dict(points=pts, return_times=times, period=T, multipliers_re=mu.real,
               multipliers_im=mu.imag, abs_mu=np.abs(mu), DP_eigs_re=muP.real, DP_eigs_im=muP.imag,
               floquet_exponents=fexp, newton_hist=hist, secs=time.time() - t0)
    try:
        ly = load("lyap")
        print(f"        QR spectrum (lyap): {fmt(ly['lam'], 6)}")
        out["qr_lam"] = ly["lam"]
    except FileNotFoundError:
        pass
    save("orbit", out)


A_GRID = np.linspace(-6.5, -5.0, 61)      # step 0.025 (contains the 31-point grid)
C_GRID = np.linspace(-0.75, -0.55, 41)    # step 0.005 (contains the 21-point grid)
MAP_TT, MAP_TA = 300.0, 1500.0


def cmd_map():
    t0 = time.time()
    os.makedirs(OUT, exist_ok=True)
    path = os.path.join(OUT, "lyap_map.csv")
    rows = []
    with open(path, "w") as fh:
        fh.write(f"# lambda1..3 QR, exact integrator, start (0.1,0,0) (retry perturbed on divergence), "
                 f"transient {MAP_TT:g}, avg {MAP_TA:g}\n")
        fh.write("a,c,lam1,lam2,lam3,retries\n")
        for a in A_GRID:
            for c in C_GRID:
                s = Jerk(a=a, c=c)
                lam, k = lam1_robust(s, MAP_TT, MAP_TA)
                rows.append((a, c, *lam, k))
                fh.write(f"{a:.4f},{c:.4f},{lam[0]:.5f},{lam[1]:.5f},{lam[2]:.5f},{k}\n")
                fh.flush()
            print(f"[map] a = {a:.3f} done ({time.time() - t0:.0f}s)", flush=True)
    arr = np.array(rows)
    summarize_map(arr)


def load_map():
    arr = np.genfromtxt(os.path.join(OUT, "lyap_map.csv"), delimiter=",", skip_header=2)
    return arr


def map_lookup(arr):
    d = {}
    for r in arr:
        d[(round(r[0], 4), round(r[1], 4))] = r[2]
    return d


def robust_on_grid(arr, a, c, frac=0.02):
    """All grid points within +-frac (relative) in a and c: lambda1 >= 0.01 and bounded."""
    sel = (np.abs(arr[:, 0] - a) <= frac * abs(a) + 1e-9) & (np.abs(arr[:, 1] - c) <= frac * abs(c) + 1e-9)
    v = arr[sel, 2]
    return bool(np.all(np.isfinite(v)) and np.all(v >= 0.01)), int(sel.sum())


def summarize_map(arr):
    l1 = arr[:, 2]
    fin = np.isfinite(l1)
    chaos = fin & (l1 >= 0.05)
    per = fin & (l1 < 0.01)
    mid = fin & (l1 >= 0.01) & (l1 < 0.05)
    i = np.nanargmax(l1)
    print(f"[map] {len(arr)} points: chaotic (l1>=0.05) {chaos.sum()}, periodic (l1<0.01) {per.sum()}, "
          f"intermediate {mid.sum()}, diverged from all starts {(~fin).sum()}; "
          f"max l1 = {l1[i]:.4f} at a={arr[i, 0]:.3f}, c={arr[i, 1]:.3f}")
    rob = [(r[0], r[1], r[2]) for r in arr if np.isfinite(r[2]) and r[2] >= 0.05
           and robust_on_grid(arr, r[0], r[1])[0]]
    print(f"[map] grid points with l1>=0.05 and no window/divergence on the grid within +-2%: {len(rob)}")
    for a, c, l in sorted(rob, key=lambda t: -t[2])[:15]:
        print(f"        a={a:.3f} c={c:.3f} l1={l:.4f}")
    # text map
    look = map_lookup(arr)
    print("[map] lambda1 map: rows c (top -0.55), cols a -6.5..-5.0;  '#' >=0.05, '+' 0.01-0.05, '.' <0.01, 'x' diverged")
    for c in C_GRID[::-1]:
        line = ""
        for a in A_GRID:
            v = look.get((round(a, 4), round(c, 4)), np.nan)
            line += "x" if not np.isfinite(v) else ("#" if v >= 0.05 else ("+" if v >= 0.01 else "."))
        print(f"        c={c:+.3f} {line}")
    summ = dict(n=len(arr), chaotic=int(chaos.sum()), periodic=int(per.sum()), intermediate=int(mid.sum()),
                diverged=int((~fin).sum()), max_l1=float(l1[i]), argmax=(float(arr[i, 0]), float(arr[i, 1])),
                robust_grid=rob)
    save("map_summary", summ)
    return summ


def local_box(a, c, frac, step, T_trans=MAP_TT, T_avg=MAP_TA):
    """lambda1 on a relative grid a*(1+i*step), c*(1+j*step), |i*step|,|j*step| <= frac."""
    n = int(round(frac / step))
    pts = []
    for i in range(-n, n + 1):
        for j in range(-n, n + 1):
            aa, cc = a * (1 + i * step), c * (1 + j * step)
            lam, k = lam1_robust(Jerk(a=aa, c=cc), T_trans, T_avg)
            pts.append((i * step, j * step, aa, cc, float(lam[0])))
    return pts


def map_score(arr, a, c, frac=0.02):
    fin = np.isfinite(arr[:, 2])
    sel = (np.abs(arr[:, 0] - a) <= frac * abs(a) + 1e-9) & (np.abs(arr[:, 1] - c) <= frac * abs(c) + 1e-9)
    f = float(np.mean(fin[sel] & (arr[sel, 2] >= 0.05))) if sel.any() else 0.0
    bad = ~fin | (arr[:, 2] < 0.01)
    dist = np.maximum(np.abs(arr[bad, 0] / a - 1), np.abs(arr[bad, 1] / c - 1))
    return f, float(dist.min()) if dist.size else 1.0


def margin(pts, thr=0.01):
    """Chebyshev distance (relative) to the nearest point with lambda1 < thr or divergence."""
    bad = [max(abs(p[0]), abs(p[1])) for p in pts if not (np.isfinite(p[4]) and p[4] >= thr)]
    return min(bad) if bad else None


def cmd_candidates():
    t0 = time.time()
    arr = load_map()
    summarize_map(arr)
    R2s = E_values(50.0, 65.0)
    R2s.setdefault(R2_PAPER, "paper")
    Rvs = E_values(R_K / 0.75, R_K / 0.55)
    Rvs.setdefault(RV_PAPER, "paper")
    # stage 0: lambda1 at every standard-value combination (one or two resistors changed)
    combos = []
    for R2 in sorted(R2s):
        for Rv in sorted(Rvs):
            nchg = int(R2 != R2_PAPER) + int(Rv != RV_PAPER)
            if nchg == 0:
                continue
            a, c = -R2 / R1_K, -R_K / Rv
            lam, k = lam1_robust(Jerk(a=a, c=c), MAP_TT, MAP_TA)
            combos.append(dict(R2=R2, Rv=Rv, tagR2=R2s[R2], tagRv=Rvs[Rv], nchg=nchg, a=a, c=c,
                               l1=float(lam[0])))
    print(f"[cand] stage 0: {len(combos)} standard-value combinations screened ({time.time() - t0:.0f}s)")
    ok0 = [d for d in combos if np.isfinite(d["l1"]) and d["l1"] >= 0.05]
    for d in combos:
        d["grid_robust"] = robust_on_grid(arr, d["a"], d["c"])[0] if d in ok0 else False
    print(f"        with l1 >= 0.05: {len(ok0)} (one-resistor: {sum(d['nchg'] == 1 for d in ok0)});"
          f" also robust on the coarse map: {sum(d['grid_robust'] for d in ok0)}")
    for d in sorted(ok0, key=lambda d: (d["nchg"], -d["l1"])):
        print(f"        R2={d['R2']:.1f}k({d['tagR2']}) Rv={d['Rv']:.1f}k({d['tagRv']}) a={d['a']:.3f} "
              f"c={d['c']:.4f} l1={d['l1']:.4f} changes={d['nchg']} coarse-robust={d['grid_robust']}")
    # coarse robustness score from the map: fraction of map points with l1 >= 0.05 inside the
    # +-2% box, and the (relative, Chebyshev) distance to the nearest map point with l1 < 0.01
    for d in ok0:
        d["map_frac2"], d["map_margin"] = map_score(arr, d["a"], d["c"])
    # stage 1: +-2% box at 0.5% steps for every one-resistor combination and the best
    # two-resistor combinations by map score
    one = [d for d in ok0 if d["nchg"] == 1]
    two = sorted([d for d in ok0 if d["nchg"] == 2],
                 key=lambda d: (-d["map_frac2"], -d["map_margin"], -d["l1"]))
    stage1 = one + two[:6]
    for d in stage1:
        pts = local_box(d["a"], d["c"], 0.02, 0.005)
        d["box2_frac"] = float(np.mean([np.isfinite(p[4]) and p[4] >= 0.05 for p in pts]))
        d["box2_min_l1"] = float(np.nanmin([p[4] for p in pts]))
        d["box2_margin"] = margin(pts)
        mg = d["box2_margin"]
        print(f"[cand] stage 1 R2={d['R2']:.1f}k Rv={d['Rv']:.1f}k (map: {100 * d['map_frac2']:.0f}% chaotic in "
              f"+-2%, window at {100 * d['map_margin']:.1f}%): +-2% box (0.5% steps, {len(pts)} pts) "
              f"{100 * d['box2_frac']:.0f}% chaotic, min l1 = {d['box2_min_l1']:.4f}, nearest window "
              f"{'> 2%' if mg is None else f'{100 * mg:.1f}%'} ({time.time() - t0:.0f}s)", flush=True)

    def key1(d):
        mg = d["box2_margin"] if d["box2_margin"] is not None else 1.0
        return (-mg, -d["box2_frac"], d["nchg"])
    ranked = sorted(stage1, key=key1)
    best = ranked[:3]
    if not any(d["nchg"] == 1 for d in best) and one:
        best = best[:2] + [sorted(one, key=key1)[0]]
    nwin = sum(d["box2_margin"] is None for d in stage1)
    print(f"[cand] {nwin} of {len(stage1)} stage-1 points have no window within +-2% at 0.5% resolution;"
          f" verifying the best {len(best)} (ranked by window margin, then chaotic fraction)")
    # stage 2: finer box (+-2.5%, 0.25% steps) -> margin to the nearest window
    for d in best:
        pts = local_box(d["a"], d["c"], 0.025, 0.0025)
        d["box3_windows"] = [p for p in pts if not (np.isfinite(p[4]) and p[4] >= 0.01)]
        d["box3_n"] = len(pts)
        d["box3_frac"] = float(np.mean([np.isfinite(p[4]) and p[4] >= 0.05 for p in pts]))
        inner = [p for p in pts if max(abs(p[0]), abs(p[1])) <= 0.02 + 1e-12]
        d["box3_frac2"] = float(np.mean([np.isfinite(p[4]) and p[4] >= 0.05 for p in inner]))
        d["margin"] = margin(pts)
        d["box3_min_l1"] = float(np.nanmin([p[4] for p in pts]))
        mtxt = "none within +-2.5%" if d["margin"] is None else f"{100 * d['margin']:.2f}%"
        print(f"[cand] stage 2 R2={d['R2']:.1f}k Rv={d['Rv']:.1f}k: +-2.5% box (0.25% steps, {len(pts)} pts): "
              f"{100 * d['box3_frac']:.0f}% with l1>=0.05 ({100 * d['box3_frac2']:.0f}% inside +-2%), min l1 = "
              f"{d['box3_min_l1']:.4f}, {len(d['box3_windows'])} window pts; nearest window (Chebyshev, "
              f"relative): {mtxt} ({time.time() - t0:.0f}s)", flush=True)
    # stage 3: 20 seeded starts, transient 500 + 5000
    for d in best:
        rng = np.random.default_rng(2024)
        s = Jerk(a=d["a"], c=d["c"])
        lams, ndiv = [], 0
        for k in range(20):
            x0 = X0 + rng.uniform(-0.2, 0.2, 3)
            try:
                lams.append(lyapunov(s, x0, 500.0, 5000.0)["lam"])
            except Diverged:
                ndiv += 1
        if not lams:
            d.update(n_bounded=0, n_diverged=ndiv)
            print(f"[cand] stage 3 R2={d['R2']:.1f}k Rv={d['Rv']:.1f}k: all 20 starts diverged")
            continue
        lams = np.array(lams)
        l1 = lams[:, 0]
        spec = lams.mean(axis=0)
        d.update(l1_mean=float(l1.mean()), l1_min=float(l1.min()), l1_max=float(l1.max()),
                 l1_std=float(l1.std()), n_bounded=len(lams), n_diverged=ndiv,
                 n_chaotic=int((l1 > 0.05).sum()), spectrum=spec, spectrum_sum=float(spec.sum()),
                 ky=ky_dim(spec), ky_min=min(ky_dim(v) for v in lams), ky_max=max(ky_dim(v) for v in lams))
        print(f"[cand] stage 3 R2={d['R2']:.1f}k Rv={d['Rv']:.1f}k (a={d['a']:.4f}, c={d['c']:.5f}): "
              f"20 starts: bounded {len(lams)}, chaotic {d['n_chaotic']}; l1 mean {l1.mean():.4f} "
              f"min {l1.min():.4f} max {l1.max():.4f}; spectrum {fmt(spec, 4)} sum {spec.sum():+.4f}; "
              f"KY {d['ky']:.4f} ({time.time() - t0:.0f}s)", flush=True)
    save("candidates", dict(combos=combos, best=best, secs=time.time() - t0))


def cmd_windows():
    """Re-test the 4 window points nearest to each best candidate: transient 1000, avg 3000,
    from (0.1,0,0) and 3 seeded starts (uniform +-0.2)."""
    t0 = time.time()
    out = []
    for d in load("candidates")["best"]:
        w = sorted(d["box3_windows"], key=lambda p: max(abs(p[0]), abs(p[1])))
        print(f"[win] R2={d['R2']:.1f}k Rv={d['Rv']:.1f}k: {len(w)} window points in the +-2.5% box")
        for p in w[:4]:
            s = Jerk(a=p[2], c=p[3])
            rng = np.random.default_rng(7)
            ls = []
            for k in range(4):
                x0 = X0 if k == 0 else X0 + rng.uniform(-0.2, 0.2, 3)
                try:
                    ls.append(float(lyapunov(s, x0, 1000.0, 3000.0)["lam"][0]))
                except Diverged:
                    ls.append(float("nan"))
            out.append(dict(R2=d["R2"], Rv=d["Rv"], da=p[0], dc=p[1], a=p[2], c=p[3], l1_box=p[4], l1_long=ls))
            print(f"      da={100 * p[0]:+.2f}% dc={100 * p[1]:+.2f}% l1(box)={p[4]:+.4f}; transient 1000 + avg 3000,"
                  f" 4 starts: " + " ".join(f"{v:+.4f}" for v in ls), flush=True)
    save("windows", out)
    print(f"[win] {time.time() - t0:.0f}s")


def _targets():
    tg = [dict(label="paper", a=PAPER["a"], c=PAPER["c"])]
    try:
        for d in load("candidates")["best"]:
            tg.append(dict(label=f"R2={d['R2']:.1f}k Rv={d['Rv']:.1f}k", a=d["a"], c=d["c"]))
    except FileNotFoundError:
        tg.append(dict(label="c=-0.63", a=-5.8, c=-0.63))
    return tg


def cmd_fd():
    t0 = time.time()
    out = []
    for tg in _targets():
        s = Jerk(a=tg["a"], c=tg["c"])
        l_fd = lyap_fd(s, X0, 500.0, 5000.0)
        out.append(dict(tg, l1_fd=l_fd))
        print(f"[fd] {tg['label']} (a={tg['a']:.4f}, c={tg['c']:.5f}): two-trajectory l1 "
              f"(d0=1e-8, renorm 1, transient 500, avg 5000) = {l_fd:+.5f} ({time.time() - t0:.0f}s)", flush=True)
    save("fd", out)


def cmd_psd():
    t0 = time.time()
    out = []
    dt, T = 0.05, 4000.0
    for tg in _targets():
        s = Jerk(a=tg["a"], c=tg["c"])
        x = s.advance(X0, 500.0)
        n = int(round(T / dt))
        x2 = np.empty(n)
        for k in range(n):
            x = s.advance(x, dt)
            x2[k] = x[1]
        f, P = welch(x2 - x2.mean(), fs=1.0 / dt, nperseg=16384)
        i = int(np.argmax(P))
        # parabolic refinement of the peak on the log spectrum
        if 0 < i < len(P) - 1:
            y0, y1, y2 = np.log(P[i - 1:i + 2])
            dlt = 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
        else:
            dlt = 0.0
        fpk = f[i] + dlt * (f[1] - f[0])
        out.append(dict(tg, f_peak=float(f[i]), f_peak_interp=float(fpk), df=float(f[1] - f[0])))
        print(f"[psd] {tg['label']}: x2 peak at {f[i]:.5f} cyc/unit (interp {fpk:.5f}; bin {f[1] - f[0]:.5f};"
              f" period {1 / fpk:.3f}) ({time.time() - t0:.0f}s)", flush=True)
    save("psd", out)


CMDS = dict(check=cmd_check, lyap=cmd_lyap, orbit=cmd_orbit, map=cmd_map, candidates=cmd_candidates,
            windows=cmd_windows, fd=cmd_fd, psd=cmd_psd)


def main():
    which = sys.argv[1:] or ["all"]
    for w in which:
        if w == "all":
            for k in ("check", "lyap", "orbit", "map", "candidates", "windows", "fd", "psd"):
                t = time.time()
                CMDS[k]()
                print(f"== {k}: {time.time() - t:.1f}s", flush=True)
        elif w == "summarize-map":
            summarize_map(load_map())
        else:
            t = time.time()
            CMDS[w]()
            print(f"== {w}: {time.time() - t:.1f}s", flush=True)


if __name__ == "__main__":
    main()
