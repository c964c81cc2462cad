#!/usr/bin/env bash
# What the training cache saves per step: builds two caches over the four training scenarios
# (history 0 for the detector, history 1 for feature fusion with 100 ms delays), then trains the
# same number of steps from live simulation and from the cache with otherwise identical flags,
# and prints seconds per step (steps 30 -> STEPS of log.csv) and the ratio live / cached.
#   tools/cache_speed.sh OUT [EPISODES] [STEPS]        (run on an idle machine)
set -euo pipefail
OUT=${1:?usage: tools/cache_speed.sh OUT [EPISODES] [STEPS]}
EPISODES=${2:-4}
STEPS=${3:-150}
ROOT=$(cd "$(dirname "$0")/.." && pwd)
CODIFF=${CODIFF:-$ROOT/build/codiff}
S=()
for s in urban_grid intersection dense_jam highway; do S+=(--scenario "$ROOT/scenarios/$s.yaml"); done
mkdir -p "$OUT"

seconds_per_step() {  # log.csv's last column is the wall time in s
  awk -F, -v last="$STEPS" '$1==30{a=$NF} $1==last{b=$NF} END{printf "%.3f", (b-a)/(last-30)}' "$1/log.csv"
}

"$CODIFF" cache build "${S[@]}" --first-seed 1000 --episodes "$EPISODES" --out "$OUT/cache_det" | tail -2
"$CODIFF" cache build "${S[@]}" --first-seed 5000 --episodes "$EPISODES" --history 1 \
  --out "$OUT/cache_coop" | tail -2

D=(--pool 96 --steps "$STEPS" --checkpoint-every 100000)
F=(--method attfuse --steps "$STEPS" --learning-rate 5e-4 --heads-first 300 --delay-max 100
   --checkpoint-every 100000)
rm -rf "$OUT"/det_* "$OUT"/att_*
"$CODIFF" train detector "${S[@]}" --first-seed 1000 "${D[@]}" --out "$OUT/det_live" > /dev/null
"$CODIFF" train detector --cache "$OUT/cache_det" "${D[@]}" --out "$OUT/det_cache" > /dev/null
"$CODIFF" train fusion "${S[@]}" --first-seed 5000 "${F[@]}" --out "$OUT/att_live" > /dev/null
"$CODIFF" train fusion --cache "$OUT/cache_coop" "${F[@]}" --out "$OUT/att_cache" > /dev/null

printf '\n| stage | live s/step | cached s/step | live / cached |\n|---|---|---|---|\n'
for pair in "detector det" "attfuse, heads only (senders frozen) att"; do
  name=${pair% *}; dir=${pair##* }
  live=$(seconds_per_step "$OUT/${dir}_live"); cached=$(seconds_per_step "$OUT/${dir}_cache")
  printf '| %s | %s | %s | %.2f |\n' "$name" "$live" "$cached" "$(echo "$live / $cached" | bc -l)"
done
echo "(steps 30 -> $STEPS, batch 2, 2 libtorch threads, $EPISODES episodes per cache)"
