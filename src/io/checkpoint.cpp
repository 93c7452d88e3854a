#include "io/checkpoint.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cstdlib>
#include <type_traits>

#include "io/h5util.hpp"

namespace hf {

namespace {
template <class T>
hid_t h5type();
template <>
hid_t h5type<double>() {
  return H5T_NATIVE_DOUBLE;
}
template <>
hid_t h5type<std::uint32_t>() {
  return H5T_NATIVE_UINT32;
}
template <>
hid_t h5type<std::uint16_t>() {
  return H5T_NATIVE_UINT16;
}
template <>
hid_t h5type<std::uint8_t>() {
  return H5T_NATIVE_UINT8;
}

template <class A>
void put(hid_t f, const std::string& name, const std::vector<Vec3, A>& v) {
  h5::write_array(f, name, H5T_NATIVE_DOUBLE, v.data(), v.size(), 3);
}
template <class T>
requires std::is_arithmetic_v<T>
void put(hid_t f, const std::string& name, const std::vector<T>& v) {
  h5::write_array(f, name, h5type<T>(), v.data(), v.size(), 1);
}
template <class A>
void get(hid_t f, const std::string& name, std::vector<Vec3, A>& v) {
  v.resize(h5::rows_of(f, name, 3));
  h5::read_array(f, name, H5T_NATIVE_DOUBLE, v.data());
}
template <class T>
requires std::is_arithmetic_v<T>
void get(hid_t f, const std::string& name, std::vector<T>& v) {
  v.resize(h5::rows_of(f, name, 1));
  h5::read_array(f, name, h5type<T>(), v.data());
}

// clang-format off
#define HF_PARTICLE_FIELDS(X)                                                                   \
  X(pos) X(vel) X(omega) X(force) X(torque) X(radius) X(mass) X(inv_mass) X(inv_inertia) X(id)  \
  X(material)
// The derivatives, stored blocked in memory (particles.hpp), one Vec3 dataset each in the file.
#define HF_DERIV_FIELDS(X)                                                                      \
  X(acc, kAcc) X(jerk, kJerk) X(snap, kSnap) X(alpha, kAlpha) X(ajerk, kAjerk) X(asnap, kAsnap)
// clang-format on
// The derivatives, one Vec3 dataset each, into P's blocks; each must have a row per grain.
void get_derivs(hid_t f, ParticleArrays& P) {
  P.derivs.resize(P.size());
  std::vector<Vec3> column;
#define X(name, d)                                                                     \
  get(f, "particles_" #name, column);                                                  \
  if (column.size() != P.size())                                                       \
    throw IoError("dataset particles_" #name " has " + std::to_string(column.size()) + \
                  " rows for " + std::to_string(P.size()) + " grains");                \
  P.derivs.set_column(Deriv::d, column);
  HF_DERIV_FIELDS(X)
#undef X
}
}  // namespace

std::string previous_checkpoint_path(const std::string& path) {
  const std::string ext = ".h5";
  if (path.size() > ext.size() && path.compare(path.size() - ext.size(), ext.size(), ext) == 0)
    return path.substr(0, path.size() - ext.size()) + ".prev.h5";
  return path + ".prev";
}

void write_checkpoint(const std::string& path, const Engine& e, const HopperController* hopper,
                      const RunCounters& c) {
  static_assert(sizeof(Pair) == 2 * sizeof(std::uint32_t));
  const std::string image = h5::build_image([&](hid_t f) {
    h5::write_attr_string(f, "format", "hopperflow-checkpoint-2");
    h5::write_attr_int(f, "step", e.step_count);
    h5::write_attr_double(f, "dt", e.settings.dt);
    h5::write_attr_double(f, "skin", e.settings.skin);
    h5::write_attr_int(f, "rebuilds", e.neighbors.rebuilds);
    h5::write_attr_int(f, "next_snapshot", c.next_snapshot);
    h5::write_attr_int(f, "next_vtk", c.next_vtk);
    h5::write_attr_int(f, "diagnostics_bytes", static_cast<std::int64_t>(c.diagnostics_bytes));
    h5::write_attr_int(f, "discharge_bytes", static_cast<std::int64_t>(c.discharge_bytes));
    h5::write_attr_double(f, "wall_seconds", c.wall_seconds);
    h5::write_attr_int(f, "diagnostics_crc32", c.diagnostics_crc32);
    h5::write_attr_int(f, "discharge_crc32", c.discharge_crc32);
    const ParticleArrays& P = e.particles;
#define X(name) put(f, "particles_" #name, P.name);
    HF_PARTICLE_FIELDS(X)
#undef X
#define X(name, d) put(f, "particles_" #name, P.derivs.column(Deriv::d, P.size()));
    HF_DERIV_FIELDS(X)
#undef X
    const NeighborList& nl = e.neighbors;
    // The whole Verlet list, not the near list the kernels run over (neighbor.hpp).
    const NeighborList::Listed L = nl.listed();
    h5::write_array(f, "neighbors_pairs", H5T_NATIVE_UINT32, L.pairs.data(), L.pairs.size(), 2);
    put(f, "neighbors_zeta", L.zeta);
    put(f, "neighbors_touching", L.touching);
    put(f, "neighbors_block_begin", L.block_begin);
    put(f, "neighbors_layer_begin", nl.layer_begin);
    put(f, "neighbors_ref_pos", nl.ref_pos);
    h5::write_attr_int(f, "wall_count", e.walls.count());
    const WallContacts& W = e.wall_contacts;
    put(f, "walls_grain", W.grain);
    put(f, "walls_wall", W.wall);
    put(f, "walls_zeta", W.zeta);
    put(f, "walls_touching", W.touching);
    put(f, "walls_layer_begin", W.layer_begin);
    std::vector<std::uint8_t> enabled;
    for (int w = 0; w < e.walls.count(); ++w) enabled.push_back(e.walls.enabled(w));
    put(f, "walls_enabled", enabled);
    if (hopper) {
      const auto st = hopper->state();
      h5::write_attr_int(f, "hopper_opened", st.opened);
      h5::write_attr_int(f, "hopper_clogged", st.clogged);
      h5::write_attr_int(f, "hopper_last_exit_step", st.last_exit_step);
      h5::write_attr_int(f, "hopper_discharged", st.discharged);
      h5::write_attr_string(f, "hopper_rng", st.rng);
    }
  });
  // Fault injection for the crash test: die half-way through writing the temporary file.
  if (const char* crash = std::getenv("HOPPERFLOW_TEST_CRASH_IN_CHECKPOINT");
      crash && std::atol(crash) == e.step_count) {
    const int fd = ::open((path + ".tmp").c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0 && ::write(fd, image.data(), image.size() / 2) > 0) ::fsync(fd);
    ::_exit(99);
  }
  durable::write_file(path, image, "checkpoint", previous_checkpoint_path(path));
}

void read_checkpoint(const std::string& path, Engine& e, HopperController* hopper, RunCounters& c,
                     double* checkpoint_dt) {
  try {
    h5::Handle f = h5::open_file(path);
    if (h5::read_attr_string(f, "format") != "hopperflow-checkpoint-2")
      throw IoError("not a hopperflow checkpoint");
    if (checkpoint_dt)
      *checkpoint_dt = h5::read_attr_double(f, "dt");
    else if (h5::read_attr_double(f, "dt") != e.settings.dt)
      throw IoError("the scene's dt differs from the checkpoint's");
    e.step_count = h5::read_attr_int(f, "step");
    e.settings.skin = h5::read_attr_double(f, "skin");
    e.neighbors.skin = e.settings.skin;
    e.neighbors.rebuilds = h5::read_attr_int(f, "rebuilds");
    c.next_snapshot = h5::read_attr_int(f, "next_snapshot");
    c.next_vtk = h5::read_attr_int(f, "next_vtk");
    c.diagnostics_bytes = static_cast<std::uint64_t>(h5::read_attr_int(f, "diagnostics_bytes"));
    c.discharge_bytes = static_cast<std::uint64_t>(h5::read_attr_int(f, "discharge_bytes"));
    c.wall_seconds = h5::read_attr_double(f, "wall_seconds");
    // Checkpoints before the CSV digests existed lack them (0 = not recorded).
    c.diagnostics_crc32 =
        h5::has_attr(f, "diagnostics_crc32")
            ? static_cast<std::uint32_t>(h5::read_attr_int(f, "diagnostics_crc32"))
            : 0;
    c.discharge_crc32 = h5::has_attr(f, "discharge_crc32")
                            ? static_cast<std::uint32_t>(h5::read_attr_int(f, "discharge_crc32"))
                            : 0;
    c.has_csv_crc32 = h5::has_attr(f, "diagnostics_crc32");
    ParticleArrays& P = e.particles;
#define X(name) get(f, "particles_" #name, P.name);
    HF_PARTICLE_FIELDS(X)
#undef X
    get_derivs(f, P);
    NeighborList& nl = e.neighbors;
    nl.pairs.resize(h5::rows_of(f, "neighbors_pairs", 2));
    h5::read_array(f, "neighbors_pairs", H5T_NATIVE_UINT32, nl.pairs.data());
    get(f, "neighbors_zeta", nl.zeta);
    get(f, "neighbors_touching", nl.touching);
    get(f, "neighbors_block_begin", nl.block_begin);
    get(f, "neighbors_layer_begin", nl.layer_begin);
    get(f, "neighbors_ref_pos", nl.ref_pos);
    if (h5::read_attr_int(f, "wall_count") != e.walls.count())
      throw IoError("the scene has a different number of walls than the checkpoint");
    WallContacts& W = e.wall_contacts;
    get(f, "walls_grain", W.grain);
    get(f, "walls_wall", W.wall);
    get(f, "walls_zeta", W.zeta);
    get(f, "walls_touching", W.touching);
    get(f, "walls_layer_begin", W.layer_begin);
    std::vector<std::uint8_t> enabled;
    get(f, "walls_enabled", enabled);
    if (enabled.size() != static_cast<std::size_t>(e.walls.count()))
      throw IoError("dataset walls_enabled has " + std::to_string(enabled.size()) + " rows for " +
                    std::to_string(e.walls.count()) + " walls");
    for (int w = 0; w < e.walls.count(); ++w) {
      const int np = static_cast<int>(e.walls.planes.size());
      if (w < np)
        e.walls.planes[w].enabled = enabled[w];
      else
        e.walls.cones[w - np].enabled = enabled[w];
    }
    if (hopper) {
      HopperController::State st;
      st.opened = h5::read_attr_int(f, "hopper_opened");
      st.clogged = h5::read_attr_int(f, "hopper_clogged");
      st.last_exit_step = h5::read_attr_int(f, "hopper_last_exit_step");
      st.discharged = h5::read_attr_int(f, "hopper_discharged");
      st.rng = h5::read_attr_string(f, "hopper_rng");
      hopper->restore(st);
    }
  } catch (const IoError& err) {
    throw IoError("checkpoint " + path + ": " + err.what());
  }
}

}  // namespace hf
