#!/usr/bin/env bash
# The simulator-fidelity table of a candidate setting: GT+PD success (the reference's stability
# test) on the DexYCB MC training and test labels and the GraspTTA test labels, and the committed
# tomato-soup-can-holding policy on its 21 training labels, each with the same `--set` overrides
# (for the policy they apply on top of its own config). Writes OUT/<name>.json per measurement and
# prints one row: name, the four success rates, seconds.
#
# Usage (from the repository root, after `cargo build --release`):
#   benches/sim_fidelity.sh --out runs/fidelity --name pgs16 [--data ../shared/data] \
#       [--threads 2] [-- --set sim.internal_pgs_iterations=16 ...]
set -euo pipefail
BIN=${DGRASP_BIN:-target/release/dgrasp}
OUT="" NAME="" DATA=${DGRASP_DATA:-../shared/data} THREADS=2
while [ $# -gt 0 ]; do
  case "$1" in
    --out) OUT=$2; shift 2 ;;
    --name) NAME=$2; shift 2 ;;
    --data) DATA=$2; shift 2 ;;
    --threads) THREADS=$2; shift 2 ;;
    --) shift; break ;;
    *) echo "sim_fidelity.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
[ -n "$OUT" ] && [ -n "$NAME" ] || { echo "sim_fidelity.sh: --out and --name are required" >&2; exit 2; }
[ -x "$BIN" ] || { echo "sim_fidelity.sh: $BIN not found (cargo build --release)" >&2; exit 2; }
mkdir -p "$OUT"
L="$DATA/labels"
success() { awk '$1 == "total" { print $3 }'; }
start=$(date +%s)
row="$NAME"
for set in dexycb_train_labels dexycb_test_labels dexycb_grasptta_test; do
  s=$("$BIN" eval --policy gt-pd --labels "$L/$set.npz" --data "$DATA" --threads "$THREADS" \
      --json "$OUT/$NAME-gtpd-$set.json" "$@" | success)
  row="$row,$s"
done
s=$("$BIN" eval --policy assets/pretrained/tomato-soup-can-holding --labels "$L/dexycb_train_labels.npz" \
    --object 4 --data "$DATA" --threads "$THREADS" --json "$OUT/$NAME-tomato-holding.json" "$@" | success)
echo "$row,$s,$(( $(date +%s) - start ))"
