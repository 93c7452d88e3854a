#!/usr/bin/env bash
# Builds the libFuzzer targets (fuzz/, clang, -fsanitize=fuzzer,address,undefined) into
# build-fuzz/ and runs each for SECONDS_PER_TARGET (default 60) from its committed seed corpus
# fuzz/corpus/<target>/. Fails on any finding: a crash, a sanitizer report, an exception that is
# not the reader's documented error, a hang (-timeout=10 s per input) or memory beyond 2 GiB.
#   bash scripts/fuzz.sh [SECONDS_PER_TARGET] [TARGET...]   # targets: scene snapshot checkpoint
#        packing_csv packing_lammps packing_hdf5 run_json discharge (default: all)
# New inputs that libFuzzer finds go to build-fuzz/corpus/<target>/ (not the repository);
# a finding is written to build-fuzz/findings/<target>/ and its reproducer command printed.
set -euo pipefail
cd "$(dirname "$0")/.."
secs="${1:-60}"
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(scene snapshot checkpoint packing_csv packing_lammps
                                     packing_hdf5 run_json discharge)
bash scripts/install-deps.sh
start=$(date +%s)
CC=clang CXX=clang++ cmake -S . -B build-fuzz -DHOPPERFLOW_FUZZ=ON -DCMAKE_BUILD_TYPE=Debug \
  -DCMAKE_CXX_FLAGS_DEBUG="-O1 -g" -DCMAKE_C_FLAGS_DEBUG="-O1 -g" \
  -DHOPPERFLOW_BUILD_TESTS=OFF -DHOPPERFLOW_BUILD_BENCH=OFF > build-fuzz-configure.log 2>&1 ||
  { cat build-fuzz-configure.log; exit 1; }
cmake --build build-fuzz -j"$(nproc)" --target $(printf 'fuzz_%s ' "${targets[@]}")
echo "fuzz: built in $(( $(date +%s) - start )) s"
# allocator_may_return_null and -malloc_limit_mb: HDF5 asks malloc for sizes read from a damaged
# file (terabytes) and handles the NULL as an error, which is right; our own readers check the
# sizes first (h5util rows_of), and memory actually used stays bounded by -rss_limit_mb.
# The HDF5 targets: digest (default) fuzzes the digest check and what passes it; deep also feeds
# every mutation to HDF5's parser behind a resealed digest or as an older file without one
# (fuzz/README.md: it finds crashes inside Debian's HDF5 1.10, not in hopperflow's code).
export HF_FUZZ_HDF5="${HF_FUZZ_HDF5:-digest}"
export ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=1:allocator_may_return_null=1:symbolize=1}"
export LSAN_OPTIONS="${LSAN_OPTIONS:-suppressions=$PWD/fuzz/lsan.supp:print_suppressions=0}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"
failed=()
for t in "${targets[@]}"; do
  work="build-fuzz/corpus/$t" found="build-fuzz/findings/$t"
  mkdir -p "$work" "$found"
  log="build-fuzz/fuzz_$t.log"
  t0=$(date +%s)
  if nice -n 5 "build-fuzz/fuzz/fuzz_$t" "$work" "fuzz/corpus/$t" -max_total_time="$secs" \
      -timeout=10 -rss_limit_mb=2048 -malloc_limit_mb=1048576 -max_len=65536 -print_final_stats=1 \
      -artifact_prefix="$found/" > "$log" 2>&1; then
    execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
    cov=$(grep -o 'cov: [0-9]*' "$log" | tail -1)
    echo "fuzz: $t: $(( $(date +%s) - t0 )) s, ${execs:-?} inputs, $cov, corpus $(ls "$work" | wc -l) new files: no finding"
  else
    echo "fuzz: $t: FINDING (log $log; inputs in $found/):" >&2
    grep -E 'ERROR|SUMMARY|runtime error|terminate|what\(\)|Test unit written' "$log" | head -20 >&2
    echo "  reproduce: build-fuzz/fuzz/fuzz_$t $found/<file>" >&2
    failed+=("$t")
  fi
done
echo "fuzz: $(( $(date +%s) - start )) s in all"
if [ ${#failed[@]} -gt 0 ]; then
  echo "fuzz: findings in: ${failed[*]}" >&2
  exit 1
fi
