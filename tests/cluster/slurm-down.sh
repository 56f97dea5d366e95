#!/usr/bin/env bash
# Stop the single-node Slurm cluster started by slurm-up.sh SCRATCH_DIR.
#
# Usage: tests/cluster/slurm-down.sh SCRATCH_DIR
#
# 1. Cancels every job still known to this cluster (scancel --full) and waits up to 15 s
#    for the queue to drain, so no slurmstepd/job processes outlive the daemons.
# 2. Stops slurmd, then slurmctld, by their pid files in SCRATCH_DIR (TERM, then KILL after 10 s).
# 3. Stops munged only if slurm-up.sh started it (SCRATCH_DIR/munged.ours); a munged that
#    was already running is left alone.
# State (SCRATCH_DIR/state), logs and slurm.conf are kept; delete SCRATCH_DIR to reset.
set -uo pipefail
export PATH="$PATH:/usr/sbin:/sbin"

log() { echo "slurm-down: $*" >&2; }
[[ $# -eq 1 ]] || { echo "usage: $0 SCRATCH_DIR" >&2; exit 2; }
[[ -d $1 ]] || { log "$1 does not exist; nothing to stop"; exit 0; }
SCRATCH=$(cd "$1" && pwd)
export SLURM_CONF="$SCRATCH/slurm.conf"

# True if pid file $1 names a live (non-zombie) process whose command is $2.
pid_alive() {
    local pid
    [[ -f $1 ]] && pid=$(cat "$1" 2>/dev/null) && [[ $pid =~ ^[0-9]+$ ]] || return 1
    [[ -r /proc/$pid/stat && $(awk '{print $3}' "/proc/$pid/stat") != Z ]] || return 1
    [[ $(cat "/proc/$pid/comm" 2>/dev/null) == "$2"* ]]
}

stop_pid() { # name pidfile
    local name=$1 pidf=$2 pid
    pid=$(cat "$pidf")
    log "stopping $name (pid $pid)"
    kill "$pid" 2>/dev/null || return 0
    for _ in $(seq 100); do pid_alive "$pidf" "$name" || return 0; sleep 0.1; done
    log "$name did not exit after TERM; sending KILL"
    kill -9 "$pid" 2>/dev/null || true
}

if pid_alive "$SCRATCH/slurmctld.pid" slurmctld && [[ -f $SLURM_CONF ]]; then
    jobs=$(timeout 10 squeue -h -o %A 2>/dev/null | paste -sd, -)
    if [[ -n $jobs ]]; then
        log "cancelling jobs $jobs"
        timeout 10 scancel --full $(echo "$jobs" | tr , ' ') 2>/dev/null || true
        for _ in $(seq 30); do
            [[ -z $(timeout 10 squeue -h -o %A 2>/dev/null) ]] && break
            sleep 0.5
        done
    fi
fi

for name in slurmd slurmctld; do
    pidf="$SCRATCH/$name.pid"
    if pid_alive "$pidf" "$name"; then
        stop_pid "$name" "$pidf"
    fi
    rm -f "$pidf"
done

if [[ -f $SCRATCH/munged.ours ]]; then
    if pid_alive /run/munge/munged.pid munged; then
        stop_pid munged /run/munge/munged.pid
    fi
    rm -f "$SCRATCH/munged.ours"
fi
log "done"
