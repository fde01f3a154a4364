#!/bin/bash
# A Skein campaign as a Slurm array job: task K of N runs shard K/N of the
# campaign; `skein merge` combines the shards (docs/campaigns.md, which shows this
# file). Set SCENARIO, SEEDS and OUT (defaults below), and --array / --cpus-per-task
# for your cluster, e.g.
#   sbatch --array=0-15 --cpus-per-task=8 tools/slurm/skein-array.sbatch
#SBATCH --job-name=skein-campaign
#SBATCH --array=0-15
#SBATCH --cpus-per-task=8
#SBATCH --time=01:00:00
#SBATCH --output=logs/%x-%a.out
set -euo pipefail
SCENARIO=${SCENARIO:-scenarios/ten-forest.toml}
SEEDS=${SEEDS:-10000}
OUT=${OUT:-shards}
# The campaign's shard count: the array's size, unless set (resubmitting one
# task with --array=K must still say the campaign has N shards).
SHARDS=${SHARDS:-$SLURM_ARRAY_TASK_COUNT}
export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}
srun skein sweep "$SCENARIO" --seeds "$SEEDS" \
    --shard "${SLURM_ARRAY_TASK_ID}/${SHARDS}" \
    --quiet --out "${OUT}/${SLURM_ARRAY_TASK_ID}"
