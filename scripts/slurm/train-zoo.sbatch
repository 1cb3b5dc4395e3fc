#!/usr/bin/env bash
# One grasp policy per object of a label file, one Slurm array task per object:
#
#   sbatch --array=0-19 scripts/slurm/train-zoo.sbatch
#
# Each task trains the object `dgrasp train-grasp --shard slurm` deals it (objects by ascending
# id; with --array=0-N-1 for N objects, one each) into ZOO/<id>_<name>/. The script is safe to
# requeue: a run directory that holds a checkpoint is resumed from it, so a preempted or failed
# node costs at most `checkpoint_every` iterations. Settings, by environment variable:
#   DGRASP        the binary                       (default: target/release/dgrasp)
#   LABELS        the label file                   (default: ../shared/data/labels/dexycb_train_labels.npz)
#   ZOO           the zoo's root directory         (default: runs/zoo)
#   DGRASP_ARGS   more train-grasp options (default recipe: the label search), e.g.
#                 "--recipe reference --iterations 300 --set checkpoint_every=5"
#SBATCH --job-name=dgrasp-zoo
#SBATCH --cpus-per-task=8
#SBATCH --requeue
#SBATCH --output=dgrasp-zoo-%A_%a.out
set -euo pipefail
DGRASP="${DGRASP:-target/release/dgrasp}"
LABELS="${LABELS:-../shared/data/labels/dexycb_train_labels.npz}"
ZOO="${ZOO:-runs/zoo}"
# shellcheck disable=SC2086  # DGRASP_ARGS is a list of options
exec "$DGRASP" train-grasp --labels "$LABELS" --shard slurm --out "$ZOO" \
  --threads "${SLURM_CPUS_PER_TASK:-1}" ${DGRASP_ARGS:-}
