// The packing readers for text files ([packing] of a scene, src/io/packing.hpp): built twice, as
// fuzz_packing_csv (HF_PACKING_FORMAT "csv": hopperflow's CSV export) and fuzz_packing_lammps
// ("lammps": a LAMMPS data file of atom_style sphere). A rejected file is a ConfigError.
#include <cstddef>
#include <cstdint>

#include "fuzz_common.hpp"
#include "io/packing.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  hf::PackingSpec p;
  p.format = HF_PACKING_FORMAT;
  p.file = hf::fuzz::write_input(std::string("packing.") + HF_PACKING_FORMAT,
                                 std::string_view(reinterpret_cast<const char*>(data), size));
  hf::MaterialSpec m;  // density 8000 kg/m^3, as in the seeds
  try {
    hf::read_packing(p, m, "fuzz.toml");
  } catch (const hf::ConfigError&) {
  }
  return 0;
}
