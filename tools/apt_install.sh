#!/usr/bin/env bash
# Installs the listed Debian packages that are not installed yet (apt, as root); the scripts in
# tools/ call it with what they need.  tools/apt_install.sh PACKAGE...
set -euo pipefail
missing=()
for p in "$@"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
((${#missing[@]})) || exit 0
echo "apt_install: installing ${missing[*]}"
if [[ $(id -u) -ne 0 ]]; then
  echo "apt_install: need root to install packages (run as root, or install them yourself)" >&2
  exit 1
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -q
apt-get install -y -q --no-install-recommends "${missing[@]}"
