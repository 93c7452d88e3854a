# libFuzzer targets (fuzz/README.md), built with -DHOPPERFLOW_FUZZ=ON by clang only; the whole
# library is instrumented (the top-level CMakeLists.txt sets the flags), so the fuzzers see
# coverage of our readers. scripts/fuzz.sh builds them into build-fuzz/ and runs each.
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
  target_link_libraries(fuzz_${t} PRIVATE hf_core)
  target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
  set_target_properties(fuzz_${t} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fuzz)
endforeach()
