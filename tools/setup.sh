#!/usr/bin/env bash
# Sets codiff up on Debian 12: installs the apt packages it needs (as root, only those missing),
# then configures and builds into build/ with Ninja and ccache.
#   tools/setup.sh            # install + configure + build
#   CODIFF_BUILD_TYPE=RelWithDebInfo tools/setup.sh   # with debug information (default Release)
#   CODIFF_WERROR=OFF tools/setup.sh   # warnings are errors unless turned off (e.g. another compiler)
set -euo pipefail
cd "$(dirname "$0")/.."

PACKAGES=(
  build-essential cmake ninja-build ccache pkg-config git python3
  python3-numpy                        # tests that read and write .npy files as OpenCOOD does
  python3-dev pybind11-dev             # the Python module codiff (tools/python)
  python3-torch                        # the worked example's PyTorch model (tests/python)
  sumo sumo-tools                      # traffic: libsumocpp, libtracicpp, netgenerate, duarouter
  libeigen3-dev libceres-dev           # geometry, pose graph (Levenberg-Marquardt)
  libembree-dev libtbb-dev             # LiDAR ray casting
  libopencv-dev                        # BEV pictures, rotated boxes
  libtorch-dev                         # networks (CPU)
  libyaml-cpp-dev nlohmann-json3-dev libcli11-dev
  libopenmpi-dev openmpi-bin           # codiff sweep under mpirun
  libgtest-dev libgmock-dev libbenchmark-dev
)

tools/apt_install.sh "${PACKAGES[@]}"

cmake -S . -B build -G Ninja \
  -DCMAKE_BUILD_TYPE="${CODIFF_BUILD_TYPE:-Release}" \
  -DCODIFF_WERROR="${CODIFF_WERROR:-ON}" >/dev/null
cmake --build build --parallel "$(nproc)"
echo "setup: built build/codiff"
