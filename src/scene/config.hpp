// Scene files (TOML): parsed and fully validated into a SceneSpec before any work starts. Every
// problem is a ConfigError naming the key, the value and why. The README documents every key.
#pragma once

#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "engine.hpp"

namespace hf {

struct ConfigError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct MaterialSpec {
  std::string name;
  double E = 1e8;         // Pa, E_i = (4/3) Y / (1 - nu^2) (given directly or from Y and nu)
  double density = 8000;  // kg/m^3
  double mu_s = 0.8, mu_d = 0.6;
  double k_t = 100;      // N/m
  double gamma_t = 0.1;  // kg/s
  double A = 0.01;       // s
};

struct ParticleSpec {
  Vec3 position, velocity, angular_velocity;
  double radius = 0;
  int material = 0;
  int line = 0;  // line of its [[particle]] table in the scene file (for messages), 0 = unknown
};

// Size and 64-bit FNV-1a hash of a packing file's bytes: a run's scene.toml records them, so a
// fresh start from that scene.toml refuses a file that has changed since.
struct PackingDigest {
  std::uint64_t bytes = 0;
  std::uint64_t fnv1a64 = 0;
  bool operator==(const PackingDigest&) const = default;
};

// Grains from a file ([packing]): see packing.hpp. Read when the grains are added
// (add_scene_grains), never when the scene is parsed, so a resumed run does not need the file.
struct PackingSpec {
  std::string file;             // absolute path (relative ones resolved against the scene file)
  std::string format = "auto";  // auto, snapshot, checkpoint, csv, lammps
  int material = 0;             // every grain of the file gets this material
  std::optional<double> time;   // s; CSV only: which of its times (default: the last)
  bool velocities = true;       // false: the grains start at rest
  std::optional<PackingDigest> digest;  // when given, the file must still have it
};

// Grains generated on a cubic lattice in an axis-aligned box (test and verification scenes).
struct LatticeSpec {
  std::size_t count = 0;
  Vec3 lo, hi;               // m, box the lattice sites fill (from lo upwards)
  double spacing = 0;        // m
  double radius = 0;         // m, mean
  double radius_spread = 0;  // relative half-width of the uniform radius distribution
  double velocity = 0;       // m/s, amplitude of random initial velocities
  int material = 0;
};

struct PlaneSpec {
  Vec3 point, normal;
  int material = 0;
};

struct ConeSpec {
  double alpha_deg = 60, orifice = 0, height = 0;
  int material = 0;
};

// The paper's hopper: lattice fill with the orifice plugged, opening, reinsertion on top.
struct HopperSpec {
  double alpha_deg = 60;  // wall angle from the horizontal
  double orifice = 0;     // m (the file may say "8R": in mean grain radii)
  double height = 0;      // m, wall height above the orifice
  std::size_t grains = 0;
  double radius = 0.005;        // m, mean grain radius R
  double radius_spread = 0.05;  // uniform within +-5% of R
  int material = 0;             // grains
  int wall_material = 0;
  double lattice_spacing = 0;         // m (file may say "3R")
  double fill_velocity = 0.05;        // m/s, amplitude of the random velocities at release
  double opening_time = 0.5;          // s
  double reinsertion_interval = 0.1;  // s
  // Where a discharged grain goes back: "surface" (the paper's "randomly chosen positions at the
  // top surface of the material": a random point of the cross-section, dropped vertically onto
  // the material below it, at rest) or "top" (above the highest grain, anywhere across).
  // "" = not given (run.cpp resolves it).
  std::string reinsertion = "surface";
  double clog_time = 0.5;  // s without any grain leaving = clog
  bool stop_on_clog = true;
};

struct OutputSpec {
  double snapshot_interval = 0.005;       // s simulated
  double diagnostics_interval = 0.001;    // s simulated
  double vtk_interval = 0;                // s simulated, 0 = no VTK files
  double checkpoint_interval = 0.1;       // s simulated, 0 = none on simulated time
  double checkpoint_wall_interval = 600;  // s wall clock, 0 = none on wall time
  double progress_interval = 10;          // s wall clock between log lines when not on a terminal
  bool snapshot_single = false;           // snapshot_precision = "single": float32 in the files
  int snapshot_compression = 4;           // deflate level of the snapshots, 0-9
};

// The "fast" preset's step (s): the largest tested step of implicit_damping whose hopper
// observables stay within the statistical errors of the "paper" preset (docs/trade.md).
inline constexpr double kFastPresetDt = 1e-5;
inline constexpr double kPaperPresetDt = 1e-6;  // the paper's step (s), with Gear
// A preset's ("paper" or "fast") time step (s) and integrator.
inline double preset_dt(const std::string& preset) {
  return preset == "fast" ? kFastPresetDt : kPaperPresetDt;
}
inline Integrator preset_integrator(const std::string& preset) {
  return preset == "fast" ? Integrator::kImplicitDamping : Integrator::kGear;
}

struct SceneSpec {
  std::string source_path;
  std::string name = "scene";
  std::uint64_t seed = 1;
  double duration = 0;  // s simulated
  int threads = 0;      // 0 = OpenMP default
  EngineSettings engine;
  std::vector<MaterialSpec> materials;
  // Explicit grains ([[particle]] tables and the [packing] file) may start overlapping by at most
  // this fraction of the smaller radius of the pair.
  double max_initial_overlap = 0.05;
  // [scene] preset: "paper" (Gear, 1e-6 s: the reference), "fast" (implicit_damping at
  // kFastPresetDt), "" none; dt and integrator keys override it.
  std::string preset;
  // Run even when dt is beyond the integrator's predicted stability limit (Engine::step_limits).
  bool allow_unstable_dt = false;
  std::vector<ParticleSpec> particles;
  std::optional<PackingSpec> packing;
  std::optional<LatticeSpec> lattice;
  std::vector<PlaneSpec> planes;
  std::vector<ConeSpec> cones;
  std::optional<HopperSpec> hopper;
  OutputSpec output;
};

// One reader per TOML table of a scene file: its name ([name], or [[name]] when `array`), every
// key it accepts (README's key tables document exactly these; a test checks both ways), the
// function that reads one table into the scene, and what an absent table means (nullptr:
// nothing). parse_scene() calls them in the list's order.
class TomlReader;  // config.cpp: one TOML table, its keys checked
struct TableReader {
  std::string name;
  bool array;
  std::vector<std::string> keys;
  void (*read)(TomlReader&, SceneSpec&);
  void (*absent)(TomlReader&, SceneSpec&);
};
const std::vector<TableReader>& scene_tables();

// Parses and validates a scene file. Throws ConfigError.
SceneSpec load_scene(const std::string& path);
SceneSpec parse_scene(const std::string& toml_text, const std::string& source_name);

// The most steps a run may take (duration / dt), and the most files one output may write: about
// 96 days of a 20000-grain run on this project's 2-core machine. Beyond them a key is surely a
// typo (e.g. duration = 1e300), and step counts would overflow.
inline constexpr double kMaxSteps = 1e10;
inline constexpr double kMaxOutputFiles = 1e7;
inline constexpr double kMaxGrains = 1e8;

// Checks the run's size from its (possibly overridden) duration, dt and intervals: steps within
// kMaxSteps, snapshots and VTK files within kMaxOutputFiles. `duration_key` names where the
// duration came from ("[scene] duration" or "--until"), `dt_key` the time step's. Throws
// ConfigError naming the key, the value and the limit.
void check_run_size(const SceneSpec& s, const std::string& duration_key = "[scene] duration",
                    const std::string& dt_key = "[scene] dt");

// The scene as run, every default filled in, as TOML (re-loadable by load_scene).
std::string scene_to_toml(const SceneSpec& s);

// Pair parameters from two materials: E_eff = (1/E_i + 1/E_j)^-1 (the paper); the other
// parameters are arithmetic means (the paper uses one material, where this is the identity).
PairParams combine(const MaterialSpec& a, const MaterialSpec& b);

}  // namespace hf
