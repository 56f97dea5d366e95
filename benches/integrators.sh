#!/usr/bin/env bash
# The multistep integrator against the fixed step in the developed flow of a
# study's recordings (issue 23): `chanmix bench --from` on the complete
# fixed-step points of a workspace, one per (dim, R, contacts), pairs in turn.
#
#   benches/integrators.sh WORKSPACE [--steps N] [--repeats R] [--bin PATH]
#
# Prints a Markdown row per point kind:
#   | dim | R | contacts | point | from step | fixed | multistep | ratios |
# with the particle-steps/s of each run and the ratio of each pair. Run it on a
# quiet machine (stop the study first): the pairs are measured in turn, one
# thread each. The default length is a fifth of a transit, at least 4000 steps.
set -uo pipefail
ws=${1:?usage: benches/integrators.sh WORKSPACE [--steps N] [--repeats R] [--bin PATH]}
shift
steps=""; repeats=2
bin=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)/target/release/chanmix
while [ $# -gt 0 ]; do
    case "$1" in
        --steps) steps=$2; shift ;;
        --repeats) repeats=$2; shift ;;
        --bin) bin=$2; shift ;;
        *) echo "unknown option $1" >&2; exit 2 ;;
    esac
    shift
done
[ -x "$bin" ] || { echo "no chanmix at $bin (cargo build --release, or --bin)" >&2; exit 2; }
echo "| dim | R | contacts | point | fixed [particle-steps/s] | multistep [particle-steps/s] | multistep / fixed |"
echo "|---|---|---|---|---|---|---|"
declare -A seen
for dir in "$ws"/workspace/*/; do
    [ -f "$dir/run.mcap" ] && [ -f "$dir/analysis.json" ] || continue
    key=$(python3 - "$dir" <<'PY'
import json, sys
sp = json.load(open(sys.argv[1] + "/signac_statepoint.json"))
integ = sp.get("numerics", {}).get("integrator", "fixed")
contacts = sp.get("physics", {}).get("contacts", True)
print("skip" if integ != "fixed" else f"{sp['dim']} {sp['reynolds']} {str(contacts).lower()}")
PY
)
    [ "$key" = skip ] && continue
    [ -n "${seen[$key]:-}" ] && continue
    seen[$key]=1
    n=$steps
    if [ -z "$n" ]; then
        n=$(python3 - "$dir" <<'PY'
import json, sys
st = json.load(open(sys.argv[1] + "/status.json"))
print(max(4000, int(st["target"]) // 15))
PY
)
    fi
    out=$("$bin" bench --from "$dir/run.mcap" --steps "$n" --threads 1 --repeats "$repeats" 2>/dev/null)
    f=$(echo "$out" | awk -F'particle_steps_per_s=' '/^bench integrator=fixed/ {printf "%s%s", s, $2; s=", "}')
    m=$(echo "$out" | awk -F'particle_steps_per_s=' '/^bench integrator=multistep/ {printf "%s%s", s, $2; s=", "}')
    r=$(echo "$out" | awk -F'|' '/^\| [0-9]+ \| [0-9]+ \|/ {gsub(/ /, "", $6); printf "%s%s", s, $6; s=", "}')
    set -- $key
    echo "| $1 | $2 | $3 | $(basename "$dir" | cut -c1-8) | $f | $m | $r |"
done
