#!/usr/bin/env bash
# chaomask simulate sync (exact event-located piecewise-affine flow) against
# scipy's odeint (rtol 1e-9, atol 1e-12) over the same horizon and start,
# both checked against a solve_ivp DOP853 (rtol = atol = 1e-13) integration
# that restarts at every crossing of x1 = 0 / y1 = 0.
#
#   bench/odeint_vs_exact.sh            # duration 300, seed 1
#   DURATION=100 SEED=3 RUNS=30 bench/odeint_vs_exact.sh
#
# Env: VENV (default /tmp/venv-odeint), BUILD (1; 0 skips `cargo build
# --release -p chaomask`), DURATION (300), H_GRID (chaomask's output grid,
# default its own 0.05; odeint uses the same), SEED (1), RUNS (20
# chaomask runs), REPEAT (5 odeint calls), MIN_RATIO (100), CPU (0: pinned
# with taskset when available).  Exits non-zero if a step fails or a
# criterion (speed ratio >= MIN_RATIO, chaomask's errors <= odeint's) fails.
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
VENV=${VENV:-/tmp/venv-odeint}
DURATION=${DURATION:-300}
SEED=${SEED:-1}
RUNS=${RUNS:-20}
REPEAT=${REPEAT:-5}
MIN_RATIO=${MIN_RATIO:-100}
CPU=${CPU:-0}
BIN=$ROOT/target/release/chaomask
PY_SCRIPT=$ROOT/bench/sync_odeint.py

export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1
PIN=()
if command -v taskset >/dev/null 2>&1; then PIN=(taskset -c "$CPU"); fi

TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT

# ---- python venv ---------------------------------------------------------
if [ ! -x "$VENV/bin/python" ]; then
    echo "creating venv $VENV" >&2
    python3 -m venv "$VENV"
fi
if ! "$VENV/bin/python" -c 'import numpy, scipy' 2>/dev/null; then
    "$VENV/bin/pip" install -q numpy scipy
fi
PY=$VENV/bin/python
"$PY" -c 'import numpy, scipy, sys; print("python", sys.version.split()[0], "numpy", numpy.__version__, "scipy", scipy.__version__)' >&2

# ---- chaomask ----------------------------------------------------------------
# BUILD=0 uses the existing binary as is (e.g. while the tree does not compile)
if [ "${BUILD:-1}" != 0 ]; then
    (cd "$ROOT" && "${PIN[@]}" cargo build --release -q -p chaomask -j 1)
fi
[ -x "$BIN" ] || { echo "no $BIN" >&2; exit 1; }

OUT=$TMP/cm
"${PIN[@]}" "$BIN" simulate sync --json --duration "$DURATION" --seed "$SEED" ${H_GRID:+--h "$H_GRID"} \
    --repeat "${REPEAT_CM:-21}" --out "$OUT" --force >"$TMP/chaomask.json"
[ -s "$OUT/sync.csv" ] || { echo "chaomask wrote no sync.csv" >&2; exit 1; }

read -r X0 Y0 H < <("$PY" - "$TMP/chaomask.json" <<'EOF'
import json, sys
d = json.load(open(sys.argv[1]))
print(",".join(repr(v) for v in d["x0"]), ",".join(repr(v) for v in d["y0"]), d["h"])
EOF
)
echo "start: x0 = $X0  y0 = $Y0  (seed $SEED), h = $H, duration $DURATION" >&2

# end-to-end timing of the CLI (process start + integration + CSV/SVG/PNG)
CM_CMD="$BIN simulate sync --json --duration $DURATION --seed $SEED ${H_GRID:+--h $H_GRID} --out $TMP/cm-bench --force"
TIMING=()
if command -v hyperfine >/dev/null 2>&1; then
    "${PIN[@]}" hyperfine -N --warmup 3 --runs "$RUNS" --style none \
        --export-json "$TMP/hyperfine.json" "$CM_CMD" \
        "$BIN simulate sync --json --duration 0.01 --seed $SEED --out $TMP/cm-floor --force" >&2
    TIMING=(--hyperfine-json "$TMP/hyperfine.json")
else
    for _ in $(seq "$RUNS"); do
        s=$(date +%s.%N)
        "${PIN[@]}" $CM_CMD >/dev/null
        e=$(date +%s.%N)
        echo "$s $e"
    done | awk '{print $2 - $1}' | sort -g >"$TMP/loop.txt"
    MED=$(awk '{a[NR]=$1} END {print (NR % 2) ? a[(NR+1)/2] : (a[NR/2] + a[NR/2+1]) / 2}' "$TMP/loop.txt")
    echo "chaomask loop median: $MED s ($RUNS runs, date +%s.%N; includes taskset exec)" >&2
    TIMING=(--chaomask-seconds "$MED")
fi

# ---- scipy ---------------------------------------------------------------------
COMMON=(--x0="$X0" --y0="$Y0" --duration "$DURATION" --h "$H" --at 10,50,100)
"${PIN[@]}" "$PY" "$PY_SCRIPT" "${COMMON[@]}" --rtol 1e-9 --atol 1e-12 --repeat "$REPEAT" \
    >"$TMP/odeint.json"
"${PIN[@]}" "$PY" "$PY_SCRIPT" --reference "${COMMON[@]}" --rtol 1e-13 --atol 1e-13 --repeat 1 \
    >"$TMP/reference.json"
# a looser reference: its distance from the 1e-13 one bounds what the
# reference itself can resolve (the master is chaotic)
"${PIN[@]}" "$PY" "$PY_SCRIPT" --reference "${COMMON[@]}" --rtol 1e-12 --atol 1e-12 --repeat 1 \
    >"$TMP/check.json"

echo
echo "duration $DURATION, seed $SEED, one core; ratio = odeint median / row median"
"$PY" "$PY_SCRIPT" --compare --min-ratio "$MIN_RATIO" \
    --chaomask-json "$TMP/chaomask.json" --chaomask-csv "$OUT/sync.csv" \
    --odeint-json "$TMP/odeint.json" --reference-json "$TMP/reference.json" \
    --check-json "$TMP/check.json" "${TIMING[@]}"
