#!/usr/bin/env bash
# The detector's ego-only metrics on held-out seeds: every shipped scenario (spider's network kind
# is never used for training) with `codiff detect --seeds`, then one Markdown table of AP with
# episode-bootstrap intervals, heading errors and recall by class. Finished scenarios are kept,
# so an interrupted study resumes.
#
#   tools/detector_study.sh OUT [WEIGHTS] [SEEDS] [FRAMES] [SCAN_EVERY]
#     OUT         folder for each scenario's files and OUT/detector.md
#     WEIGHTS     default: the shipped weights
#     SEEDS       comma-separated, default 21,22,23 (training episodes use seeds >= 1000)
#     FRAMES      ticks per episode, default 100
#     SCAN_EVERY  evaluate every N-th tick, default 5
#
# Uses build/codiff (CODIFF=... to use another binary) and jq (installed through apt if missing).
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
out=${1:?usage: tools/detector_study.sh OUT [WEIGHTS] [SEEDS] [FRAMES] [SCAN_EVERY]}
weights=${2:-}
seeds=${3:-21,22,23}
frames=${4:-100}
scan_every=${5:-5}
codiff=${CODIFF:-$here/build/codiff}
"$here/tools/apt_install.sh" jq
[[ -x $codiff ]] || { echo "detector_study: $codiff is not built (tools/setup.sh)" >&2; exit 1; }
mkdir -p "$out"

scenarios=(urban_grid intersection dense_jam highway spider)
for name in "${scenarios[@]}"; do
  [[ -f $out/${name}_quality.json ]] && continue
  args=("$here/scenarios/$name.yaml" --seeds "$seeds" --frames "$frames" --scan-every "$scan_every"
    --out "$out/$name")
  [[ -n $weights ]] && args+=(--weights "$weights")
  echo "detector_study: $name" >&2
  "$codiff" detect "${args[@]}" > "$out/$name.txt"
done

{
  echo "Seeds $seeds, $frames ticks, every ${scan_every}th evaluated; ego-only, vehicles with >= 5"
  echo "ego points (1-4: don't care), +-48 m, global sorting; [95 % episode-bootstrap interval]."
  echo
  echo "| scenario | AP@0.5 | AP@0.7 | heading median / p90 (deg) | flips | recall by class (IoU 0.5, score >= 0.3) | ms/frame |"
  echo "|---|---|---|---|---|---|---|"
  for name in "${scenarios[@]}"; do
    jq -r --arg name "$name" '
      def f3: (. * 1000 | round) / 1000 | tostring;
      def ap(k): "\(.[k].ap | f3) [\(.[k].low | f3), \(.[k].high | f3)]";
      "| \($name) | \(ap("ap@0.5")) | \(ap("ap@0.7")) | "
      + "\(.median_heading_deg * 100 | round / 100) / \(.p90_heading_deg * 100 | round / 100) | "
      + "\(.flip_rate * 1000 | round / 10) % | "
      + ([.recall_by_class | to_entries[] | "\(.key) \(.value.recall | f3) (\(.value.ground_truth))"]
         | join(", "))
      + " | \(.ms_per_frame | round) |"' "$out/${name}_quality.json"
  done
} > "$out/detector.md"
cat "$out/detector.md"
