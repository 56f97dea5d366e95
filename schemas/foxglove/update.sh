#!/usr/bin/env bash
# Refreshes the Foxglove JSON Schemas chanmix writes into recordings and
# exports (foxglove.PointCloud, foxglove.FrameTransform), from the package
# Foxglove publishes on npm. The files are Foxglove's, not ours: they are
# taken verbatim (pretty-printed by node) so that a viewer's own schema and
# ours are the same document. tests/e2e/viewers.rs checks that the committed
# copies equal the package's.
#
#   bash schemas/foxglove/update.sh [VERSION]     (default: the pinned one)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
version="${1:-$(cat "$here/VERSION")}"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
(cd "$tmp" && npm pack --silent "@foxglove/schemas@$version" >/dev/null && tar xzf foxglove-schemas-*.tgz)
for name in PointCloud FrameTransform; do
  node -e 'const s = require(process.argv[1]); process.stdout.write(JSON.stringify(s[process.argv[2]], null, 2) + "\n")' \
    "$tmp/package/jsonschema" "$name" > "$here/$name.json"
done
echo "$version" > "$here/VERSION"
echo "schemas/foxglove: @foxglove/schemas@$version"
