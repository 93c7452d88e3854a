#!/usr/bin/env bash
# Installs hopperflow's build and run dependencies from Debian 12's packages (as root).
# Skips apt entirely when everything is already there, so it is quick and works offline then.
set -euo pipefail
pkgs=(build-essential cmake pkg-config libeigen3-dev libfftw3-dev libhdf5-dev
      libtomlplusplus-dev libcli11-dev nlohmann-json3-dev libgtest-dev libgmock-dev
      libbenchmark-dev libboost-dev python3 python3-numpy python3-matplotlib snakemake python3-paraview
      python3-h5py python3-pandas
      clang-14 clang libclang-rt-14-dev libomp-14-dev)
# python3-paraview: pvpython, for the test that ParaView reads a run's XDMF index.
# clang-14, libclang-rt-14-dev (libFuzzer and the sanitizer runtimes), libomp-14-dev (LLVM's
# OpenMP runtime with the Archer tool for ThreadSanitizer): scripts/fuzz.sh, scripts/sanitize.sh.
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
