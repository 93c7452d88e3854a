// Snapshot files: one HDF5 file per output time, written atomically (temporary file, then
// rename), so a run killed at any instant leaves every earlier snapshot intact.
//
// Layout of DIR/snapshots/snap_NNNNNNNN.h5 (NNNNNNNN = output index from 0):
//   root attributes: format = "hopperflow-snapshot-1" (string), time (float64, s), step (int64)
//   datasets, one row per grain, rows sorted by id:
//     id (uint32, N), radius (float64, N, m),
//     position (float64, N x 3, m), velocity (float64, N x 3, m/s),
//     angular_velocity (float64, N x 3, rad/s)
//   each one chunk with the shuffle and deflate filters (SnapshotStorage) and a Fletcher32
//   checksum that every read verifies; with precision "single" radius, position, velocity and
//   angular_velocity are float32 in the file (read back as doubles). Files of earlier versions
//   (contiguous, no filters) read the same.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "particles.hpp"
#include "vec3.hpp"

namespace hf {

struct IoError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct Snapshot {
  double time = 0;  // s
  std::int64_t step = 0;
  std::vector<std::uint32_t> id;
  std::vector<double> radius;
  std::vector<Vec3> position, velocity, angular_velocity;
  std::size_t size() const { return id.size(); }
};

// The grains of P as a snapshot with rows sorted by id.
Snapshot snapshot_of(const ParticleArrays& P, double time, std::int64_t step);

// How snapshots are stored ([output] snapshot_precision, snapshot_compression).
struct SnapshotStorage {
  bool single = false;  // float32 for the real-valued datasets
  int deflate = 4;      // deflate level 0-9 (0: no compression; the checksum stays)
};

// Writes `path` atomically (path + ".tmp", fsync, rename). Throws IoError.
void write_snapshot(const std::string& path, const Snapshot& s, const SnapshotStorage& how = {});

// Reads a snapshot file. Throws IoError naming the file and what is wrong.
Snapshot read_snapshot(const std::string& path);

// Snapshot file paths of a run directory (DIR/snapshots/snap_*.h5), in time order.
std::vector<std::string> list_snapshots(const std::string& run_dir);

// Name of output index k: "snap_00000042.h5".
std::string snapshot_name(std::int64_t k);

}  // namespace hf
