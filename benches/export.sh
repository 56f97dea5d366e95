#!/usr/bin/env bash
# Speed of `chanmix export` (issue 12) on paper-2d frames, side by side:
# paper-2d with the box pre-filled (about 31,800 particles), STEPS steps
# with a /particles frame every K steps and a checkpoint every C steps,
# then each format exported in turn (xyz, vtu, foxglove), and one checked
# pass over the whole recording that exports nothing (chanmix info),
# in ROUNDS rounds. Reports export's own wall time (--json: the recording
# read, frames built, files written), frames per second and MB/s written.
# Usage: benches/export.sh [STEPS] [K] [C] [ROUNDS]   (default 10000 500 5000 3)
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${1:-10000}
k=${2:-500}
c=${3:-5000}
rounds=${4:-3}
cargo build --release --quiet
bin=target/release/chanmix
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$bin" record --preset paper-2d --set 'particles.initial="filled"' --steps "$steps" --quiet \
  --set record.frame_every="$k" --set record.checkpoint_every="$c" \
  --set record.tracer_every="$steps" -o "$tmp/run.mcap"
"$bin" info --format json "$tmp/run.mcap" > "$tmp/info.json"
python3 - "$tmp/info.json" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
mb = lambda t: d["bytes"][t] / 1e6
print(f"recording: {d['len'] / 1e6:.1f} MB, {d['counts']['/particles']} frames ({mb('/particles'):.1f} MB), "
      f"{len(d['checkpoints'])} checkpoints ({mb('/checkpoint'):.1f} MB)")
PY
report() {
  python3 -c '
import json, sys
fmt = sys.argv[1]
d = json.load(sys.stdin)
s, n, b = d["seconds"], d["frames"], d["bytes"]
per = d["particles"] / max(n, 1)
print(f"  {fmt:<9} {s:6.2f} s  {n:3d} frames  {n / s:6.1f} frames/s  {b / 1e6:7.2f} MB  {b / 1e6 / s:6.1f} MB/s  {per:.0f} particles/frame")' "$1"
}
for r in $(seq "$rounds"); do
  echo "round $r"
  for f in xyz vtu foxglove; do
    out="$tmp/out-$f"; [ "$f" = foxglove ] && out="$tmp/view.mcap"
    "$bin" export "$tmp/run.mcap" --format "$f" -o "$out" --overwrite --quiet --json | report "$f"
  done
  # One checked pass over the whole recording (every chunk decompressed,
  # every CRC and message checked), nothing exported: chanmix info.
  t0=$(date +%s.%N)
  "$bin" info --format json "$tmp/run.mcap" >/dev/null
  t1=$(date +%s.%N)
  python3 -c "import sys; print(f'  read-only {float(sys.argv[2]) - float(sys.argv[1]):6.2f} s (chanmix info: one checked pass over the whole recording, process wall time)')" "$t0" "$t1"
done
