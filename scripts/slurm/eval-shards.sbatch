#!/usr/bin/env bash
# One shard of a grasp stability test per Slurm array task, each writing OUT/part_<task>.json:
#
#   sbatch --array=0-7 scripts/slurm/eval-shards.sbatch
#
# (`scripts/slurm/submit-eval.sh` submits this array and the dependent merge in one go.) A shard
# writes its part atomically, so a failed task can be re-run alone (`sbatch --array=5 …`).
# Settings, by environment variable:
#   DGRASP        the binary                 (default: target/release/dgrasp)
#   POLICY        the policy (a directory, gt-pd or gt-ik)   (default: assets/pretrained/demo)
#   LABELS        the label file             (default: the built-in demo labels)
#   OUT           the parts' directory       (default: runs/eval-shards)
#   DGRASP_ARGS   more eval options, e.g. "--object 4 --shard-order strided"
#SBATCH --job-name=dgrasp-eval
#SBATCH --cpus-per-task=4
#SBATCH --requeue
#SBATCH --output=dgrasp-eval-%A_%a.out
set -euo pipefail
DGRASP="${DGRASP:-target/release/dgrasp}"
POLICY="${POLICY:-assets/pretrained/demo}"
LABELS="${LABELS:-assets/labels/demo_labels.npz}"
OUT="${OUT:-runs/eval-shards}"
mkdir -p "$OUT"
# shellcheck disable=SC2086  # DGRASP_ARGS is a list of options
exec "$DGRASP" eval --policy "$POLICY" --labels "$LABELS" --shard slurm \
  --threads "${SLURM_CPUS_PER_TASK:-1}" --json "$OUT/part_${SLURM_ARRAY_TASK_ID}.json" ${DGRASP_ARGS:-}
