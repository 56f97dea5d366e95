#!/usr/bin/env bash
# chanmix peer benchmark against LAMMPS (see README.md in this folder).
#
#   benches/peer/run.sh [--quick] [--steps2d N] [--steps3d N] [--repeats2d N]
#                       [--repeats3d N] [--no-mpi] [--no-fast] [--no-chanmix]
#                       [--wait-idle SECS]
#
# Prints, per LAMMPS case and process count (best of the repeats):
#   peer case=paper-2d-contacts engine=lammps threads=1 particle_steps_per_s=<v>
#   peer case=paper-3d-contacts engine=lammps threads=1 particle_steps_per_s=<v>
# (engine=lammps-fast: the same physics with gran/hooke + fix nve; threads=2:
# 2 MPI ranks), then runs `target/release/chanmix bench` if it is built and
# prints ours/LAMMPS ratios per chanmix case:
#   ratio case=paper-2d-contacts threads=1 ours/lammps=<r>
# Lines starting with '#' are information only. --wait-idle SECS: before each
# LAMMPS run wait (at most SECS) until the CPUs are idle (shared machines).
set -uo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
root=$(cd "$here/../.." && pwd)

steps2d=3000; steps3d=3000; repeats2d=5; repeats3d=1; warmup=200
use_mpi=1; use_fast=1; use_chanmix=1; wait_idle=0
while [ $# -gt 0 ]; do
    case "$1" in
        --quick) steps2d=500; steps3d=300; repeats2d=1; repeats3d=1; warmup=50 ;;
        --steps2d) steps2d=$2; shift ;;
        --steps3d) steps3d=$2; shift ;;
        --repeats2d) repeats2d=$2; shift ;;
        --repeats3d) repeats3d=$2; shift ;;
        --warmup) warmup=$2; shift ;;
        --no-mpi) use_mpi=0 ;;
        --no-fast) use_fast=0 ;;
        --no-chanmix) use_chanmix=0 ;;
        --wait-idle) wait_idle=$2; shift ;;
        -h|--help) sed -n '2,19p' "$0"; exit 0 ;;
        *) echo "run.sh: unknown option $1" >&2; exit 2 ;;
    esac
    shift
done

lmp=$("$here/install.sh") || { echo "run.sh: LAMMPS not available" >&2; exit 1; }
out="$here/out"
mkdir -p "$out"
version=$("$lmp" -h 2>/dev/null | sed -n 's/^Large-scale Atomic\/Molecular Massively Parallel Simulator - //p' | head -1)
echo "# lammps binary=$lmp version=\"$version\" nproc=$(nproc) load=\"$(cut -d' ' -f1-3 /proc/loadavg)\""

# Same parameters as chanmix's paper-*-contacts benchmark states.
R=1e-5; UMEAN=0.3834; SIGMA=0.3834; SEED=12345
N2=31831;  LX2=0.025; LY2=0.002; LZ2=0
N3=143239; LX3=0.01;  LY3=0.001; LZ3=0.0003

data_file() { # dim -> path of the (cached) data file
    local dim=$1 n lx ly lz f
    if [ "$dim" = 2 ]; then n=$N2 lx=$LX2 ly=$LY2 lz=$LZ2; else n=$N3 lx=$LX3 ly=$LY3 lz=$LZ3; fi
    f="$out/data.${dim}d.n$n.s$SEED"
    if [ ! -s "$f" ] || [ "$f" -ot "$here/gen_data.py" ]; then
        python3 "$here/gen_data.py" "$dim" "$n" "$lx" "$ly" "$lz" "$R" "$UMEAN" "$SIGMA" "$SEED" "$f.tmp" 2>/dev/null \
            && mv "$f.tmp" "$f" || { echo "run.sh: gen_data.py failed for ${dim}d" >&2; return 1; }
    fi
    echo "$f"
}

mpi_ok=0
if [ "$use_mpi" = 1 ] && command -v mpirun >/dev/null 2>&1 && [ "$(nproc)" -ge 2 ]; then
    export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
    if timeout 60 mpirun -np 2 true >/dev/null 2>&1; then mpi_ok=1; fi
fi
nps="1"; [ "$mpi_ok" = 1 ] && nps="1 2"

cpu_busy() { # percent of all CPU time busy over 2 s
    local a b t=0 i
    read -r -a a </proc/stat; sleep 2; read -r -a b </proc/stat
    for i in 1 2 3 4 5 6 7 8; do t=$((t + b[i] - a[i])); done
    [ "$t" -gt 0 ] || { echo 0; return; }
    echo $((100 - 100 * (b[4] - a[4]) / t))
}
await_idle() {
    [ "$wait_idle" -gt 0 ] || return 0
    local end=$(($(date +%s) + wait_idle))
    while [ "$(cpu_busy)" -ge 10 ]; do
        [ "$(date +%s)" -lt "$end" ] || { echo "# warning: CPUs still busy after ${wait_idle}s, running anyway"; return 0; }
    done
}

# one LAMMPS run -> particle-steps/s on stdout (empty on failure)
lammps_rate() { # dim variant np steps data log
    local dim=$1 variant=$2 np=$3 steps=$4 data=$5 log=$6
    local cmd=("$lmp")
    [ "$np" -gt 1 ] && cmd=(mpirun -np "$np" "$lmp")
    (cd "$out" && "${cmd[@]}" -in "$here/in.contacts${dim}d" -var data "$data" \
        -var steps "$steps" -var warmup "$warmup" -var variant "$variant" \
        -log none -nocite -screen "$log" >/dev/null 2>&1) || { echo "# run failed, see $log" >&2; return 1; }
    # mass check: every particle must carry rho (4/3) pi r^3
    awk '/^CHECK dim=.*mass_min=/ {
            for (i = 1; i <= NF; i++) { split($i, kv, "="); v[kv[1]] = kv[2] }
            e = v["expected"] + 0
            if (e <= 0 || (v["mass_min"] - e)^2 > (1e-9 * e)^2 || (v["mass_max"] - e)^2 > (1e-9 * e)^2) bad = 1
            seen = 1 }
         END { exit (seen && !bad) ? 0 : 1 }' "$log" \
        || { echo "# mass check failed, see $log" >&2; return 1; }
    # "Loop time of X on P procs for S steps with N atoms" of the timed run
    # and the "NN.N% CPU use" line after it; prints "<rate> <cpu%>"
    awk '/^TIMED_RUN_START/ { f = 1 }
         f && /^Loop time of/ { if ($4 > 0) rate = sprintf("%.6g", $12 * $9 / $4); next }
         rate != "" && /% CPU use/ { sub(/%/, "", $1); print rate, $1; exit }' "$log"
}

declare -A best
for dim in 2 3; do
    data=$(data_file "$dim") || continue
    if [ "$dim" = 2 ]; then steps=$steps2d reps=$repeats2d; else steps=$steps3d reps=$repeats3d; fi
    variants="std"; [ "$use_fast" = 1 ] && variants="std fast"
    for variant in $variants; do
        engine=lammps; [ "$variant" = fast ] && engine=lammps-fast
        for np in $nps; do
            b=""; bcpu=""
            for ((k = 1; k <= reps; k++)); do
                log="$out/log.${dim}d.$variant.np$np.r$k.txt"
                await_idle
                res=$(lammps_rate "$dim" "$variant" "$np" "$steps" "$data" "$log") || continue
                read -r rate cpu <<<"$res"
                [ -n "${rate:-}" ] || continue
                if [ -z "$b" ] || awk -v a="$rate" -v b="$b" 'BEGIN { exit !(a > b) }'; then b=$rate; bcpu=$cpu; fi
            done
            if [ -n "$b" ]; then
                best[$dim.$engine.$np]=$b
                echo "peer case=paper-${dim}d-contacts engine=$engine threads=$np particle_steps_per_s=$b"
                if awk -v c="$bcpu" 'BEGIN { exit !(c < 90) }'; then
                    echo "# warning: that run got only ${bcpu}% CPU per process: the machine is busy, the number is low"
                fi
            else
                echo "# peer case=paper-${dim}d-contacts engine=$engine threads=$np FAILED (logs in $out)"
            fi
        done
    done
    n=$N2; [ "$dim" = 3 ] && n=$N3
    echo "# paper-${dim}d-contacts: N=$n steps=$steps warmup=$warmup best-of=$reps"
done

[ "$use_chanmix" = 1 ] || exit 0
bin="${CARGO_TARGET_DIR:-$root/target}/release/chanmix"
if [ ! -x "$bin" ]; then
    echo "# chanmix: $bin not built (cargo build --release); no ratios, LAMMPS numbers above"
    exit 0
fi
# CHANMIX_BENCH_ARGS: extra arguments for `chanmix bench` (none by default)
read -r -a extra <<<"${CHANMIX_BENCH_ARGS:-}"
await_idle
bench_out=$("$bin" bench "${extra[@]}" 2>"$out/chanmix-bench.stderr")
rc=$?
echo "$bench_out" >"$out/chanmix-bench.stdout"
lines=$(grep -E '^bench case=paper-[23]d-(full|contacts) threads=[0-9]+ particle_steps_per_s=' <<<"$bench_out" || true)
if [ $rc -ne 0 ] || [ -z "$lines" ]; then
    echo "# chanmix: '$bin bench' failed (exit $rc) or printed no bench lines; see $out/chanmix-bench.std{out,err}; LAMMPS numbers above"
    exit 0
fi
echo "$lines"
for engine in lammps lammps-fast; do
    while read -r _ c t p; do
        case=${c#case=}; threads=${t#threads=}; ours=${p#particle_steps_per_s=}
        dim=${case#paper-}; dim=${dim%%d-*}
        ref=${best[$dim.$engine.$threads]:-}; note=""
        if [ -z "$ref" ]; then ref=${best[$dim.$engine.1]:-}; note=" vs_lammps_threads=1"; fi
        [ -n "$ref" ] || continue
        r=$(awk -v a="$ours" -v b="$ref" 'BEGIN { printf "%.3g", a / b }')
        echo "ratio case=$case threads=$threads ours/$engine=$r$note"
    done <<<"$lines"
done
