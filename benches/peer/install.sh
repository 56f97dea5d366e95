#!/usr/bin/env bash
# Installs LAMMPS (Debian package `lammps`: binary `lmp`, with the GRANULAR
# package and OpenMPI) and python3 (for gen_data.py) if missing, then prints
# the path of the LAMMPS binary. Idempotent; quiet when already installed.
set -euo pipefail

find_lmp() {
    local b
    for b in lmp lmp_serial lmp_stable lmp_mpi; do
        if command -v "$b" >/dev/null 2>&1; then command -v "$b"; return 0; fi
    done
    return 1
}

need=()
find_lmp >/dev/null || need+=(lammps)
command -v python3 >/dev/null 2>&1 || need+=(python3)
command -v mpirun >/dev/null 2>&1 || need+=(openmpi-bin)

if [ ${#need[@]} -gt 0 ]; then
    if [ "$(id -u)" -ne 0 ]; then
        echo "install.sh: need root to apt-get install ${need[*]}" >&2
        exit 1
    fi
    echo "install.sh: installing ${need[*]} from Debian ..." >&2
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq >/dev/null
    apt-get install -y -qq "${need[@]}" >/dev/null
fi

lmp_bin=$(find_lmp) || { echo "install.sh: no LAMMPS binary after install" >&2; exit 1; }
help=$("$lmp_bin" -h 2>/dev/null || true)
if ! grep -qw granular <<<"$help"; then
    echo "install.sh: $lmp_bin lacks pair_style granular (GRANULAR package)" >&2
    exit 1
fi
echo "$lmp_bin"
