#!/usr/bin/env bash
# Quick start command 2: installs dependencies, builds, and runs every test.
# Usage: scripts/test.sh   (as root on Debian 12; CI runs exactly this via .ci/run)
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/build.sh
build_dir="${DQ_BUILD_DIR:-build}"
cd "$build_dir"
ctest --output-on-failure -j "${DQ_JOBS:-$(nproc)}" --timeout 900
