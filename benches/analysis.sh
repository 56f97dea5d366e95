#!/usr/bin/env bash
# Analyser benchmarks (issue 4), measured side by side in one run:
#  1. `analyze` from the recorded /slices base grid on a recording of STEPS
#     steps (target: under 1 s);
#  2. `analyze --resimulate` over all STEPS steps on 1 and 2 threads against
#     `run` of the same steps on 1 thread (target: within 1.2x; faster with
#     more threads);
#  3. peak memory (max RSS) of the re-simulation on a recording and on one
#     4x longer: bounded by the segments in flight, not by the file's size.
# Usage: benches/analysis.sh [STEPS] [REPEATS]    (default 100000 steps, 3 repeats)
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${1:-100000}
reps=${2:-3}
cargo build --release --quiet
bin=target/release/chanmix
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
t() { /usr/bin/time -f "%e" "$@" 2>&1 >/dev/null | tail -1; }
rss() { /usr/bin/time -f "%M" "$@" 2>&1 >/dev/null | tail -1; }
min() { python3 -c "print(min($1,$2))"; }
"$bin" record --preset quick-2d --steps "$steps" --quiet --overwrite -o "$tmp/r.mcap" >/dev/null 2>&1
"$bin" record --preset quick-2d --steps "$((4 * steps))" --quiet --overwrite -o "$tmp/long.mcap" >/dev/null 2>&1
base=1e9; run1=1e9; res1=1e9; res2=1e9
for r in $(seq "$reps"); do
  base=$(min "$base" "$(t "$bin" analyze "$tmp/r.mcap" --base-only)")
  run1=$(min "$run1" "$(t "$bin" run --preset quick-2d --steps "$steps" --quiet --threads 1)")
  res1=$(min "$res1" "$(t "$bin" analyze "$tmp/r.mcap" --resimulate --from-step 0 --until-step "$steps" --threads 1)")
  res2=$(min "$res2" "$(t "$bin" analyze "$tmp/r.mcap" --resimulate --from-step 0 --until-step "$steps" --threads 2)")
done
echo "analyze_base steps=$steps seconds=$base"
echo "analyze_resimulate steps=$steps run_threads1_s=$run1 resim_threads1_s=$res1 resim_threads2_s=$res2 resim1/run=$(python3 -c "print(round($res1/$run1,3))") speedup2=$(python3 -c "print(round($res1/$res2,3))")"
for f in r long; do
  n=$steps; [ "$f" = long ] && n=$((4 * steps))
  echo "memory file=$f bytes=$(stat -c %s "$tmp/$f.mcap") resim_max_rss_kb=$(rss "$bin" analyze "$tmp/$f.mcap" --resimulate --from-step 0 --until-step "$n" --threads 2) base_max_rss_kb=$(rss "$bin" analyze "$tmp/$f.mcap" --base-only)"
done
