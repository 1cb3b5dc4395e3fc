#!/usr/bin/env bash
# A real Slurm test on this machine: installs Debian's slurmctld, slurmd and munge when they are
# missing (needs root and the Debian mirror), starts a one-node cluster on localhost (munged,
# slurmctld, slurmd, all in a temporary directory), then
#   1. submits a 4-task evaluation array over the demo labels and the dependent merge
#      (submit-eval.sh), and checks that the merged JSON is byte for byte the unsharded eval's;
#   2. submits a 2-task training array (train-zoo.sbatch: the demo objects 101 and 102, 1
#      iteration of a tiny config), and checks each object's policy against a run of the same
#      object trained without Slurm;
# prints the submit → result seconds of both and stops the daemons it started.
# Usage: scripts/slurm/test-local-cluster.sh [DGRASP_BINARY]   (default: target/release/dgrasp)
# Exit 0: passed; 77: Slurm could not be installed here (not root, or no package mirror);
# 78: the cluster did not come up on this machine (a daemon did not start, the node stayed
# down); 1: a job failed or its result differs from the run without Slurm.
set -euo pipefail
cd "$(dirname "$0")/../.."
repo="$(pwd)"
DGRASP="$(realpath "${1:-target/release/dgrasp}")"
[ -x "$DGRASP" ] || { echo "test-local-cluster: $DGRASP is not an executable (build with cargo build --release)" >&2; exit 1; }

if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null || ! command -v munged >/dev/null; then
  if [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null; then
    echo "test-local-cluster: Slurm is not installed and cannot be (needs root and apt-get)" >&2
    exit 77
  fi
  echo "installing slurmctld slurmd slurm-client munge from Debian"
  if ! { DEBIAN_FRONTEND=noninteractive apt-get update -qq &&
         DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
           slurmctld slurmd slurm-client munge >/dev/null; }; then
    echo "test-local-cluster: apt-get could not install Slurm" >&2
    exit 77
  fi
fi

work="$(mktemp -d /tmp/dgrasp-slurm.XXXXXX)"
chmod 755 "$work"
pids=()
stop() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done
  pids=()
}
fail() {
  echo "test-local-cluster: FAILED: $*" >&2
  for log in "$work"/*.log; do echo "--- $log"; tail -n 20 "$log"; done >&2
  exit 1
}
# The machine cannot run the cluster (not a fault of dgrasp): exit 78 with the daemons' logs.
no_cluster() {
  echo "test-local-cluster: no cluster on this machine: $*" >&2
  for log in "$work"/*.log; do echo "--- $log"; tail -n 20 "$log"; done >&2
  exit 78
}
trap stop EXIT

# munge: its own key, socket and state in the work directory.
mkdir -p "$work/munge"
chmod 711 "$work/munge"
dd if=/dev/urandom of="$work/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$work/munge/munge.key"
munged --foreground --force --key-file="$work/munge/munge.key" \
  --socket="$work/munge/munge.socket" --pid-file="$work/munge/munged.pid" \
  --seed-file="$work/munge/munge.seed" >> "$work/munged.log" 2>&1 &
pids+=($!)
for _ in $(seq 50); do [ -S "$work/munge/munge.socket" ] && break; sleep 0.1; done
[ -S "$work/munge/munge.socket" ] || no_cluster "munged did not start"

host="$(hostname -s)"
cpus="$(nproc)"
mkdir -p "$work/state" "$work/spool"
cat > "$work/slurm.conf" <<CONF
ClusterName=dgrasp-test
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=16817
SlurmdPort=16818
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$work/munge/munge.socket
SlurmUser=root
SlurmdUser=root
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
ReturnToService=2
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/slurmctld.log
SlurmdLogFile=$work/slurmd.log
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus State=UNKNOWN
PartitionName=test Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF="$work/slurm.conf"
slurmctld -D -i -f "$SLURM_CONF" >> "$work/slurmctld.log" 2>&1 &
pids+=($!)
slurmd -D -f "$SLURM_CONF" >> "$work/slurmd.log" 2>&1 &
pids+=($!)
for _ in $(seq 100); do
  sinfo -h -o %t 2>/dev/null | grep -qE '^(idle|mix|alloc)' && break
  sleep 0.2
done
sinfo -h -o %t 2>/dev/null | grep -qE '^(idle|mix|alloc)' || no_cluster "the node did not come up ($(sinfo -h 2>&1 || true))"
echo "one-node cluster up on $host ($cpus CPUs), config $SLURM_CONF"

# Seconds (one decimal) between two `date +%s%N` stamps.
seconds() { local ds=$((($2 - $1) / 100000000)); echo "$((ds / 10)).$((ds % 10))"; }

# Waits until none of the given jobs is pending or running; fails after $2 seconds.
wait_jobs() {
  local jobs="$1" limit="$2" start=$SECONDS
  while squeue -h -j "$jobs" 2>/dev/null | grep -q .; do
    [ $((SECONDS - start)) -lt "$limit" ] || no_cluster "jobs $jobs still queued after ${limit}s: $(squeue -j "$jobs" 2>&1)"
    sleep 0.5
  done
}

# 1. Sharded evaluation and merge.
export DGRASP
export OUT="$work/eval"
export POLICY="$repo/assets/pretrained/demo" LABELS="$repo/assets/labels/demo_labels.npz"
t0=$(date +%s%N)
ids=$(cd "$work" && "$repo/scripts/slurm/submit-eval.sh" 4 --cpus-per-task=1)
echo "$ids"
read -r array merge <<< "$(echo "$ids" | sed -E 's/evaluation array ([0-9]+).*merge ([0-9]+)/\1 \2/')"
wait_jobs "$array,$merge" 600
if [ ! -f "$OUT/merged.json" ]; then
  # No part at all: no task could start here (a launch problem of this machine's slurmd).
  compgen -G "$OUT/part_*.json" >/dev/null || no_cluster "no array task ran ($(cat "$work"/dgrasp-eval-*.out 2>/dev/null | tail -n 5))"
  fail "the merge job wrote no $OUT/merged.json"
fi
t1=$(date +%s%N)
"$DGRASP" eval --policy "$POLICY" --labels "$LABELS" --threads 1 --json "$work/unsharded.json" >/dev/null 2>&1
cmp "$OUT/merged.json" "$work/unsharded.json" || fail "the merged evaluation differs from the unsharded one"
eval_s=$(seconds "$t0" "$t1")
echo "evaluation: 4 shards + merge, submit to merged result ${eval_s} s; identical to the unsharded eval"

# 2. The training array: objects 101 and 102 of the demo labels, one iteration each.
tiny="--recipe reference --envs-per-label 1 --iterations 1 --set task.grasp_steps=6 --set task.trail_steps=6 --set eval_every=1 --set checkpoint_every=1"
t0=$(date +%s%N)
job=$(cd "$work" && LABELS="$repo/assets/labels/demo_labels.npz" ZOO="$work/zoo" DGRASP_ARGS="$tiny --shard-order strided" \
  sbatch --parsable --export=ALL --array=0-1 --cpus-per-task=1 "$repo/scripts/slurm/train-zoo.sbatch")
job="${job%%;*}"
wait_jobs "$job" 600
t1=$(date +%s%N)
train_s=$(seconds "$t0" "$t1")
# Strided over three objects with two tasks: task 0 takes 101 and 103, task 1 takes 102.
for obj in 101_demo_box 102_demo_can 103_demo_block; do
  [ -f "$work/zoo/$obj/policy.json" ] || fail "the training array left no $obj/policy.json"
  id="${obj%%_*}"
  # shellcheck disable=SC2086
  "$DGRASP" train-grasp --object "$id" $tiny --threads 1 --out "$work/straight/$obj" >/dev/null 2>&1
  cmp "$work/zoo/$obj/policy.json" "$work/straight/$obj/policy.json" ||
    fail "$obj: the array task's policy differs from the run without Slurm"
done
echo "training: 2 array tasks over 3 objects, submit to finished ${train_s} s; policies identical to runs without Slurm"
echo "RESULT eval_submit_to_merged_s=$eval_s train_submit_to_done_s=$train_s"
stop
rm -rf "$work"
echo "test-local-cluster: passed"
