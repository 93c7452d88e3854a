// Grains from a file ([packing] table of a scene): a hopperflow snapshot, the particles of a
// hopperflow checkpoint, hopperflow's CSV export, or a LAMMPS/LIGGGHTS data file of atom_style
// sphere. Everything is read and validated before a run writes anything; every problem is a
// ConfigError naming the file, the line (text) or dataset and row (HDF5), and what is wrong.
// The README ("[packing]") documents the formats, their columns and units.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "scene/config.hpp"
#include "vec3.hpp"

namespace hf {

struct PackingGrains {
  std::string file;    // absolute path
  std::string format;  // "snapshot", "checkpoint", "csv" or "lammps" (auto resolved)
  double time = 0;     // s, of the state read (snapshot, checkpoint, CSV); 0 for LAMMPS
  PackingDigest digest;
  // One entry per grain, sorted by id.
  std::vector<std::uint32_t> id;
  std::vector<Vec3> pos, vel, omega;  // m, m/s, rad/s
  std::vector<double> radius;         // m
  std::vector<std::uint64_t> where;   // line of the file (text) or row of the datasets (HDF5)
  std::size_t size() const { return id.size(); }
  // "FILE line 17" or "FILE row 16 of the particle datasets": where grain k came from.
  std::string origin(std::size_t k) const;
};

// Reads and validates the packing of a scene (the material's density checks LAMMPS's per-atom
// density). When the spec carries a digest (a run's scene.toml does), the file must still have
// it. Throws ConfigError.
PackingGrains read_packing(const PackingSpec& p, const MaterialSpec& material,
                           const std::string& scene_file);

// Size and 64-bit FNV-1a hash of bytes (a packing file's digest).
PackingDigest digest_of_bytes(const std::string& bytes);
std::string hex64(std::uint64_t v);

}  // namespace hf
