cmake_minimum_required(VERSION 3.25)
project(hopperflow VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG")

# Portable by default; -DHOPPERFLOW_NATIVE=ON tunes for the build machine's CPU.
option(HOPPERFLOW_NATIVE "Compile with -march=native" OFF)
option(HOPPERFLOW_BUILD_TESTS "Build the GoogleTest suite" ON)
option(HOPPERFLOW_BUILD_BENCH "Build the Google Benchmark suite" ON)
# libFuzzer targets in fuzz/ (clang only; scripts/fuzz.sh): everything is built with
# -fsanitize=fuzzer-no-link,address,undefined, the targets link -fsanitize=fuzzer.
option(HOPPERFLOW_FUZZ "Build the libFuzzer targets of fuzz/ (clang)" OFF)
if(HOPPERFLOW_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "HOPPERFLOW_FUZZ needs clang (CXX=clang++); this is ${CMAKE_CXX_COMPILER_ID}")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=all
                      -fno-omit-frame-pointer -g)
  add_link_options(-fsanitize=address,undefined)
endif()
# Sanitizer builds (scripts/sanitize.sh): -DHOPPERFLOW_SANITIZE=address,undefined (g++) or
# thread (clang with LLVM's libomp; the stage builds only hf_engine_tests, below).
set(HOPPERFLOW_SANITIZE "" CACHE STRING "Sanitizers for every target (-fsanitize=...), empty: none")
if(NOT HOPPERFLOW_SANITIZE STREQUAL "")
  add_compile_options(-fsanitize=${HOPPERFLOW_SANITIZE} -fno-sanitize-recover=all
                      -fno-omit-frame-pointer -g)
  add_link_options(-fsanitize=${HOPPERFLOW_SANITIZE})
endif()

find_package(OpenMP REQUIRED)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(tomlplusplus REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(ZLIB REQUIRED)  # CRC-32 of the whole-file digests (src/io/durable.hpp)
find_package(PkgConfig REQUIRED)
pkg_check_modules(FFTW3 REQUIRED IMPORTED_TARGET fftw3)

# kernels/: header-only hot loop (SoA particles, neighbour list, contact table, force kernels,
# integrators, engine).
add_library(hf_kernels INTERFACE)
target_include_directories(hf_kernels INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/kernels)
target_link_libraries(hf_kernels INTERFACE OpenMP::OpenMP_CXX)
# -ffp-contract=off: no fused multiply-add, so every build and every instruction-set variant of
# a kernel rounds the same way (results do not depend on the CPU); -fno-math-errno: sqrt without
# errno bookkeeping, so loops with sqrt vectorise (no result changes).
target_compile_options(hf_kernels INTERFACE -Wall -Wextra -ffp-contract=off -fno-math-errno)
if(HOPPERFLOW_NATIVE)
  target_compile_options(hf_kernels INTERFACE -march=native)
endif()
# The kernels' dispatch (Engine::select_step) in one object, so that only it instantiates every
# kernel variant; everything that builds an Engine links it.
add_library(hf_engine STATIC kernels/engine_dispatch.cpp)
target_link_libraries(hf_engine PUBLIC hf_kernels)

# src/, one folder a layer (ARCHITECTURE.md): scene/ (configuration, scene builder, hopper fill),
# io/ (durable files, HDF5, snapshots, checkpoints, XDMF, packing readers), run/ (the run driver
# and `check`), analysis/ (the analysis stages); cli/ holds the command line (main).
file(GLOB HF_CORE_SOURCES CONFIGURE_DEPENDS src/scene/*.cpp src/io/*.cpp src/run/*.cpp
     src/analysis/*.cpp)
add_library(hf_core STATIC ${HF_CORE_SOURCES})
# The commit the engine is built from (src/run/version.cpp), recorded in run.json and in every
# analysis summary so that a result names the build that made it.
add_custom_target(hf_build_id
                  COMMAND ${CMAKE_COMMAND} -DSRC=${CMAKE_CURRENT_SOURCE_DIR}
                          -DOUT=${CMAKE_CURRENT_BINARY_DIR}/generated/hf_build_id.hpp
                          -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/git_describe.cmake
                  BYPRODUCTS ${CMAKE_CURRENT_BINARY_DIR}/generated/hf_build_id.hpp)
add_dependencies(hf_core hf_build_id)
target_include_directories(hf_core PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated)
target_include_directories(hf_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src ${HDF5_INCLUDE_DIRS})
target_link_libraries(hf_core PUBLIC hf_engine Eigen3::Eigen tomlplusplus::tomlplusplus
                                     nlohmann_json::nlohmann_json PkgConfig::FFTW3 CLI11::CLI11
                                     ${HDF5_C_LIBRARIES} ZLIB::ZLIB)
target_compile_definitions(hf_core PUBLIC HOPPERFLOW_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}")

add_executable(hopperflow src/cli/main.cpp)
target_link_libraries(hopperflow PRIVATE hf_core)
set_target_properties(hopperflow PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})

if(HOPPERFLOW_FUZZ)
  add_subdirectory(fuzz)
endif()

if(HOPPERFLOW_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  file(GLOB HF_TEST_SOURCES CONFIGURE_DEPENDS tests/*.cpp)
  # The engine tests alone (header-only kernels, no hf_core): the ThreadSanitizer stage.
  add_executable(hf_engine_tests EXCLUDE_FROM_ALL tests/test_engine.cpp)
  target_link_libraries(hf_engine_tests PRIVATE hf_engine GTest::gtest_main)
  # The I/O tests alone (run, resume, faults, packings, readers): the ASan+UBSan stage of CI
  # (scripts/sanitize.sh asan-io), which builds only these and the program.
  add_executable(hf_io_tests EXCLUDE_FROM_ALL tests/test_run.cpp tests/test_packing.cpp
                                              tests/test_reader_regressions.cpp)
  target_link_libraries(hf_io_tests PRIVATE hf_core GTest::gtest_main)
  target_compile_definitions(hf_io_tests PRIVATE HOPPERFLOW_BINARY="$<TARGET_FILE:hopperflow>")
  add_executable(hf_tests ${HF_TEST_SOURCES})
  target_link_libraries(hf_tests PRIVATE hf_core GTest::gtest_main)
  target_compile_definitions(hf_tests PRIVATE HOPPERFLOW_BINARY="$<TARGET_FILE:hopperflow>")
  add_dependencies(hf_tests hopperflow)
  # The impact table of the speed/accuracy trade (docs/trade.md), on the tests' reference.
  add_executable(hf_impact_table bench/tools/impact_table.cpp)
  target_include_directories(hf_impact_table PRIVATE tests)
  target_link_libraries(hf_impact_table PRIVATE hf_core)
  add_executable(hf_stability_map bench/tools/stability_map.cpp)
  target_include_directories(hf_stability_map PRIVATE tests)
  target_link_libraries(hf_stability_map PRIVATE hf_core)
  include(GoogleTest)
  gtest_discover_tests(hf_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900)
endif()

if(HOPPERFLOW_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  file(GLOB HF_BENCH_SOURCES CONFIGURE_DEPENDS bench/*.cpp)
  add_executable(hf_bench ${HF_BENCH_SOURCES})
  target_link_libraries(hf_bench PRIVATE hf_core benchmark::benchmark)
  set_target_properties(hf_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
  # Whether the two CPUs share a last-level cache now (the host moves the vCPUs; bench/tools).
  add_executable(hf_core_probe bench/tools/core_probe.cpp)
  find_package(Threads REQUIRED)
  target_link_libraries(hf_core_probe PRIVATE Threads::Threads)
  # What writing lines the other CPU has just read costs, per way of writing (bench/tools).
  add_executable(hf_line_handoff bench/tools/line_handoff.cpp)
  target_link_libraries(hf_line_handoff PRIVATE Threads::Threads)
  # A deliberately slowed benchmark, to test the regression check (bench/inject_delay.hpp):
  # -DHOPPERFLOW_BENCH_INJECT_DELAY_US=200 makes every timed step of hf_bench busy-wait 200 us.
  # The header is force-included, so the benchmark loops need only `hf_bench_inject_delay();`.
  set(HOPPERFLOW_BENCH_INJECT_DELAY_US "" CACHE STRING
      "Microseconds of busy-waiting added to each timed step of hf_bench (empty: none)")
  set(HF_INJECT_DELAY_HEADER ${CMAKE_CURRENT_SOURCE_DIR}/bench/inject_delay.hpp)
  target_compile_options(hf_bench PRIVATE -include ${HF_INJECT_DELAY_HEADER})
  if(NOT HOPPERFLOW_BENCH_INJECT_DELAY_US STREQUAL "")
    if(NOT HOPPERFLOW_BENCH_INJECT_DELAY_US MATCHES "^[0-9]+(\\.[0-9]*)?$")
      message(FATAL_ERROR "HOPPERFLOW_BENCH_INJECT_DELAY_US='${HOPPERFLOW_BENCH_INJECT_DELAY_US}' "
                          "is not a number of microseconds")
    endif()
    target_compile_definitions(hf_bench
                               PRIVATE HOPPERFLOW_BENCH_INJECT_DELAY_US=${HOPPERFLOW_BENCH_INJECT_DELAY_US})
    message(STATUS "hf_bench: ${HOPPERFLOW_BENCH_INJECT_DELAY_US} us injected into each step")
  endif()
  # hf_bench_slow: the same benchmark with the delay compiled in, for the perf-ab end-to-end test
  # (built with the tests; its delay is overridden at run time by HF_BENCH_INJECT_DELAY_US).
  if(HOPPERFLOW_BUILD_TESTS)
    set(HOPPERFLOW_BENCH_SLOW_DELAY_US 1000 CACHE STRING
        "Default microseconds of busy-waiting per step in hf_bench_slow")
    add_executable(hf_bench_slow ${HF_BENCH_SOURCES})
    target_link_libraries(hf_bench_slow PRIVATE hf_core benchmark::benchmark)
    target_compile_options(hf_bench_slow PRIVATE -include ${HF_INJECT_DELAY_HEADER})
    target_compile_definitions(hf_bench_slow
                               PRIVATE HOPPERFLOW_BENCH_INJECT_DELAY_US=${HOPPERFLOW_BENCH_SLOW_DELAY_US})
    set_target_properties(hf_bench_slow PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
  endif()
endif()

# Tests of the nightly performance regression check (scripts/perf-ab), label "perfab":
#   perfab_stats           the statistics and the command line on synthetic data (seconds)
#   perfab_e2e_identical   hf_bench_slow (no delay) against a copy of itself: must pass (exit 0)
#   perfab_e2e_slowed      hf_bench against hf_bench_slow with a delay of half a step: must
#                          be caught (exit 1); skipped (77) while the benchmark lacks the hook
# The end-to-end tests time benchmarks, so they run alone (RUN_SERIAL). They share perf-ab's
# benchmark input state (~/.cache/hopperflow-perfab/bench-input/), made once per machine.
if(HOPPERFLOW_BUILD_TESTS)
  find_program(HF_PYTHON3 python3 PATHS /usr/bin NO_DEFAULT_PATH)  # Debian's, with numpy
  find_program(HF_PYTHON3 python3)
  set(HF_PERFAB_TEST ${CMAKE_CURRENT_SOURCE_DIR}/tests/perfab)
  # No function in src/ over 80 lines without a "long:" reason above it (ARCHITECTURE.md).
  add_test(NAME longest_functions
           COMMAND ${HF_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/scripts/longest_functions.py -n 5
                   --over 80
           WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
  add_test(NAME perfab_stats COMMAND ${HF_PYTHON3} ${HF_PERFAB_TEST}/test_perfab_stats.py)
  set_tests_properties(perfab_stats PROPERTIES LABELS perfab TIMEOUT 120)
  # The study's Beverloo fit (workflow/scripts/paper_figures.py): C and k from exact rates, a
  # clogged case left out.
  add_test(NAME paper_figures_beverloo
           COMMAND ${HF_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/tests/workflow/test_paper_figures.py)
  set_tests_properties(paper_figures_beverloo PROPERTIES TIMEOUT 120)
  # The study's run_case.py leaves a run directory another engine holds untouched.
  add_test(NAME workflow_run_case_lock
           COMMAND ${HF_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/tests/workflow/test_run_case.py)
  set_tests_properties(workflow_run_case_lock PROPERTIES TIMEOUT 120)
  # stationarity.py --merge: one run's rows replaced or added, the rest of the page kept.
  add_test(NAME workflow_page_merge
           COMMAND ${HF_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/tests/workflow/test_page_merge.py)
  set_tests_properties(workflow_page_merge PROPERTIES TIMEOUT 120)
  # drift.py's constant, line and relaxation fits recover known synthetic exponents.
  add_test(NAME workflow_drift_fits
           COMMAND ${HF_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/tests/workflow/test_drift.py)
  set_tests_properties(workflow_drift_fits PROPERTIES TIMEOUT 120)
  # turnover.py: one turnover per case, `turnover: N` per case, the cases it leaves alone.
  add_test(NAME workflow_turnover
           COMMAND ${HF_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/tests/workflow/test_turnover.py)
  set_tests_properties(workflow_turnover PROPERTIES TIMEOUT 120)
  # The experiments' analysis cache is keyed by engine binary, run, options and window.
  add_test(NAME workflow_analysis_cache
           COMMAND ${HF_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/tests/workflow/test_analysis_cache.py)
  set_tests_properties(workflow_analysis_cache PROPERTIES TIMEOUT 120)
  if(HOPPERFLOW_BUILD_BENCH)
    foreach(mode identical slowed)
      add_test(NAME perfab_e2e_${mode}
               COMMAND ${HF_PYTHON3} ${HF_PERFAB_TEST}/test_perfab_e2e.py --mode ${mode}
                       --bench $<TARGET_FILE:hf_bench> --slow $<TARGET_FILE:hf_bench_slow>)
      set_tests_properties(perfab_e2e_${mode} PROPERTIES LABELS perfab RUN_SERIAL TRUE
                                                         TIMEOUT 1200 SKIP_RETURN_CODE 77)
    endforeach()
  endif()
endif()
