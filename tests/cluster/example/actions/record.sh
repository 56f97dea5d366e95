#!/bin/bash
# Dummy "record" action: record.sh WORKSPACE/DIR. Logs its env and signals, runs for
# DIR/record.seconds (else $RECORD_SECONDS, else 1) seconds, then writes DIR/run.mcap.
d=$1
log() { echo "$(date +%s.%N) job=${SLURM_JOB_ID:-none} step=${SLURM_STEP_ID:-none} restart=${SLURM_RESTART_COUNT:-0} $*" >> "$d/record.marker"; }
trap 'log got USR1' USR1
trap 'log got TERM; exit 143' TERM
log start
env | grep -E '^(ACTION_|SLURM_JOB_ID=|SLURM_STEP_ID=|SLURM_CPUS_PER_TASK=|SLURM_NTASKS=|SLURM_JOB_PARTITION=|SLURM_RESTART_COUNT=)' | sort > "$d/record.env"
secs=$(cat "$d/record.seconds" 2>/dev/null || echo "${RECORD_SECONDS:-1}")
for _ in $(seq $(( secs * 5 ))); do sleep 0.2; done
echo data > "$d/run.mcap"
log done
