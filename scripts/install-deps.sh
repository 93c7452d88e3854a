#!/usr/bin/env bash
# Installs hopperflow's build and run dependencies from Debian 12's packages (as root).
# Skips apt entirely when everything is already there, so it is quick and works offline then.
set -euo pipefail
pkgs=(build-essential cmake pkg-config libeigen3-dev libfftw3-dev libhdf5-dev
      libtomlplusplus-dev libcli11-dev nlohmann-json3-dev libgtest-dev libgmock-dev
      libbenchmark-dev libboost-dev python3 python3-numpy python3-matplotlib snakemake)
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "installing: ${missing[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
