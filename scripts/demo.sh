#!/usr/bin/env bash
# Quick start command 1: installs dependencies, builds, and runs the main job on the
# bundled sample data (sample_data/), writing results under out/demo/.
# Usage: scripts/demo.sh   (as root on Debian 12)
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/build.sh
dq="${DQ_BUILD_DIR:-build}/cli/dq"
data=sample_data/pick_place
out=out/demo
mkdir -p "$out"

echo "== dq data info $data"
"$dq" data info "$data"
echo "== dq data validate $data"
"$dq" data validate "$data"
echo "== done: outputs in $out"
