// The snapshot reader: hf::read_snapshot(path) on the fuzz input as a file (both modes of
// fuzz_common.hpp: raw bytes, or the bytes behind a freshly sealed digest block). A rejected
// file is an IoError.
#include <cstddef>
#include <cstdint>

#include "fuzz_common.hpp"
#include "io/snapshot_io.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string path = hf::fuzz::write_input("snap.h5", hf::fuzz::hdf5_file_bytes(data, size));
  try {
    hf::read_snapshot(path);
  } catch (const hf::IoError&) {
  }
  return 0;
}
