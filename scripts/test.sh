#!/usr/bin/env bash
# Builds and runs the whole test suite (GoogleTest through CTest).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh
ctest --test-dir build --output-on-failure -j2 --timeout 1200
# The miniature study (two demo-sized cases) through the Snakemake workflow (workflow/README.md).
bash scripts/mini_study.sh
