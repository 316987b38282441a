#!/usr/bin/env bash
# A `chaomask sweep` split into N shards run by GNU parallel on one
# machine (or, with parallel's --sshlogin, on several), then merged.
#
#   scripts/sweep-parallel.sh N OUT [SWEEP FLAGS...]
#   e.g. scripts/sweep-parallel.sh 8 out/sweep-par --axis snr_sync=40:100:20 --axis snr_masked=20:100:20 --replicates 3
#
# Shard I of N (I from 0) writes OUT/shard-I-of-N; the merged result is
# OUT/merged. CHAOMASK is the binary (default target/release/chaomask).
set -euo pipefail
n=${1:?usage: sweep-parallel.sh N OUT [SWEEP FLAGS...]}
out=${2:?usage: sweep-parallel.sh N OUT [SWEEP FLAGS...]}
shift 2
bin=${CHAOMASK:-target/release/chaomask}
mkdir -p "$out"
# The one line: shard {} of N, one thread each, as many at once as cores.
parallel -q --halt now,fail=1 "$bin" sweep "$@" --threads 1 --shard {}/"$n" --out "$out"/shard-{}-of-"$n" --force ::: $(seq 0 $((n - 1)))
"$bin" sweep merge "$out"/shard-*-of-"$n" --out "$out/merged" --force
