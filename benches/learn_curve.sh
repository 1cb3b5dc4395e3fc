#!/usr/bin/env bash
# Time-to-hold: trains one object's training labels from random initialisation for a wall-clock
# budget (and at most --max-iterations, so curves can be compared at equal environment steps)
# and, every N iterations, runs the stability test (the reference's protocol) on the
# object's training labels and on its test labels. Writes OUT/curve.csv:
#   iteration, train_seconds, env_steps, train_success, test_success
# train_seconds counts training only (the evaluations are measurement, not learning).
# Time-to-hold is the first row with train_success >= 0.8.
# --eval-every 0: one training run with the config's own iterations (e.g. the label-search
# recipe, train-grasp's default, whose search is the whole run), then one evaluation. With
# --eval-every N > 0 the run is PPO in steps of N iterations: the reference's recipe
# (`--recipe reference`) unless the train-grasp options name `--recipe` or `--config`.
#
# Usage (from the repository root, after `cargo build --release`):
#   benches/learn_curve.sh --out runs/curve-cracker --object 2 \
#       --train-labels ../shared/data/labels/dexycb_train_labels.npz \
#       --test-labels ../shared/data/labels/dexycb_test_labels.npz \
#       [--budget-min 30] [--max-iterations N] [--eval-every 10] [--threads 2] \
#       [-- train-grasp options, e.g. --set k=v]
set -euo pipefail
BIN=${DGRASP_BIN:-target/release/dgrasp}
OUT="" OBJECT="" TRAIN="" TEST="" BUDGET_MIN=30 MAX_IT=0 EVERY=10 THREADS=2
while [ $# -gt 0 ]; do
  case "$1" in
    --out) OUT=$2; shift 2 ;;
    --object) OBJECT=$2; shift 2 ;;
    --train-labels) TRAIN=$2; shift 2 ;;
    --test-labels) TEST=$2; shift 2 ;;
    --budget-min) BUDGET_MIN=$2; shift 2 ;;
    --max-iterations) MAX_IT=$2; shift 2 ;;
    --eval-every) EVERY=$2; shift 2 ;;
    --threads) THREADS=$2; shift 2 ;;
    --) shift; break ;;
    *) echo "learn_curve.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
for v in OUT OBJECT TRAIN TEST; do
  if [ -z "${!v}" ]; then echo "learn_curve.sh: --$(echo $v | tr A-Z a-z | sed 's/train/train-labels/;s/test/test-labels/') is required" >&2; exit 2; fi
done
[ -x "$BIN" ] || { echo "learn_curve.sh: $BIN not found (cargo build --release)" >&2; exit 2; }
RUN="$OUT/run"
mkdir -p "$OUT"
RECIPE=()
if [ "$EVERY" != 0 ] && ! printf '%s\n' "$@" | grep -qx -e --config -e --recipe; then
  RECIPE=(--recipe reference)
fi
CSV="$OUT/curve.csv"
# The stability test's total success from eval's table (the row named "total", third column).
success() { awk '$1 == "total" { print $3 }'; }
if [ -f "$CSV" ] && [ "$(wc -l < "$CSV")" -gt 1 ]; then
  IT=$(tail -n 1 "$CSV" | cut -d, -f1)
  SPENT=$(tail -n 1 "$CSV" | cut -d, -f2)
else
  echo "iteration,train_seconds,env_steps,train_success,test_success" > "$CSV"
  IT=0 SPENT=0
fi
BUDGET_S=$(awk -v m="$BUDGET_MIN" 'BEGIN { print m * 60 }')
# Another evaluation while the budget lasts and the iteration cap (0: none) is not reached.
ONCE=0
if [ "$EVERY" = 0 ]; then
  [ -d "$RUN" ] && { echo "learn_curve.sh: --eval-every 0 trains once; $RUN exists" >&2; exit 2; }
  ONCE=1
fi
while awk -v s="$SPENT" -v b="$BUDGET_S" -v i="$IT" -v m="$MAX_IT" 'BEGIN { exit !(s < b && (m == 0 || i < m)) }'; do
  T0=$(date +%s.%N)
  if [ "$ONCE" = 1 ]; then
    "$BIN" train-grasp --labels "$TRAIN" --object "$OBJECT" --threads "$THREADS" \
      --set eval_every=0 --out "$RUN" "$@" > "$OUT/train.log" 2>&1
    IT=$(grep -o '"iteration": *[0-9]*' "$RUN/checkpoints/latest.json" | head -n 1 | grep -o '[0-9]*$')
  elif [ -d "$RUN/checkpoints" ]; then
    IT=$((IT + EVERY))
    "$BIN" train-grasp --resume "$RUN" --iterations "$IT" --threads "$THREADS" > "$OUT/train.log" 2>&1
  else
    IT=$((IT + EVERY))
    "$BIN" train-grasp --labels "$TRAIN" --object "$OBJECT" --iterations "$IT" --threads "$THREADS" \
      "${RECIPE[@]}" --set eval_every=0 --set checkpoint_every="$EVERY" --out "$RUN" "$@" > "$OUT/train.log" 2>&1
  fi
  T1=$(date +%s.%N)
  SPENT=$(awk -v s="$SPENT" -v a="$T0" -v b="$T1" 'BEGIN { printf "%.1f", s + b - a }')
  if [ -f "$RUN/metrics.csv" ]; then
    # The env_steps column of the last row of metrics.csv (found by its header name).
    STEPS=$(awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) if ($i == "env_steps") c = i } END { print $c }' "$RUN/metrics.csv")
  else
    # No PPO iteration ran (a search-only run): the steps its checkpoint counts.
    STEPS=$(grep -o '"env_steps": *[0-9]*' "$RUN/checkpoints/latest.json" | tail -n 1 | grep -o '[0-9]*$')
  fi
  TR=$("$BIN" eval --policy "$RUN" --labels "$TRAIN" --object "$OBJECT" --threads "$THREADS" 2>/dev/null | success)
  TE=$("$BIN" eval --policy "$RUN" --labels "$TEST" --object "$OBJECT" --threads "$THREADS" 2>/dev/null | success)
  echo "$IT,$SPENT,$STEPS,$TR,$TE" | tee -a "$CSV"
  [ "$ONCE" = 1 ] && break
done
