#!/usr/bin/env bash
# Install glotzerlab's `row` workflow tool into a per-user cache outside the repo.
# Usage: tests/cluster/row-install.sh
# Last stdout line: absolute path of the row binary.
# Env: ROW_VERSION (default pinned below), XDG_CACHE_HOME.
set -euo pipefail

ROW_VERSION="${ROW_VERSION:-1.1.0}"
ROOT="${XDG_CACHE_HOME:-$HOME/.cache}/chanmix-test-tools/row-${ROW_VERSION}"
BIN="$ROOT/bin/row"

if [[ -x "$BIN" ]]; then
    echo "row-install: $BIN already present" >&2
else
    if ! command -v cargo >/dev/null 2>&1; then
        echo "row-install: ERROR: cargo not found in PATH" >&2
        exit 1
    fi
    mkdir -p "$ROOT"
    echo "row-install: cargo install --locked row --version $ROW_VERSION --root $ROOT" >&2
    start=$(date +%s)
    # stdout of cargo goes to stderr so the last stdout line stays the binary path
    cargo install --locked row --version "$ROW_VERSION" --root "$ROOT" 1>&2
    echo "row-install: installed in $(( $(date +%s) - start )) s" >&2
    if [[ ! -x "$BIN" ]]; then
        echo "row-install: ERROR: $BIN missing after cargo install" >&2
        exit 1
    fi
fi
echo "$BIN"
