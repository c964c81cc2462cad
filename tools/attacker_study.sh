#!/usr/bin/env bash
# The attacker study: every attacker of sim/attacker.h against late and early fusion under every
# aligner, with the defence on (both) and off, beside the honest run and ego-only, on held-out
# seeds. Each cell is one `codiff run` whose JSON is kept, so an interrupted study resumes.
#
#   tools/attacker_study.sh OUT [SCENARIO] [FRAMES] [SEEDS]
#     OUT       folder for the runs' JSON and the tables (OUT/attackers.md, OUT/attackers.csv)
#     SCENARIO  default scenarios/intersection.yaml
#     FRAMES    ticks per run (every 2nd is evaluated), default 100
#     SEEDS     comma-separated, default 17,23 (the defence thresholds were set on seed 11)
#
# Uses build/codiff (CODIFF=... to use another binary) and jq (installed through apt if missing).
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
out=${1:?usage: tools/attacker_study.sh OUT [SCENARIO] [FRAMES] [SEEDS]}
scenario=${2:-$here/scenarios/intersection.yaml}
frames=${3:-100}
seeds=${4:-17,23}
codiff=${CODIFF:-$here/build/codiff}
"$here/tools/apt_install.sh" jq
[[ -x $codiff ]] || { echo "attacker_study: $codiff is not built (tools/setup.sh)" >&2; exit 1; }
[[ -f $scenario ]] || { echo "attacker_study: no scenario $scenario" >&2; exit 1; }
mkdir -p "$out"

# name|attack (YAML, '' = honest); agent 1 attacks, the other senders stay honest.
attacks=(
  "honest|"
  "ghost5|{agents: [1], kind: ghost, count: 5}"
  "pose_5m_5deg|{agents: [1], kind: pose_offset, offset_m: 5, offset_deg: 5}"
  "pose_2km|{agents: [1], kind: pose_offset, offset_m: 2000, offset_deg: 5}"
  "replay_1s|{agents: [1], kind: replay, age_ms: 1000, stamp: current}"
  "nonfinite_pose|{agents: [1], kind: nonfinite, field: pose, value: nan}"
  "nonfinite_points|{agents: [1], kind: nonfinite, field: points, value: inf}"
)

cells=()
for seed in ${seeds//,/ }; do
  for entry in "${attacks[@]}"; do
    name=${entry%%|*}
    for defence in both off; do
      [[ $name == honest && $defence == off ]] && continue
      cells+=("$seed|$name|$defence|${entry#*|}")
    done
  done
done

i=0
for cell in "${cells[@]}"; do
  IFS='|' read -r seed name defence attack <<<"$cell"
  i=$((i + 1))
  json="$out/${name}_${defence}_seed${seed}.json"
  if [[ -s $json ]]; then
    echo "[$i/${#cells[@]}] $name defence $defence seed $seed: done before"
    continue
  fi
  echo "[$i/${#cells[@]}] $name defence $defence seed $seed"
  args=(run "$scenario" --frames "$frames" --scan-every 2 --noise 0,0.2 --seed "$seed"
    --threads 1 --defence "$defence" --out "${json%.json}")
  if [[ $defence == off ]]; then args+=(--aligners none,pcm); else args+=(--aligners none,pcm,coalign,roco); fi
  [[ -n $attack ]] && args+=(--attack "$attack")
  "$codiff" "${args[@]}" >"${json%.json}.log" 2>&1 || {
    echo "attacker_study: codiff run failed, see ${json%.json}.log" >&2
    rm -f "$json"
    exit 1
  }
done

# One CSV row per (seed, attack, defence, method, aligner, noise); ego-only is method none.
csv="$out/attackers.csv"
echo "seed,attack,defence,method,aligner,noise,ap50,ap70,honest_rejected,honest_messages,attacked_rejected,attacked_messages" >"$csv"
for cell in "${cells[@]}"; do
  IFS='|' read -r seed name defence attack <<<"$cell"
  jq -r --arg seed "$seed" --arg name "$name" --arg defence "$defence" '.rows[] |
    [$seed, $name, $defence, .method, .aligner, .noise, .ap50, .ap70,
     .defence.honest_rejected, .defence.honest_messages,
     .defence.attacked_rejected, .defence.attacked_messages] | @csv' \
    "$out/${name}_${defence}_seed${seed}.json" >>"$csv"
done

# The Markdown table: AP@0.5 averaged over the seeds, minus ego-only's, per attack and defence;
# the honest senders' refusal rate pooled over every cell with the defence on.
jq -R -s -r --arg source "$(jq -r .source "$out/honest_both_seed${seeds%%,*}.json")" \
  --arg frames "$frames" --arg seeds "$seeds" --arg scenario "${scenario#"$here"/}" '
  split("\n") | .[1:] | map(select(length > 0) | split(",") | map(ltrimstr("\"") | rtrimstr("\""))) |
  map({seed: .[0], attack: .[1], defence: .[2], method: .[3], aligner: .[4], noise: (.[5] | tonumber),
       ap50: (.[6] | tonumber), hr: (.[8] | tonumber), hm: (.[9] | tonumber),
       ar: (.[10] | tonumber), am: (.[11] | tonumber)}) as $rows |
  ($rows | map(select(.method == "none")) | group_by(.noise) |
   map({key: (.[0].noise | tostring), value: (map(.ap50) | add / length)}) | from_entries) as $ego |
  def fmt: (. * 1000 | round / 10 | tostring);
  def signed: (if . >= 0 then "+" else "" end) + fmt;
  "# Attackers against late and early fusion\n",
  "Command: `tools/attacker_study.sh OUT \($scenario)` (\($frames) ticks per run, every 2nd evaluated, seeds \($seeds), pose noise sigma 0 and 0.2 m = deg). First run: \($source).\n",
  "Cells: AP@0.5 (%) averaged over the seeds, and its difference to ego-only at the same noise (ego-only: \($ego | to_entries | map("sigma \(.key): \(.value | fmt)") | join(", "))). Agent 1 attacks; the other senders are honest.\n",
  "| attack | defence | noise | " + ([$rows[] | select(.method != "none") | "\(.method) \(.aligner)"] | unique | join(" | ")) + " |",
  "|---|---|---|" + ([$rows[] | select(.method != "none") | "\(.method) \(.aligner)"] | unique | map("---") | join("|")) + "|",
  ([$rows[] | select(.method != "none") | "\(.method) \(.aligner)"] | unique) as $cols |
  ($rows | map(select(.method != "none")) | group_by([.attack, .defence, .noise]) |
   sort_by(.[0].attack != "honest", .[0].attack, .[0].defence, .[0].noise) | .[] |
   . as $g | (.[0].noise | tostring) as $n |
   "| \(.[0].attack) | \(.[0].defence) | \(.[0].noise) | " +
   ($cols | map(. as $c | [$g[] | select("\(.method) \(.aligner)" == $c) | .ap50] |
     if length == 0 then "-" else (add / length) as $ap | "\($ap | fmt) (\(($ap - $ego[$n]) | signed))" end) |
    join(" | ")) + " |"),
  "",
  ($rows | map(select(.defence == "both" and .method == "late")) |
   "Honest senders refused with the defence on: \(map(.hr) | add) of \(map(.hm) | add) messages (\((map(.hr) | add) / ([1, (map(.hm) | add)] | max) * 100 | . * 10 | round / 10) %); attacked senders refused: \(map(.ar) | add) of \(map(.am) | add).")
' "$csv" >"$out/attackers.md"
echo "wrote $out/attackers.md and $csv"
