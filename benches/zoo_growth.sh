#!/usr/bin/env bash
# What a full retrain of the three committed zoos adds to the repository when its entries are
# picked the default way (networks only, no optimiser state): in a throw-away clone, every entry
# becomes a networks-only `policy.json` whose weights are random bytes of the entry's layout (as
# incompressible as trained ones, so git's deltas cannot shrink them) and a changed
# `metrics.csv`; the pack size is printed before and after the commit.
# Usage, from the repository root after `cargo build --release`: benches/zoo_growth.sh
set -euo pipefail
BIN=$(realpath "${DGRASP_BIN:-target/release/dgrasp}")
ROOT=$(pwd)
WORK=$(mktemp -d)
git clone -q "$ROOT" "$WORK/clone" && cd "$WORK/clone"
git gc -q
before=$(git count-objects -v | awk '/size-pack/ {print $2}')
n=0
for e in assets/pretrained/dexycb-mc/*/ assets/pretrained/dexycb-syn/*/ assets/pretrained/ho3d-img/*/; do
  [ -f "$e/checkpoints/latest.json" ] || continue
  out="$WORK/pick$n"
  "$BIN" pick-checkpoint "$e/checkpoints/latest.json" --out "$out" > /dev/null 2>&1
  python3 - "$out/policy.json" <<'PY'
import base64, json, os, sys
path = sys.argv[1]
policy = json.load(open(path))
policy["params"] = base64.b64encode(os.urandom(len(base64.b64decode(policy["params"])))).decode()
json.dump(policy, open(path, "w"))
PY
  rm -rf "$e/checkpoints" && cp "$out/policy.json" "$e/policy.json"
  date +%s%N >> "$e/metrics.csv"
  n=$((n + 1))
done
git add -A && git commit -qm "simulated retrain" && git gc -q
after=$(git count-objects -v | awk '/size-pack/ {print $2}')
echo "entries $n; pack ${before} KiB before, ${after} KiB after: +$(( (after - before) / 1024 )) MiB"
rm -rf "$WORK"
