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

find_package(OpenMP REQUIRED)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(tomlplusplus REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C)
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

# src/: scenes, configuration, I/O, run driver and the analysis stage.
file(GLOB HF_CORE_SOURCES CONFIGURE_DEPENDS src/*.cpp src/analysis/*.cpp)
list(FILTER HF_CORE_SOURCES EXCLUDE REGEX ".*/src/main\\.cpp$")
add_library(hf_core STATIC ${HF_CORE_SOURCES})
target_include_directories(hf_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src ${HDF5_INCLUDE_DIRS})
target_link_libraries(hf_core PUBLIC hf_kernels Eigen3::Eigen tomlplusplus::tomlplusplus
                                     nlohmann_json::nlohmann_json PkgConfig::FFTW3 CLI11::CLI11
                                     ${HDF5_C_LIBRARIES})
target_compile_definitions(hf_core PUBLIC HOPPERFLOW_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}")

add_executable(hopperflow src/main.cpp)
target_link_libraries(hopperflow PRIVATE hf_core)
set_target_properties(hopperflow PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})

if(HOPPERFLOW_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  file(GLOB HF_TEST_SOURCES CONFIGURE_DEPENDS tests/*.cpp)
  add_executable(hf_tests ${HF_TEST_SOURCES})
  target_link_libraries(hf_tests PRIVATE hf_core GTest::gtest_main)
  target_compile_definitions(hf_tests PRIVATE HOPPERFLOW_BINARY="$<TARGET_FILE:hopperflow>")
  add_dependencies(hf_tests hopperflow)
  include(GoogleTest)
  gtest_discover_tests(hf_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900)
endif()

if(HOPPERFLOW_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  file(GLOB HF_BENCH_SOURCES CONFIGURE_DEPENDS bench/*.cpp)
  add_executable(hf_bench ${HF_BENCH_SOURCES})
  target_link_libraries(hf_bench PRIVATE hf_core benchmark::benchmark)
  set_target_properties(hf_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
endif()
