#!/usr/bin/env bash
# Cost of the in-recording Foxglove channel (issue 12), side by side:
# paper-2d with the box pre-filled (about 31,800 particles), recorded
# without the channel (E) and with it every K steps (F), alternating, in
# ROUNDS rounds. Reports the recorder's own wall time (setup excluded),
# the extra wall time per point-cloud frame, and the file growth per
# particle-frame (sizes are deterministic).
# Usage: benches/viewers.sh [STEPS] [K] [ROUNDS]   (default 10000 100 3)
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${1:-10000}
k=${2:-100}
rounds=${3:-3}
cargo build --release --quiet
bin=target/release/chanmix
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
common=(--preset paper-2d --set 'particles.initial="filled"' --steps "$steps" --quiet
  --overwrite --set record.checkpoint_every="$steps" --set record.frame_every="$steps"
  --set record.tracer_every="$steps")
wall() { sed -n 's/.* in \([0-9.]*\) s into.*/\1/p'; }
for r in $(seq "$rounds"); do
  e=$("$bin" record "${common[@]}" -o "$tmp/E.mcap" 2>&1 | wall)
  f=$("$bin" record "${common[@]}" --set record.foxglove=true --set record.foxglove_every="$k" \
    -o "$tmp/F.mcap" 2>&1 | wall)
  echo "round $r without_s=$e with_s=$f"
done
frames=$(( steps / k + 1 ))
n=$("$bin" info --format json "$tmp/F.mcap" | python3 -c 'import json,sys; print(sum(json.load(sys.stdin)["last_diagnostics"]["species"]))')
se=$(stat -c %s "$tmp/E.mcap"); sf=$(stat -c %s "$tmp/F.mcap")
json=$("$bin" info --format json "$tmp/F.mcap" | python3 -c 'import json,sys; print(json.load(sys.stdin)["bytes"]["/foxglove/particles"])')
python3 - "$frames" "$n" "$se" "$sf" "$json" <<'PY'
import sys
frames, n, se, sf, js = map(int, sys.argv[1:])
print(f"foxglove frames={frames} particles={n} json_bytes_per_frame={js // frames} "
      f"json_B_per_particle={js / frames / n:.1f} file_growth_per_frame={(sf - se) // frames} "
      f"file_B_per_particle_frame={(sf - se) / frames / n:.1f}")
PY
