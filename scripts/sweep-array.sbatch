#!/usr/bin/env bash
# One shard of a `chaomask sweep` per task of a Slurm job array, then
# `sweep merge` joins them into exactly what one run writes.
#
#   cargo build --release                                # once, on the login node
#   sbatch --array=0-7 scripts/sweep-array.sbatch [SWEEP FLAGS...]
#   target/release/chaomask sweep merge out/sweep-array/shard-*-of-8 --out out/sweep-array/merged
#
# Task I of an array of N tasks runs `--shard I/N` (I counted from 0, as
# `--shard` takes it; an array 1-8 works too: I is the task id less the
# array's first id). With a fixed array size, more tasks than grid points
# is fine: the spare shards are empty and merge accepts them. The sweep
# flags default to the README's sharded example. Environment: CHAOMASK
# (the binary, default target/release/chaomask), SWEEP_OUT (default
# out/sweep-array). The array must be contiguous (no `:step`).
#SBATCH --job-name=chaomask-sweep
#SBATCH --array=0-7
#SBATCH --cpus-per-task=2
#SBATCH --time=00:30:00
#SBATCH --output=chaomask-sweep-%A_%a.log
set -euo pipefail

: "${SLURM_ARRAY_TASK_ID:?run as a Slurm array task (sbatch --array=0-7 ...)}"
count=${SLURM_ARRAY_TASK_COUNT:?run as a Slurm array task}
first=${SLURM_ARRAY_TASK_MIN:-0}
i=$((SLURM_ARRAY_TASK_ID - first))
n=$count
bin=${CHAOMASK:-target/release/chaomask}
out=${SWEEP_OUT:-out/sweep-array}
if [ "$#" -eq 0 ]; then
    set -- --axis snr_sync=40:100:20 --axis snr_masked=20:100:20 --replicates 3
fi
mkdir -p "$out"
exec "$bin" sweep "$@" --threads "${SLURM_CPUS_PER_TASK:-1}" \
    --shard "$i/$n" --out "$out/shard-$i-of-$n" --force
