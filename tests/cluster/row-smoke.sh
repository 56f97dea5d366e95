#!/usr/bin/env bash
# End-to-end check of row + the local Slurm cluster with the dummy workflow in example/.
#
# Usage: tests/cluster/row-smoke.sh [SCRATCH_DIR]   (default /tmp/chanmix-slurm)
#
# Brings the cluster up (slurm-up.sh), installs row (row-install.sh), builds a throw-away
# project under $TMPDIR, and checks: status counts, grouping, --dry-run script, local
# execution (--cluster=none), submission to Slurm, no double submission, completion,
# requeue (job keeps its row "submitted" status, gets TERM, restarts after
# `scontrol update starttime=now`), and resubmission after scancel.
# Leaves the cluster running; stop it with slurm-down.sh SCRATCH_DIR.
# Prints "N passed, N failed" at the end; exit status 1 if anything failed.
set -uo pipefail

HERE=$(cd "$(dirname "$0")" && pwd)
SCRATCH=${1:-/tmp/chanmix-slurm}
pass=0; fail=0
ok()   { echo "ok: $*"; pass=$((pass + 1)); }
bad()  { echo "FAIL: $*"; fail=$((fail + 1)); }
check() { local what=$1; shift; if "$@"; then ok "$what"; else bad "$what"; fi; }
die()  { echo "row-smoke: ERROR: $*" >&2; echo "$pass passed, $((fail + 1)) failed"; exit 1; }

eval "$("$HERE/slurm-up.sh" "$SCRATCH" | tail -n 1)" || die "slurm-up.sh failed"
ROW=$("$HERE/row-install.sh" | tail -n 1) || die "row-install.sh failed"
[[ -x $ROW ]] || die "no row binary"

WORK=$(mktemp -d "${TMPDIR:-/tmp}/row-smoke.XXXXXX")
PROJ=$WORK/project
export ROW_HOME=$WORK/home CHANMIX_ROW_CLUSTER=chanmix-test ROW_NO_PROGRESS=true ROW_COLOR=never
mkdir -p "$ROW_HOME/.config/row" "$PROJ/logs"
cp "$HERE/example/clusters.toml" "$HERE/example/launchers.toml" "$ROW_HOME/.config/row/"
cp -r "$HERE/example/workflow.toml" "$HERE/example/actions" "$PROJ/"
cd "$PROJ" || die "cd $PROJ"
echo "row-smoke: project $PROJ, row $ROW, SLURM_CONF=$SLURM_CONF"

# signac-style workspace: workspace/<id>/signac_statepoint.json; ids sort like the seeds.
mkdir_sp() { mkdir -p "workspace/$1"; echo "$2" > "workspace/$1/signac_statepoint.json"; }
for s in 0 1 2 3; do mkdir_sp "s$s" "{\"seed\": $s, \"size\": \"small\"}"; done
for s in 4 5; do mkdir_sp "l$s" "{\"seed\": $s, \"size\": \"large\"}"; done

wait_queue_empty() { # timeout seconds
    local t=$1
    for _ in $(seq $((t * 2))); do [[ -z $(squeue -h -o %A) ]] && return 0; sleep 0.5; done
    return 1
}
status_line() { # action index(1-based among lines of that action) -> "completed submitted eligible waiting"
    "$ROW" show status --all --no-header | awk -v a="$1" -v n="${2:-1}" '$1 == a { if (++k == n) print $2, $3, $4, $5 }'
}

# ---- status and grouping
check "initial status record(small) = 0 0 4 0" test "$(status_line record 1)" == "0 0 4 0"
check "initial status record(large) = 0 0 2 0" test "$(status_line record 2)" == "0 0 2 0"
check "initial status analyze = 0 0 0 6" test "$(status_line analyze)" == "0 0 0 6"
groups=$("$ROW" show directories --action record --no-header | awk 'NF == 0 {g++} NF {print g+0, $1}')
check "small dirs grouped in pairs" test "$(echo "$groups" | awk '$1==0{printf "%s ", $2}')" == "s0 s1 "
check "large dirs alone" test "$(echo "$groups" | awk '$2=="l4"{print $1}')" != "$(echo "$groups" | awk '$2=="l5"{print $1}')"

# ---- dry run
dry=$("$ROW" submit --dry-run -a record 2>&1)
check "dry-run has #SBATCH --partition=test" grep -q '^#SBATCH --partition=test$' <<<"$dry"
check "dry-run has custom --signal" grep -q '^#SBATCH --signal=USR1@60$' <<<"$dry"
check "dry-run uses srun launcher" grep -q 'srun --ntasks=1 --cpus-per-task=2 actions/record.sh' <<<"$dry"
check "dry-run --time=10 for a pair" grep -q '^#SBATCH --time=10$' <<<"$dry"

# ---- local execution of one pair
"$ROW" submit --cluster=none -a record s0 s1 >/dev/null 2>&1
check "local run wrote products" test -e workspace/s0/run.mcap -a -e workspace/s1/run.mcap
check "local env ACTION_CLUSTER=none" grep -q '^ACTION_CLUSTER=none$' workspace/s0/record.env
check "after local run record(small) = 2 0 2 0" test "$(status_line record 1)" == "2 0 2 0"

# ---- submit to Slurm
out=$("$ROW" submit --yes 2>&1)
njobs=$(grep -c '^Row submitted job' <<<"$out")
check "submitted 4 jobs (1 pair, 2 large, 1 analyze)" test "$njobs" -eq 4
again=$("$ROW" submit --yes 2>&1)
check "second submit finds nothing eligible" grep -q 'no eligible jobs' <<<"$again"
check "queued work shows as submitted" test "$(status_line record 2 | awk '{print $2}')" == 2
wait_queue_empty 120 || bad "queue did not drain in 120 s"
check "slurm env ACTION_CLUSTER=chanmix-test" grep -q '^ACTION_CLUSTER=chanmix-test$' workspace/l4/record.env
check "slurm env SLURM_CPUS_PER_TASK=2 (large)" grep -q '^SLURM_CPUS_PER_TASK=2$' workspace/l4/record.env
"$ROW" submit --yes >/dev/null 2>&1
wait_queue_empty 120 || bad "queue did not drain in 120 s"
check "all record complete" test "$(status_line record 1) $(status_line record 2)" == "4 0 0 0 2 0 0 0"
check "all analyze complete" test "$(status_line analyze)" == "6 0 0 0"

# ---- requeue: still "submitted" for row, TERM to the step, prompt restart
mkdir_sp l9 '{"seed": 9, "size": "large"}'
echo 30 > workspace/l9/record.seconds
"$ROW" submit --yes -a record >/dev/null 2>&1
job=$("$ROW" show jobs --short l9)
for _ in $(seq 100); do grep -q start workspace/l9/record.marker 2>/dev/null && break; sleep 0.2; done
t0=$(date +%s.%N)
scontrol requeue "$job"
for _ in $(seq 100); do [[ $(squeue -h -j "$job" -o %T) == PENDING ]] && break; sleep 0.2; done
check "requeued job still submitted for row" grep -q submitted <<<"$("$ROW" show directories --action record l9)"
scontrol update jobid="$job" starttime=now
for _ in $(seq 150); do grep -q 'restart=1 start' workspace/l9/record.marker 2>/dev/null && break; sleep 0.2; done
check "requeued step got TERM" grep -q 'restart=0 got TERM' workspace/l9/record.marker
check "requeued job restarted (SLURM_RESTART_COUNT=1)" grep -q 'restart=1 start' workspace/l9/record.marker
echo "row-smoke: requeue -> restart took $(awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN{printf "%.1f", b-a}') s"

# ---- scancel: row forgets the job, next submit resubmits
scancel "$job"
for _ in $(seq 60); do [[ -z $(squeue -h -j "$job" -o %A 2>/dev/null) ]] && break; sleep 0.5; done
check "cancelled directory eligible again" grep -q eligible <<<"$("$ROW" show directories --action record l9)"
echo 1 > workspace/l9/record.seconds
out=$("$ROW" submit --yes -a record 2>&1)
check "cancelled directory resubmitted" grep -q '^Row submitted job' <<<"$out"
wait_queue_empty 60 || bad "queue did not drain in 60 s"
check "resubmitted directory complete" test -e workspace/l9/run.mcap

echo "row-smoke: work dir $WORK (delete when done)"
echo "$pass passed, $fail failed"
[[ $fail -eq 0 ]]
