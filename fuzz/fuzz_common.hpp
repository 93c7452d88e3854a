// Shared helpers of the libFuzzer targets (fuzz/README.md): the fuzz input as a file, the two
// modes of the HDF5 targets, and the rule that a rejected input is one of the library's
// documented exceptions (std::runtime_error subclasses); anything else escapes and is a finding.
#pragma once

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>

#include "io/durable.hpp"

namespace hf::fuzz {

// A per-process scratch directory (in /dev/shm when there is one: the targets write every input).
inline const std::filesystem::path& scratch() {
  static const std::filesystem::path d = [] {
    namespace fs = std::filesystem;
    const fs::path base =
        fs::is_directory("/dev/shm") ? fs::path("/dev/shm") : fs::temp_directory_path();
    fs::path p = base / ("hf_fuzz_" + std::to_string(::getpid()));
    fs::create_directories(p);
    return p;
  }();
  return d;
}

inline std::string write_input(const std::string& name, std::string_view bytes) {
  const std::string path = (scratch() / name).string();
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  out.close();
  if (!out) std::abort();  // the harness itself failed, not the reader
  return path;
}

// The bytes of an HDF5 target's file. The first input byte picks the mode:
//   even: the rest is the file as it is (the digest check comes first: a mutated sealed file is
//         nearly always refused there, and a plain HDF5 file without a digest always is);
//   odd:  the rest is the HDF5 image behind the digest block: the harness prepends the 512-byte
//         block and seals it (durable::seal), so every mutation reaches HDF5 and our readers.
//
// HF_FUZZ_HDF5=digest (what CI runs, scripts/fuzz.sh's default) keeps to the bytes a damaged
// file can present: the odd mode is skipped (an empty file, refused at once), so only the
// digest check and what passes it are fuzzed. HF_FUZZ_HDF5=deep runs both modes: HDF5's own
// parser then sees every mutation, and finds crashes inside Debian's HDF5 1.10 (fuzz/README.md).
inline bool hdf5_deep() {
  static const bool deep = [] {
    const char* v = std::getenv("HF_FUZZ_HDF5");
    return v && std::string_view(v) == "deep";
  }();
  return deep;
}

inline std::string hdf5_file_bytes(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return {};
  const std::string_view rest(reinterpret_cast<const char*>(data) + 1, size - 1);
  if (!hdf5_deep() && (data[0] & 1) != 0) return {};
  if ((data[0] & 1) == 0) return std::string(rest);
  std::string image(durable::kUserBlock, '\0');
  image.append(rest);
  if (image.size() > durable::kUserBlock) durable::seal(image);
  return image;
}

}  // namespace hf::fuzz
