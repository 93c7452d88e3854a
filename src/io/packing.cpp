#include "io/packing.hpp"

#include <hdf5.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <numeric>
#include <set>
#include <sstream>
#include <string_view>

#include "contact_table.hpp"  // kWallKeyBase: grain ids must stay below the wall keys
#include "io/h5util.hpp"
#include "io/snapshot_io.hpp"

namespace hf {

namespace {

std::string num(double v) {
  char buf[32];
  return std::string(buf, std::to_chars(buf, buf + sizeof buf, v).ptr);
}

// Collects the grains and the context for messages: "SCENE: [packing] FILE (FORMAT): WHERE: WHY".
class Reader {
 public:
  Reader(std::string scene, std::string file) : scene_(std::move(scene)), file_(std::move(file)) {}
  void set_format(const std::string& f) { g.format = f; }
  [[noreturn]] void fail(const std::string& where, const std::string& why) const {
    std::string m = scene_ + ": [packing] file " + file_;
    if (!g.format.empty()) m += " (" + describe(g.format) + ")";
    m += ": ";
    if (!where.empty()) m += where + ": ";
    throw ConfigError(m + why);
  }
  static std::string describe(const std::string& format) {
    if (format == "snapshot") return "hopperflow snapshot";
    if (format == "checkpoint") return "hopperflow checkpoint";
    if (format == "csv") return "hopperflow CSV export";
    if (format == "lammps") return "LAMMPS data file";
    return format;
  }
  // Checks that apply to every format. `where(k)` names grain k's line or row.
  template <class Where>
  void check_values(Where where) const {
    for (std::size_t k = 0; k < g.size(); ++k) {
      if (g.id[k] >= kWallKeyBase)
        fail(where(k, "id"), "id " + std::to_string(g.id[k]) +
                                 " is too large: grain ids must be below 4294901760 (2^32 - "
                                 "65536; wall keys live above)");
      if (!(std::isfinite(g.radius[k]) && g.radius[k] > 0))
        fail(where(k, "radius"), "radius " + num(g.radius[k]) + " m must be a finite number > 0");
      const std::pair<const char*, Vec3> vs[] = {
          {"position", g.pos[k]}, {"velocity", g.vel[k]}, {"angular_velocity", g.omega[k]}};
      for (const auto& [name, v] : vs)
        if (!(std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z)))
          fail(where(k, name), std::string(name) + " (" + num(v.x) + ", " + num(v.y) + ", " +
                                   num(v.z) + ") is not finite");
    }
  }
  // Sorts the grains by id; a repeated id is an error naming both places.
  template <class Where>
  void sort_by_id(Where where) {
    std::vector<std::size_t> order(g.size());
    std::iota(order.begin(), order.end(), 0);
    std::stable_sort(order.begin(), order.end(), [&](auto a, auto b) { return g.id[a] < g.id[b]; });
    for (std::size_t k = 1; k < order.size(); ++k)
      if (g.id[order[k]] == g.id[order[k - 1]])
        fail(where(order[k], "id"), "id " + std::to_string(g.id[order[k]]) +
                                        " appears twice (also " + where(order[k - 1], "id") +
                                        "): grain ids must be unique");
    PackingGrains s = g;
    for (std::size_t k = 0; k < order.size(); ++k) {
      const std::size_t o = order[k];
      s.id[k] = g.id[o];
      s.pos[k] = g.pos[o];
      s.vel[k] = g.vel[o];
      s.omega[k] = g.omega[o];
      s.radius[k] = g.radius[o];
      s.where[k] = g.where[o];
    }
    g = std::move(s);
  }
  void clear() {
    g.id.clear();
    g.pos.clear();
    g.vel.clear();
    g.omega.clear();
    g.radius.clear();
    g.where.clear();
  }
  void add(std::uint32_t id, Vec3 x, Vec3 v, Vec3 w, double r, std::uint64_t where) {
    g.id.push_back(id);
    g.pos.push_back(x);
    g.vel.push_back(v);
    g.omega.push_back(w);
    g.radius.push_back(r);
    g.where.push_back(where);
  }

  PackingGrains g;
  bool text = true;

 private:
  std::string scene_, file_;
};

std::string read_bytes(const std::string& path, const Reader& rd) {
  std::ifstream in(path, std::ios::binary);
  if (!in) rd.fail("", std::string("cannot read it: ") + std::strerror(errno));
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) rd.fail("", "read error");
  return ss.str();
}

// --- text helpers ---------------------------------------------------------------------------

bool is_space(char c) {
  return c == ' ' || c == '\t' || c == '\r' || c == '\f' || c == '\v';
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && is_space(s.front())) s.remove_prefix(1);
  while (!s.empty() && is_space(s.back())) s.remove_suffix(1);
  return s;
}

template <class T>
bool parse_number(std::string_view s, T& out) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  if (s.empty()) return false;
  const auto res = std::from_chars(s.data(), s.data() + s.size(), out);
  return res.ec == std::errc() && res.ptr == s.data() + s.size();
}

// Iterates over the lines of a text (1-based numbers), without their newline.
template <class F>
void for_each_line(const std::string& text, F&& f) {
  std::size_t pos = 0, line = 0;
  while (pos < text.size()) {
    std::size_t end = text.find('\n', pos);
    if (end == std::string::npos) end = text.size();
    std::string_view l(text.data() + pos, end - pos);
    if (!l.empty() && l.back() == '\r') l.remove_suffix(1);
    if (!f(++line, l)) return;
    pos = end + 1;
  }
}

// --- hopperflow snapshot and checkpoint (HDF5) -------------------------------------------------

// HDF5 prints an error stack for every failed call unless told not to; the messages here say
// what is wrong instead.
class QuietHdf5 {
 public:
  QuietHdf5() {
    H5Eget_auto2(H5E_DEFAULT, &f_, &d_);
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  }
  ~QuietHdf5() { H5Eset_auto2(H5E_DEFAULT, f_, d_); }

 private:
  H5E_auto2_t f_ = nullptr;
  void* d_ = nullptr;
};

const char* const kSnapshotSets[] = {"id", "radius", "position", "velocity", "angular_velocity"};
// The particle datasets of a checkpoint, as src/io/checkpoint.cpp writes them ("particles_" + the
// ParticleArrays field). Only these five are read, never the neighbour data, so the packing
// reader does not depend on the rest of the checkpoint's layout. Keep in step with checkpoint.cpp.
const char* const kCheckpointSets[] = {"particles_id", "particles_radius", "particles_pos",
                                       "particles_vel", "particles_omega"};

// The dataset of field `what` (id, radius, position, velocity, angular_velocity).
std::string dataset_of(const char* const* sets, const std::string& what) {
  if (what == "id") return sets[0];
  if (what == "radius") return sets[1];
  if (what == "position") return sets[2];
  if (what == "velocity") return sets[3];
  return sets[4];
}

void read_hdf5(Reader& rd, const std::string& path) {
  QuietHdf5 quiet;
  rd.text = false;
  const bool ckpt = rd.g.format == "checkpoint";
  const char* const* sets = ckpt ? kCheckpointSets : kSnapshotSets;
  try {
    h5::Handle f = h5::open_file(path);
    std::string format;
    try {
      format = h5::read_attr_string(f, "format");
    } catch (const IoError&) {
      rd.fail("attribute format", "missing: not a hopperflow file");
    }
    // Checkpoints of format 1 and 2 hold the same particles_* datasets read here.
    const std::string want = ckpt ? "hopperflow-checkpoint-2" : "hopperflow-snapshot-1";
    if (format != want && !(ckpt && format == "hopperflow-checkpoint-1"))
      rd.fail("attribute format", "is \"" + format + "\", expected \"" + want + "\"");
    if (ckpt) {
      rd.g.time = static_cast<double>(h5::read_attr_int(f, "step")) * h5::read_attr_double(f, "dt");
    } else {
      rd.g.time = h5::read_attr_double(f, "time");
    }
    const std::uint64_t n = h5::rows_of(f, sets[0], 1);
    for (int d = 1; d < 5; ++d) {
      const std::uint64_t rows = h5::rows_of(f, sets[d], d == 1 ? 1 : 3);
      if (rows != n)
        rd.fail(std::string("dataset ") + sets[d], std::to_string(rows) + " rows, but dataset " +
                                                       sets[0] + " has " + std::to_string(n) +
                                                       ": one row per grain in each");
    }
    static_assert(sizeof(Vec3) == 3 * sizeof(double));
    PackingGrains& g = rd.g;
    g.id.resize(n);
    g.radius.resize(n);
    g.pos.resize(n);
    g.vel.resize(n);
    g.omega.resize(n);
    g.where.resize(n);
    std::iota(g.where.begin(), g.where.end(), 0);
    h5::read_array(f, sets[0], H5T_NATIVE_UINT32, g.id.data());
    h5::read_array(f, sets[1], H5T_NATIVE_DOUBLE, g.radius.data());
    h5::read_array(f, sets[2], H5T_NATIVE_DOUBLE, g.pos.data());
    h5::read_array(f, sets[3], H5T_NATIVE_DOUBLE, g.vel.data());
    h5::read_array(f, sets[4], H5T_NATIVE_DOUBLE, g.omega.data());
  } catch (const IoError& e) {
    rd.fail("", e.what());  // h5util's messages name the dataset or attribute
  }
  auto where = [&](std::size_t k, const std::string& what) {
    return "dataset " + dataset_of(sets, what) + " row " + std::to_string(rd.g.where[k]) +
           (what == "id" ? "" : " (id " + std::to_string(rd.g.id[k]) + ")");
  };
  rd.check_values(where);
  rd.sort_by_id(where);
}

// --- hopperflow CSV export -------------------------------------------------------------------

constexpr const char* kCsvCols[] = {"t",  "id", "x",  "y",  "z",  "vx",
                                    "vy", "vz", "wx", "wy", "wz", "r"};

// The comma-separated fields of a line, trimmed.
void split_fields(std::string_view l, std::vector<std::string_view>& f) {
  f.clear();
  std::size_t a = 0;
  while (true) {
    const std::size_t b = l.find(',', a);
    f.push_back(trim(l.substr(a, b == std::string_view::npos ? l.npos : b - a)));
    if (b == std::string_view::npos) break;
    a = b + 1;
  }
}

// The header: where each of kCsvCols is (col), and how many columns there are.
std::size_t csv_header(Reader& rd, const std::string& where, std::string_view l, int (&col)[12]) {
  if (trim(l).empty()) rd.fail(where, "empty: the first line must be the CSV header");
  std::vector<std::string_view> names;
  split_fields(l, names);
  for (int c = 0; c < 12; ++c) {
    const auto it = std::find(names.begin(), names.end(), kCsvCols[c]);
    if (it == names.end())
      rd.fail(where, "the header lacks column '" + std::string(kCsvCols[c]) +
                         "' (hopperflow export writes t,id,x,y,z,vx,vy,vz,wx,wy,wz,r)");
    if (std::find(it + 1, names.end(), kCsvCols[c]) != names.end())
      rd.fail(where, "the header names column '" + std::string(kCsvCols[c]) + "' twice");
    col[c] = static_cast<int>(it - names.begin());
  }
  return names.size();
}

// A data row's twelve values (v[1] unused: the id is returned in id).
void csv_row(Reader& rd, const std::string& where, const std::vector<std::string_view>& f,
             const int (&col)[12], double (&v)[12], std::uint64_t& id) {
  for (int c = 0; c < 12; ++c) {
    const std::string_view s = f[col[c]];
    const bool ok = c == 1 ? parse_number(s, id) : parse_number(s, v[c]);
    if (!ok)
      rd.fail(
          where + ", column " + kCsvCols[c],
          "'" + std::string(s) + "' is not " + (c == 1 ? "a non-negative integer" : "a number"));
    if (c != 1 && !std::isfinite(v[c]))
      rd.fail(where + ", column " + kCsvCols[c], "'" + std::string(s) + "' is not finite");
  }
  if (id >= kWallKeyBase)
    rd.fail(where + ", column id", "id " + std::to_string(id) +
                                       " is too large: grain ids must be below 4294901760 "
                                       "(2^32 - 65536; wall keys live above)");
  if (!(v[11] > 0)) rd.fail(where + ", column r", "radius " + num(v[11]) + " m must be > 0");
}

// "t1, t2, ..." (at most the first and last six).
std::string time_list(const std::set<double>& times) {
  std::string list;
  std::size_t k = 0;
  for (double t : times) {
    if (times.size() > 12 && k == 6) list += ", ...";
    if (times.size() <= 12 || k < 6 || k + 6 >= times.size())
      list += (list.empty() ? "" : ", ") + num(t);
    ++k;
  }
  return list;
}

void read_csv(Reader& rd, const std::string& text, const std::optional<double>& want) {
  int col[12];
  std::size_t ncols = 0;
  bool header = false, any = false;
  double t_keep = -HUGE_VAL;  // the time whose rows are kept (the largest so far, or `want`)
  std::set<double> times;
  std::vector<std::string_view> f;
  for_each_line(text, [&](std::size_t ln, std::string_view l) {
    const std::string where = "line " + std::to_string(ln);
    if (!header) {
      ncols = csv_header(rd, where, l, col);
      header = true;
      return true;
    }
    if (trim(l).empty()) return true;
    split_fields(l, f);
    if (f.size() != ncols)
      rd.fail(where,
              std::to_string(f.size()) + " fields, but the header has " + std::to_string(ncols));
    double v[12];
    std::uint64_t id = 0;
    csv_row(rd, where, f, col, v, id);
    any = true;
    const double t = v[0];
    times.insert(t);
    if (want) {
      if (std::abs(t - *want) > 1e-9 * std::abs(*want) + 1e-15) return true;
    } else if (t < t_keep) {
      return true;
    } else if (t > t_keep) {
      rd.clear();
      t_keep = t;
    }
    rd.g.time = t;
    rd.add(static_cast<std::uint32_t>(id), {v[2], v[3], v[4]}, {v[5], v[6], v[7]},
           {v[8], v[9], v[10]}, v[11], ln);
    return true;
  });
  if (!header) rd.fail("", "empty file: expected the header t,id,x,y,z,vx,vy,vz,wx,wy,wz,r");
  if (!any) rd.fail("", "no data rows after the header");
  if (want && rd.g.size() == 0)
    rd.fail("", "no rows at t = " + num(*want) +
                    " s (packing.time); the file holds t = " + time_list(times));
  auto where = [&](std::size_t k, const std::string&) {
    return "line " + std::to_string(rd.g.where[k]);
  };
  rd.check_values(where);
  rd.sort_by_id(where);
}

// --- LAMMPS / LIGGGHTS data file, atom_style sphere ----------------------------------------------

// Section keywords of LAMMPS data files that hopperflow skips.
bool known_section(const std::string& name) {
  for (const char* s : {"Masses", "Ellipsoids", "Lines", "Triangles", "Bodies", "Bonds", "Angles",
                        "Dihedrals", "Impropers"})
    if (name == s) return true;
  return name.size() > 7 && name.compare(name.size() - 7, 7, " Coeffs") == 0;
}

// A LAMMPS data file, line by line: the title, the header, the sections' keywords, the Atoms and
// Velocities rows; finish() checks the counts and gives each grain its velocities.
class LammpsReader {
 public:
  LammpsReader(Reader& rd, double density) : rd_(rd), density_(density) {}

  void line(std::size_t ln, std::string_view l) {
    const std::string where = "line " + std::to_string(ln);
    if (ln == 1) return title(where, l);
    const std::size_t hash = l.find('#');
    const std::string_view body = l.substr(0, hash);
    const std::string_view comment = hash == l.npos ? std::string_view{} : trim(l.substr(hash + 1));
    tok_.clear();
    for (std::size_t a = 0; a < body.size();) {
      while (a < body.size() && is_space(body[a])) ++a;
      std::size_t b = a;
      while (b < body.size() && !is_space(body[b])) ++b;
      if (b > a) tok_.push_back(body.substr(a, b - a));
      a = b;
    }
    if (tok_.empty()) return;
    const char c0 = tok_[0][0];
    if ((c0 >= 'A' && c0 <= 'Z') || (c0 >= 'a' && c0 <= 'z'))
      return keyword(where, ln, l, body, comment);
    switch (sec_) {
      case kHeader:
        return header_row(where, ln);
      case kOther:
        return;
      case kAtoms:
        return atoms_row(where, ln);
      case kVelocities:
        return velocities_row(where, ln);
    }
  }

  void finish() {
    if (!atoms_line_) rd_.fail("", "no Atoms section");
    if (!natoms_) rd_.fail("header", "no 'N atoms' line before the first section");
    if (rd_.g.size() != *natoms_)
      rd_.fail("Atoms section (line " + std::to_string(atoms_line_) + ")",
               std::to_string(rd_.g.size()) + " rows, but the header says " +
                   std::to_string(*natoms_) + " atoms (line " + std::to_string(natoms_line_) + ")");
    auto where = [&](std::size_t k, const std::string&) {
      return "line " + std::to_string(rd_.g.where[k]);
    };
    rd_.check_values(where);
    rd_.sort_by_id(where);
    if (vel_line_ && vels_.size() != rd_.g.size())
      rd_.fail("Velocities section (line " + std::to_string(vel_line_) + ")",
               std::to_string(vels_.size()) + " rows for " + std::to_string(rd_.g.size()) +
                   " atoms: LAMMPS data files have one row per atom");
    std::vector<std::size_t> vel_from(rd_.g.size(), 0);  // line of each grain's Velocities row
    for (const Vel& v : vels_) {
      const auto it = std::lower_bound(rd_.g.id.begin(), rd_.g.id.end(), v.id);
      if (it == rd_.g.id.end() || *it != v.id)
        rd_.fail("line " + std::to_string(v.line),
                 "Velocities for atom " + std::to_string(v.id) + ", which the Atoms section lacks");
      const std::size_t k = it - rd_.g.id.begin();
      if (vel_from[k])
        rd_.fail("line " + std::to_string(v.line),
                 "a second Velocities row for atom " + std::to_string(v.id) +
                     " (the first at line " + std::to_string(vel_from[k]) + ")");
      vel_from[k] = v.line;
      rd_.g.vel[k] = v.v;
      rd_.g.omega[k] = v.w;
    }
  }

 private:
  enum Section { kHeader, kAtoms, kVelocities, kOther };
  struct Vel {
    std::uint64_t id;
    Vec3 v, w;
    std::size_t line;
  };

  // The title; write_data puts "units = si" there (since 2020).
  void title(const std::string& where, std::string_view l) {
    const std::size_t u = l.find("units = ");
    if (u == std::string_view::npos) return;
    std::string_view units = l.substr(u + 8);
    units = units.substr(0, std::min(units.find_first_of(" ,\t"), units.size()));
    if (units != "si")
      rd_.fail(where, "the file says units = " + std::string(units) +
                          "; hopperflow reads LAMMPS units si (m, kg/m^3, m/s, rad/s)");
  }

  void keyword(const std::string& where, std::size_t ln, std::string_view l, std::string_view body,
               std::string_view comment) {
    const std::string name(trim(body));
    if (name == "Atoms") {
      if (atoms_line_)
        rd_.fail(where,
                 "a second Atoms section (the first at line " + std::to_string(atoms_line_) + ")");
      if (!comment.empty() && comment != "sphere")
        rd_.fail(where, "Atoms section of atom_style '" + std::string(comment) +
                            "'; hopperflow reads atom_style sphere (columns: id type diameter "
                            "density x y z, optionally ix iy iz)");
      atoms_line_ = ln;
      sec_ = kAtoms;
    } else if (name == "Velocities") {
      if (vel_line_)
        rd_.fail(where, "a second Velocities section (the first at line " +
                            std::to_string(vel_line_) + ")");
      vel_line_ = ln;
      sec_ = kVelocities;
    } else if (known_section(name)) {
      sec_ = kOther;  // Masses, Pair Coeffs, ...: nothing hopperflow needs
    } else {
      rd_.fail(where, "'" + std::string(trim(l)) +
                          "' is neither a data row (those begin with a number) nor a LAMMPS "
                          "section keyword");
    }
  }

  void header_row(const std::string& where, std::size_t ln) {
    if (tok_.size() != 2 || tok_[1] != "atoms") return;
    std::uint64_t n = 0;
    if (!parse_number(tok_[0], n))
      rd_.fail(where, "'" + std::string(tok_[0]) + "' is not a number of atoms");
    natoms_ = n;
    natoms_line_ = ln;
  }

  void atoms_row(const std::string& where, std::size_t ln) {
    if (tok_.size() != 7 && tok_.size() != 10)
      rd_.fail(where, "an Atoms row of " + std::to_string(tok_.size()) +
                          " columns; atom_style sphere has 7 (id type diameter density x y "
                          "z) or 10 (with image flags ix iy iz)");
    static const char* const kNames[] = {"id", "type", "diameter", "density", "x",
                                         "y",  "z",    "ix",       "iy",      "iz"};
    std::uint64_t id = 0;
    std::int64_t type = 0, image = 0;
    double d[7] = {};
    for (std::size_t c = 0; c < tok_.size(); ++c) {
      bool ok;
      if (c == 0)
        ok = parse_number(tok_[c], id);
      else if (c == 1)
        ok = parse_number(tok_[c], type) && type >= 1;
      else if (c >= 7)
        ok = parse_number(tok_[c], image);
      else
        ok = parse_number(tok_[c], d[c]);
      if (!ok)
        rd_.fail(where + ", column " + std::to_string(c + 1) + " (" + kNames[c] + ")",
                 "'" + std::string(tok_[c]) + "' is not " +
                     (c == 0   ? "a non-negative integer atom id"
                      : c == 1 ? "a positive integer atom type"
                      : c >= 7 ? "an integer image flag"
                               : "a number"));
      if (c >= 2 && c < 7 && !std::isfinite(d[c]))
        rd_.fail(where + ", column " + std::to_string(c + 1) + " (" + kNames[c] + ")",
                 "'" + std::string(tok_[c]) + "' is not finite");
    }
    const std::string atom = "atom " + std::to_string(id);
    if (id >= kWallKeyBase)
      rd_.fail(where, atom +
                          ": the id is too large: grain ids must be below 4294901760 "
                          "(2^32 - 65536; wall keys live above)");
    if (!(d[2] > 0)) rd_.fail(where, atom + ": diameter " + num(d[2]) + " m must be > 0");
    if (!(std::abs(d[3] - density_) <= 1e-6 * density_))
      rd_.fail(where, atom + ": density " + num(d[3]) +
                          " kg/m^3 differs from the density of the packing's material (" +
                          num(density_) + " kg/m^3) by more than 1e-6 relative");
    rd_.add(static_cast<std::uint32_t>(id), {d[4], d[5], d[6]}, {}, {}, 0.5 * d[2], ln);
  }

  void velocities_row(const std::string& where, std::size_t ln) {
    if (tok_.size() != 7)
      rd_.fail(where, "a Velocities row of " + std::to_string(tok_.size()) +
                          " columns; atom_style sphere has 7 (id vx vy vz wx wy wz)");
    static const char* const kNames[] = {"id", "vx", "vy", "vz", "wx", "wy", "wz"};
    Vel v{0, {}, {}, ln};
    double d[7] = {};
    for (std::size_t c = 0; c < 7; ++c) {
      const bool ok = c == 0 ? parse_number(tok_[c], v.id) : parse_number(tok_[c], d[c]);
      if (!ok || (c > 0 && !std::isfinite(d[c])))
        rd_.fail(where + ", column " + std::to_string(c + 1) + " (" + kNames[c] + ")",
                 "'" + std::string(tok_[c]) + "' is not " +
                     (c == 0 ? "a non-negative integer atom id"
                      : ok   ? "finite"
                             : "a number"));
    }
    v.v = {d[1], d[2], d[3]};
    v.w = {d[4], d[5], d[6]};
    vels_.push_back(v);
  }

  Reader& rd_;
  double density_;
  Section sec_ = kHeader;
  std::optional<std::uint64_t> natoms_;
  std::size_t natoms_line_ = 0, atoms_line_ = 0, vel_line_ = 0;
  std::vector<Vel> vels_;
  std::vector<std::string_view> tok_;
};

void read_lammps(Reader& rd, const std::string& text, double density) {
  LammpsReader lr(rd, density);
  for_each_line(text, [&](std::size_t ln, std::string_view l) {
    lr.line(ln, l);
    return true;
  });
  lr.finish();
}

}  // namespace

std::string hex64(std::uint64_t v) {
  char buf[20];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(v));
  return buf;
}

PackingDigest digest_of_bytes(const std::string& bytes) {
  std::uint64_t h = 0xcbf29ce484222325ull;  // FNV-1a, 64 bits
  for (const char c : bytes) {
    h ^= static_cast<unsigned char>(c);
    h *= 0x100000001b3ull;
  }
  return {bytes.size(), h};
}

std::string PackingGrains::origin(std::size_t k) const {
  if (format == "snapshot" || format == "checkpoint")
    return file + " row " + std::to_string(where[k]) + " (from 0)";
  return file + " line " + std::to_string(where[k]);
}

PackingGrains read_packing(const PackingSpec& p, const MaterialSpec& material,
                           const std::string& scene_file) {
  Reader rd(scene_file, p.file);
  const std::string bytes = read_bytes(p.file, rd);
  const PackingDigest digest = digest_of_bytes(bytes);
  if (p.digest && !(*p.digest == digest))
    rd.fail("", "the file has changed since the run was started (the scene records " +
                    std::to_string(p.digest->bytes) + " bytes, fnv1a64 " +
                    hex64(p.digest->fnv1a64) + "; the file now has " +
                    std::to_string(digest.bytes) + " bytes, fnv1a64 " + hex64(digest.fnv1a64) +
                    "), so this would not be the same start. A run started from it continues "
                    "with 'hopperflow run --resume DIR', which does not read the file; to start "
                    "afresh from the file as it is now, delete packing.bytes and packing.fnv1a64");
  // HDF5's own signature, or hopperflow's digest block in front of it (durable.hpp)
  const bool hdf5 = bytes.size() >= 8 && (std::memcmp(bytes.data(), "\x89HDF\r\n\x1a\n", 8) == 0 ||
                                          std::memcmp(bytes.data(), "HFDIGEST", 8) == 0);
  std::string format = p.format;
  if (format == "auto") {
    if (hdf5) {
      QuietHdf5 quiet;
      std::string attr;
      try {
        h5::Handle f = h5::open_file(p.file);
        attr = h5::read_attr_string(f, "format");
      } catch (const IoError& e) {
        rd.fail("", std::string("an HDF5 file, but not a hopperflow snapshot or checkpoint: ") +
                        e.what());
      }
      if (attr == "hopperflow-snapshot-1")
        format = "snapshot";
      else if (attr == "hopperflow-checkpoint-2" || attr == "hopperflow-checkpoint-1")
        format = "checkpoint";
      else
        rd.fail("attribute format", "is \"" + attr +
                                        "\": an HDF5 file, but neither a hopperflow snapshot "
                                        "nor a checkpoint");
    } else {
      const std::string_view first(bytes.data(), std::min(bytes.find('\n'), bytes.size()));
      const bool csv_ext = p.file.size() >= 4 && p.file.compare(p.file.size() - 4, 4, ".csv") == 0;
      format = csv_ext || first.rfind("t,", 0) == 0 ? "csv" : "lammps";
    }
  }
  rd.set_format(format);
  if (p.time && format != "csv")
    rd.fail("",
            "packing.time applies only to CSV files (hopperflow export), which may hold "
            "several times; this file holds one state");
  if ((format == "snapshot" || format == "checkpoint") && !hdf5)
    rd.fail("", "not an HDF5 file (format = \"" + format + "\")");
  if ((format == "csv" || format == "lammps") && hdf5)
    rd.fail("", "an HDF5 file, not text (format = \"" + format +
                    "\"; use \"snapshot\", \"checkpoint\" or \"auto\")");
  if (format == "snapshot" || format == "checkpoint")
    read_hdf5(rd, p.file);
  else if (format == "csv")
    read_csv(rd, bytes, p.time);
  else
    read_lammps(rd, bytes, material.density);
  if (rd.g.size() == 0) rd.fail("", "holds no grains");
  PackingGrains g = std::move(rd.g);
  g.file = p.file;
  g.format = format;
  g.digest = digest;
  if (!p.velocities) {
    std::fill(g.vel.begin(), g.vel.end(), Vec3{});
    std::fill(g.omega.begin(), g.omega.end(), Vec3{});
  }
  return g;
}

}  // namespace hf
