// The scene parser: hf::parse_scene(text, name) on any text. A rejected scene is a ConfigError.
#include <cstddef>
#include <cstdint>
#include <string>

#include "scene/config.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    hf::parse_scene(text, "fuzz.toml");
  } catch (const hf::ConfigError&) {
  }
  return 0;
}
