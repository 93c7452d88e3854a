# libFuzzer targets (fuzz/README.md), built with -DHOPPERFLOW_FUZZ=ON by clang only; the whole
# library is instrumented (the top-level CMakeLists.txt sets the flags), so the fuzzers see
# coverage of our readers. scripts/fuzz.sh builds them into build-fuzz/ and runs each.
# Only the sources the readers need, instrumented (the run driver and the analysis pipeline, slow
# to compile with the sanitizers, are left out of the fuzz build).
set(HF_FUZZ_SOURCES scene/config.cpp scene/scene.cpp scene/hopper_fill.cpp
                    scene/initial_overlap.cpp io/packing.cpp io/snapshot_io.cpp io/h5util.cpp
                    io/durable.cpp io/checkpoint.cpp analysis/run_input.cpp analysis/discharge.cpp)
list(TRANSFORM HF_FUZZ_SOURCES PREPEND ${PROJECT_SOURCE_DIR}/src/)
add_library(hf_fuzz_core STATIC ${HF_FUZZ_SOURCES})
target_include_directories(hf_fuzz_core PUBLIC ${PROJECT_SOURCE_DIR}/src ${HDF5_INCLUDE_DIRS})
target_link_libraries(hf_fuzz_core PUBLIC hf_kernels Eigen3::Eigen tomlplusplus::tomlplusplus
                                          nlohmann_json::nlohmann_json ${HDF5_C_LIBRARIES}
                                          ZLIB::ZLIB)
target_compile_definitions(hf_fuzz_core PUBLIC HOPPERFLOW_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

set(HF_FUZZ_TARGETS scene snapshot checkpoint packing_hdf5 run_json discharge)
foreach(t ${HF_FUZZ_TARGETS})
  add_executable(fuzz_${t} fuzz_${t}.cpp)
endforeach()
foreach(fmt csv lammps)
  add_executable(fuzz_packing_${fmt} fuzz_packing_text.cpp)
  target_compile_definitions(fuzz_packing_${fmt} PRIVATE HF_PACKING_FORMAT="${fmt}")
  list(APPEND HF_FUZZ_TARGETS packing_${fmt})
endforeach()
foreach(t ${HF_FUZZ_TARGETS})
  target_link_libraries(fuzz_${t} PRIVATE hf_fuzz_core)
  target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
  set_target_properties(fuzz_${t} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fuzz)
endforeach()
