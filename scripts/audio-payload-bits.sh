#!/usr/bin/env bash
# The digital payload through the sound card, per bits per symbol: seal a
# file to a fresh identity, send it with `chaomask tx --to audio
# --bits-per-symbol K`, receive it with `chaomask rx --from audio
# --identity`, and print one row per run: bits, tx and rx seeds, level,
# the rx JSON's `.payload` fields (verdict, uncoded symbol error rate,
# noise floor, bits per sample, codewords, worst codeword) and whether
# the opened file is byte-identical to the input (`cmp`).
#
#   cargo build --release --features audio
#   . .ci/audio-loopback.sh && audio_loopback_up
#   scripts/audio-payload-bits.sh [FILE]          # default: samples/speech-16k-mono-s16.wav
#   audio_loopback_down
#
# Environment: CHAOMASK (binary, default target/release/chaomask), BITS
# (default "1 2 3 4 5 6 7 8"), SEEDS (tx seeds, default "1"; rx seed is
# tx seed + 1000), LEVELS (--level-db values, default "-30"). Runs one at
# a time (the loopback is one shared sink). Exits non-zero if any run was
# not ok and identical.
set -euo pipefail

cd "$(dirname "$0")/.."
bin=${CHAOMASK:-target/release/chaomask}
file=${1:-samples/speech-16k-mono-s16.wav}
bits_list=${BITS:-1 2 3 4 5 6 7 8}
seeds=${SEEDS:-1}
levels=${LEVELS:--30}
: "${PULSE_SERVER:?no audio loopback: . .ci/audio-loopback.sh && audio_loopback_up}"

work=$(mktemp -d)
rx_pid=""
cleanup() {
    if [ -n "$rx_pid" ]; then kill "$rx_pid" 2>/dev/null || true; fi
    rm -rf "$work"
}
trap cleanup EXIT

"$bin" keygen --out "$work/key" >/dev/null 2>&1
recipient=$(cat "$work/key/recipient.txt")

printf '# file %s (%s bytes), %s\n' "$file" "$(stat -c %s "$file")" "$("$bin" --version 2>/dev/null || echo chaomask)"
printf '%-4s %-6s %-6s %-6s %-14s %-12s %-12s %-10s %-9s %-6s %-9s %-7s\n' \
    bits txseed rxseed level verdict sym_err_rate noise_floor bits/smp codewords worst identical secs
fail=0
for level in $levels; do
    for k in $bits_list; do
        for seed in $seeds; do
            rxseed=$((seed + 1000))
            out="$work/out.bin"
            rm -f "$out"
            "$bin" rx --from audio --json --accept-timeout-s 30 --seed "$rxseed" \
                --identity "$work/key/identity.txt" --output "$out" --force \
                >"$work/rx.json" 2>"$work/rx.err" &
            rx_pid=$!
            for _ in $(seq 1 200); do
                grep -q 'listening on' "$work/rx.err" 2>/dev/null && break
                sleep 0.05
            done
            t0=$(date +%s.%N)
            "$bin" tx --to audio --quiet --seal "$recipient" --input "$file" \
                --bits-per-symbol "$k" --seed "$seed" --level-db "$level" 2>"$work/tx.err" ||
                { echo "tx failed:"; cat "$work/tx.err"; }
            rc=0
            wait "$rx_pid" || rc=$?
            rx_pid=""
            t1=$(date +%s.%N)
            if [ -s "$work/rx.json" ] && jq -e .payload "$work/rx.json" >/dev/null 2>&1; then
                read -r verdict ser floor bps cw worst < <(jq -r \
                    '.payload | "\(.verdict) \(.uncoded_symbol_error_rate) \(.noise_floor) \(.bits_per_sample) \(.codewords) \(.worst_codeword)"' \
                    "$work/rx.json")
            else
                verdict="rx-exit-$rc" ser=nan floor=nan bps=nan cw=- worst=-
                tail -n 3 "$work/rx.err" | sed 's/^/#   /'
            fi
            if [ -f "$out" ] && cmp -s "$file" "$out"; then ident=yes; else ident=no; fi
            printf '%-4s %-6s %-6s %-6s %-14s %-12.4g %-12.4g %-10.4f %-9s %-6s %-9s %-7.1f\n' \
                "$k" "$seed" "$rxseed" "$level" "$verdict" "$ser" "$floor" "$bps" "$cw" "$worst" "$ident" \
                "$(echo "$t1 - $t0" | bc)"
            if [ "$verdict" != ok ] || [ "$ident" != yes ]; then fail=1; fi
        done
    done
done
exit "$fail"
