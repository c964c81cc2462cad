#!/usr/bin/env bash
# Builds codiff with AddressSanitizer + UndefinedBehaviorSanitizer (gcc) into build-asan/ and runs
# the default test suite under them. Every codiff target is instrumented (codiff_target_defaults);
# SUMO, Embree, libtorch and the other system libraries are not, see tests/sanitizers/.
#   tools/sanitize.sh                    # configure + build + ctest -L default
#   tools/sanitize.sh build              # configure + build only
#   tools/sanitize.sh test [ctest args]  # run the suite on an existing build-asan/
#   CODIFF_SANITIZE=address tools/sanitize.sh   CODIFF_SANITIZE_DIR=build-ubsan ...
# Run tools/setup.sh first (it installs the packages).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
dir=${CODIFF_SANITIZE_DIR:-build-asan}
step=${1:-all}
[[ $# -gt 0 ]] && shift

# Reports abort the process (and so fail the test) with a symbolised stack.
export ASAN_OPTIONS="abort_on_error=1:detect_leaks=1:strict_string_checks=1:detect_stack_use_after_return=1:check_initialization_order=1${ASAN_OPTIONS:+:$ASAN_OPTIONS}"
export LSAN_OPTIONS="suppressions=$root/tests/sanitizers/lsan.supp:print_suppressions=0${LSAN_OPTIONS:+:$LSAN_OPTIONS}"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1${UBSAN_OPTIONS:+:$UBSAN_OPTIONS}"

if [[ $step == all || $step == build ]]; then
  cmake -S . -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCODIFF_SANITIZE="${CODIFF_SANITIZE:-address,undefined}" >/dev/null
  # The build runs the test binaries (gtest discovery), so it needs the options above too.
  cmake --build "$dir" --parallel "${CODIFF_JOBS:-$(nproc)}"
fi
if [[ $step == all || $step == test ]]; then
  ctest --test-dir "$dir" -L default -j "${CODIFF_JOBS:-$(nproc)}" --output-on-failure "$@"
fi
