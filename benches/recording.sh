#!/usr/bin/env bash
# Recording benchmarks (issue 3), measured side by side in one run:
#  1. overhead of recording at the preset's cadence over the same run
#     unrecorded (quick-2d; `chanmix bench --record-overhead`);
#  2. `replay --verify` wall time on 1 vs 2 threads;
#  3. peak memory (max RSS) of `replay --verify` and `info` on a short and a
#     4x longer recording: bounded by one segment, not by the file's size.
# Usage: benches/recording.sh [STEPS] [REPEATS]    (default 300000 steps, 5 repeats)
# Replay times are best-of the repeats (a shared machine has slow spells).
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${1:-300000}
reps=${2:-5}
cargo build --release --quiet
bin=target/release/chanmix
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
secs() { /usr/bin/time -f "%e" "$@" 2>&1 >/dev/null | tail -1; }
# Side by side in one process, alternating blocks of 10000 steps (separate
# processes differ by more than 3 % from one minute to the next here).
"$bin" bench --record-overhead quick-2d --record-steps "$steps" 2>/dev/null | grep '^bench'
"$bin" record --preset quick-2d --steps "$steps" --quiet --threads 1 --overwrite -o "$tmp/r.mcap" >/dev/null 2>&1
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
