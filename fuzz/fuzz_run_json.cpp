// The analysis stage's run description: hf::analysis::read_run_info(DIR) on the fuzz input as
// DIR/run.json (what `hopperflow analyze` and `compare` read first). A rejected file is an
// AnalysisError.
#include <cstddef>
#include <cstdint>
#include <filesystem>

#include "analysis/run_input.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  hf::fuzz::write_input("run.json", std::string_view(reinterpret_cast<const char*>(data), size));
  try {
    hf::analysis::read_run_info(hf::fuzz::scratch().string());
  } catch (const hf::analysis::AnalysisError&) {
  }
  return 0;
}
