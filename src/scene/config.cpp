#include "scene/config.hpp"

#include <toml++/toml.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <map>
#include <set>
#include <sstream>
#include <stdexcept>

namespace hf {
namespace {

std::string fmt(double v) {
  std::ostringstream o;
  o << std::setprecision(17) << v;
  return o.str();
}
std::string fmt(Vec3 v) {
  // Appended piece by piece: "[" + std::string trips g++ 12's false -Wrestrict warning.
  std::string s = "[";
  s.append(fmt(v.x)).append(", ").append(fmt(v.y)).append(", ").append(fmt(v.z)).append("]");
  return s;
}

// A TOML basic string: quoted, with backslash, quote and control characters escaped.
std::string quoted(const std::string& s) {
  std::string o = "\"";
  for (const char c : s) {
    if (c == '"' || c == '\\') {
      o += '\\';
      o += c;
    } else if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\u%04x", static_cast<unsigned char>(c));
      o += buf;
    } else {
      o += c;
    }
  }
  return o + "\"";
}

std::string node_text(const toml::node& n) {
  std::ostringstream o;
  if (auto s = n.as_string()) {
    o << '"' << s->get() << '"';
  } else if (auto d = n.as_floating_point()) {
    // The shortest text that reads back as the same number, as the user wrote it: "-1e-06",
    // not toml++'s "-9.9999999999999995e-07".
    char buf[32];
    o.write(buf, std::to_chars(buf, buf + sizeof buf, d->get()).ptr - buf);
  } else {
    n.visit([&](auto&& v) { o << v; });
  }
  return o.str();
}

// Reads one TOML table, remembering which keys were used so unknown keys can be rejected.
}  // namespace

// `keys` are the keys the table may hold (its TableReader's): reading any other is a bug of
// the reader (std::logic_error), so what is parsed and what is declared, and with it what the
// README documents (tests/test_run.cpp, ConfigTables), cannot drift apart.
class TomlReader {
 public:
  TomlReader(const toml::table& t, std::string path, std::string file,
             const std::vector<std::string>* keys = nullptr)
      : t_(t), path_(std::move(path)), file_(std::move(file)), keys_(keys) {}

  std::string key(const std::string& k) const { return path_.empty() ? k : path_ + "." + k; }

  [[noreturn]] void fail(const std::string& k, const toml::node* n, const std::string& why) const {
    std::ostringstream m;
    m << file_ << ": key '" << key(k) << "'";
    if (n) {
      m << " = " << node_text(*n);
      if (n->source().begin.line) m << " (line " << n->source().begin.line << ")";
    }
    m << ": " << why;
    throw ConfigError(m.str());
  }

  const toml::node* get(const std::string& k) {
    declared(k);
    used_.insert(k);
    return t_.get(k);
  }
  bool has(const std::string& k) const {
    declared(k);
    return t_.contains(k);
  }
  // The table's line in the file (0 if unknown).
  int line() const { return static_cast<int>(t_.source().begin.line); }

  double number(const std::string& k, double def) {
    const toml::node* n = get(k);
    if (!n) return def;
    if (auto v = n->value<double>(); v && (n->is_floating_point() || n->is_integer())) {
      if (!std::isfinite(*v)) fail(k, n, "must be a finite number");
      return *v;
    }
    fail(k, n, "must be a number");
  }
  double positive(const std::string& k, double def, const std::string& unit) {
    const double v = number(k, def);
    if (!(v > 0)) fail(k, get(k), "must be > 0 (" + unit + ")");
    return v;
  }
  double non_negative(const std::string& k, double def, const std::string& unit) {
    const double v = number(k, def);
    if (v < 0) fail(k, get(k), "must be >= 0 (" + unit + ")");
    return v;
  }
  std::int64_t integer(const std::string& k, std::int64_t def) {
    const toml::node* n = get(k);
    if (!n) return def;
    // The node's type first: toml++'s value<int64_t>() of a float converts it, undefined for
    // 5.6e110 (a fuzz input).
    if (const auto* v = n->as_integer()) return v->get();
    fail(k, n, "must be an integer");
  }
  bool boolean(const std::string& k, bool def) {
    const toml::node* n = get(k);
    if (!n) return def;
    if (auto v = n->value<bool>()) return *v;
    fail(k, n, "must be true or false");
  }
  std::string string(const std::string& k, const std::string& def) {
    const toml::node* n = get(k);
    if (!n) return def;
    if (auto v = n->value<std::string>()) return *v;
    fail(k, n, "must be a string");
  }
  std::string choice(const std::string& k, const std::string& def,
                     const std::vector<std::string>& allowed) {
    const std::string v = string(k, def);
    for (const auto& a : allowed)
      if (a == v) return v;
    std::string list;
    for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
    fail(k, get(k), "must be one of " + list);
  }
  Vec3 vec(const std::string& k, Vec3 def) {
    const toml::node* n = get(k);
    if (!n) return def;
    const toml::array* a = n->as_array();
    if (!a || a->size() != 3) fail(k, n, "must be an array of 3 numbers");
    double c[3];
    for (int i = 0; i < 3; ++i) {
      auto v = (*a)[i].value<double>();
      if (!v || !std::isfinite(*v)) fail(k, n, "must be an array of 3 finite numbers");
      c[i] = *v;
    }
    return {c[0], c[1], c[2]};
  }
  // A length in metres, or a string "<x>R" meaning x mean grain radii.
  double length(const std::string& k, double def, double grain_radius) {
    const toml::node* n = get(k);
    if (!n) return def;
    if (auto s = n->value<std::string>()) {
      const std::string& str = *s;
      if (str.size() >= 2 && (str.back() == 'R' || str.back() == 'r')) {
        try {
          std::size_t used = 0;
          const double x = std::stod(str.substr(0, str.size() - 1), &used);
          if (used == str.size() - 1 && x > 0 && std::isfinite(x)) return x * grain_radius;
        } catch (const std::exception&) {
        }
      }
      fail(k, n, "must be a length in metres or a multiple of the grain radius such as \"8R\"");
    }
    const double v = number(k, def);
    if (!(v > 0)) fail(k, n, "must be > 0 (m)");
    return v;
  }
  const toml::table* table(const std::string& k) {
    const toml::node* n = get(k);
    if (!n) return nullptr;
    if (!n->is_table()) fail(k, n, "must be a table [" + key(k) + "]");
    return n->as_table();
  }
  const toml::array* table_array(const std::string& k) {
    const toml::node* n = get(k);
    if (!n) return nullptr;
    if (!n->is_array_of_tables()) fail(k, n, "must be an array of tables [[" + key(k) + "]]");
    return n->as_array();
  }
  void finish() const {
    for (const auto& [k, v] : t_) {
      const std::string ks(k.str());
      if (!used_.count(ks)) fail(ks, &v, "unknown key (see the README for the keys of this table)");
    }
  }
  const std::string& file() const { return file_; }

 private:
  void declared(const std::string& k) const {
    if (keys_ && std::find(keys_->begin(), keys_->end(), k) == keys_->end())
      throw std::logic_error("the reader of [" + path_ + "] reads key '" + k +
                             "', which its TableReader does not declare (config.cpp)");
  }
  const toml::table& t_;
  std::string path_, file_;
  const std::vector<std::string>* keys_;
  std::set<std::string> used_;
};

namespace {

MaterialSpec read_material(TomlReader& r) {
  MaterialSpec m;
  m.name = r.string("name", "");
  if (m.name.empty()) r.fail("name", r.get("name"), "every material needs a non-empty name");
  const bool has_E = r.has("E"), has_Y = r.has("Y") || r.has("nu");
  if (has_E && has_Y) r.fail("E", r.get("E"), "give either E or Y and nu, not both");
  if (has_Y) {
    const double Y = r.positive("Y", 1e8, "Pa");
    const double nu = r.number("nu", 0.1);
    if (nu < 0 || nu >= 0.5) r.fail("nu", r.get("nu"), "Poisson ratio must be in [0, 0.5)");
    m.E = 4.0 / 3.0 * Y / (1 - nu * nu);
  } else {
    m.E = r.positive("E", 1e8, "Pa");
  }
  m.density = r.positive("density", 8000, "kg/m^3");
  m.mu_s = r.non_negative("mu_s", 0.8, "static friction coefficient");
  m.mu_d = r.non_negative("mu_d", 0.6, "dynamic friction coefficient");
  if (m.mu_d > m.mu_s)
    r.fail("mu_d", r.get("mu_d"), "dynamic friction must not exceed static friction mu_s");
  m.k_t = r.non_negative("k_t", 100, "N/m");
  m.gamma_t = r.non_negative("gamma_t", 0.1, "kg/s");
  m.A = r.non_negative("A", 0.01, "s");
  // Even with mu_s = 0 the law divides by k_t when it cuts the spring back (a k_t of 0 gave
  // NaN at the first sliding contact, found by the stability map's k_t sweep).
  if (m.k_t == 0)
    r.fail("k_t", r.get("k_t"),
           "must be > 0: the Cundall-Strack spring's stiffness (for grains without tangential "
           "forces set [physics] friction = false)");
  return m;
}

int material_index(TomlReader& r, const std::string& k, const std::vector<MaterialSpec>& mats) {
  const std::string name = r.string(k, mats.empty() ? "" : mats[0].name);
  for (std::size_t i = 0; i < mats.size(); ++i)
    if (mats[i].name == name) return static_cast<int>(i);
  r.fail(k, r.get(k), "no [[material]] has this name");
}

}  // namespace

PairParams combine(const MaterialSpec& a, const MaterialSpec& b) {
  PairParams p;
  p.E_eff = 1.0 / (1.0 / a.E + 1.0 / b.E);
  p.A = 0.5 * (a.A + b.A);
  p.k_t = 0.5 * (a.k_t + b.k_t);
  p.gamma_t = 0.5 * (a.gamma_t + b.gamma_t);
  p.mu_s = 0.5 * (a.mu_s + b.mu_s);
  p.mu_d = 0.5 * (a.mu_d + b.mu_d);
  return p;
}

namespace {

// The readers of the scene's tables, one each; `r` is the table (one element of an array of
// tables), `s` the scene read so far. Each table's checks are its reader's.

void read_materials(TomlReader& r, SceneSpec& s) {
  MaterialSpec m = read_material(r);
  for (const MaterialSpec& other : s.materials)
    if (other.name == m.name) r.fail("name", r.get("name"), "two materials share this name");
  s.materials.push_back(m);
  if (s.materials.size() > 255) r.fail("name", r.get("name"), "at most 255 materials");
}

void read_scene(TomlReader& r, SceneSpec& s) {
  s.name = r.string("name", "scene");
  const std::int64_t seed = r.integer("seed", 1);
  if (seed < 0) r.fail("seed", r.get("seed"), "must be >= 0");
  s.seed = static_cast<std::uint64_t>(seed);
  s.preset = r.choice("preset", "none", {"none", "paper", "fast"});
  if (s.preset == "none") s.preset.clear();
  s.engine.dt = r.positive("dt", preset_dt(s.preset), "s");
  if (s.engine.dt > 1e-3) r.fail("dt", r.get("dt"), "must be <= 1e-3 s for any DEM contact");
  s.duration = r.positive("duration", 1.0, "s of simulated time");
  s.engine.integrator =
      integrator_from_name(r.choice("integrator", integrator_name(preset_integrator(s.preset)),
                                    {"gear", "verlet", "implicit_damping"}));
  s.allow_unstable_dt = r.boolean("allow_unstable_dt", false);
  s.engine.gravity = r.vec("gravity", {0, 0, -10});
  s.engine.skin = r.non_negative("skin", 0, "m; 0 = 0.2 mean radii");
  const std::int64_t th = r.integer("threads", 0);
  if (th < 0 || th > 1024) r.fail("threads", r.get("threads"), "must be in 0..1024 (0 = all)");
  s.threads = static_cast<int>(th);
  s.max_initial_overlap =
      r.non_negative("max_initial_overlap", 0.05, "fraction of the smaller radius of a pair");
  if (s.max_initial_overlap >= 0.2)
    r.fail("max_initial_overlap", r.get("max_initial_overlap"),
           "must be < 0.2: the run stops as a numerical blow-up when an overlap reaches 0.2 of "
           "a grain radius");
}

void read_physics(TomlReader& r, SceneSpec& s) {
  s.engine.normal_damping = r.boolean("normal_damping", true);
  s.engine.friction = r.boolean("friction", true);
}

void read_output(TomlReader& r, SceneSpec& s) {
  OutputSpec& o = s.output;
  o.snapshot_interval = r.positive("snapshot_interval", o.snapshot_interval, "s");
  o.diagnostics_interval = r.positive("diagnostics_interval", o.diagnostics_interval, "s");
  o.vtk_interval = r.non_negative("vtk_interval", o.vtk_interval, "s; 0 = off");
  o.checkpoint_interval = r.non_negative("checkpoint_interval", o.checkpoint_interval, "s");
  o.checkpoint_wall_interval =
      r.non_negative("checkpoint_wall_interval", o.checkpoint_wall_interval, "s wall clock");
  o.progress_interval = r.positive("progress_interval", o.progress_interval, "s wall clock");
  o.snapshot_single = r.choice("snapshot_precision", "double", {"double", "single"}) == "single";
  const std::int64_t level = r.integer("snapshot_compression", o.snapshot_compression);
  if (level < 0 || level > 9)
    r.fail("snapshot_compression", r.get("snapshot_compression"),
           "must be a deflate level 0-9 (0 = none)");
  o.snapshot_compression = static_cast<int>(level);
  for (const char* k : {"snapshot_interval", "diagnostics_interval"})
    if (r.number(k, 1) < s.engine.dt) r.fail(k, r.get(k), "must be at least one time step dt");
}

void read_particle(TomlReader& r, SceneSpec& s) {
  ParticleSpec p;
  if (!r.has("position")) r.fail("position", nullptr, "missing (m)");
  p.position = r.vec("position", {});
  p.velocity = r.vec("velocity", {});
  p.angular_velocity = r.vec("angular_velocity", {});
  if (!r.has("radius")) r.fail("radius", nullptr, "missing (m)");
  p.radius = r.positive("radius", 0, "m");
  p.material = material_index(r, "material", s.materials);
  p.line = r.line();
  s.particles.push_back(p);
}

void read_packing(TomlReader& r, SceneSpec& s) {
  PackingSpec p;
  if (!r.has("file")) r.fail("file", nullptr, "missing: the path of the file holding the grains");
  const std::string given = r.string("file", "");
  if (given.empty()) r.fail("file", r.get("file"), "must be a non-empty path");
  std::filesystem::path path(given);
  if (path.is_relative()) path = std::filesystem::path(r.file()).parent_path() / path;
  p.file = std::filesystem::absolute(path).lexically_normal().string();
  p.format = r.choice("format", "auto", {"auto", "snapshot", "checkpoint", "csv", "lammps"});
  p.material = material_index(r, "material", s.materials);
  if (r.has("time")) {
    p.time = r.number("time", 0);
    if (p.format != "auto" && p.format != "csv")
      r.fail("time", r.get("time"),
             "applies only to CSV files (hopperflow export), which may hold several times");
  }
  p.velocities = r.boolean("velocities", true);
  const bool has_bytes = r.has("bytes"), has_hash = r.has("fnv1a64");
  if (has_bytes != has_hash)
    r.fail(has_bytes ? "bytes" : "fnv1a64", r.get(has_bytes ? "bytes" : "fnv1a64"),
           "give both bytes and fnv1a64 (the file's digest, which hopperflow writes into a "
           "run's scene.toml) or neither");
  if (has_bytes) {
    PackingDigest d;
    const std::int64_t bytes = r.integer("bytes", 0);
    if (bytes < 0) r.fail("bytes", r.get("bytes"), "must be >= 0 (the file's size in bytes)");
    d.bytes = static_cast<std::uint64_t>(bytes);
    const std::string h = r.string("fnv1a64", "");
    const auto res = std::from_chars(h.data(), h.data() + h.size(), d.fnv1a64, 16);
    if (h.size() != 16 || res.ec != std::errc() || res.ptr != h.data() + h.size())
      r.fail("fnv1a64", r.get("fnv1a64"), "must be 16 hexadecimal digits");
    p.digest = d;
  }
  s.packing = p;
}

void read_lattice(TomlReader& r, SceneSpec& s) {
  LatticeSpec l;
  const std::int64_t count = r.integer("count", 0);
  if (count <= 0) r.fail("count", r.get("count"), "must be a positive number of grains");
  l.count = static_cast<std::size_t>(count);
  l.radius = r.positive("radius", 0.005, "m");
  l.radius_spread = r.non_negative("radius_spread", 0.0, "relative");
  if (l.radius_spread >= 1) r.fail("radius_spread", r.get("radius_spread"), "must be < 1");
  l.spacing = r.length("spacing", 3 * l.radius, l.radius);
  if (l.spacing < 2 * l.radius * (1 + l.radius_spread))
    r.fail("spacing", r.get("spacing"), "must be at least the largest grain diameter");
  l.lo = r.vec("box_min", {});
  l.hi = r.vec("box_max", {});
  if (!(l.hi.x > l.lo.x && l.hi.y > l.lo.y && l.hi.z > l.lo.z))
    r.fail("box_max", r.get("box_max"), "must exceed box_min in every coordinate");
  l.velocity = r.non_negative("velocity", 0.0, "m/s");
  l.material = material_index(r, "material", s.materials);
  s.lattice = l;
}

void read_plane(TomlReader& r, SceneSpec& s) {
  PlaneSpec p;
  p.point = r.vec("point", {});
  p.normal = r.vec("normal", {0, 0, 1});
  const double len = norm(p.normal);
  if (!(len > 0)) r.fail("normal", r.get("normal"), "must be a non-zero vector");
  p.normal = (1.0 / len) * p.normal;
  p.material = material_index(r, "material", s.materials);
  s.planes.push_back(p);
}

void read_cone(TomlReader& r, SceneSpec& s) {
  ConeSpec c;
  c.alpha_deg = r.number("angle", 60);
  if (!(c.alpha_deg > 0 && c.alpha_deg < 90))
    r.fail("angle", r.get("angle"), "wall angle from the horizontal must be in (0, 90) degrees");
  c.orifice = r.positive("orifice", 0.04, "m");
  c.height = r.positive("height", 0.3, "m");
  c.material = material_index(r, "material", s.materials);
  s.cones.push_back(c);
}

void read_hopper(TomlReader& r, SceneSpec& s) {
  HopperSpec h;
  h.radius = r.positive("radius", h.radius, "m, mean grain radius R");
  h.radius_spread = r.non_negative("radius_spread", h.radius_spread, "relative");
  if (h.radius_spread >= 1) r.fail("radius_spread", r.get("radius_spread"), "must be < 1");
  h.alpha_deg = r.number("angle", h.alpha_deg);
  if (!(h.alpha_deg > 0 && h.alpha_deg < 90))
    r.fail("angle", r.get("angle"), "wall angle from the horizontal must be in (0, 90) degrees");
  if (!r.has("orifice")) r.fail("orifice", nullptr, "missing (m, or grain radii as \"8R\")");
  h.orifice = r.length("orifice", 0, h.radius);
  const double dmax = 2 * h.radius * (1 + h.radius_spread);
  if (h.orifice <= dmax)
    r.fail("orifice", r.get("orifice"),
           "the orifice (" + fmt(h.orifice) + " m) must be wider than the largest grain (" +
               fmt(dmax) + " m)");
  if (!r.has("height")) r.fail("height", nullptr, "missing (m, or grain radii)");
  h.height = r.length("height", 0, h.radius);
  const std::int64_t n = r.integer("grains", 0);
  if (n <= 0) r.fail("grains", r.get("grains"), "must be a positive number of grains");
  h.grains = static_cast<std::size_t>(n);
  h.material = material_index(r, "material", s.materials);
  h.wall_material = material_index(r, "wall_material", s.materials);
  h.lattice_spacing = r.length("lattice_spacing", 3 * h.radius, h.radius);
  if (h.lattice_spacing < dmax)
    r.fail("lattice_spacing", r.get("lattice_spacing"),
           "must be at least the largest grain diameter (" + fmt(dmax) + " m)");
  h.fill_velocity = r.non_negative("fill_velocity", h.fill_velocity, "m/s");
  h.opening_time = r.non_negative("opening_time", h.opening_time, "s");
  h.reinsertion_interval = r.positive("reinsertion_interval", h.reinsertion_interval, "s");
  // Absent: "" here, resolved by the run (run.cpp): "surface" for a new scene, "top" for the
  // scene.toml of a run made before the key existed, which reinserted on top.
  h.reinsertion =
      r.has("reinsertion") ? r.choice("reinsertion", "surface", {"surface", "top"}) : std::string();
  h.clog_time = r.positive("clog_time", h.clog_time, "s");
  h.stop_on_clog = r.choice("on_clog", "stop", {"stop", "continue"}) == "stop";
  s.hopper = h;
}

// What an absent table means.
void default_materials(TomlReader&, SceneSpec& s) {
  s.materials.push_back(MaterialSpec{"paper"});  // the paper's material
}
void require_scene(TomlReader& top, SceneSpec&) {
  top.fail("scene", nullptr,
           "missing: every scene file needs a [scene] table with dt and duration");
}

}  // namespace

const std::vector<TableReader>& scene_tables() {
  // Materials first: other tables refer to them by name; [scene] before [output], whose
  // intervals are checked against dt.
  static const std::vector<TableReader> tables = {
      {"material",
       true,
       {"name", "E", "Y", "nu", "density", "mu_s", "mu_d", "k_t", "gamma_t", "A"},
       read_materials,
       default_materials},
      {"scene",
       false,
       {"name", "seed", "preset", "dt", "duration", "integrator", "allow_unstable_dt", "gravity",
        "skin", "threads", "max_initial_overlap"},
       read_scene,
       require_scene},
      {"physics", false, {"normal_damping", "friction"}, read_physics, nullptr},
      {"output",
       false,
       {"snapshot_interval", "diagnostics_interval", "vtk_interval", "checkpoint_interval",
        "checkpoint_wall_interval", "progress_interval", "snapshot_compression",
        "snapshot_precision"},
       read_output,
       nullptr},
      {"particle",
       true,
       {"position", "velocity", "angular_velocity", "radius", "material"},
       read_particle,
       nullptr},
      {"packing",
       false,
       {"file", "format", "material", "time", "velocities", "bytes", "fnv1a64"},
       read_packing,
       nullptr},
      {"lattice",
       false,
       {"count", "box_min", "box_max", "spacing", "radius", "radius_spread", "velocity",
        "material"},
       read_lattice,
       nullptr},
      {"plane", true, {"point", "normal", "material"}, read_plane, nullptr},
      {"cone", true, {"angle", "orifice", "height", "material"}, read_cone, nullptr},
      {"hopper",
       false,
       {"angle", "orifice", "height", "grains", "radius", "radius_spread", "material",
        "wall_material", "lattice_spacing", "fill_velocity", "opening_time", "reinsertion_interval",
        "reinsertion", "clog_time", "on_clog"},
       read_hopper,
       nullptr},
  };
  return tables;
}

SceneSpec parse_scene(const std::string& text, const std::string& file) {
  toml::table root;
  try {
    root = toml::parse(text, file);
  } catch (const toml::parse_error& e) {
    std::ostringstream m;
    m << file << ": TOML syntax error at line " << e.source().begin.line << ": " << e.description();
    throw ConfigError(m.str());
  }
  SceneSpec s;
  s.source_path = file;
  static const std::vector<std::string> table_names = [] {
    std::vector<std::string> v;
    for (const TableReader& t : scene_tables()) v.push_back(t.name);
    return v;
  }();
  TomlReader top(root, "", file, &table_names);
  for (const TableReader& t : scene_tables()) {
    if (t.array) {
      if (const toml::array* a = top.table_array(t.name)) {
        for (std::size_t i = 0; i < a->size(); ++i) {
          TomlReader r(*(*a)[i].as_table(), t.name + "[" + std::to_string(i) + "]", file, &t.keys);
          t.read(r, s);
          r.finish();
        }
        continue;
      }
    } else if (const toml::table* tb = top.table(t.name)) {
      TomlReader r(*tb, t.name, file, &t.keys);
      t.read(r, s);
      r.finish();
      continue;
    }
    if (t.absent) t.absent(top, s);
  }
  top.finish();
  if (s.packing && s.hopper)
    top.fail("packing", nullptr,
             "[packing] and [hopper] cannot be combined: the hopper procedure fills the cone with "
             "its own grains. To start from a packing, give the walls as [[cone]] and [[plane]] "
             "tables");
  if (s.particles.empty() && !s.lattice && !s.hopper && !s.packing)
    top.fail("particle", nullptr,
             "the scene has no grains: give [[particle]] entries, a [packing] file, a [lattice] "
             "or a [hopper]");
  try {
    check_run_size(s);
  } catch (const ConfigError& e) {
    throw ConfigError(file + ": " + e.what());
  }
  return s;
}

void check_run_size(const SceneSpec& s, const std::string& duration_key,
                    const std::string& dt_key) {
  const double dt = s.engine.dt;
  auto say = [](double v) {
    std::ostringstream o;
    o << v;
    return o.str();
  };
  const double steps = s.duration / dt;
  if (!(steps <= kMaxSteps))
    throw ConfigError(duration_key + " = " + say(s.duration) + " s with " + dt_key + " = " +
                      say(dt) + " s is " + say(steps) + " steps, more than the limit of " +
                      say(kMaxSteps) + " (about 96 days of a 20000-grain run on 2 cores)");
  const struct {
    const char* key;
    double v;
    bool files;
  } intervals[] = {{"[output] snapshot_interval", s.output.snapshot_interval, true},
                   {"[output] diagnostics_interval", s.output.diagnostics_interval, false},
                   {"[output] vtk_interval", s.output.vtk_interval, true},
                   {"[output] checkpoint_interval", s.output.checkpoint_interval, false}};
  for (const auto& iv : intervals) {
    if (iv.v <= 0) continue;  // 0 = off where allowed (the parser checked the sign)
    if (!(iv.v / dt <= kMaxSteps))
      throw ConfigError(std::string(iv.key) + " = " + say(iv.v) + " s is " + say(iv.v / dt) +
                        " steps of " + say(dt) + " s, more than the limit of " + say(kMaxSteps));
    if (iv.files && s.duration / iv.v > kMaxOutputFiles)
      throw ConfigError(std::string(iv.key) + " = " + say(iv.v) + " s over " + duration_key +
                        " = " + say(s.duration) + " s would write " + say(s.duration / iv.v) +
                        " files, more than the limit of " + say(kMaxOutputFiles));
  }
  for (double w : {s.output.checkpoint_wall_interval, s.output.progress_interval})
    if (w > 1e9)
      throw ConfigError("[output] wall-clock intervals must be below 1e9 s, not " + say(w));
  std::size_t grains = s.particles.size();
  if (s.lattice) grains += s.lattice->count;
  if (s.hopper) grains += s.hopper->grains;
  if (static_cast<double>(grains) > kMaxGrains)
    throw ConfigError("the scene has " + std::to_string(grains) +
                      " grains, more than the limit of " + say(kMaxGrains) +
                      " ([lattice] count / [hopper] grains)");
}

SceneSpec load_scene(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw ConfigError("cannot read scene file " + path);
  std::stringstream ss;
  ss << in.rdbuf();
  return parse_scene(ss.str(), path);
}

std::string scene_to_toml(const SceneSpec& s) {
  std::ostringstream o;
  o << "# The scene as run by hopperflow, every default filled in (SI units).\n";
  o << "[scene]\nname = \"" << s.name << "\"\nseed = " << s.seed << "\ndt = " << fmt(s.engine.dt)
    << "\nduration = " << fmt(s.duration) << "\nintegrator = \""
    << integrator_name(s.engine.integrator)
    << "\"\nallow_unstable_dt = " << (s.allow_unstable_dt ? "true" : "false")
    << (s.preset.empty() ? "" : "\npreset = \"" + s.preset + "\"")
    << "\ngravity = " << fmt(s.engine.gravity) << "\nskin = " << fmt(s.engine.skin)
    << "\nthreads = " << s.threads << "\nmax_initial_overlap = " << fmt(s.max_initial_overlap)
    << "\n\n";
  o << "[physics]\nnormal_damping = " << (s.engine.normal_damping ? "true" : "false")
    << "\nfriction = " << (s.engine.friction ? "true" : "false") << "\n\n";
  const OutputSpec& out = s.output;
  o << "[output]\nsnapshot_interval = " << fmt(out.snapshot_interval)
    << "\ndiagnostics_interval = " << fmt(out.diagnostics_interval)
    << "\nvtk_interval = " << fmt(out.vtk_interval)
    << "\ncheckpoint_interval = " << fmt(out.checkpoint_interval)
    << "\ncheckpoint_wall_interval = " << fmt(out.checkpoint_wall_interval)
    << "\nprogress_interval = " << fmt(out.progress_interval) << "\nsnapshot_precision = \""
    << (out.snapshot_single ? "single" : "double")
    << "\"\nsnapshot_compression = " << out.snapshot_compression << "\n\n";
  for (const MaterialSpec& m : s.materials)
    o << "[[material]]\nname = \"" << m.name << "\"\nE = " << fmt(m.E)
      << "\ndensity = " << fmt(m.density) << "\nmu_s = " << fmt(m.mu_s)
      << "\nmu_d = " << fmt(m.mu_d) << "\nk_t = " << fmt(m.k_t) << "\ngamma_t = " << fmt(m.gamma_t)
      << "\nA = " << fmt(m.A) << "\n\n";
  auto mat = [&](int k) { return "\"" + s.materials[k].name + "\""; };
  for (const ParticleSpec& p : s.particles)
    o << "[[particle]]\nposition = " << fmt(p.position) << "\nvelocity = " << fmt(p.velocity)
      << "\nangular_velocity = " << fmt(p.angular_velocity) << "\nradius = " << fmt(p.radius)
      << "\nmaterial = " << mat(p.material) << "\n\n";
  if (s.packing) {
    const PackingSpec& p = *s.packing;
    o << "[packing]\nfile = " << quoted(p.file) << "\nformat = \"" << p.format
      << "\"\nmaterial = " << mat(p.material)
      << "\nvelocities = " << (p.velocities ? "true" : "false") << "\n";
    if (p.time) o << "time = " << fmt(*p.time) << "\n";
    if (p.digest) {
      char hash[32];
      std::snprintf(hash, sizeof hash, "%016llx",
                    static_cast<unsigned long long>(p.digest->fnv1a64));
      o << "bytes = " << p.digest->bytes << "\nfnv1a64 = \"" << hash << "\"\n";
    }
    o << "\n";
  }
  if (s.lattice) {
    const LatticeSpec& l = *s.lattice;
    o << "[lattice]\ncount = " << l.count << "\nbox_min = " << fmt(l.lo)
      << "\nbox_max = " << fmt(l.hi) << "\nspacing = " << fmt(l.spacing)
      << "\nradius = " << fmt(l.radius) << "\nradius_spread = " << fmt(l.radius_spread)
      << "\nvelocity = " << fmt(l.velocity) << "\nmaterial = " << mat(l.material) << "\n\n";
  }
  for (const PlaneSpec& p : s.planes)
    o << "[[plane]]\npoint = " << fmt(p.point) << "\nnormal = " << fmt(p.normal)
      << "\nmaterial = " << mat(p.material) << "\n\n";
  for (const ConeSpec& c : s.cones)
    o << "[[cone]]\nangle = " << fmt(c.alpha_deg) << "\norifice = " << fmt(c.orifice)
      << "\nheight = " << fmt(c.height) << "\nmaterial = " << mat(c.material) << "\n\n";
  if (s.hopper) {
    const HopperSpec& h = *s.hopper;
    o << "[hopper]\nangle = " << fmt(h.alpha_deg) << "\norifice = " << fmt(h.orifice)
      << "\nheight = " << fmt(h.height) << "\ngrains = " << h.grains
      << "\nradius = " << fmt(h.radius) << "\nradius_spread = " << fmt(h.radius_spread)
      << "\nmaterial = " << mat(h.material) << "\nwall_material = " << mat(h.wall_material)
      << "\nlattice_spacing = " << fmt(h.lattice_spacing)
      << "\nfill_velocity = " << fmt(h.fill_velocity) << "\nopening_time = " << fmt(h.opening_time)
      << "\nreinsertion_interval = " << fmt(h.reinsertion_interval)
      << (h.reinsertion.empty() ? "" : "\nreinsertion = \"" + h.reinsertion + "\"")
      << "\nclog_time = " << fmt(h.clog_time) << "\non_clog = \""
      << (h.stop_on_clog ? "stop" : "continue") << "\"\n";
  }
  return o.str();
}

}  // namespace hf
