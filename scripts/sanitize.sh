#!/usr/bin/env bash
# Sanitizer stages of the test suite (README "Fuzzing and sanitizers"):
#   asan  g++, -fsanitize=address,undefined (-fno-sanitize-recover: any report fails), -O1 -g,
#         into build-asan/: hf_tests and hopperflow (the tests spawn the sanitized binary through
#         HOPPERFLOW_BINARY), the whole GoogleTest suite through ctest.
#   asan-io  the same build, but only hopperflow and hf_io_tests (the run, resume, fault, packing
#         and reader tests), in two shards side by side: CI's stage (scripts/test.sh).
#   tsan  clang, -fsanitize=thread with LLVM's OpenMP runtime (libomp) and its Archer tool, which
#         tells ThreadSanitizer about OpenMP's barriers and worksharing (libgomp is not
#         instrumented and gives false reports), into build-tsan/: only hf_engine_tests
#         (tests/test_engine.cpp on the header-only kernels), the engine tests that run 2 threads (1-vs-2-thread bit identity, AVX-512 on 2 threads, the
#         kernels' worksharing loops).
#   bash scripts/sanitize.sh [asan|asan-io|tsan|all]    # default all
set -euo pipefail
cd "$(dirname "$0")/.."
stage="${1:-all}"
bash scripts/install-deps.sh
export ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1:strict_string_checks=1}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"

if [ "$stage" = asan ] || [ "$stage" = asan-io ] || [ "$stage" = all ]; then
  t0=$(date +%s)
  cmake -S . -B build-asan -DCMAKE_BUILD_TYPE=Debug -DCMAKE_CXX_FLAGS_DEBUG="-O1 -g" \
    -DCMAKE_C_FLAGS_DEBUG="-O1 -g" -DHOPPERFLOW_SANITIZE=address,undefined \
    -DHOPPERFLOW_BUILD_BENCH=OFF > build-asan-configure.log 2>&1 ||
    { cat build-asan-configure.log; exit 1; }
  if [ "$stage" = asan-io ]; then
    cmake --build build-asan -j"$(nproc)" --target hopperflow hf_io_tests
    t1=$(date +%s)
    # Two gtest shards side by side (the tests are mostly one-thread runs of the program).
    GTEST_TOTAL_SHARDS=2 GTEST_SHARD_INDEX=0 build-asan/hf_io_tests > build-asan/io_shard0.log 2>&1 &
    shard0=$!
    rc1=0
    GTEST_TOTAL_SHARDS=2 GTEST_SHARD_INDEX=1 build-asan/hf_io_tests > build-asan/io_shard1.log 2>&1 ||
      rc1=$?
    rc0=0
    wait "$shard0" || rc0=$?
    tail -n 3 build-asan/io_shard0.log build-asan/io_shard1.log
    if [ "$rc0" != 0 ] || [ "$rc1" != 0 ]; then
      cat build-asan/io_shard0.log build-asan/io_shard1.log
      echo "sanitize: asan-io: a test failed or a sanitizer reported (shards: $rc0, $rc1)" >&2
      exit 1
    fi
  else
    cmake --build build-asan -j"$(nproc)" --target hopperflow hf_tests
    t1=$(date +%s)
    # perfab_stats is Python (no compiled code of ours): not this stage's business.
    ctest --test-dir build-asan --output-on-failure -j2 --timeout 1800 -E '^perfab|^longest'
  fi
  echo "sanitize: $stage asan+ubsan: built in $(( t1 - t0 )) s, tests ran in $(( $(date +%s) - t1 )) s"
fi

if [ "$stage" = tsan ] || [ "$stage" = all ]; then
  t0=$(date +%s)
  CC=clang CXX=clang++ cmake -S . -B build-tsan -DCMAKE_BUILD_TYPE=Debug \
    -DCMAKE_CXX_FLAGS_DEBUG="-O1 -g" -DCMAKE_C_FLAGS_DEBUG="-O1 -g" -DHOPPERFLOW_SANITIZE=thread \
    -DHOPPERFLOW_BUILD_BENCH=OFF \
    > build-tsan-configure.log 2>&1 || { cat build-tsan-configure.log; exit 1; }
  cmake --build build-tsan -j"$(nproc)" --target hf_engine_tests
  t1=$(date +%s)
  # Archer: LLVM's OpenMP tool for ThreadSanitizer (libomp-14-dev); it must be found, or the
  # barriers would look like races.
  archer=/usr/lib/llvm-14/lib/libarcher.so
  [ -f "$archer" ] || { echo "sanitize: $archer missing (apt-get install libomp-14-dev)" >&2; exit 1; }
  # tests/tsan.supp: only libomp's own pthread calls (it is not instrumented) are suppressed
  TSAN_OPTIONS="${TSAN_OPTIONS:-halt_on_error=1:second_deadlock_stack=1:suppressions=$PWD/tests/tsan.supp}" \
    OMP_TOOL_LIBRARIES="$archer" ARCHER_OPTIONS="${ARCHER_OPTIONS:-verbose=1}" \
    OMP_WAIT_POLICY=passive build-tsan/hf_engine_tests \
    --gtest_filter='EngineThreads.*:EngineIsa.*:EngineReferenceKernel.*'
  echo "sanitize: tsan: built in $(( t1 - t0 )) s, tests ran in $(( $(date +%s) - t1 )) s"
fi
