#!/usr/bin/env bash
# Counts comparisons of a kind's name as a string ("pcm", "ddim", "ghost", "sender", a method's
# name, ...) in the library and the CLI, outside the edge where such names are parsed. Past the
# edge, kinds are enums (aligners, frames, attack kinds, samplers) or registry entries
# (methods): code compares those, never words.
#   tools/count_string_dispatch.sh          # prints each comparison and the count per kind
#   tools/count_string_dispatch.sh --check  # exits 1 if any is found
set -euo pipefail
cd "$(dirname "$0")/.."

# The edge: files that turn words into enums and registry entries (and back, for printing).
EDGE=(
  sim/base/config_io.h              # EnumTable: YAML <-> enum
  tools/flags.h                     # CLI11 <-> enum
  pipeline/cooperative/methods.cpp  # the method registry: names -> entries
  pipeline/tcm/diffusion.cpp        # ParseSampler: a sampler's name -> tcm::Sampler
  pipeline/detector/detector_config.h  # the tags of a weights file (trained_for)
)

# "none" names both an aligner and the ego-only method (and unrelated settings such as a robust
# loss): it counts where the line speaks of a method or an aligner.
declare -A KINDS=(
  [aligner]='pcm|coalign|roco'
  [frame]='ego|sender|capture|arrival'
  [attack]='ghost|pose_offset|replay|nonfinite'
  [sampler]='ddim|ddpm'
  [method]='late|late-mc|early|fcooper|fcooper-mc|attfuse|v2vnet|v2xvit|codiff|codiff-latent|codiff-base'
  [none]='none'
)

mapfile -t files < <(git ls-files --cached --others --exclude-standard -- \
  'sim/*.cpp' 'sim/*.h' 'lidar/*.cpp' 'lidar/*.h' 'pipeline/*.cpp' 'pipeline/*.h' \
  'tools/*.cpp' 'tools/*.h')
kept=()
for f in "${files[@]}"; do
  skip=0
  for e in "${EDGE[@]}"; do [[ "$f" == "$e" ]] && skip=1; done
  [[ -f "$f" ]] || skip=1
  ((skip)) || kept+=("$f")
done

total=0
for kind in aligner frame attack sampler method none; do
  words=${KINDS[$kind]}
  pattern="(==|!=)[[:space:]]*\"($words)\"|\"($words)\"[[:space:]]*(==|!=)"
  hits=$(grep -nE "$pattern" "${kept[@]}" || true)
  if [[ $kind == none ]]; then
    hits=$(printf '%s\n' "$hits" | grep -iE 'method|aligner|\bm\b' || true)
  fi
  n=0
  [[ -n "$hits" ]] && n=$(printf '%s\n' "$hits" | wc -l)
  if [[ "${1:-}" != "--check" && -n "$hits" ]]; then printf '%s\n' "$hits"; fi
  printf '%-8s %d\n' "$kind" "$n"
  total=$((total + n))
done
echo "total    $total string comparisons of kinds outside the edge (${#EDGE[@]} files)"
if [[ "${1:-}" == "--check" && $total -gt 0 ]]; then exit 1; fi
