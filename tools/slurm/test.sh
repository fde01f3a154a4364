#!/usr/bin/env bash
# A real single-node Slurm cluster on this machine (Debian's slurm-wlm and munge,
# installed if missing), a Skein campaign through the documented array job
# (tools/slurm/skein-array.sbatch), `skein merge`, and the merged files compared
# byte for byte with the same campaign run unsharded. Then a killed task: merge
# names the missing shard, resubmitting that task alone completes the campaign.
# The daemons are stopped on exit, also on failure. Needs root (it starts the
# daemons and writes /etc/slurm); prints SKIPPED and exits 0 without it (where
# SKEIN_REQUIRE_SLURM, CI or SKEIN_STRICT is set, as in .ci/run, exits 1).
# Usage: tools/slurm/test.sh [SKEIN_BIN_DIR]   (default target/release)
set -euo pipefail
cd "$(dirname "$0")/../.."
root=$PWD
bin_dir=$(cd "${1:-target/release}" && pwd)
[ -x "$bin_dir/skein" ] || { echo "no skein binary in $bin_dir"; exit 1; }
if [ "$(id -u)" -ne 0 ]; then
  # Where CI, SKEIN_STRICT or SKEIN_REQUIRE_SLURM is set (not 0 or false), a
  # test that cannot run fails.
  required=0
  for v in "${CI:-}" "${SKEIN_STRICT:-}" "${SKEIN_REQUIRE_SLURM:-}"; do
    case "$v" in ""|0|false) ;; *) required=1 ;; esac
  done
  if [ "$required" = 1 ]; then
    echo "FAILED (required): the Slurm test needs root to start slurmctld, slurmd and munged"; exit 1
  fi
  echo "SKIPPED: the Slurm test needs root to start slurmctld, slurmd and munged"; exit 0
fi
start=$(date +%s)
say() { echo "--- slurm test ($(( $(date +%s) - start )) s): $*"; }

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
  say "installing slurm-wlm and munge"
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge >/dev/null
fi

work=$(mktemp -d /tmp/skein-slurm.XXXXXX)
host=$(hostname -s)
cpus=$(nproc)
mem_mb=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 - 512 ))
cleanup() {
  set +e
  scancel --user=root >/dev/null 2>&1
  [ -f "$work/slurmd.pid" ] && kill "$(cat "$work/slurmd.pid")" 2>/dev/null
  [ -f "$work/slurmctld.pid" ] && kill "$(cat "$work/slurmctld.pid")" 2>/dev/null
  [ -f "$work/munged.pid" ] && kill "$(cat "$work/munged.pid")" 2>/dev/null
  sleep 1
  pkill -f "slurmd -f $work" 2>/dev/null; pkill -f "slurmctld -f $work" 2>/dev/null
  rm -rf "$work"
}
trap cleanup EXIT

say "munge"
mkdir -p "$work"/{munge,spool/ctld,spool/d,log,run}
dd if=/dev/urandom bs=1 count=1024 of="$work/munge/munge.key" 2>/dev/null
chmod 400 "$work/munge/munge.key"
munged --force --key-file="$work/munge/munge.key" --socket="$work/munge/socket" \
  --pid-file="$work/munged.pid" --log-file="$work/log/munged.log" --seed-file="$work/munge/seed"
export MUNGE_SOCKET="$work/munge/socket"

say "slurm.conf: one node, $host, $cpus CPUs"
cat > "$work/slurm.conf" <<CONF
ClusterName=skein-test
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$work/munge/socket
CredType=cred/munge
StateSaveLocation=$work/spool/ctld
SlurmdSpoolDir=$work/spool/d
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/log/slurmctld.log
SlurmdLogFile=$work/log/slurmd.log
SlurmctldPort=16817
SlurmdPort=16818
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MpiDefault=none
SchedulerType=sched/backfill
NodeName=$host CPUs=$cpus RealMemory=$mem_mb State=UNKNOWN
PartitionName=main Nodes=$host Default=YES MaxTime=INFINITE State=UP OverSubscribe=YES
CONF
export SLURM_CONF="$work/slurm.conf"
slurmctld -f "$work/slurm.conf"
slurmd -f "$work/slurm.conf"
for _ in $(seq 30); do
  sinfo -h -o %T 2>/dev/null | grep -q idle && break
  sleep 1
done
sinfo

# A campaign small enough for CI: 4 array tasks over 24 seeds of the pair forest.
scenario=scenarios/pair-forest.toml
seeds=24
jobdir="$work/job"
mkdir -p "$jobdir/logs"
export PATH="$bin_dir:$PATH"

submit() {  # ARRAY [EXTRA...] → job id
  local array=$1; shift
  sbatch --parsable --chdir="$jobdir" --array="$array" --cpus-per-task=1 \
    --export=ALL,SCENARIO="$root/$scenario",SEEDS=$seeds,OUT="$jobdir/shards",SHARDS=4 "$@" \
    "$root/tools/slurm/skein-array.sbatch"
}
wait_for() {  # JOBID: until it has left the queue
  for _ in $(seq 600); do
    [ -z "$(squeue -h -j "$1" 2>/dev/null)" ] && return 0
    sleep 1
  done
  echo "job $1 did not finish in 600 s"; squeue; return 1
}

say "the unsharded campaign, locally"
skein sweep "$scenario" --seeds $seeds --quiet --out "$work/local" >/dev/null

say "sbatch --array=0-3"
job=$(submit 0-3)
wait_for "$job"
sacct -j "$job" >/dev/null 2>&1 || true
for k in 0 1 2 3; do
  test -s "$jobdir/shards/$k/runs.csv" || { echo "shard $k missing"; cat "$jobdir"/logs/*; exit 1; }
done
skein merge --out "$jobdir/merged" "$jobdir"/shards/* >/dev/null
for f in runs.csv aggregate.csv aggregate.json; do
  cmp "$jobdir/merged/$f" "$work/local/$f"
done
say "merged = unsharded, byte for byte (runs.csv, aggregate.csv, aggregate.json)"

say "a task killed mid-run"
rm -rf "$jobdir/shards" "$jobdir/merged"
job=$(submit 0-3)
wait_for "$job" &
waiter=$!
# Task 2 is cancelled as soon as it runs: it leaves no finished shard.
for _ in $(seq 100); do
  squeue -h -j "${job}_2" -t RUNNING 2>/dev/null | grep -q . && break
  [ -s "$jobdir/shards/2/runs.csv" ] && break
  sleep 0.1
done
state=$(squeue -h -j "${job}_2" -o %T 2>/dev/null || true)
scancel "${job}_2"
say "task 2 cancelled while ${state:-gone}"
wait $waiter
rm -rf "$jobdir/shards/2"   # whatever a killed task left
if skein merge --out "$jobdir/merged" "$jobdir"/shards/* 2> "$work/merge.err"; then
  echo "merge succeeded without shard 2"; exit 1
fi
cat "$work/merge.err"
grep -q "2" "$work/merge.err"
say "resubmitting task 2 alone"
job=$(submit 2)
wait_for "$job"
skein merge --out "$jobdir/merged" "$jobdir"/shards/* >/dev/null
for f in runs.csv aggregate.csv aggregate.json; do
  cmp "$jobdir/merged/$f" "$work/local/$f"
done
say "passed: the resubmitted campaign equals the unsharded one"

# docs/campaigns.md shows the job script as it is.
python3 - "$root" <<'PY'
import re, sys, pathlib
root = pathlib.Path(sys.argv[1])
doc = (root / "docs/campaigns.md").read_text()
section = doc[doc.index("### Slurm (array job)"):]
block = re.search(r"```bash\n(.*?)```", section, re.S).group(1)
script = (root / "tools/slurm/skein-array.sbatch").read_text()
assert block.rstrip() == script.rstrip(), "docs/campaigns.md's Slurm block differs from tools/slurm/skein-array.sbatch"
print("--- slurm test: docs/campaigns.md shows tools/slurm/skein-array.sbatch as it is")
PY
