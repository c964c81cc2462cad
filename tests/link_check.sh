#!/usr/bin/env bash
# The pure-math targets (BEV boxes, pose calibration, the drive core) must not pull SUMO, Embree
# or torch: each argument is a test binary that links only such a target; the shared libraries it
# needs must name none of them.
#   tests/link_check.sh build/tests/pipeline/bev_box_test build/tests/calib/aligner_test
set -euo pipefail
status=0
for binary in "$@"; do
  if [[ ! -x "$binary" ]]; then
    echo "link check: $binary is not an executable" >&2
    exit 2
  fi
  pulled=$(ldd "$binary" | grep -Eio 'lib(sumo|tracicpp|embree|torch|c10)[^ ]*' | sort -u || true)
  if [[ -n "$pulled" ]]; then
    echo "link check: $(basename "$binary") pulls $(echo $pulled)" >&2
    status=1
  else
    echo "link check: $(basename "$binary") pulls no SUMO, Embree or torch"
  fi
done
exit $status
