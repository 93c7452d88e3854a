#include "run/version.hpp"

#include "hf_build_id.hpp"

namespace hf {
const char* version() {
  return "0.1.0";
}
// `git describe --always --dirty` of the source tree at build time (cmake/git_describe.cmake).
const char* build_id() {
  return HF_BUILD_ID;
}
}  // namespace hf
