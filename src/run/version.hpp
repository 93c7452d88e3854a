// The engine's version and the build it is (the commit it was compiled from).
#pragma once

namespace hf {
const char* version();   // the release, "0.1.0"
const char* build_id();  // `git describe --always --dirty` at build time, or "unknown"
}  // namespace hf
