#!/usr/bin/env bash
# Quick start command 2: installs dependencies, builds, and runs every test.
# Usage: scripts/test.sh   (as root on Debian 12; CI runs exactly this via .ci/run)
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/build.sh
build_dir="${DQ_BUILD_DIR:-build}"
(cd "$build_dir" && ctest --output-on-failure -j "${DQ_JOBS:-$(nproc)}" --timeout 900)
# A bounded fuzz smoke (docs/fuzzing.md): the harnesses whose parsers need no simulator, 3 s each
# under ASan+UBSan (clang-14, its own build in build-fuzz/), from libFuzzer seed 1.
# DQ_FUZZ_SMOKE=0 skips it.
if [ "${DQ_FUZZ_SMOKE:-1}" != 0 ]; then
  DQ_FUZZ_ARGS="-seed=1 ${DQ_FUZZ_ARGS:-}" scripts/fuzz.sh --seconds 3 --jobs "${DQ_JOBS:-$(nproc)}" \
    episode safetensors npy pickle yaml protocol xr glove modbus
fi
