// The analysis stage's discharge record: hf::analysis::read_discharge_csv on the fuzz input as
// discharge.csv, then the discharge rate over the whole record and over its middle half (what
// `hopperflow analyze` computes from it). A rejected file is an AnalysisError.
#include <cstddef>
#include <cstdint>

#include "analysis/discharge.hpp"
#include "analysis/run_input.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string path = hf::fuzz::write_input(
      "discharge.csv", std::string_view(reinterpret_cast<const char*>(data), size));
  try {
    const auto events = hf::analysis::read_discharge_csv(path);
    if (!events.empty()) {
      const double t0 = events.front().time, t1 = events.back().time;
      hf::analysis::discharge_rate(events, 0.0, -1e300, 1e300);
      hf::analysis::discharge_rate(events, t0, t0 + 0.25 * (t1 - t0), t0 + 0.75 * (t1 - t0));
    }
  } catch (const hf::analysis::AnalysisError&) {
  }
  return 0;
}
