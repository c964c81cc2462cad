#!/usr/bin/env bash
# clang-tidy with the checks of .clang-tidy over every translation unit of the project listed in
# build/compile_commands.json (written by tools/setup.sh's configure), in parallel; any finding is
# an error and makes the script exit non-zero.
#   tools/tidy.sh                   # every TU of sim/ lidar/ pipeline/ tools/ tests/
#   tools/tidy.sh 'pipeline/calib'  # only TUs whose path matches this regular expression
#   CODIFF_JOBS=4 CODIFF_BUILD_DIR=build tools/tidy.sh
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
build=${CODIFF_BUILD_DIR:-build}
tools/apt_install.sh clang-tidy-14
if [[ ! -f $build/compile_commands.json ]]; then
  echo "tidy: no $build/compile_commands.json (run tools/setup.sh first)" >&2
  exit 1
fi
project="^$root/(sim|lidar|pipeline|tools|tests)/"
files=$project
[[ -n ${1:-} ]] && files="^$root/.*$1"
run-clang-tidy-14 -p "$build" -j "${CODIFF_JOBS:-2}" -quiet -clang-tidy-binary clang-tidy-14 \
  -header-filter="$project" "$files"
