#!/usr/bin/env bash
# libFuzzer campaigns over codiff's readers of outside files (tests/fuzz/): installs clang and its
# fuzzer runtime if missing (apt, as root), configures a clang build in build-fuzz/ with
# -DCODIFF_FUZZ=ON (libFuzzer + AddressSanitizer + UndefinedBehaviorSanitizer), builds the targets
# and runs them from the seed corpora in tests/fuzz/corpus/<target>/.
#   tools/fuzz.sh                           # build + the ctest smoke (ctest -L fuzz, 12 s a target)
#   tools/fuzz.sh build                     # configure + build only
#   tools/fuzz.sh run pcd -runs=1000000     # one target; extra arguments go to libFuzzer
#   tools/fuzz.sh run scenario -max_total_time=600
# Targets: pcd opv2v scenario eval detector_config. New inputs are kept in build-fuzz/fuzz/corpus/,
# crashing inputs in build-fuzz/fuzz/artifacts/ (reproduce: build-fuzz/fuzz/<target>_fuzz FILE).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
dir=${CODIFF_FUZZ_DIR:-build-fuzz}
targets=(pcd opv2v scenario eval detector_config)
step=${1:-all}
[[ $# -gt 0 ]] && shift

tools/apt_install.sh clang-14 libclang-rt-14-dev

export UBSAN_OPTIONS="print_stacktrace=1${UBSAN_OPTIONS:+:$UBSAN_OPTIONS}"

if [[ $step == all || $step == build ]]; then
  cmake -S . -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER=clang++-14 \
    -DCODIFF_FUZZ=ON -DCODIFF_SANITIZE=address,undefined -DCODIFF_BUILD_TESTS=OFF >/dev/null
  cmake --build "$dir" --parallel "${CODIFF_JOBS:-$(nproc)}" --target "${targets[@]/%/_fuzz}"
fi
case $step in
  all) ctest --test-dir "$dir" -L fuzz --output-on-failure "$@" ;;
  build) ;;
  run)
    target=${1:?usage: tools/fuzz.sh run <target> [libFuzzer flags]}
    shift
    dict=()
    [[ -f tests/fuzz/$target.dict ]] && dict=(-dict="$root/tests/fuzz/$target.dict")
    mkdir -p "$dir/fuzz/corpus/$target" "$dir/fuzz/artifacts"
    exec "$dir/fuzz/${target}_fuzz" -rss_limit_mb=2048 -timeout=10 -print_final_stats=1 \
      -artifact_prefix="$dir/fuzz/artifacts/$target-" "${dict[@]}" "$@" \
      "$dir/fuzz/corpus/$target" "tests/fuzz/corpus/$target"
    ;;
  *) echo "fuzz: unknown step '$step' (build | run <target> | nothing for build + smoke)" >&2; exit 2 ;;
esac
