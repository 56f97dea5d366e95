#!/usr/bin/env bash
# Recording benchmarks (issue 3), measured side by side in one run:
#  1. overhead of `record` at the default cadence over the same `run` unrecorded
#     (quick-2d, alternating, best of N each);
#  2. `replay --verify` wall time on 1 vs 2 threads;
#  3. peak memory (max RSS) of `replay --verify` and `info` on a short and a
#     4x longer recording: bounded by one segment, not by the file's size.
# Usage: benches/recording.sh [STEPS] [REPEATS]    (default 300000 steps, 5 repeats)
# Times are best-of and median-of the repeats (a shared machine has slow spells).
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${1:-300000}
reps=${2:-5}
cargo build --release --quiet
bin=target/release/chanmix
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
secs() { /usr/bin/time -f "%e" "$@" 2>&1 >/dev/null | tail -1; }
runs=(); recs=()
for r in $(seq "$reps"); do
  runs+=("$(/usr/bin/time -f "%e" "$bin" run --preset quick-2d --steps "$steps" --quiet --threads 1 2>&1 >/dev/null | tail -1)")
  recs+=("$(/usr/bin/time -f "%e" "$bin" record --preset quick-2d --steps "$steps" --quiet --threads 1 --overwrite -o "$tmp/r.mcap" 2>&1 >/dev/null | tail -1)")
done
python3 - "$steps" "${runs[*]}" "${recs[*]}" <<'PY'
import statistics as s, sys
steps, runs, recs = sys.argv[1], [float(x) for x in sys.argv[2].split()], [float(x) for x in sys.argv[3].split()]
print(f"record_overhead steps={steps} run_best_s={min(runs)} record_best_s={min(recs)} overhead_best_pct={100*(min(recs)/min(runs)-1):.2f} "
      f"run_median_s={s.median(runs)} record_median_s={s.median(recs)} overhead_median_pct={100*(s.median(recs)/s.median(runs)-1):.2f}")
PY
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
