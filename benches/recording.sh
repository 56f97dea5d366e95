#!/usr/bin/env bash
# Recording benchmarks (issue 3), measured side by side in one run:
#  1. overhead of `record` at the default cadence over the same `run` unrecorded
#     (quick-2d, alternating, best of N each);
#  2. `replay --verify` wall time on 1 vs 2 threads;
#  3. peak memory (max RSS) of `replay --verify` and `info` on a short and a
#     4x longer recording: bounded by one segment, not by the file's size.
# Usage: benches/recording.sh [STEPS] [REPEATS]    (default 100000 steps, 3 repeats)
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${1:-100000}
reps=${2:-3}
cargo build --release --quiet
bin=target/release/chanmix
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
secs() { /usr/bin/time -f "%e" "$@" 2>&1 >/dev/null | tail -1; }
best_run=1e9; best_rec=1e9
for r in $(seq "$reps"); do
  t=$(/usr/bin/time -f "%e" "$bin" run --preset quick-2d --steps "$steps" --quiet --threads 1 2>&1 >/dev/null | tail -1)
  best_run=$(python3 -c "print(min($best_run,$t))")
  t=$(/usr/bin/time -f "%e" "$bin" record --preset quick-2d --steps "$steps" --quiet --threads 1 --overwrite -o "$tmp/r.mcap" 2>&1 >/dev/null | tail -1)
  best_rec=$(python3 -c "print(min($best_rec,$t))")
done
echo "record_overhead steps=$steps run_s=$best_run record_s=$best_rec overhead_pct=$(python3 -c "print(round(100*($best_rec/$best_run-1),2))")"
t1=1e9; t2=1e9
for r in $(seq "$reps"); do
  t=$(/usr/bin/time -f "%e" "$bin" replay --verify --threads 1 "$tmp/r.mcap" 2>&1 >/dev/null | tail -1); t1=$(python3 -c "print(min($t1,$t))")
  t=$(/usr/bin/time -f "%e" "$bin" replay --verify --threads 2 "$tmp/r.mcap" 2>&1 >/dev/null | tail -1); t2=$(python3 -c "print(min($t2,$t))")
done
echo "replay_verify steps=$steps threads1_s=$t1 threads2_s=$t2 speedup=$(python3 -c "print(round($t1/$t2,3))")"
"$bin" record --preset quick-2d --steps "$((4 * steps))" --quiet --overwrite -o "$tmp/long.mcap" >/dev/null 2>&1
for f in r long; do
  size=$(stat -c %s "$tmp/$f.mcap")
  rss_v=$(/usr/bin/time -f "%M" "$bin" replay --verify --threads 2 "$tmp/$f.mcap" 2>&1 >/dev/null | tail -1)
  rss_i=$(/usr/bin/time -f "%M" "$bin" info "$tmp/$f.mcap" 2>&1 >/dev/null | tail -1)
  echo "memory file=$f bytes=$size replay_max_rss_kb=$rss_v info_max_rss_kb=$rss_i"
done
