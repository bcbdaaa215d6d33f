#!/usr/bin/env bash
# Installs the dependencies (Debian packages) and builds dq in ./build (Release).
# Usage: scripts/build.sh [extra cmake -D options]
# Env: DQ_BUILD_DIR (default build), DQ_JOBS (default: number of cores).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "$(id -u)" -eq 0 ]; then
  scripts/install-deps.sh
else
  echo "build: not root; skipping scripts/install-deps.sh (run it with sudo if configure fails)" >&2
fi
build_dir="${DQ_BUILD_DIR:-build}"
jobs="${DQ_JOBS:-$(nproc)}"
# Ninja when it is there (scripts/install-deps.sh installs ninja-build): it schedules the whole
# build as one graph and starts faster than make. A build folder keeps the generator it has.
gen=()
if [ ! -f "$build_dir/CMakeCache.txt" ] && command -v ninja > /dev/null; then
  gen=(-G Ninja)
fi
cmake -S . -B "$build_dir" "${gen[@]}" -DCMAKE_BUILD_TYPE=Release "$@"
cmake --build "$build_dir" -j "$jobs"
