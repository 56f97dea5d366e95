#!/usr/bin/env bash
# Regenerates the reference recordings and their expected diagnostics.
# Run after an intended physics change:   bash recordings/regenerate.sh
# tests/physics/reference.rs replays each recording with --verify and compares its
# last /diagnostics with recordings/expected/*.json.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
bin=target/release/chanmix
mkdir -p recordings/expected
"$bin" record --quiet --overwrite --preset quick-2d --steps 30000 -o recordings/quick-2d.mcap
"$bin" record --quiet --overwrite --preset paper-3d \
  --set domain.lx=0.0008 --set domain.ly=0.0004 --set domain.lz=0.0002 \
  --set 'particles.initial="filled"' --set record.frame_every=2000 --set record.tracer_every=4000 \
  --set record.checkpoint_every=2000 --set 'record.grid=[8,8,4]' --steps 4000 \
  -o recordings/tiny-3d.mcap
for f in quick-2d tiny-3d; do
  "$bin" info --format json "recordings/$f.mcap" > "recordings/expected/$f.info.json"
done
ls -l recordings/*.mcap
