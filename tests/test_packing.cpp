// Tests of starting from a packing: explicit grains may start in contact up to
// scene.max_initial_overlap (checked on a cell grid, against an all-pairs reference), and a scene
// can take its grains from a file ([packing]): a hopperflow snapshot, a checkpoint, the CSV
// export, or a LAMMPS data file of atom_style sphere. Each reader gives back exactly what it
// read; every bad file is a ConfigError naming the file, the line or dataset and the reason; the
// CLI refuses a bad packing with exit code 2 before writing anything; a run from a packing
// resumes to the bit without the file and its scene.toml pins the file's content.
//
// Runs are tiny (27 to 64 grains, at most 1000 steps), so the file takes a few seconds.
#include <gtest/gtest.h>
#include <omp.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <memory>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "engine.hpp"
#include "io/h5util.hpp"
#include "io/packing.hpp"
#include "io/snapshot_io.hpp"
#include "scene/config.hpp"
#include "scene/initial_overlap.hpp"
#include "scene/scene.hpp"

namespace {

namespace fs = std::filesystem;
using hf::Vec3;

// ---------------------------------------------------------------------------------------------
// Files, processes

fs::path base_dir() {
  static const fs::path d = [] {
    fs::path p = fs::path(testing::TempDir()) / ("hf_test_packing_" + std::to_string(::getpid()));
    fs::remove_all(p);
    fs::create_directories(p);
    return p;
  }();
  return d;
}

class CleanUp : public testing::Environment {
 public:
  void TearDown() override {
    if (testing::UnitTest::GetInstance()->Passed()) {
      std::error_code ec;
      fs::remove_all(base_dir(), ec);
    }
  }
};
[[maybe_unused]] testing::Environment* const kCleanUp =
    testing::AddGlobalTestEnvironment(new CleanUp);

fs::path fresh(const std::string& name) {
  const fs::path p = base_dir() / name;
  fs::remove_all(p);
  return p;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

fs::path write_file(const fs::path& p, const std::string& text) {
  fs::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary) << text;
  return p;
}

std::string replace(std::string s, const std::string& from, const std::string& to) {
  const auto at = s.find(from);
  if (at == std::string::npos) throw std::logic_error("replace: '" + from + "' not in the text");
  return s.replace(at, from.size(), to);
}

struct Exit {
  int code = -1;
  std::string err;
};

std::ostream& operator<<(std::ostream& o, const Exit& x) {
  return o << "exit code " << x.code << ", stderr:\n" << x.err;
}

// Runs the binary (stdout discarded) and returns its exit code and stderr.
Exit cli(const std::vector<std::string>& args) {
  static int serial = 0;
  const fs::path err = base_dir() / ("stderr_" + std::to_string(serial++) + ".txt");
  std::string cmd = "env -u HOPPERFLOW_TEST_CRASH_IN_CHECKPOINT OMP_WAIT_POLICY=passive '" +
                    std::string(HOPPERFLOW_BINARY) + "'";
  for (const auto& a : args) cmd += " '" + a + "'";
  cmd += " >/dev/null 2>'" + err.string() + "'";
  const int st = std::system(cmd.c_str());
  return {WIFEXITED(st) ? WEXITSTATUS(st) : -1, slurp(err)};
}

std::string num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

bool same_bits(double a, double b) {
  return std::memcmp(&a, &b, sizeof a) == 0;
}
bool same_bits(Vec3 a, Vec3 b) {
  return same_bits(a.x, b.x) && same_bits(a.y, b.y) && same_bits(a.z, b.z);
}

// Expects `f` to throw a ConfigError; returns its message ("" and a failure otherwise).
std::string config_error(const std::function<void()>& f) {
  try {
    f();
  } catch (const hf::ConfigError& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "wrong exception type: " << e.what();
    return "";
  }
  ADD_FAILURE() << "no ConfigError";
  return "";
}

void expect_says(const std::string& m, const std::vector<std::string>& parts) {
  for (const auto& s : parts)
    EXPECT_NE(m.find(s), std::string::npos) << "lacks '" << s << "': " << m;
}

// ---------------------------------------------------------------------------------------------
// Scenes and grains

struct OneThread {
  int saved = omp_get_max_threads();
  OneThread() { omp_set_num_threads(1); }
  ~OneThread() { omp_set_num_threads(saved); }
};

struct Built {
  OneThread threads;
  hf::SceneSpec spec;
  hf::Engine e;
  hf::PackingSpec resolved;
};

// Parses `toml` as if read from `scene_path` and adds its grains (no init).
std::unique_ptr<Built> build(const std::string& toml, const fs::path& scene_path) {
  auto b = std::make_unique<Built>();
  b->spec = hf::parse_scene(toml, scene_path.string());
  hf::build_structure(b->spec, b->e);
  hf::add_scene_grains(b->spec, b->e, &b->resolved);
  return b;
}

// A scene whose grains come from `file` (no walls; gravity on).
std::string packing_scene(const std::string& file, const std::string& extra = "") {
  return "[scene]\nname = \"pk\"\ndt = 1e-6\nduration = 0.001\nthreads = 1\n"
         "[output]\nsnapshot_interval = 0.0002\ndiagnostics_interval = 0.0001\n"
         "checkpoint_interval = 0.0005\ncheckpoint_wall_interval = 0\n"
         "[[material]]\nname = \"paper\"\n"
         "[packing]\nfile = \"" +
         file + "\"\n" + extra;
}

struct Atom {
  std::uint64_t id;
  double diameter, density;
  Vec3 x, v, w;
};

// A 4 x 4 x 4 cluster of grains of diameter 0.01 m +- 1 % in contact (overlaps up to 4 % of the
// radius) at z ~ 0.2 m,
// near the axis of the peer's cone (vertex at the origin, 60 degrees), with scattered ids and
// random velocities and spins.
std::vector<Atom> cluster(unsigned seed = 5) {
  std::mt19937_64 g(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<Atom> a;
  std::uint64_t id = 11;
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j)
      for (int k = 0; k < 4; ++k) {
        const double d = 0.01 * (1 + 0.01 * u(g));
        const double s = 0.0099;
        a.push_back({id,
                     d,
                     8000 * (1 + 1e-9 * u(g)),
                     {(i - 1.5) * s, (j - 1.5) * s, 0.2 + k * s},
                     {0.05 * u(g), 0.05 * u(g), 0.05 * u(g)},
                     {3 * u(g), 3 * u(g), 3 * u(g)}});
        id += 1 + (id % 7);  // ids with gaps
      }
  std::shuffle(a.begin(), a.end(), g);  // rows out of id order, as write_data leaves them
  return a;
}

// LAMMPS write_data layout (atom_style sphere, units si, image flags, Velocities in another
// order than Atoms).
std::string lammps_data(const std::vector<Atom>& atoms) {
  std::ostringstream o;
  o << "LAMMPS data file via write_data, version 29 Sep 2021, timestep = 0, units = si\n\n"
    << atoms.size() << " atoms\n1 atom types\n\n-0.3 0.3 xlo xhi\n-0.3 0.3 ylo yhi\n"
    << "0 0.51 zlo zhi\n\nAtoms # sphere\n\n";
  for (const Atom& a : atoms)
    o << a.id << " 1 " << num(a.diameter) << ' ' << num(a.density) << ' ' << num(a.x.x) << ' '
      << num(a.x.y) << ' ' << num(a.x.z) << " 0 0 0\n";
  o << "\nVelocities\n\n";
  for (auto it = atoms.rbegin(); it != atoms.rend(); ++it)
    o << it->id << ' ' << num(it->v.x) << ' ' << num(it->v.y) << ' ' << num(it->v.z) << ' '
      << num(it->w.x) << ' ' << num(it->w.y) << ' ' << num(it->w.z) << '\n';
  return o.str();
}

// The grains of an engine sorted by id: (id, radius, position, velocity, angular velocity).
hf::Snapshot grains_of(const hf::Engine& e) {
  return hf::snapshot_of(e.particles, 0, 0);
}

void expect_same_grains(const hf::Snapshot& a, const hf::Snapshot& b, bool compare_ids = true) {
  ASSERT_EQ(a.size(), b.size());
  std::size_t bad = 0;
  for (std::size_t k = 0; k < a.size() && bad < 5; ++k) {
    const bool ok = (!compare_ids || a.id[k] == b.id[k]) && same_bits(a.radius[k], b.radius[k]) &&
                    same_bits(a.position[k], b.position[k]) &&
                    same_bits(a.velocity[k], b.velocity[k]) &&
                    same_bits(a.angular_velocity[k], b.angular_velocity[k]);
    if (!ok) {
      ++bad;
      ADD_FAILURE() << "grain " << k << " differs: id " << a.id[k] << " vs " << b.id[k]
                    << ", radius " << num(a.radius[k]) << " vs " << num(b.radius[k]) << ", x "
                    << num(a.position[k].x) << " vs " << num(b.position[k].x) << ", v "
                    << num(a.velocity[k].x) << " vs " << num(b.velocity[k].x) << ", w "
                    << num(a.angular_velocity[k].x) << " vs " << num(b.angular_velocity[k].x);
    }
  }
}

// The tiny box run whose snapshots, CSV export and checkpoint the readers are tested on.
const fs::path& box_run() {
  static const fs::path dir = [] {
    const fs::path scene = write_file(base_dir() / "box.toml", R"(
[scene]
name = "box"
seed = 7
dt = 1e-6
duration = 0.0005
threads = 1
[output]
snapshot_interval = 0.0001
diagnostics_interval = 0.0001
[[material]]
name = "paper"
[lattice]
count = 27
box_min = [0, 0, 0]
box_max = [0.05, 0.05, 0.05]
spacing = "2.2R"
radius = 0.005
radius_spread = 0.05
velocity = 0.5
[[plane]]
point = [0, 0, 0]
normal = [0, 0, 1]
)");
    const fs::path d = fresh("box_run");
    const Exit x = cli({"run", scene.string(), "--out", d.string(), "-q"});
    if (x.code != 0) throw std::runtime_error("the box run failed: " + x.err);
    const Exit y = cli({"export", d.string(), "--csv"});
    if (y.code != 0) throw std::runtime_error("the export failed: " + y.err);
    return d;
  }();
  return dir;
}

}  // namespace

// =============================================================================================
// The overlap check

namespace {
struct Brute {
  std::size_t i = 0, j = 0, pairs = 0;
  double rel = -1;
};
Brute brute_force(const std::vector<Vec3>& x, const std::vector<double>& r, double lim) {
  Brute b;
  for (std::size_t i = 0; i < x.size(); ++i)
    for (std::size_t j = i + 1; j < x.size(); ++j) {
      const double ov = r[i] + r[j] - hf::norm(x[i] - x[j]), rmin = std::min(r[i], r[j]);
      if (!(ov > lim * rmin + 1e-12)) continue;
      ++b.pairs;
      if (ov / rmin > b.rel) b = {i, j, b.pairs, ov / rmin};
    }
  return b;
}
}  // namespace

TEST(InitialOverlap, GridFindsTheSamePairsAsAllPairs) {
  std::mt19937_64 g(42);
  std::uniform_real_distribution<double> u(0, 1);
  int with_findings = 0;
  for (int round = 0; round < 24; ++round) {
    SCOPED_TRACE("round " + std::to_string(round));
    const std::size_t n = 50 + 40 * round;
    const double box = 0.02 * std::cbrt(static_cast<double>(n)) * (0.7 + 0.03 * round);
    std::vector<Vec3> x(n);
    std::vector<double> r(n);
    for (std::size_t k = 0; k < n; ++k) {
      x[k] = {box * u(g), box * u(g), box * u(g)};
      r[k] = 0.005 * (round % 3 == 0 ? 1 : 0.5 + 1.5 * u(g));  // mono- and polydisperse
    }
    // Some rounds put one grain far away: the grid is then sparse (the hash path).
    if (round % 4 == 1) x[n / 2] = {1e3, -2e3, 5e2};
    const double lim = round % 2 ? 0.05 : 0.0;
    const Brute want = brute_force(x, r, lim);
    const auto got = hf::find_excess_overlap(x, r, lim);
    ASSERT_EQ(got.has_value(), want.pairs > 0);
    if (!got) continue;
    ++with_findings;
    EXPECT_EQ(got->pairs, want.pairs);
    EXPECT_EQ(std::make_pair(got->i, got->j), std::make_pair(want.i, want.j));
    EXPECT_DOUBLE_EQ(got->relative, want.rel);
    EXPECT_NEAR(got->overlap, want.rel * std::min(r[want.i], r[want.j]), 1e-15);
  }
  EXPECT_GE(with_findings, 18) << "too few rounds with overlaps to test anything";
}

TEST(InitialOverlap, TouchingPassesAtZeroAndTheLimitIsRelativeToTheSmallerRadius) {
  const std::vector<Vec3> x{{0, 0, 0}, {0.015, 0, 0}};
  // Radii 0.01 and 0.005 exactly touching: accepted even with no overlap allowed.
  EXPECT_FALSE(hf::find_excess_overlap(x, {0.01, 0.005}, 0.0));
  // Overlap 0.0004 m = 0.08 of the smaller radius 0.005 (0.04 of the larger).
  EXPECT_TRUE(hf::find_excess_overlap(x, {0.0102, 0.0052}, 0.05));
  EXPECT_FALSE(hf::find_excess_overlap(x, {0.0102, 0.0052}, 0.09));
}

TEST(InitialOverlap, TwoHundredThousandTouchingGrainsAreCheckedQuickly) {
  // A simple cubic lattice with every neighbour overlapping 0.1 %: all pairs would be 2e10 pair
  // tests (tens of seconds); the grid takes a fraction of a second.
  const int m = 59;  // 205379 grains
  std::vector<Vec3> x;
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < m; ++j)
      for (int k = 0; k < m; ++k) x.push_back({i * 0.00999, j * 0.00999, k * 0.00999});
  const std::vector<double> r(x.size(), 0.005);
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_FALSE(hf::find_excess_overlap(x, r, 0.05));
  const auto f = hf::find_excess_overlap(x, r, 0.0);
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_TRUE(f);
  EXPECT_EQ(f->pairs, 3u * (m - 1) * m * m) << "every lattice neighbour pair overlaps";
  EXPECT_LT(s, 3.0) << "two checks of " << x.size() << " grains took " << s << " s";
}

// =============================================================================================
// [[particle]] tables may start in contact

namespace {
std::string three_grains(double gap_rel, const std::string& scene_extra = "") {
  // Grains 1 and 2 (radius 0.005 m) overlap by gap_rel of their radius; grain 0 is far away.
  const double d = 0.01 - gap_rel * 0.005;
  return "[scene]\ndt = 1e-6\nduration = 0.001\n" + scene_extra +
         "\n[[particle]]\nposition = [0, 0, 1]\nradius = 0.005\n"
         "\n[[particle]]\nposition = [0, 0, 0]\nradius = 0.005\n"
         "\n[[particle]]\nposition = [" +
         num(d) + ", 0, 0]\nradius = 0.005\n";
}
}  // namespace

TEST(ParticleOverlap, BelowTheLimitIsAcceptedAboveItIsRefusedNamingBothGrains) {
  const fs::path scene = base_dir() / "three.toml";
  EXPECT_NO_THROW(build(three_grains(0.04), scene)) << "a 4 % overlap is below the 5 % default";
  const std::string m = config_error([&] { build(three_grains(0.06), scene); });
  expect_says(m, {scene.string(), "grain 1 (id 1, particle[1] at line 9)",
                  "grain 2 (id 2, particle[2] at line 13)", "0.0003 m", "0.06",
                  "smaller radius 0.005 m", "scene.max_initial_overlap"});
  // The limit is the scene's.
  EXPECT_NO_THROW(build(three_grains(0.06, "max_initial_overlap = 0.1"), scene));
  config_error([&] { build(three_grains(0.01, "max_initial_overlap = 0"), scene); });
  EXPECT_NO_THROW(build(three_grains(0.0, "max_initial_overlap = 0"), scene)) << "touching";
  const std::string big = config_error(
      [&] { hf::parse_scene(three_grains(0.0, "max_initial_overlap = 0.2"), "s.toml"); });
  expect_says(big, {"scene.max_initial_overlap", "0.2", "must be < 0.2"});
}

TEST(ParticleOverlap, ThePeerLikeBedOfTouchingTablesLoads) {
  // 1000 grains in contact (0.3 % overlaps, as in the peers' packed state), as tables.
  std::ostringstream o;
  o << "[scene]\ndt = 1e-6\nduration = 0.001\n";
  for (int i = 0; i < 10; ++i)
    for (int j = 0; j < 10; ++j)
      for (int k = 0; k < 10; ++k)
        o << "[[particle]]\nposition = [" << num(i * 0.00997) << ", " << num(j * 0.00997) << ", "
          << num(k * 0.00997) << "]\nradius = 0.005\n";
  const auto b = build(o.str(), base_dir() / "bed.toml");
  EXPECT_EQ(b->e.particles.size(), 1000u);
  b->e.init();
  EXPECT_NO_THROW(b->e.check_health());
  EXPECT_GT(b->e.diagnostics().contacts, 2000u);
}

// =============================================================================================
// Readers give back what they read

TEST(PackingLammps, DataFileGivesItsGrainsWithRadiusHalfTheDiameter) {
  const auto atoms = cluster();
  const fs::path data = write_file(base_dir() / "lmp" / "c.data", lammps_data(atoms));
  // Relative to the scene file's directory, not to the working directory.
  const auto b = build(packing_scene("c.data"), base_dir() / "lmp" / "scene.toml");
  const hf::Snapshot s = grains_of(b->e);
  ASSERT_EQ(s.size(), atoms.size());
  std::vector<Atom> sorted = atoms;
  std::sort(sorted.begin(), sorted.end(), [](auto& a, auto& c) { return a.id < c.id; });
  for (std::size_t k = 0; k < s.size(); ++k) {
    const Atom& a = sorted[k];
    ASSERT_EQ(s.id[k], a.id) << "grains keep their file ids";
    EXPECT_TRUE(same_bits(s.radius[k], 0.5 * a.diameter)) << a.id;
    EXPECT_TRUE(same_bits(s.position[k], a.x)) << a.id;
    EXPECT_TRUE(same_bits(s.velocity[k], a.v)) << a.id;
    EXPECT_TRUE(same_bits(s.angular_velocity[k], a.w)) << a.id;
  }
  // Mass from the material's density (8000), not the file's 8000 +- 1e-9.
  const auto& P = b->e.particles;
  EXPECT_DOUBLE_EQ(P.mass[0], 8000 * 4.0 / 3.0 * M_PI * std::pow(P.radius[0], 3));
  EXPECT_EQ(b->resolved.format, "lammps");
  EXPECT_EQ(b->resolved.file, fs::absolute(data).lexically_normal().string());
  EXPECT_EQ(b->resolved.digest->bytes, fs::file_size(data));

  // velocities = false: the same grains at rest.
  const auto rest =
      build(packing_scene("c.data", "velocities = false\n"), base_dir() / "lmp" / "scene.toml");
  const hf::Snapshot r = grains_of(rest->e);
  for (std::size_t k = 0; k < r.size(); ++k) {
    EXPECT_TRUE(same_bits(r.position[k], s.position[k]));
    EXPECT_TRUE(r.velocity[k] == Vec3{} && r.angular_velocity[k] == Vec3{});
  }
}

TEST(PackingLammps, SameGrainsAndSameRunAsTheTablesOfDataToScenePy) {
  const fs::path script =
      fs::path(HOPPERFLOW_SOURCE_DIR).parent_path() / "shared" / "peers" / "data_to_scene.py";
  if (!fs::exists(script) || std::system("python3 -c 1 >/dev/null 2>&1") != 0)
    GTEST_SKIP() << "needs python3 and " << script;
  const auto atoms = cluster(9);
  const fs::path data = write_file(base_dir() / "peer" / "flowing.data", lammps_data(atoms));
  const fs::path tables = base_dir() / "peer" / "tables.toml";
  const std::string cmd = "python3 '" + script.string() + "' '" + data.string() + "' '" +
                          tables.string() + "' 1 100 >/dev/null";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  // The script's scene with its [[particle]] tables replaced by the data file.
  const std::string t = slurp(tables);
  const std::string from_file = t.substr(0, t.find("[[particle]]")) + "[packing]\nfile = \"" +
                                data.string() + "\"\nformat = \"lammps\"\n";
  const auto a = build(t, tables), b = build(from_file, base_dir() / "peer" / "packing.toml");
  const hf::Snapshot sa = grains_of(a->e), sb = grains_of(b->e);
  // The script numbers its tables 0..N-1 in the order of the atom ids; the packing keeps the
  // atom ids. Same grains in the same order otherwise, to the bit.
  expect_same_grains(sa, sb, false);
  for (std::size_t k = 1; k < sb.size(); ++k) ASSERT_LT(sb.id[k - 1], sb.id[k]);
  EXPECT_EQ(sa.id.back(), atoms.size() - 1);
  EXPECT_NE(sb.id.back(), atoms.size() - 1) << "the file's ids were renumbered";
  // And the same run: 300 steps of the packed cluster falling in the cone, to the bit.
  a->e.init();
  b->e.init();
  ASSERT_GT(a->e.diagnostics().contacts, 100u) << "the cluster does not start in contact";
  a->e.run(300);
  b->e.run(300);
  expect_same_grains(grains_of(a->e), grains_of(b->e), false);
}

TEST(PackingSnapshot, WrittenSnapshotReadsBackAsTheSameGrains) {
  hf::Snapshot s;
  s.time = 0.125;
  s.step = 125000;
  std::mt19937_64 g(3);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int k = 0; k < 30; ++k) {
    s.id.push_back(static_cast<std::uint32_t>(1000 - 7 * k));  // not sorted, with gaps
    s.radius.push_back(0.004 + 0.001 * u(g));
    s.position.push_back({0.03 * (k % 5), 0.03 * ((k / 5) % 3), 0.03 * (k / 15) + 1e-9 * u(g)});
    s.velocity.push_back({u(g), u(g), u(g)});
    s.angular_velocity.push_back({10 * u(g), 10 * u(g), 10 * u(g)});
  }
  const fs::path f = base_dir() / "snap" / "snap_00000042.h5";
  fs::create_directories(f.parent_path());
  hf::write_snapshot(f.string(), s);
  const auto b = build(packing_scene(f.string()), base_dir() / "snap.toml");
  EXPECT_EQ(b->resolved.format, "snapshot");
  std::vector<std::size_t> o(s.size());
  for (std::size_t k = 0; k < o.size(); ++k) o[k] = k;
  std::sort(o.begin(), o.end(), [&](auto a, auto c) { return s.id[a] < s.id[c]; });
  hf::Snapshot sorted = s;
  for (std::size_t k = 0; k < o.size(); ++k) {
    sorted.id[k] = s.id[o[k]];
    sorted.radius[k] = s.radius[o[k]];
    sorted.position[k] = s.position[o[k]];
    sorted.velocity[k] = s.velocity[o[k]];
    sorted.angular_velocity[k] = s.angular_velocity[o[k]];
  }
  expect_same_grains(grains_of(b->e), sorted);
}

TEST(PackingCheckpoint, CheckpointOfARunGivesItsGrainsAtTheEnd) {
  const fs::path& run = box_run();
  const auto b = build(packing_scene((run / "checkpoint.h5").string(), "format = \"auto\"\n"),
                       base_dir() / "ckpt.toml");
  EXPECT_EQ(b->resolved.format, "checkpoint");
  // The final checkpoint and the last snapshot hold the same state (step 500).
  const auto snaps = hf::list_snapshots(run.string());
  const hf::Snapshot last = hf::read_snapshot(snaps.back());
  ASSERT_EQ(last.step, 500);
  expect_same_grains(grains_of(b->e), last);
  // The grains moved: the checkpoint is not the lattice of the start.
  const hf::Snapshot first = hf::read_snapshot(snaps.front());
  EXPECT_FALSE(same_bits(first.position[0], last.position[0]));
}

TEST(PackingCsv, ExportGivesTheLastSnapshotOrTheOneAtTheTimeAsked) {
  const fs::path& run = box_run();
  const fs::path csv = run / "snapshots.csv";
  const auto snaps = hf::list_snapshots(run.string());
  ASSERT_EQ(snaps.size(), 6u);
  const auto last = build(packing_scene(csv.string()), base_dir() / "csv.toml");
  EXPECT_EQ(last->resolved.format, "csv");
  const hf::Snapshot s_last = hf::read_snapshot(snaps.back());
  expect_same_grains(grains_of(last->e), s_last);
  ASSERT_TRUE(last->resolved.time);
  EXPECT_EQ(*last->resolved.time, s_last.time) << "the run's scene.toml records the time read";

  const hf::Snapshot s2 = hf::read_snapshot(snaps[2]);
  const auto at =
      build(packing_scene(csv.string(), "time = " + num(s2.time) + "\n"), base_dir() / "csv.toml");
  expect_same_grains(grains_of(at->e), s2);
  // Written as 2e-4 in the scene, 200 x 1e-6 in the file (not always the same double).
  const auto typed = build(packing_scene(csv.string(), "time = 2e-4\n"), base_dir() / "csv.toml");
  expect_same_grains(grains_of(typed->e), s2);

  const std::string m = config_error(
      [&] { build(packing_scene(csv.string(), "time = 0.00025\n"), base_dir() / "csv.toml"); });
  expect_says(m, {csv.string(), "no rows at t = ", "(packing.time); the file holds t = 0, "});
}

// =============================================================================================
// Bad files

namespace {

const std::string kGoodData =
    "LAMMPS data file via write_data, version 29 Sep 2021, timestep = 0, units = si\n"  // 1
    "\n"
    "3 atoms\n"  // 3
    "1 atom types\n"
    "\n"
    "-0.1 0.1 xlo xhi\n"
    "-0.1 0.1 ylo yhi\n"
    "0 0.2 zlo zhi\n"
    "\n"
    "Atoms # sphere\n"  // 10
    "\n"
    "3 1 0.01 8000 0 0 0.05 0 0 0\n"     // 12
    "1 1 0.01 8000 0.02 0 0.05 0 0 0\n"  // 13
    "7 1 0.012 8000 0 0.02 0.05\n"       // 14 (no image flags)
    "\n"
    "Velocities # sphere\n"  // 16
    "\n"
    "1 0.1 0 0 0 0 1\n"    // 18
    "3 0 0.2 0 0 1 0\n"    // 19
    "7 0 0 -0.3 2 0 0\n";  // 20

const std::string kGoodCsv =
    "t,id,x,y,z,vx,vy,vz,wx,wy,wz,r\n"              // 1
    "0,0,0,0,0.05,0,0,0,0,0,0,0.005\n"              // 2
    "0,1,0.02,0,0.05,0,0,0,0,0,0,0.005\n"           // 3
    "0.001,0,0,0,0.049,0,0,-0.1,0,0,0,0.005\n"      // 4
    "0.001,1,0.02,0,0.049,0,0,-0.1,0,0,0,0.005\n";  // 5

struct BadFile {
  std::string what, name, text;
  std::vector<std::string> must_say;
  std::string extra = "";  // more [packing] keys
};

std::vector<BadFile> bad_text_files() {
  return {
      {"no Atoms section",
       "noatoms.data",
       kGoodData.substr(0, kGoodData.find("Atoms")),
       {"LAMMPS data file", "no Atoms section"}},
      {"no atom count",
       "nocount.data",
       replace(kGoodData, "3 atoms\n", "\n"),
       {"header", "no 'N atoms' line"}},
      {"atom count differs",
       "count.data",
       replace(kGoodData, "3 atoms", "4 atoms"),
       {"Atoms section (line 10)", "3 rows", "says 4 atoms (line 3)"}},
      {"wrong column count",
       "cols.data",
       replace(kGoodData, "1 1 0.01 8000 0.02 0 0.05 0 0 0", "1 1 0.01 8000 0.02 0 0.05 0"),
       {"line 13", "8 columns", "atom_style sphere has 7"}},
      {"non-numeric field",
       "text.data",
       replace(kGoodData, "0.02 0 0.05 0 0 0", "0.02 zero 0.05 0 0 0"),
       {"line 13, column 6 (y)", "'zero' is not a number"}},
      {"duplicate id",
       "dup.data",
       replace(kGoodData, "7 1 0.012", "3 1 0.012"),
       {"line 14", "id 3 appears twice", "also line 12", "unique"}},
      {"zero diameter",
       "diam.data",
       replace(kGoodData, "3 1 0.01 8000", "3 1 0 8000"),
       {"line 12", "atom 3", "diameter 0 m must be > 0"}},
      {"NaN position",
       "nan.data",
       replace(kGoodData, "0.02 0 0.05 0 0 0", "nan 0 0.05 0 0 0"),
       {"line 13, column 5 (x)", "'nan' is not finite"}},
      {"density differs",
       "rho.data",
       replace(kGoodData, "7 1 0.012 8000", "7 1 0.012 2500"),
       {"line 14", "atom 7", "density 2500 kg/m^3", "material (8000 kg/m^3)", "1e-6 relative"}},
      {"velocities of an unknown atom",
       "vel.data",
       replace(kGoodData, "7 0 0 -0.3", "8 0 0 -0.3"),
       {"line 20", "Velocities for atom 8", "Atoms section lacks"}},
      {"velocities row too short",
       "velcols.data",
       replace(kGoodData, "3 0 0.2 0 0 1 0", "3 0 0.2 0"),
       {"line 19", "Velocities row of 4 columns", "id vx vy vz wx wy wz"}},
      {"velocities missing a row",
       "velrows.data",
       replace(kGoodData, "3 0 0.2 0 0 1 0\n", ""),
       {"Velocities section (line 16)", "2 rows for 3 atoms"}},
      {"a second velocities row",
       "veltwice.data",
       replace(kGoodData, "3 0 0.2 0 0 1 0", "1 0 0.2 0 0 1 0"),
       {"line 19", "second Velocities row for atom 1", "first at line 18"}},
      {"another atom style",
       "style.data",
       replace(kGoodData, "Atoms # sphere", "Atoms # atomic"),
       {"line 10", "atom_style 'atomic'", "atom_style sphere"}},
      {"other units",
       "lj.data",
       replace(kGoodData, "units = si", "units = lj"),
       {"line 1", "units = lj", "units si"}},
      {"id above the wall keys",
       "big.data",
       replace(kGoodData, "7 1 0.012", "4294901760 1 0.012"),
       {"line 14", "atom 4294901760", "too large"}},
      {"garbage line",
       "junk.data",
       replace(kGoodData, "1 1 0.01 8000", "x1 1 0.01 8000"),
       {"line 13", "neither a data row", "section keyword"}},
      {"empty CSV", "empty.csv", "", {"hopperflow CSV export", "empty file"}},
      {"CSV header without vz",
       "header.csv",
       replace(kGoodCsv, ",vz,", ",vq,"),
       {"line 1", "lacks column 'vz'"}},
      {"CSV only a header",
       "nodata.csv",
       "t,id,x,y,z,vx,vy,vz,wx,wy,wz,r\n",
       {"no data rows after the header"}},
      {"CSV row too short",
       "short.csv",
       replace(kGoodCsv, "0,1,0.02,0,0.05,0,0,0,0,0,0,0.005", "0,1,0.02"),
       {"line 3", "3 fields", "header has 12"}},
      {"CSV non-numeric",
       "text.csv",
       replace(kGoodCsv, "0.001,0,0,0,0.049,0,0,-0.1", "0.001,0,0,0,0.049,0,0,fast"),
       {"line 4, column vz", "'fast' is not a number"}},
      {"CSV NaN",
       "nan.csv",
       replace(kGoodCsv, "0.001,1,0.02", "0.001,1,nan"),
       {"line 5, column x", "'nan' is not finite"}},
      {"CSV duplicate id",
       "dup.csv",
       replace(kGoodCsv, "0.001,1,0.02", "0.001,0,0.02"),
       {"line 5", "id 0 appears twice", "also line 4"}},
      {"CSV negative radius",
       "radius.csv",
       replace(kGoodCsv, "0,0,0.005\n0.001,1", "0,0,-0.005\n0.001,1"),
       {"line 4, column r", "radius -0.005 m must be > 0"}},
      {"CSV negative id",
       "id.csv",
       replace(kGoodCsv, "0.001,1,0.02", "0.001,-1,0.02"),
       {"line 5, column id", "'-1' is not a non-negative integer"}},
      {"text as a snapshot", "text.h5", kGoodCsv, {"not an HDF5 file"}, "format = \"snapshot\"\n"},
  };
}

// HDF5 files made by hand: a snapshot or checkpoint with something wrong.
struct BadH5 {
  std::string what, name;
  std::function<void(hid_t)> fill;
  std::vector<std::string> must_say;
  std::string extra = "";
};

void good_snapshot(hid_t f, int skip = -1, std::uint64_t rows_radius = 3, double bad_x = 0.0,
                   double radius0 = 0.005, std::uint32_t id2 = 9) {
  namespace h5 = hf::h5;
  h5::write_attr_string(f, "format", "hopperflow-snapshot-1");
  h5::write_attr_double(f, "time", 0.5);
  h5::write_attr_int(f, "step", 1);
  const std::uint32_t id[3] = {4, 5, id2};
  const double r[4] = {radius0, 0.005, 0.005, 0.005};
  const Vec3 x[3] = {{bad_x, 0, 0}, {0.02, 0, 0}, {0.04, 0, 0}}, v[3] = {};
  if (skip != 0) h5::write_array(f, "id", H5T_NATIVE_UINT32, id, 3, 1);
  if (skip != 1) h5::write_array(f, "radius", H5T_NATIVE_DOUBLE, r, rows_radius, 1);
  if (skip != 2) h5::write_array(f, "position", H5T_NATIVE_DOUBLE, x, 3, 3);
  if (skip != 3) h5::write_array(f, "velocity", H5T_NATIVE_DOUBLE, v, 3, 3);
  if (skip != 4) h5::write_array(f, "angular_velocity", H5T_NATIVE_DOUBLE, v, 3, 3);
}

std::vector<BadH5> bad_h5_files() {
  namespace h5 = hf::h5;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  return {
      {"snapshot without velocity",
       "novel.h5",
       [](hid_t f) { good_snapshot(f, 3); },
       {"hopperflow snapshot", "missing dataset velocity"}},
      {"snapshot with a short radius dataset",
       "rows.h5",
       [](hid_t f) { good_snapshot(f, -1, 2); },
       {"dataset radius", "2 rows", "dataset id has 3"}},
      {"snapshot with a NaN position",
       "nan.h5",
       [=](hid_t f) { good_snapshot(f, -1, 3, nan); },
       {"dataset position row 0 (id 4)", "not finite"}},
      {"snapshot with a negative radius",
       "radius.h5",
       [](hid_t f) { good_snapshot(f, -1, 3, 0.0, -0.001); },
       {"dataset radius row 0 (id 4)", "radius -0.001 m must be a finite number > 0"}},
      {"snapshot with a repeated id",
       "dup.h5",
       [](hid_t f) { good_snapshot(f, -1, 3, 0.0, 0.005, 5); },
       {"dataset id row 2", "id 5 appears twice", "also dataset id row 1"}},
      {"snapshot read as a checkpoint",
       "notckpt.h5",
       [](hid_t f) { good_snapshot(f); },
       {"hopperflow checkpoint", "attribute format", "\"hopperflow-snapshot-1\"",
        "expected \"hopperflow-checkpoint-2\""},
       "format = \"checkpoint\"\n"},
      {"other HDF5 file",
       "other.h5",
       [](hid_t f) { h5::write_attr_string(f, "format", "somebody-else-2"); },
       {"attribute format", "\"somebody-else-2\"",
        "neither a hopperflow snapshot nor a checkpoint"}},
      {"checkpoint without particles_vel",
       "ckpt.h5",
       [](hid_t f) {
         h5::write_attr_string(f, "format", "hopperflow-checkpoint-2");
         h5::write_attr_int(f, "step", 10);
         h5::write_attr_double(f, "dt", 1e-6);
         const std::uint32_t id[1] = {0};
         const double r[1] = {0.005};
         const Vec3 x[1] = {};
         h5::write_array(f, "particles_id", H5T_NATIVE_UINT32, id, 1, 1);
         h5::write_array(f, "particles_radius", H5T_NATIVE_DOUBLE, r, 1, 1);
         h5::write_array(f, "particles_pos", H5T_NATIVE_DOUBLE, x, 1, 3);
         h5::write_array(f, "particles_omega", H5T_NATIVE_DOUBLE, x, 1, 3);
       },
       {"hopperflow checkpoint", "missing dataset particles_vel"}},
  };
}

}  // namespace

TEST(PackingBadFiles, TextFilesAreRefusedNamingFileLineAndReason) {
  for (const BadFile& b : bad_text_files()) {
    SCOPED_TRACE(b.what);
    const fs::path f = write_file(base_dir() / "badtext" / b.name, b.text);
    const std::string m =
        config_error([&] { build(packing_scene(f.string(), b.extra), base_dir() / "bad.toml"); });
    expect_says(m, {(base_dir() / "bad.toml").string(), "[packing] file " + f.string()});
    expect_says(m, b.must_say);
  }
}

TEST(PackingBadFiles, GoodTextFilesOfTheBadCasesLoad) {
  // The negative control of the table above: the unmodified files are accepted.
  const fs::path d = write_file(base_dir() / "goodtext" / "good.data", kGoodData);
  const auto a = build(packing_scene(d.string()), base_dir() / "good.toml");
  ASSERT_EQ(a->e.particles.size(), 3u);
  const hf::Snapshot s = grains_of(a->e);
  EXPECT_EQ(s.id, (std::vector<std::uint32_t>{1, 3, 7}));
  EXPECT_EQ(s.radius[2], 0.006);
  EXPECT_TRUE(s.velocity[2] == (Vec3{0, 0, -0.3}) && s.angular_velocity[2] == (Vec3{2, 0, 0}));
  const fs::path c = write_file(base_dir() / "goodtext" / "good.csv", kGoodCsv);
  const auto b = build(packing_scene(c.string()), base_dir() / "good.toml");
  EXPECT_EQ(grains_of(b->e).position[0].z, 0.049) << "the last time of the file";
}

TEST(PackingBadFiles, Hdf5FilesAreRefusedNamingFileDatasetAndReason) {
  for (const BadH5& b : bad_h5_files()) {
    SCOPED_TRACE(b.what);
    const fs::path f = base_dir() / "badh5" / b.name;
    fs::create_directories(f.parent_path());
    hf::h5::write_atomically(f.string(), b.fill, "test");
    const std::string m =
        config_error([&] { build(packing_scene(f.string(), b.extra), base_dir() / "bad.toml"); });
    expect_says(m, {"[packing] file " + f.string()});
    expect_says(m, b.must_say);
  }
  // Control: the same writer without a defect gives a loadable snapshot.
  const fs::path ok = base_dir() / "badh5" / "ok.h5";
  hf::h5::write_atomically(
      ok.string(), [](hid_t f) { good_snapshot(f); }, "test");
  EXPECT_EQ(build(packing_scene(ok.string()), base_dir() / "ok.toml")->e.particles.size(), 3u);
}

TEST(PackingBadFiles, MissingFileAndBadKeysAreConfigErrors) {
  const std::string none = (base_dir() / "no_such.data").string();
  expect_says(config_error([&] { build(packing_scene(none), base_dir() / "s.toml"); }),
              {none, "cannot read it"});
  expect_says(config_error([&] {
                hf::parse_scene(packing_scene(none, "format = \"lammps\"\ntime = 1\n"), "s.toml");
              }),
              {"s.toml", "packing.time", "applies only to CSV"});
  expect_says(
      config_error([&] { hf::parse_scene(packing_scene(none, "format = \"xyz\"\n"), "s.toml"); }),
      {"packing.format", "\"xyz\"", "must be one of auto, snapshot"});
  expect_says(config_error([&] { hf::parse_scene(packing_scene(none, "bytes = 12\n"), "s.toml"); }),
              {"packing.bytes", "give both bytes and fnv1a64"});
  expect_says(config_error([&] {
                hf::parse_scene(
                    packing_scene(none) + "[hopper]\norifice = \"8R\"\nheight = 0.1\ngrains = 10\n",
                    "s.toml");
              }),
              {"[packing] and [hopper] cannot be combined", "[[cone]]"});
  // A text file given as time-holding CSV by auto detection, but the time is for CSV only.
  const fs::path d = write_file(base_dir() / "t" / "x.data", kGoodData);
  expect_says(
      config_error([&] { build(packing_scene(d.string(), "time = 1\n"), base_dir() / "s.toml"); }),
      {d.string(), "packing.time applies only to CSV"});
}

// =============================================================================================
// Combining sources, overlaps with the file's grains

TEST(PackingCombined, TablesGetIdsAfterTheFileAndOverlapsAcrossSourcesAreChecked) {
  const fs::path d = write_file(base_dir() / "comb" / "x.data", kGoodData);
  // A table grain far away: ids 1, 3, 7 from the file, then 8 for the table.
  const auto a =
      build(packing_scene(d.string()) + "[[particle]]\nposition = [0, 0, 1]\nradius = 0.005\n",
            base_dir() / "comb.toml");
  EXPECT_EQ(grains_of(a->e).id, (std::vector<std::uint32_t>{1, 3, 7, 8}));
  // A table grain 20 % into the file's atom 3 (line 12, at z = 0.05 m on the axis; grain 1 in
  // id order). The table is at line 15 of the scene.
  const std::string m = config_error([&] {
    build(packing_scene(d.string()) + "[[particle]]\nposition = [0, 0, 0.059]\nradius = 0.005\n",
          base_dir() / "comb.toml");
  });
  expect_says(m, {"grain 1 (id 3, " + d.string() + " line 12)",
                  "grain 3 (id 8, particle[0] at line 15)", "0.2 of the smaller radius"});
  // Two of the file's grains too close: named by their lines.
  const fs::path close =
      write_file(base_dir() / "comb" / "close.data",
                 replace(kGoodData, "1 1 0.01 8000 0.02 0 0.05", "1 1 0.01 8000 0.0095 0 0.05"));
  expect_says(config_error([&] { build(packing_scene(close.string()), base_dir() / "c.toml"); }),
              {"grain 0 (id 1, " + close.string() + " line 13)",
               "grain 1 (id 3, " + close.string() + " line 12)", "0.0005 m", "0.1 of the smaller"});
}

TEST(PackingScene, RunSceneTomlRoundTripsAndResolvesThePathAgainstTheSceneFile) {
  const fs::path d = write_file(base_dir() / "rt" / "sub" / "x.data", kGoodData);
  const std::string scene = packing_scene("sub/x.data", "velocities = false\n");
  const hf::SceneSpec s = hf::parse_scene(scene, (base_dir() / "rt" / "scene.toml").string());
  ASSERT_TRUE(s.packing);
  EXPECT_EQ(s.packing->file, d.string());
  EXPECT_FALSE(s.packing->velocities);
  const std::string t = hf::scene_to_toml(s);
  EXPECT_NE(t.find("file = \"" + d.string() + "\""), std::string::npos) << t;
  EXPECT_EQ(hf::scene_to_toml(hf::parse_scene(t, "elsewhere/again.toml")), t);
  // With the digest and the resolved format, as the run writes it.
  hf::SceneSpec r = s;
  r.packing->format = "lammps";
  r.packing->digest = hf::digest_of_bytes(kGoodData);
  const std::string tr = hf::scene_to_toml(r);
  EXPECT_NE(tr.find("bytes = " + std::to_string(kGoodData.size()) + "\nfnv1a64 = \"" +
                    hf::hex64(r.packing->digest->fnv1a64) + "\""),
            std::string::npos)
      << tr;
  const hf::SceneSpec again = hf::parse_scene(tr, "x/again.toml");
  EXPECT_TRUE(again.packing->digest == r.packing->digest);
  EXPECT_EQ(hf::scene_to_toml(again), tr);
  // FNV-1a 64 of "a" (the published test vector).
  EXPECT_EQ(hf::digest_of_bytes("a").fnv1a64, 0xaf63dc4c8601ec8cull);
}

// =============================================================================================
// The command line

TEST(PackingCli, BadPackingFileExitsTwoAndWritesNothing) {
  for (const std::string& name : {std::string("dup.data"), std::string("missing.data")}) {
    SCOPED_TRACE(name);
    const fs::path f = base_dir() / "cli" / name;
    if (name == "dup.data") write_file(f, replace(kGoodData, "7 1 0.012", "3 1 0.012"));
    const fs::path scene = write_file(base_dir() / "cli" / (name + ".toml"), packing_scene(name));
    const fs::path out = fresh("cli_out_" + name);
    const Exit x = cli({"run", scene.string(), "--out", out.string(), "-q"});
    EXPECT_EQ(x.code, 2) << x;
    EXPECT_EQ(x.err.rfind("error: ", 0), 0u) << x.err;
    expect_says(x.err, {f.string(), name == "dup.data" ? "line 14" : "cannot read it"});
    EXPECT_FALSE(fs::exists(out)) << "the run directory was created for a bad packing";
  }
}

TEST(PackingCli, RunFromAPackingResumesWithoutTheFileAndItsSceneTomlPinsTheFile) {
  const auto atoms = cluster(21);
  const std::string data_text = lammps_data(atoms);
  const fs::path data = write_file(base_dir() / "res" / "bed.data", data_text);
  const fs::path scene = write_file(base_dir() / "res" / "scene.toml", packing_scene("bed.data"));
  const fs::path a = fresh("res_a"), b = fresh("res_b");
  const Exit xa = cli({"run", scene.string(), "--out", a.string(), "-q"});
  ASSERT_EQ(xa.code, 0) << xa;
  const std::string st = slurp(a / "scene.toml");
  expect_says(st, {"[packing]\nfile = \"" + data.string() + "\"\nformat = \"lammps\"",
                   "bytes = " + std::to_string(data_text.size()),
                   "fnv1a64 = \"" + hf::hex64(hf::digest_of_bytes(data_text).fnv1a64) + "\""});
  const hf::Snapshot last_a = hf::read_snapshot(hf::list_snapshots(a.string()).back());
  ASSERT_EQ(last_a.step, 1000);
  ASSERT_EQ(last_a.size(), atoms.size());

  // Half, then the file changes (here: is removed), then resume: the same run to the bit.
  const Exit xb = cli({"run", scene.string(), "--out", b.string(), "-q", "--until", "0.0005"});
  ASSERT_EQ(xb.code, 0) << xb;
  fs::remove(data);
  const Exit rb = cli({"run", "--resume", b.string(), "--until", "0.001", "-q"});
  ASSERT_EQ(rb.code, 0) << rb;
  expect_same_grains(hf::read_snapshot(hf::list_snapshots(b.string()).back()), last_a);

  // A fresh start from the run's scene.toml checks the file's digest.
  write_file(data, replace(data_text, "timestep = 0", "timestep = 1"));
  const fs::path c = fresh("res_c");
  const Exit xc = cli({"run", (a / "scene.toml").string(), "--out", c.string(), "-q"});
  EXPECT_EQ(xc.code, 2) << xc;
  expect_says(xc.err, {data.string(), "has changed since the run was started", "--resume"});
  EXPECT_FALSE(fs::exists(c));
  // With the file as it was, the run's scene.toml reproduces the run.
  write_file(data, data_text);
  const Exit yc = cli({"run", (a / "scene.toml").string(), "--out", c.string(), "-q"});
  ASSERT_EQ(yc.code, 0) << yc;
  expect_same_grains(hf::read_snapshot(hf::list_snapshots(c.string()).back()), last_a);
}
