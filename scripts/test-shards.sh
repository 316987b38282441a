#!/usr/bin/env bash
# Tests the cluster recipe: runs scripts/sweep-array.sbatch as N array
# tasks at once (background jobs with the environment Slurm gives them; no
# Slurm needed), merges the shards, and checks the merged sweep-runs.csv
# and sweep.csv equal, byte for byte, an unsharded run of the same grid.
# N exceeds the grid's points, so some shards are empty. With GNU parallel
# installed, scripts/sweep-parallel.sh gets the same check.
#
#   scripts/test-shards.sh [N]      (CHAOMASK: the binary, default target/release/chaomask)
#
# Run by tests/sweep.rs::the_cluster_recipe_merges_to_the_single_run.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
n=${1:-6}
bin=${CHAOMASK:-$here/../target/release/chaomask}
bin=$(cd "$(dirname "$bin")" && pwd)/$(basename "$bin")
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cd "$work"
# 4 points, 2 seeds each; a short message keeps it to seconds.
grid=(--axis snr_both=20,60 --axis mask=x1,x3 --replicates 2 --duration-s 0.5
      --input "$here/../samples/speech-16k-mono-s16.wav")

"$bin" sweep "${grid[@]}" --out single >/dev/null

pids=()
for i in $(seq 0 $((n - 1))); do
    SLURM_ARRAY_TASK_ID=$i SLURM_ARRAY_TASK_COUNT=$n SLURM_ARRAY_TASK_MIN=0 \
        SLURM_CPUS_PER_TASK=1 CHAOMASK=$bin SWEEP_OUT=array \
        bash "$here/sweep-array.sbatch" "${grid[@]}" >"task-$i.log" 2>&1 &
    pids+=($!)
done
for i in "${!pids[@]}"; do
    wait "${pids[$i]}" || { echo "array task $i failed:"; cat "task-$i.log"; exit 1; }
done
"$bin" sweep merge array/shard-*-of-"$n" --out array/merged >/dev/null
for f in sweep-runs.csv sweep.csv; do
    cmp "single/$f" "array/merged/$f" || { echo "merged $f differs from the single run"; exit 1; }
done
empty=0
for i in $(seq 0 $((n - 1))); do
    rows=$(grep -vc '^#' "array/shard-$i-of-$n/sweep-runs.csv" || true)
    [ "$rows" -eq 1 ] && empty=$((empty + 1))
done
echo "sbatch recipe: $n shards ($empty empty) merged equal the single run"

if command -v parallel >/dev/null; then
    CHAOMASK=$bin bash "$here/sweep-parallel.sh" "$n" par "${grid[@]}" >/dev/null
    for f in sweep-runs.csv sweep.csv; do
        cmp "single/$f" "par/merged/$f" || { echo "GNU parallel: merged $f differs"; exit 1; }
    done
    echo "GNU parallel recipe: $n shards merged equal the single run"
else
    echo "GNU parallel not installed: scripts/sweep-parallel.sh not run"
fi
