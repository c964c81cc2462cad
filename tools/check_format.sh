#!/usr/bin/env bash
# Checks, without changing anything, that the project's C++ files are formatted as .clang-format
# says (Google style, 100 columns): clang-format --dry-run --Werror. Fix a file with
# `clang-format-14 -i FILE`.
#   tools/check_format.sh            # every .h / .cpp git knows (tracked or new, not ignored)
#   tools/check_format.sh FILE...    # only these
set -euo pipefail
cd "$(dirname "$0")/.."
tools/apt_install.sh clang-format-14
if (($#)); then
  files=("$@")
else
  mapfile -t files < <(git ls-files --cached --others --exclude-standard -- '*.h' '*.cpp')
fi
clang-format-14 --dry-run --Werror "${files[@]}"
echo "check_format: ${#files[@]} files formatted as .clang-format says"
