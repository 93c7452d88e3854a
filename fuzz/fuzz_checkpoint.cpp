// The checkpoint reader: hf::read_checkpoint into an engine and hopper controller built from a
// small fixed hopper scene (fuzz/corpus/checkpoint/ holds checkpoints of that scene, written by
// `hopperflow run fuzz/checkpoint_scene.toml`), on the fuzz input as a file (both modes of
// fuzz_common.hpp). A rejected file is an IoError.
#include <cstddef>
#include <cstdint>
#include <fstream>
#include <sstream>

#include "fuzz_common.hpp"
#include "io/checkpoint.hpp"
#include "scene/scene.hpp"

namespace {

const hf::SceneSpec& scene() {
  static const hf::SceneSpec s = [] {
    const std::string path = std::string(HOPPERFLOW_SOURCE_DIR) + "/fuzz/checkpoint_scene.toml";
    std::ifstream in(path);
    std::stringstream ss;
    ss << in.rdbuf();
    return hf::parse_scene(ss.str(), path);
  }();
  return s;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const hf::SceneSpec& s = scene();
  const std::string path =
      hf::fuzz::write_input("checkpoint.h5", hf::fuzz::hdf5_file_bytes(data, size));
  hf::Engine e;
  hf::build_structure(s, e);
  auto hopper = hf::make_hopper_controller(s, e);
  hf::RunCounters c;
  try {
    hf::read_checkpoint(path, e, hopper ? &*hopper : nullptr, c);
  } catch (const hf::IoError&) {
  }
  return 0;
}
