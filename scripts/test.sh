#!/usr/bin/env bash
# Builds and runs the whole test suite (GoogleTest through CTest).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh
ctest --test-dir build --output-on-failure -j2 --timeout 1200
# The miniature study (two demo-sized cases) through the Snakemake workflow (workflow/README.md).
bash scripts/mini_study.sh
# Reliability (docs/reliability.md): the 2-thread engine tests under ThreadSanitizer, the I/O
# tests under AddressSanitizer + UndefinedBehaviorSanitizer, then each libFuzzer target for 15 s
# (README "Fuzzing and sanitizers"; each stage has its own build dir).
bash scripts/sanitize.sh tsan
bash scripts/sanitize.sh asan-io
bash scripts/fuzz.sh 15
