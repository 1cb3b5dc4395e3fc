#!/usr/bin/env bash
# Submits a sharded evaluation: SHARDS array tasks of eval-shards.sbatch, then merge.sbatch
# once all of them have succeeded. Usage (the variables as in eval-shards.sbatch):
#
#   POLICY=runs/zoo/4_005_tomato_soup_can LABELS=…/dexycb_test_labels.npz OUT=runs/t1 \
#     scripts/slurm/submit-eval.sh 8 [more sbatch options]
#
# Prints the array's and the merge's job ids.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
shards="${1:?usage: submit-eval.sh SHARDS [sbatch options]}"
shift
case "$shards" in '' | *[!0-9]*) echo "submit-eval.sh: SHARDS must be a positive whole number, got $shards" >&2; exit 2 ;; esac
[ "$shards" -ge 1 ] || { echo "submit-eval.sh: SHARDS must be at least 1" >&2; exit 2; }
array=$(sbatch --parsable --export=ALL "$@" --array="0-$((shards - 1))" "$here/eval-shards.sbatch")
array="${array%%;*}"
merge=$(sbatch --parsable --export=ALL "$@" --dependency="afterok:$array" "$here/merge.sbatch")
echo "evaluation array $array ($shards shards), merge $merge"
