#!/usr/bin/env bash
# Two-process throughput over loopback TCP at 48 kHz (issue 3's target:
# 10 minutes of audio in under 2 s, memory flat).
#
#   scripts/throughput.sh [RUNS] [-- extra tx flags, e.g. --carrier-hz 3000]
#
# Builds a 10 min 4 s, 48 kHz copy of samples/speech-long (needs sox), then
# per run: starts rx (listening on an OS-chosen loopback port, writing and
# scoring the recovered WAV), starts tx, and times from tx's start to rx's
# exit. Prints each run, then the medians of the end-to-end time, of each
# side's own real-time factor and of each side's peak RSS.
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-5}
shift || true
[ "${1:-}" = "--" ] && shift
cargo build --release -q
bin=$PWD/target/release/chaomask
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
sox samples/speech-long-16k-mono-s16.wav -r 48000 "$work/one.wav"
one=$(soxi -D "$work/one.wav")
n=$(python3 -c "import math; print(math.ceil(604 / $one))")
sox $(for _ in $(seq "$n"); do echo "$work/one.wav"; done) "$work/long.wav"
secs=$(soxi -D "$work/long.wav")
echo "input: $secs s of 48 kHz speech; tx flags: ${*:-(defaults)}"
for i in $(seq "$runs"); do
  rm -f "$work/rec.wav"
  /usr/bin/time -f "%M" -o "$work/rx.rss" "$bin" rx --from tcp://127.0.0.1:0 \
    --output "$work/rec.wav" --reference "$work/long.wav" --json \
    >"$work/rx.json" 2>"$work/rx.err" &
  rxp=$!
  # rx says where it listens on stderr (stdout is its JSON report alone).
  for _ in $(seq 100); do grep -q "listening on" "$work/rx.err" && break; sleep 0.05; done
  ep=$(grep -o "tcp://127[0-9.:]*" "$work/rx.err" | head -1)
  t0=$(date +%s.%N)
  /usr/bin/time -f "%M" -o "$work/tx.rss" "$bin" tx --input "$work/long.wav" --to "$ep" \
    --json "$@" >"$work/tx.json"
  wait "$rxp"
  t1=$(date +%s.%N)
  python3 - "$t0" "$t1" "$secs" "$work" <<'PY'
import json, sys
t0, t1, secs, work = float(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
rx, tx = (json.load(open(f"{work}/{side}.json")) for side in ("rx", "tx"))
rss = lambda side: int(open(f"{work}/{side}.rss").read().split()[-1]) / 1024
print(f"end-to-end {t1 - t0:.3f} s = {secs / (t1 - t0):.0f}x | "
      f"tx {tx['realtime_factor']:.0f}x {rss('tx'):.1f} MB | "
      f"rx {rx['realtime_factor']:.0f}x {rss('rx'):.1f} MB | snr {'identical' if rx.get('identical_to_reference') else format(rx['snr_db'], '.2f') + ' dB'}"
      f" (signal {rx['signal_snr_db']:.2f} dB)",
      flush=True)
PY
done | tee "$work/runs.txt"
python3 - "$work/runs.txt" <<'PY'
import re, statistics, sys
rows = [l for l in open(sys.argv[1]) if l.startswith("end-to-end")]
col = lambda pat: statistics.median(float(re.search(pat, r).group(1)) for r in rows)
print(f"median of {len(rows)}: end-to-end {col(r'end-to-end ([0-9.]+) s'):.3f} s "
      f"({col(r'= ([0-9.]+)x'):.0f}x), tx {col(r'tx ([0-9.]+)x'):.0f}x, "
      f"rx {col(r'rx ([0-9.]+)x'):.0f}x, RSS tx {col(r'x ([0-9.]+) MB . rx'):.1f} MB, "
      f"rx {col(r'rx [0-9.]+x ([0-9.]+) MB'):.1f} MB")
PY
