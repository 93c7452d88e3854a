// The packing reader for HDF5 files ([packing] of a scene, src/io/packing.hpp): a hopperflow
// snapshot or checkpoint, with format "auto" (the format found from the file's attribute, the
// path a user's scene takes by default). Both modes of fuzz_common.hpp. A rejected file is a
// ConfigError.
#include <cstddef>
#include <cstdint>

#include "fuzz_common.hpp"
#include "io/packing.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  hf::PackingSpec p;
  p.format = "auto";
  p.file = hf::fuzz::write_input("packing.h5", hf::fuzz::hdf5_file_bytes(data, size));
  hf::MaterialSpec m;
  try {
    hf::read_packing(p, m, "fuzz.toml");
  } catch (const hf::ConfigError&) {
  }
  return 0;
}
