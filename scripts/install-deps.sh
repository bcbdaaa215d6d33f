#!/usr/bin/env bash
# Installs every package dq needs to build, test and run, by Debian package name.
# Idempotent; run as root on Debian 12 (bookworm). Usage: scripts/install-deps.sh
set -euo pipefail

PACKAGES=(
  # toolchain
  build-essential cmake ninja-build pkg-config git
  # the fuzz harnesses (scripts/fuzz.sh): clang and its libFuzzer/ASan/UBSan runtimes
  clang-14 libclang-rt-14-dev
  # numerics and geometry
  libeigen3-dev libceres-dev libnlopt-cxx-dev libsuitesparse-dev
  # perception
  libopencv-dev libpcl-dev
  # meshes and simulation; EGL surfaceless Mesa for offscreen rendering
  libassimp-dev libmujoco-dev libegl-dev libgl-dev libegl-mesa0 libgl1-mesa-dri
  # distributed training
  libopenmpi-dev openmpi-bin
  # formatting, CLI, JSON, YAML, hardware protocol
  libfmt-dev libcli11-dev nlohmann-json3-dev libyaml-cpp-dev libmodbus-dev
  # the SpaceMouse's client library (spacenavd's protocol; its header includes Xlib's)
  libspnav-dev libx11-dev
  # the teleop page's HTTP + WebSocket server (Boost.Beast, header-only)
  libboost-dev
  # images and compression
  libpng-dev zlib1g-dev
  # SHA-256 (libcrypto)
  libssl-dev
  # tests and benchmarks
  libgtest-dev libgmock-dev libbenchmark-dev python3 python3-numpy python3-pil
  # the teleop page's test runs its JavaScript in a real browser (headless); the video test too
  chromium
  # dataset exports (lib/exports): zarr chunks (Blosc), robomimic HDF5; their tests read them
  # with the field's own readers: h5py, zarr, and npm packages (hyparquet, @mcap/core) under node
  libblosc-dev libhdf5-dev python3-h5py python3-zarr nodejs
)

if [ "$(id -u)" -ne 0 ]; then
  echo "install-deps: error: must run as root (apt-get install)" >&2
  exit 1
fi

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

# Debian's nodejs comes without npm (a separate package); NodeSource's nodejs includes it.
if ! command -v npm > /dev/null; then
  dpkg-query -W -f='${Status}' npm 2>/dev/null | grep -q "install ok installed" || missing+=(npm)
fi

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#PACKAGES[@]} packages already installed"
  exit 0
fi

echo "install-deps: installing ${#missing[@]} packages: ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${missing[@]}"
echo "install-deps: done"
