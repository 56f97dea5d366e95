#!/usr/bin/env bash
# Regenerates a committed reproduction report from scratch:
#
#   bash docs/reproduction/regenerate.sh quick          # studies/quick.toml, ~10 min on 2 cores
#   bash docs/reproduction/regenerate.sh paper-high-R   # studies/paper-high-R.toml, ~1.5 h on 2 cores
#
# It lays out the study's workspace under runs/ (or resumes it there: a
# stopped run continues where it stopped), runs every point on this machine
# (JOBS points at a time, default 2), and writes the report into
# docs/reproduction/NAME/ from the points' small results, which it copies
# into docs/reproduction/NAME/results/ (committed: the report regenerates
# from them alone). The recordings stay in runs/NAME (not committed).
set -euo pipefail
cd "$(dirname "$0")/../.."
name="${1:?usage: regenerate.sh quick|paper-high-R}"
study="studies/$name.toml"
[ -f "$study" ] || { echo "no study file $study" >&2; exit 2; }
cargo build --release --quiet
bin=target/release/chanmix
ws="runs/$name"
mkdir -p runs
"$bin" study init "$study" -w "$ws"
"$bin" study run "$ws" --jobs "${JOBS:-2}"
"$bin" study status "$ws"
rm -rf "docs/reproduction/$name"
"$bin" study results "$ws" -o "docs/reproduction/$name/results"
"$bin" study report "docs/reproduction/$name/results" -o "docs/reproduction/$name"
