#!/usr/bin/env bash
# Sets codiff up on Debian 12: installs the apt packages it needs (as root, only those missing),
# then configures and builds into build/ with Ninja and ccache.
#   tools/setup.sh            # install + configure + build
#   CODIFF_BUILD_TYPE=Debug tools/setup.sh
set -euo pipefail
cd "$(dirname "$0")/.."

PACKAGES=(
  build-essential cmake ninja-build ccache pkg-config git python3
  sumo sumo-tools                      # traffic: libsumocpp, libtracicpp, netgenerate, duarouter
  libeigen3-dev libceres-dev           # geometry, pose graph (Levenberg-Marquardt)
  libembree-dev libtbb-dev             # LiDAR ray casting
  libopencv-dev                        # BEV pictures, rotated boxes
  libtorch-dev                         # networks (CPU)
  libyaml-cpp-dev nlohmann-json3-dev libcli11-dev
  libgtest-dev libgmock-dev libbenchmark-dev
)

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "setup: installing ${missing[*]}"
  if [[ $(id -u) -ne 0 ]]; then
    echo "setup: need root to install packages (run as root, or install them yourself)" >&2
    exit 1
  fi
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -q
  apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

werror=OFF
[[ "${CI:-}" == "true" ]] && werror=ON
cmake -S . -B build -G Ninja \
  -DCMAKE_BUILD_TYPE="${CODIFF_BUILD_TYPE:-RelWithDebInfo}" \
  -DCODIFF_WERROR="$werror" >/dev/null
cmake --build build --parallel "$(nproc)"
echo "setup: built build/codiff"
