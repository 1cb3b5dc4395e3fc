#!/usr/bin/env bash
# Merges the parts of a sharded evaluation into OUT/merged.json, the report the unsharded
# `dgrasp eval` would write; submitted by `submit-eval.sh` with --dependency=afterok on the
# evaluation array, so it runs once every shard has succeeded (`dgrasp merge` names any
# missing shard). Settings: DGRASP and OUT as for eval-shards.sbatch.
#SBATCH --job-name=dgrasp-merge
#SBATCH --cpus-per-task=1
#SBATCH --output=dgrasp-merge-%j.out
set -euo pipefail
DGRASP="${DGRASP:-target/release/dgrasp}"
OUT="${OUT:-runs/eval-shards}"
exec "$DGRASP" merge "$OUT"/part_*.json --json "$OUT/merged.json"
