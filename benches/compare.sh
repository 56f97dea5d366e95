#!/usr/bin/env bash
# Side-by-side speed of two builds of chanmix (issue 7: the library refactor
# must not slow anything down): `record`, `resume`, `replay --verify` and
# `analyze --resimulate` of the same quick-2d recording, each run by the old
# and the new binary in alternation, best of REPEATS (a shared machine has
# slow spells, which alternation spreads over both). Also checks that both
# builds write byte-identical recordings.
# Usage: benches/compare.sh [OLD_REV] [STEPS] [REPEATS]
#        (default: the commit before the refactor, 300000 steps, 5 repeats)
set -euo pipefail
cd "$(dirname "$0")/.."
old_rev=${1:-f027b9b}
steps=${2:-300000}
reps=${3:-5}
cargo build --release --quiet
new=target/release/chanmix
old_dir=target/compare/$old_rev
# CHANMIX_OLD_BIN: an already built binary of OLD_REV (skips building it).
if [ -n "${CHANMIX_OLD_BIN:-}" ]; then
  mkdir -p "$old_dir/target/release" && cp "$CHANMIX_OLD_BIN" "$old_dir/target/release/chanmix"
elif [ ! -x "$old_dir/target/release/chanmix" ]; then
  rm -rf "$old_dir"
  git worktree add --force --detach "$old_dir" "$old_rev" >/dev/null
  (cd "$old_dir" && CARGO_TARGET_DIR="$PWD/target" cargo build --release --quiet)
fi
old=$old_dir/target/release/chanmix
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
t() { /usr/bin/time -f "%e" "$@" 2>&1 >/dev/null | tail -1; }
min() { python3 -c "print(min($1,$2))"; }
half=$((steps / 2 / 10000 * 10000))
declare -A best
for k in old new; do for m in record resume replay1 replay2 resim1 resim2; do best[$k.$m]=1e9; done; done
for r in $(seq "$reps"); do
  for k in old new; do
    b=${!k}
    best[$k.record]=$(min "${best[$k.record]}" "$(t "$b" record --preset quick-2d --steps "$steps" --quiet --threads 1 --overwrite -o "$tmp/$k.mcap")")
    # A resume from the middle: index, copy of the first half, second half.
    best[$k.resume]=$(min "${best[$k.resume]}" "$(t "$b" resume "$tmp/$k.mcap" --from-step "$half" --quiet --threads 1 --overwrite -o "$tmp/$k-res.mcap")")
    best[$k.replay1]=$(min "${best[$k.replay1]}" "$(t "$b" replay --verify --threads 1 "$tmp/$k.mcap")")
    best[$k.replay2]=$(min "${best[$k.replay2]}" "$(t "$b" replay --verify --threads 2 "$tmp/$k.mcap")")
    best[$k.resim1]=$(min "${best[$k.resim1]}" "$(t "$b" analyze "$tmp/$k.mcap" --resimulate --from-step 0 --until-step "$steps" --threads 1)")
    best[$k.resim2]=$(min "${best[$k.resim2]}" "$(t "$b" analyze "$tmp/$k.mcap" --resimulate --from-step 0 --until-step "$steps" --threads 2)")
  done
done
cmp "$tmp/old.mcap" "$tmp/new.mcap" && echo "recordings byte-identical: yes"
cmp "$tmp/old-res.mcap" "$tmp/new-res.mcap" && echo "resumed recordings byte-identical: yes"
echo "| measure (best of $reps, $steps steps) | $old_rev [s] | new [s] | new / old |"
echo "|---|---|---|---|"
for m in record resume replay1 replay2 resim1 resim2; do
  o=${best[old.$m]}; n=${best[new.$m]}
  echo "| $m | $o | $n | $(python3 -c "print(round($n/$o,3))") |"
done
