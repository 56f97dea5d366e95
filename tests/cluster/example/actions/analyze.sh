#!/bin/bash
# Dummy "analyze" action: analyze.sh WORKSPACE DIR... Writes DIR/analysis.json for each.
ws=$1; shift
for d in "$@"; do
    test -e "$ws/$d/run.mcap" || { echo "analyze: $ws/$d/run.mcap missing" >&2; exit 1; }
    env | grep -E '^(ACTION_|SLURM_JOB_ID=)' | sort > "$ws/$d/analyze.env"
    echo "{\"ndirs\": $#}" > "$ws/$d/analysis.json"
done
