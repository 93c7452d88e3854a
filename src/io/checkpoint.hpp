// Checkpoints: the complete state of a run (particles in storage order with every Gear
// derivative, the neighbour list with its reference positions and contact histories, the wall
// springs, wall switches, the hopper procedure and its random generator, output counters), so
// that a resumed run continues to the bit as if it had never stopped. Written atomically with a
// whole-file digest (durable.hpp): a kill at any instant leaves the previous checkpoint intact,
// and every read verifies every byte.
#pragma once

#include <cstdint>
#include <string>

#include "engine.hpp"
#include "scene/scene.hpp"

namespace hf {

struct RunCounters {
  std::int64_t next_snapshot = 0;  // index of the next snapshot file
  std::int64_t next_vtk = 0;
  std::uint64_t diagnostics_bytes = 0;  // size of diagnostics.csv at the checkpoint
  std::uint64_t discharge_bytes = 0;    // size of discharge.csv at the checkpoint
  double wall_seconds = 0;              // wall time spent so far (s)
  std::uint32_t diagnostics_crc32 = 0;  // CRC-32 of those diagnostics_bytes bytes
  std::uint32_t discharge_crc32 = 0;    // and of the discharge_bytes bytes
  bool has_csv_crc32 = false;           // read: the checkpoint records the two CRCs
};

// The previous checkpoint kept next to PATH ("checkpoint.h5" -> "checkpoint.prev.h5"): each
// write keeps the one it replaces there, so a damaged latest checkpoint can fall back.
std::string previous_checkpoint_path(const std::string& path);

void write_checkpoint(const std::string& path, const Engine& e, const HopperController* hopper,
                      const RunCounters& c);

// Restores into an engine whose structure (materials, walls, settings) was built from the same
// scene. Throws IoError.
// The checkpoint's dt must equal e.settings.dt, unless checkpoint_dt is given: then the file's
// dt is stored there and the caller rescales the step counts (a branch with another step).
void read_checkpoint(const std::string& path, Engine& e, HopperController* hopper, RunCounters& c,
                     double* checkpoint_dt = nullptr);

}  // namespace hf
