#!/usr/bin/env bash
# Regenerates src/helideck/io/console_static/vendor/ from the exact versions pinned in package.json and
# package-lock.json (npm ci: the lock file's integrity hashes are checked). The console never fetches
# anything at run time; this script is the only step that needs the npm registry.
#
#   tools/frontend/vendor.sh            # from anywhere in the repository
#
# To upgrade: edit the versions in package.json, run `npm install --package-lock-only` in tools/frontend,
# then this script, and update the versions in vendor/README.md.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
dest="$root/src/helideck/io/console_static/vendor"

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cp "$here/package.json" "$here/package-lock.json" "$work/"
(cd "$work" && npm ci --ignore-scripts --no-audit --no-fund)

nm="$work/node_modules"
mkdir -p "$dest"
# three ships no minified build any more (r187: build/ has three.module.js and three.core.js only), and
# three.module.js imports ./three.core.js: both are needed, under their own names.
rm -f "$dest"/three.*.js
cp "$nm/three/build/three.module.js" "$dest/three.module.js"
cp "$nm/three/build/three.core.js" "$dest/three.core.js"
cp "$nm/three/LICENSE" "$dest/three.LICENSE"
cp "$nm/uplot/dist/uPlot.esm.js" "$dest/uPlot.esm.js"
cp "$nm/uplot/dist/uPlot.min.css" "$dest/uPlot.min.css"
cp "$nm/uplot/LICENSE" "$dest/uPlot.LICENSE"

three_v="$(node -p "require('$nm/three/package.json').version")"
uplot_v="$(node -p "require('$nm/uplot/package.json').version")"
echo "vendored three $three_v and uPlot $uplot_v into $dest"
