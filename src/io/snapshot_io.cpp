#include "io/snapshot_io.hpp"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <numeric>

#include "io/h5util.hpp"

namespace hf {

Snapshot snapshot_of(const ParticleArrays& P, double time, std::int64_t step) {
  std::vector<std::size_t> order(P.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](auto a, auto b) { return P.id[a] < P.id[b]; });
  Snapshot s;
  s.time = time;
  s.step = step;
  for (std::size_t k : order) {
    s.id.push_back(P.id[k]);
    s.radius.push_back(P.radius[k]);
    s.position.push_back(P.pos[k]);
    s.velocity.push_back(P.vel[k]);
    s.angular_velocity.push_back(P.omega[k]);
  }
  return s;
}

void write_snapshot(const std::string& path, const Snapshot& s, const SnapshotStorage& how) {
  static_assert(sizeof(Vec3) == 3 * sizeof(double));
  h5::StorageOptions ids{-1, how.deflate, how.deflate > 0, true};
  h5::StorageOptions reals = ids;
  if (how.single) reals.file_type = H5T_IEEE_F32LE;
  h5::write_atomically(
      path,
      [&](hid_t f) {
        h5::write_attr_string(f, "format", "hopperflow-snapshot-1");
        h5::write_attr_double(f, "time", s.time);
        h5::write_attr_int(f, "step", s.step);
        h5::write_attr_string(f, "precision", how.single ? "single" : "double");
        const std::uint64_t n = s.size();
        h5::write_array(f, "id", H5T_NATIVE_UINT32, s.id.data(), n, 1, ids);
        h5::write_array(f, "radius", H5T_NATIVE_DOUBLE, s.radius.data(), n, 1, reals);
        h5::write_array(f, "position", H5T_NATIVE_DOUBLE, s.position.data(), n, 3, reals);
        h5::write_array(f, "velocity", H5T_NATIVE_DOUBLE, s.velocity.data(), n, 3, reals);
        h5::write_array(f, "angular_velocity", H5T_NATIVE_DOUBLE, s.angular_velocity.data(), n, 3,
                        reals);
      },
      "snapshot");
}

Snapshot read_snapshot(const std::string& path) {
  try {
    h5::Handle f = h5::open_file(path);
    Snapshot s;
    if (h5::read_attr_string(f, "format") != "hopperflow-snapshot-1")
      throw IoError("not a hopperflow snapshot (format attribute)");
    s.time = h5::read_attr_double(f, "time");
    s.step = h5::read_attr_int(f, "step");
    const std::uint64_t n = h5::rows_of(f, "id", 1);
    s.id.resize(n);
    s.radius.resize(n);
    s.position.resize(n);
    s.velocity.resize(n);
    s.angular_velocity.resize(n);
    for (const char* name : {"radius", "position", "velocity", "angular_velocity"})
      if (h5::rows_of(f, name, std::string(name) == "radius" ? 1 : 3) != n)
        throw IoError(std::string("dataset ") + name + " has a different row count than id");
    h5::read_array(f, "id", H5T_NATIVE_UINT32, s.id.data());
    h5::read_array(f, "radius", H5T_NATIVE_DOUBLE, s.radius.data());
    h5::read_array(f, "position", H5T_NATIVE_DOUBLE, s.position.data());
    h5::read_array(f, "velocity", H5T_NATIVE_DOUBLE, s.velocity.data());
    h5::read_array(f, "angular_velocity", H5T_NATIVE_DOUBLE, s.angular_velocity.data());
    return s;
  } catch (const IoError& e) {
    throw IoError("snapshot " + path + ": " + e.what());
  }
}

std::vector<std::string> list_snapshots(const std::string& run_dir) {
  namespace fs = std::filesystem;
  std::vector<std::string> out;
  const fs::path dir = fs::path(run_dir) / "snapshots";
  if (!fs::is_directory(dir)) return out;
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string name = e.path().filename().string();
    if (name.rfind("snap_", 0) == 0 && e.path().extension() == ".h5") out.push_back(e.path());
  }
  std::sort(out.begin(), out.end());  // zero-padded index: lexical = time order
  return out;
}

std::string snapshot_name(std::int64_t k) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "snap_%08lld.h5", static_cast<long long>(k));
  return buf;
}

}  // namespace hf
