// Tests of the run driver, scene validation and the hopper procedure, mostly through the real
// binary (HOPPERFLOW_BINARY): bad scenes are refused before anything is written, resume and
// signals reproduce the uninterrupted run to the bit, crashes and kill -9 lose nothing, the hopper
// fill, reinsertion, discharge record and clog detection do what the README says, and the CSV
// export equals the snapshots.
//
// The scenes are small (a few hundred grains, one thread, gravity raised to 60 m/s^2 so the
// grains reach the orifice within a few hundredths of a second) so the whole file runs in well
// under a minute on two loaded cores.
#include <fcntl.h>
#include <gtest/gtest-spi.h>
#include <gtest/gtest.h>
#include <omp.h>
#include <sched.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iomanip>
#include <map>
#include <memory>
#include <optional>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "engine.hpp"
#include "io/checkpoint.hpp"
#include "io/durable.hpp"
#include "io/h5util.hpp"
#include "io/snapshot_io.hpp"
#include "run/version.hpp"
#include "scene/config.hpp"
#include "scene/hopper_fill.hpp"
#include "scene/scene.hpp"

extern char** environ;

namespace {

namespace fs = std::filesystem;
using hf::Vec3;

// ---------------------------------------------------------------------------------------------
// Files and processes

fs::path base_dir() {
  static const fs::path d = [] {
    fs::path p = fs::path(testing::TempDir()) / ("hf_test_run_" + std::to_string(::getpid()));
    fs::remove_all(p);
    fs::create_directories(p);
    return p;
  }();
  return d;
}

// Removes the scratch directory when every test passed (kept for inspection otherwise).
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

// A path under the scratch directory that does not exist yet.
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

// Every file and directory under `dir` (relative path -> bytes; directories end in '/'), but
// run.lock: it names whoever last locked the directory, a refused command included.
std::map<std::string, std::string> tree(const fs::path& dir) {
  std::map<std::string, std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (e.path().filename() == "run.lock") continue;
    if (e.is_regular_file())
      out[fs::relative(e.path(), dir).string()] = slurp(e.path());
    else if (e.is_directory())
      out[fs::relative(e.path(), dir).string() + "/"] = "";
  }
  return out;
}

struct Exit {
  bool exited = false;  // normal exit (code) or killed by a signal (sig)
  int code = -1, sig = 0;
  std::string err;  // stderr
};

std::ostream& operator<<(std::ostream& o, const Exit& x) {
  if (x.exited)
    o << "exit code " << x.code;
  else
    o << "killed by signal " << x.sig;
  return o << ", stderr:\n" << x.err;
}

// Starts the binary; stdout goes to /dev/null, stderr to `err_file`. Extra environment entries
// ("K=V") are added; any inherited fault-injection variable is dropped.
pid_t start(const std::vector<std::string>& args, const fs::path& err_file,
            const std::vector<std::string>& env_extra = {}) {
  std::vector<std::string> argv_s{HOPPERFLOW_BINARY};
  argv_s.insert(argv_s.end(), args.begin(), args.end());
  std::vector<std::string> env_s;
  for (char** e = environ; *e; ++e) {
    const std::string kv(*e);
    if (kv.rfind("HOPPERFLOW_TEST_", 0) == 0 || kv.rfind("OMP_WAIT_POLICY=", 0) == 0) continue;
    env_s.push_back(kv);
  }
  env_s.push_back("OMP_WAIT_POLICY=passive");
  env_s.insert(env_s.end(), env_extra.begin(), env_extra.end());
  std::vector<char*> argv, envp;
  for (auto& a : argv_s) argv.push_back(a.data());
  argv.push_back(nullptr);
  for (auto& e : env_s) envp.push_back(e.data());
  envp.push_back(nullptr);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&fa, STDERR_FILENO, err_file.c_str(),
                                   O_WRONLY | O_CREAT | O_TRUNC, 0644);
  pid_t pid = -1;
  const int rc = posix_spawn(&pid, argv[0], &fa, nullptr, argv.data(), envp.data());
  posix_spawn_file_actions_destroy(&fa);
  if (rc != 0) throw std::runtime_error("posix_spawn failed: " + std::string(std::strerror(rc)));
  return pid;
}

Exit finish(pid_t pid, const fs::path& err_file) {
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  Exit x;
  x.exited = WIFEXITED(status);
  x.code = x.exited ? WEXITSTATUS(status) : -1;
  x.sig = WIFSIGNALED(status) ? WTERMSIG(status) : 0;
  x.err = slurp(err_file);
  return x;
}

// Runs the binary to completion.
Exit cli(const std::vector<std::string>& args, const std::vector<std::string>& env_extra = {}) {
  static int serial = 0;
  const fs::path err = base_dir() / ("stderr_" + std::to_string(serial++) + ".txt");
  return finish(start(args, err, env_extra), err);
}

// Non-blocking: has the child exited? (then *x is filled in)
bool poll_exit(pid_t pid, const fs::path& err_file, Exit* x) {
  int status = 0;
  const pid_t r = ::waitpid(pid, &status, WNOHANG);
  if (r != pid) return false;
  x->exited = WIFEXITED(status);
  x->code = x->exited ? WEXITSTATUS(status) : -1;
  x->sig = WIFSIGNALED(status) ? WTERMSIG(status) : 0;
  x->err = slurp(err_file);
  return true;
}

bool exists_nonempty(const fs::path& p) {
  std::error_code ec;
  return fs::exists(p, ec) && fs::file_size(p, ec) > 0;
}

// ---------------------------------------------------------------------------------------------
// Scenes

// The resume scene: 300 grains of the paper's material with friction, opened at 2 ms, first
// grains reinserted at about 22 ms, a steady trickle afterwards. 25000 steps of 2 us.
constexpr const char* kHopperScene = R"(
[scene]
name = "resume_test"
seed = 11
gravity = [0, 0, -60]
dt = 2e-6
duration = 0.05
threads = 1

[output]
snapshot_interval = 0.005
diagnostics_interval = 0.001
checkpoint_interval = 0.01
checkpoint_wall_interval = 0

[[material]]
name = "paper"
mu_s = 0.8
mu_d = 0.6

[physics]
friction = true

[hopper]
angle = 60
orifice = "8R"
height = 0.16
grains = 300
radius = 0.005
radius_spread = 0.05
lattice_spacing = "2.4R"
opening_time = 0.002
reinsertion_interval = 0.004
clog_time = 1
on_clog = "continue"
)";
constexpr int kHopperGrains = 300;
constexpr double kHopperT = 0.05;
constexpr std::int64_t kHopperSteps = 25000;
constexpr std::int64_t kCheckpointSteps = 5000;  // checkpoint_interval / dt

// A valid box scene, tiny and fast (for the CLI refusal tests).
constexpr const char* kBoxScene = R"(
[scene]
name = "box"
seed = 7
dt = 1e-6
duration = 0.0005

[output]
snapshot_interval = 0.0001
diagnostics_interval = 0.0001

[[material]]
name = "paper"

[lattice]
count = 27
box_min = [0, 0, 0]
box_max = [0.05, 0.05, 0.05]
spacing = "3R"
radius = 0.005
radius_spread = 0.05
velocity = 0.05

[[plane]]
point = [0, 0, 0]
normal = [0, 0, 1]
)";

std::string replace(std::string s, const std::string& from, const std::string& to) {
  const auto at = s.find(from);
  if (at == std::string::npos) throw std::logic_error("replace: '" + from + "' not in the text");
  return s.replace(at, from.size(), to);
}

fs::path hopper_scene_file() {
  static const fs::path p = write_file(base_dir() / "hopper.toml", kHopperScene);
  return p;
}

// The uninterrupted reference run of kHopperScene, made once per test process.
const fs::path& straight_run() {
  static const fs::path dir = [] {
    const fs::path d = fresh("straight");
    const Exit x = cli({"run", hopper_scene_file().string(), "--out", d.string(), "-q"});
    if (!(x.exited && x.code == 0)) {
      std::ostringstream m;
      m << "the reference run failed: " << x;
      throw std::runtime_error(m.str());
    }
    return d;
  }();
  return dir;
}

// ---------------------------------------------------------------------------------------------
// Comparisons

template <class T>
std::size_t first_diff(const std::vector<T>& a, const std::vector<T>& b) {
  for (std::size_t k = 0; k < std::min(a.size(), b.size()); ++k)
    if (std::memcmp(&a[k], &b[k], sizeof(T)) != 0) return k;
  return a.size() == b.size() ? a.size() : std::min(a.size(), b.size());
}

std::string hex(Vec3 v) {
  char buf[160];
  std::snprintf(buf, sizeof buf, "(%a, %a, %a)", v.x, v.y, v.z);
  return buf;
}

// Bit-for-bit equality of two snapshot files (time, step, ids, radii, positions, velocities,
// angular velocities).
void expect_same_snapshot(const std::string& a, const std::string& b) {
  const hf::Snapshot s = hf::read_snapshot(a), t = hf::read_snapshot(b);
  EXPECT_EQ(std::memcmp(&s.time, &t.time, sizeof(double)), 0) << a << " vs " << b;
  EXPECT_EQ(s.step, t.step) << a << " vs " << b;
  ASSERT_EQ(s.size(), t.size()) << a << " vs " << b;
  EXPECT_EQ(first_diff(s.id, t.id), s.size()) << "ids differ: " << a << " vs " << b;
  EXPECT_EQ(first_diff(s.radius, t.radius), s.size()) << "radii differ: " << a;
  const std::size_t p = first_diff(s.position, t.position);
  EXPECT_EQ(p, s.size()) << "positions differ: " << a << " row " << p << ": "
                         << (p < s.size() ? hex(s.position[p]) + " vs " + hex(t.position[p]) : "");
  const std::size_t v = first_diff(s.velocity, t.velocity);
  EXPECT_EQ(v, s.size()) << "velocities differ: " << a << " row " << v << ": "
                         << (v < s.size() ? hex(s.velocity[v]) + " vs " + hex(t.velocity[v]) : "");
  const std::size_t w = first_diff(s.angular_velocity, t.angular_velocity);
  EXPECT_EQ(w, s.size()) << "angular velocities differ: " << a << " row " << w;
}

void expect_same_text(const fs::path& a, const fs::path& b) {
  const std::string x = slurp(a), y = slurp(b);
  if (x == y) return;
  std::istringstream ia(x), ib(y);
  std::string la, lb;
  int line = 1;
  while (std::getline(ia, la) && std::getline(ib, lb) && la == lb) ++line;
  ADD_FAILURE() << a << " and " << b << " differ (" << x.size() << " vs " << y.size()
                << " bytes), first at line " << line << ":\n  " << la << "\n  " << lb;
}

// Same snapshot files with bit-identical contents, same diagnostics and discharge records.
void expect_runs_identical(const fs::path& ref, const fs::path& run) {
  const auto a = hf::list_snapshots(ref.string()), b = hf::list_snapshots(run.string());
  ASSERT_EQ(a.size(), b.size()) << ref << " vs " << run;
  ASSERT_FALSE(a.empty());
  for (std::size_t k = 0; k < a.size(); ++k) {
    EXPECT_EQ(fs::path(a[k]).filename(), fs::path(b[k]).filename());
    expect_same_snapshot(a[k], b[k]);
  }
  const hf::Snapshot last = hf::read_snapshot(b.back());
  EXPECT_EQ(last.step, kHopperSteps) << "the last snapshot is not at the end of the run";
  expect_same_text(ref / "diagnostics.csv", run / "diagnostics.csv");
  expect_same_text(ref / "discharge.csv", run / "discharge.csv");
}

// Opens a run's checkpoint the way `run --resume` does; returns its step. Throws on damage.
std::int64_t checkpoint_step(const fs::path& dir, std::size_t expect_grains = kHopperGrains) {
  const hf::SceneSpec s = hf::load_scene((dir / "scene.toml").string());
  hf::Engine e;
  hf::build_structure(s, e);
  auto hc = hf::make_hopper_controller(s, e);
  hf::RunCounters c;
  hf::read_checkpoint((dir / "checkpoint.h5").string(), e, hc ? &*hc : nullptr, c);
  EXPECT_EQ(e.particles.size(), expect_grains) << dir;
  EXPECT_EQ(e.particles.derivs.blocks.size(), hf::GearDerivs::blocks_for(e.particles.size()));
  for (const Vec3& x : e.particles.pos) EXPECT_TRUE(std::isfinite(hf::norm(x)));
  EXPECT_LE(c.diagnostics_bytes, fs::file_size(dir / "diagnostics.csv"));
  return e.step_count;
}

// Every snapshot in the run directory reads back whole.
std::size_t expect_snapshots_readable(const fs::path& dir) {
  const auto files = hf::list_snapshots(dir.string());
  for (const auto& f : files) {
    try {
      const hf::Snapshot s = hf::read_snapshot(f);
      EXPECT_EQ(s.size(), static_cast<std::size_t>(kHopperGrains)) << f;
    } catch (const std::exception& e) {
      ADD_FAILURE() << "unreadable snapshot: " << e.what();
    }
  }
  return files.size();
}

std::vector<std::vector<std::string>> read_csv(const fs::path& p) {
  std::vector<std::vector<std::string>> rows;
  std::ifstream in(p);
  std::string line;
  while (std::getline(in, line)) {
    std::vector<std::string> row;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) row.push_back(cell);
    rows.push_back(row);
  }
  return rows;
}

// ---------------------------------------------------------------------------------------------
// In-process hopper helpers

// In-process engines run on one thread, as the scene says (the run driver does the same): the
// per-step barriers of two threads on a loaded two-core machine cost ten times the work.
struct OneThread {
  int saved = omp_get_max_threads();
  OneThread() { omp_set_num_threads(1); }
  ~OneThread() { omp_set_num_threads(saved); }
};

struct Built {
  OneThread threads;
  hf::SceneSpec spec;
  hf::Engine e;
  std::optional<hf::HopperController> hc;
};

std::unique_ptr<Built> build(const std::string& toml) {
  auto b = std::make_unique<Built>();
  b->spec = hf::parse_scene(toml, "test.toml");
  hf::build_structure(b->spec, b->e);
  hf::add_scene_grains(b->spec, b->e);
  b->e.init();
  b->hc = hf::make_hopper_controller(b->spec, b->e);
  return b;
}

const hf::ConeWall& hopper_cone(const hf::Engine& e) {
  return e.walls.cones.front();
}

// Checks grains `ids` right after a reinsertion event: inside the hopper below its top, above
// the orifice, clear of the wall and of every other grain, at rest, with no contact history.
void expect_cleanly_reinserted(const hf::Engine& e, const std::vector<std::uint32_t>& ids,
                               double z_o) {
  const hf::ParticleArrays& P = e.particles;
  const auto idx = P.index_of_ids();
  const hf::ConeWall& cone = hopper_cone(e);
  std::vector<std::uint8_t> moved(P.size(), 0);
  for (auto id : ids) moved[idx[id]] = 1;
  for (auto id : ids) {
    const std::size_t k = idx[id];
    const Vec3 x = P.pos[k];
    const double r = P.radius[k];
    EXPECT_GE(x.z - z_o, r) << "grain " << id << " reinserted below the orifice plane";
    EXPECT_LE(x.z, cone.z_top() - r) << "grain " << id << " reinserted above the hopper top";
    EXPECT_LT(std::hypot(x.x, x.y), cone.radius_at(x.z)) << "grain " << id << " outside the cone";
    EXPECT_GE(hf::cone_gap(cone, x).d, r) << "grain " << id << " reinserted overlapping the wall";
    for (std::size_t m = 0; m < P.size(); ++m) {
      if (m == k) continue;
      const double d = hf::norm(P.pos[m] - x);
      EXPECT_GE(d, P.radius[m] + r) << "reinserted grain " << id << " overlaps grain " << P.id[m]
                                    << " by " << P.radius[m] + r - d << " m";
    }
    EXPECT_TRUE(P.vel[k] == Vec3{}) << "grain " << id << " not at rest";
    EXPECT_TRUE(P.omega[k] == Vec3{}) << "grain " << id << " still spinning";
    for (hf::Deriv d : {hf::Deriv::kJerk, hf::Deriv::kSnap, hf::Deriv::kAlpha, hf::Deriv::kAjerk,
                        hf::Deriv::kAsnap})
      EXPECT_TRUE(P.derivs.get(d, k) == Vec3{}) << "grain " << id << " keeps Gear derivative "
                                                << static_cast<int>(d) << " of its old motion";
    const hf::WallContacts& W = e.wall_contacts;
    for (std::size_t c = 0; c < W.size(); ++c)
      if (W.grain[c] == k) {
        EXPECT_EQ(W.touching[c], 0) << "grain " << id << " wall " << W.wall[c];
        EXPECT_TRUE(W.zeta[c] == Vec3{}) << "grain " << id << " wall spring kept";
      }
  }
  const hf::NeighborList& nl = e.neighbors;
  for (std::size_t p = 0; p < nl.pairs.size(); ++p)
    if (moved[nl.pairs[p].i] || moved[nl.pairs[p].j]) {
      EXPECT_EQ(nl.touching[p], 0) << "pair " << P.id[nl.pairs[p].i] << "-" << P.id[nl.pairs[p].j];
      EXPECT_TRUE(nl.zeta[p] == Vec3{}) << "pair spring kept across the reinsertion";
    }
}

// Grain count conserved, ids still 0..N-1.
void expect_ids_intact(const hf::ParticleArrays& P, std::size_t n) {
  ASSERT_EQ(P.size(), n);
  std::vector<std::uint32_t> ids = P.id;
  std::sort(ids.begin(), ids.end());
  for (std::size_t k = 0; k < n; ++k) ASSERT_EQ(ids[k], k) << "grain ids no longer 0..N-1";
}

// Hopper scene for the teleport tests: opened after the first step, a reinsertion check after
// every step, so the test can move grains below the orifice and see them put back at once.
std::string every_step_scene(double angle, const std::string& height, int grains, int seed = 3,
                             const std::string& reinsertion = "surface") {
  std::ostringstream o;
  o << "[scene]\nseed = " << seed << "\ndt = 2e-6\nduration = 1\nthreads = 1\n"
    << "[[material]]\nname = \"paper\"\n"
    << "[hopper]\nangle = " << angle << "\norifice = \"8R\"\nheight = " << height
    << "\ngrains = " << grains << "\nradius = 0.005\nradius_spread = 0.05\n"
    << "lattice_spacing = \"2.4R\"\nopening_time = 2e-6\nreinsertion_interval = 2e-6\n"
    << "clog_time = 1\non_clog = \"continue\"\nreinsertion = \"" << reinsertion << "\"\n";
  return o.str();
}

// "surface" reinsertion: every reinserted grain rests on a grain below it (touching to within
// the placement's clearance of 1e-6 r, so 2e-6 r here), the drop's first contact.
void expect_resting_on_material(const hf::Engine& e, const std::vector<std::uint32_t>& ids) {
  const hf::ParticleArrays& P = e.particles;
  const auto idx = P.index_of_ids();
  for (auto id : ids) {
    const std::size_t k = idx[id];
    const double r = P.radius[k];
    double best = 1e9;  // smallest gap to a grain whose centre is lower
    for (std::size_t m = 0; m < P.size(); ++m)
      if (m != k && P.pos[m].z < P.pos[k].z)
        best = std::min(best, hf::norm(P.pos[m] - P.pos[k]) - P.radius[m] - r);
    EXPECT_GE(best, 0.0) << "grain " << id;
    EXPECT_LE(best, 2e-6 * r) << "grain " << id << " does not rest on the material: nearest "
                              << best << " m below";
  }
}

// Moves the `count` lowest grains (so the top of the material stays where it is) far below the
// orifice, one above the other, overlapping nothing: the next reinsertion check must put them back.
std::vector<std::uint32_t> drop_below_orifice(hf::Engine& e, double z_o, std::size_t count) {
  hf::ParticleArrays& P = e.particles;
  std::vector<std::size_t> order(P.size());
  for (std::size_t k = 0; k < order.size(); ++k) order[k] = k;
  std::sort(order.begin(), order.end(), [&](auto a, auto b) { return P.pos[a].z < P.pos[b].z; });
  std::vector<std::uint32_t> ids;
  for (std::size_t j = 0; j < count; ++j) {
    const std::size_t k = order[j];
    P.pos[k] = {0, 0, z_o - 0.05 - 0.012 * static_cast<double>(j)};
    ids.push_back(P.id[k]);
  }
  return ids;
}

}  // namespace

// =============================================================================================
// Config: bad scene files are refused with the key, the value and the reason.

namespace {

struct BadScene {
  std::string what, toml;
  std::vector<std::string> must_say;  // substrings of the message
};

const std::string kGoodHopper = R"(
[scene]
dt = 2e-6
duration = 0.01
[[material]]
name = "paper"
mu_s = 0.8
mu_d = 0.6
[hopper]
angle = 60
orifice = "8R"
height = 0.1
grains = 50
)";

std::vector<BadScene> bad_scenes() {
  return {
      {"unknown key",
       replace(kGoodHopper, "duration = 0.01", "duration = 0.01\ncolour = 3"),
       {"scene.colour", "= 3", "unknown key"}},
      {"unknown table", kGoodHopper + "[hoper]\nangle = 60\n", {"'hoper'", "unknown key"}},
      {"negative dt",
       replace(kGoodHopper, "dt = 2e-6", "dt = -1e-6"),
       {"scene.dt", "= -1e-06 (line", "must be > 0"}},
      {"dt of the wrong type",
       replace(kGoodHopper, "dt = 2e-6", "dt = \"fast\""),
       {"scene.dt", "\"fast\"", "must be a number"}},
      {"mu_d > mu_s",
       replace(kGoodHopper, "mu_d = 0.6", "mu_d = 0.9"),
       {"material[0].mu_d", "= 0.9 (line", "must not exceed static friction"}},
      {"k_t of zero, even without static friction",
       replace(kGoodHopper, "mu_s = 0.8\nmu_d = 0.6", "mu_s = 0\nmu_d = 0\nk_t = 0"),
       {"material[0].k_t", "must be > 0"}},
      {"orifice smaller than a grain",
       replace(kGoodHopper, "orifice = \"8R\"", "orifice = \"1R\""),
       {"hopper.orifice", "\"1R\"", "wider than the largest grain"}},
      {"angle 95",
       replace(kGoodHopper, "angle = 60", "angle = 95"),
       {"hopper.angle", "95", "(0, 90)"}},
      {"unknown material",
       kGoodHopper + "material = \"steel\"\n",
       {"hopper.material", "\"steel\"", "no [[material]] has this name"}},
      {"TOML syntax error",
       replace(kGoodHopper, "grains = 50", "grains = = 50"),
       {"TOML syntax error", "line"}},
      {"missing [scene]", replace(kGoodHopper, "[scene]", "[physics]"), {"scene", "missing"}},
      {"integer key given a float beyond any integer (a fuzz finding)",
       replace(kGoodHopper, "dt = 2e-6", "dt = 2e-6\nseed = 5.5e110"),
       {"scene.seed", "must be an integer"}},
  };
}

}  // namespace

// The scene parser's tables (config.cpp, scene_tables()) against README's key tables: every
// documented key is parsed and every parsed key documented. README's "Scene files" section
// names a table at the start of a heading or paragraph ("### `[scene]`", "`[[cone]]` — ...")
// and lists its keys in the first column of the next table whose header starts "| key |".
std::map<std::string, std::set<std::string>> readme_scene_keys() {
  std::ifstream in(std::string(HOPPERFLOW_SOURCE_DIR) + "/README.md");
  EXPECT_TRUE(in.good()) << "README.md not found";
  std::map<std::string, std::set<std::string>> keys;
  std::string line, table;
  bool in_section = false, in_keys = false, paragraph_start = true;
  while (std::getline(in, line)) {
    if (line.rfind("## ", 0) == 0) in_section = line == "## Scene files";
    if (!in_section) continue;
    std::string rest = line.rfind("### ", 0) == 0 ? line.substr(4) : line;
    if ((paragraph_start || line.rfind("### ", 0) == 0) && rest.rfind("`[", 0) == 0) {
      std::string name;
      for (char c : rest.substr(1))
        if (c == '[')
          continue;
        else if (c == ']')
          break;
        else
          name += c;
      table = name;
    }
    if (line.rfind("| key |", 0) == 0) {
      in_keys = !table.empty();
    } else if (line.rfind("|", 0) == 0) {
      if (in_keys && line.rfind("|---", 0) != 0) {
        const std::string first = line.substr(1, line.find('|', 1) - 1);
        for (std::size_t a = first.find('`'); a != std::string::npos; a = first.find('`', a + 1)) {
          const std::size_t b = first.find('`', a + 1);
          if (b == std::string::npos) break;
          keys[table].insert(first.substr(a + 1, b - a - 1));
          a = b;
        }
      }
    } else {
      in_keys = false;
    }
    paragraph_start = line.empty() || line.rfind("#", 0) == 0;
  }
  return keys;
}

TEST(ConfigTables, ReadmeDocumentsExactlyTheParsedKeys) {
  const auto documented = readme_scene_keys();
  std::set<std::string> tables;
  for (const hf::TableReader& t : hf::scene_tables()) {
    tables.insert(t.name);
    SCOPED_TRACE("table " + t.name);
    ASSERT_TRUE(documented.count(t.name)) << "README has no key table for [" << t.name << "]";
    const std::set<std::string> parsed(t.keys.begin(), t.keys.end());
    for (const std::string& k : parsed)
      EXPECT_TRUE(documented.at(t.name).count(k)) << "parsed but not documented: " << k;
    for (const std::string& k : documented.at(t.name))
      EXPECT_TRUE(parsed.count(k)) << "documented but not parsed: " << k;
  }
  for (const auto& [name, ks] : documented)
    EXPECT_TRUE(tables.count(name)) << "README documents [" << name << "], which nothing parses";
  EXPECT_GE(documented.size(), 10u);
}

// Every declared key is really read by its table's reader: each in turn, given a value of no
// key's type (an inline table) inside an otherwise valid table, must be refused by name with a
// type error, never as an unknown key (which is what a declared key no reader reads would get).
TEST(ConfigTables, EveryDeclaredKeyIsReadByItsReader) {
  const std::map<std::string, std::string> minimal = {
      {"material", "name = \"m\"\n"},
      {"scene", "dt = 1e-6\nduration = 0.001\n"},
      {"particle", "position = [0, 0, 0]\nradius = 0.005\n"},
      {"packing", "file = \"grains.csv\"\n"},
      {"lattice", "count = 8\nbox_min = [0, 0, 0]\nbox_max = [1, 1, 1]\n"},
      {"hopper", "orifice = \"8R\"\nheight = 0.3\ngrains = 100\n"},
  };
  int checked = 0;
  for (const hf::TableReader& t : hf::scene_tables()) {
    for (const std::string& k : t.keys) {
      // the table's minimal body without k, then k with the wrong type
      std::string body, rest = minimal.count(t.name) ? minimal.at(t.name) : "";
      std::istringstream lines(rest);
      for (std::string l; std::getline(lines, l);)
        if (l.rfind(k + " =", 0) != 0) body += l + "\n";
      body += k + " = { wrong = 1 }\n";
      const std::string head = t.array ? "[[" + t.name + "]]\n" : "[" + t.name + "]\n";
      std::string scene = head + body;
      if (t.name != "scene") scene += "[scene]\ndt = 1e-6\nduration = 0.001\n";
      if (t.name != "particle") scene += "[[particle]]\nposition = [0, 0, 0]\nradius = 0.005\n";
      const std::string where = "'" + t.name + (t.array ? "[0]." : ".") + k + "'";
      SCOPED_TRACE(scene);
      try {
        hf::parse_scene(scene, "key.toml");
        ADD_FAILURE() << "accepted " << where << " = { wrong = 1 }";
      } catch (const hf::ConfigError& e) {
        const std::string m = e.what();
        EXPECT_NE(m.find(where), std::string::npos) << m;
        EXPECT_EQ(m.find("unknown key"), std::string::npos) << m;
      }
      ++checked;
    }
  }
  EXPECT_GE(checked, 70);
}

// Every ready scene of profiles/ parses, and its readers read only declared keys (a reader that
// reads an undeclared key throws std::logic_error).
TEST(ConfigTables, EveryProfileParses) {
  int n = 0;
  for (const auto& e :
       fs::recursive_directory_iterator(std::string(HOPPERFLOW_SOURCE_DIR) + "/profiles")) {
    if (e.path().extension() != ".toml") continue;
    SCOPED_TRACE(e.path().string());
    EXPECT_NO_THROW(hf::load_scene(e.path().string()));
    ++n;
  }
  EXPECT_GE(n, 15);
}

TEST(ConfigParse, GoodSceneParsesAndRoundTrips) {
  const hf::SceneSpec s = hf::parse_scene(kGoodHopper, "good.toml");
  ASSERT_TRUE(s.hopper);
  EXPECT_DOUBLE_EQ(s.hopper->orifice, 8 * 0.005);
  EXPECT_EQ(s.hopper->grains, 50u);
  // The scene as written into the run directory loads back to the same scene.
  const std::string t = hf::scene_to_toml(s);
  EXPECT_EQ(hf::scene_to_toml(hf::parse_scene(t, "again.toml")), t);
}

TEST(ConfigParse, BadScenesThrowConfigErrorNamingKeyValueAndReason) {
  for (const BadScene& b : bad_scenes()) {
    SCOPED_TRACE(b.what);
    try {
      hf::parse_scene(b.toml, "bad.toml");
      ADD_FAILURE() << "accepted: " << b.what;
    } catch (const hf::ConfigError& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find("bad.toml"), std::string::npos) << "message does not name the file: " << m;
      for (const auto& s : b.must_say)
        EXPECT_NE(m.find(s), std::string::npos) << "message lacks '" << s << "': " << m;
    } catch (const std::exception& e) {
      ADD_FAILURE() << "wrong exception type for " << b.what << ": " << e.what();
    }
  }
}

TEST(ConfigParse, LatticeThatDoesNotFitIsGeometryErrorAtBuild) {
  // Valid keys, but 2000 grains at 2.4R do not fit in a 10 cm hopper: found when the grains are
  // placed (before the run directory is made).
  const hf::SceneSpec s = hf::parse_scene(replace(kGoodHopper, "grains = 50",
                                                  "grains = 2000\n"
                                                  "lattice_spacing = "
                                                  "\"2.4R\""),
                                          "tall.toml");
  hf::Engine e;
  hf::build_structure(s, e);
  try {
    hf::add_scene_grains(s, e);
    FAIL() << "2000 grains fitted into a 0.1 m hopper";
  } catch (const hf::GeometryError& g) {
    const std::string m = g.what();
    EXPECT_NE(m.find("does not fit"), std::string::npos) << m;
    EXPECT_NE(m.find("2000"), std::string::npos) << m;
    EXPECT_NE(m.find("hopper.height"), std::string::npos) << m;
  }
}

TEST(ConfigCli, BadScenesExitTwoBeforeCreatingAnything) {
  std::vector<BadScene> cases = bad_scenes();
  cases.push_back({"lattice does not fit",
                   replace(kGoodHopper, "grains = 50", "grains = 2000\nlattice_spacing = \"2.4R\""),
                   {"does not fit", "hopper.height"}});
  for (std::size_t n = 0; n < cases.size(); ++n) {
    const BadScene& b = cases[n];
    SCOPED_TRACE(b.what);
    const std::string tag = std::to_string(n);
    const fs::path scene = write_file(base_dir() / "bad" / (tag + ".toml"), b.toml);
    const fs::path out = fresh("bad_out_" + tag);
    const Exit x = cli({"run", scene.string(), "--out", out.string(), "-q"});
    EXPECT_TRUE(x.exited && x.code == 2) << x;
    EXPECT_EQ(x.err.rfind("error: ", 0), 0u) << x.err;
    for (const auto& s : b.must_say)
      EXPECT_NE(x.err.find(s), std::string::npos) << "stderr lacks '" << s << "': " << x.err;
    EXPECT_FALSE(fs::exists(out)) << "the --out directory was created for a refused scene";
  }
}

TEST(ConfigCli, ExistingRunIsRefusedAndLeftByteIdentical) {
  const fs::path scene = write_file(base_dir() / "box.toml", kBoxScene);
  const fs::path out = fresh("existing");
  const Exit first = cli({"run", scene.string(), "--out", out.string(), "-q"});
  ASSERT_TRUE(first.exited && first.code == 0) << first;
  const auto before = tree(out);
  ASSERT_TRUE(before.count("checkpoint.h5") && before.count("scene.toml") &&
              before.count("diagnostics.csv"));
  ASSERT_GT(hf::list_snapshots(out.string()).size(), 2u);

  // The same good scene again, a bad scene, and a scene whose lattice does not fit: all refused.
  const fs::path bad =
      write_file(base_dir() / "box_bad.toml", replace(kBoxScene, "dt = 1e-6", "dt = -1e-6"));
  const fs::path nofit =
      write_file(base_dir() / "box_nofit.toml", replace(kBoxScene, "count = 27", "count = 5000"));
  for (const fs::path& s : {scene, bad, nofit}) {
    SCOPED_TRACE(s.string());
    const Exit x = cli({"run", s.string(), "--out", out.string(), "-q"});
    EXPECT_TRUE(x.exited && x.code == 2) << x;
    EXPECT_EQ(x.err.rfind("error: ", 0), 0u) << x.err;
    if (s == scene) {
      EXPECT_NE(x.err.find("already holds a run"), std::string::npos) << x.err;
    }
    const auto after = tree(out);
    EXPECT_EQ(after.size(), before.size());
    for (const auto& [name, bytes] : before) {
      ASSERT_TRUE(after.count(name)) << name << " disappeared";
      EXPECT_TRUE(after.at(name) == bytes) << name << " was changed";
    }
  }
}

TEST(ConfigCli, MissingSceneFileOrCheckpointIsExitTwo) {
  const fs::path out = fresh("missing_out");
  const Exit x = cli({"run", (base_dir() / "no_such.toml").string(), "--out", out.string()});
  EXPECT_TRUE(x.exited && x.code == 2) << x;
  EXPECT_NE(x.err.find("no_such.toml"), std::string::npos) << x.err;
  EXPECT_FALSE(fs::exists(out));

  const fs::path empty = fresh("empty_dir");
  fs::create_directories(empty);
  const Exit y = cli({"run", "--resume", empty.string()});
  EXPECT_TRUE(y.exited && y.code == 2) << y;
  EXPECT_NE(y.err.find("no checkpoint.h5"), std::string::npos) << y.err;
  EXPECT_TRUE(fs::is_empty(empty)) << "resume of an empty directory wrote into it";
}

// =============================================================================================
// Run: resume, signals, crashes.

// The reference scene must actually exercise what the resume tests claim: the orifice opens and
// grains are reinserted both before and after the half-way point.
TEST(RunResume, ReferenceRunHasReinsertionsOnBothSidesOfTheSplit) {
  const fs::path& a = straight_run();
  const auto rows = read_csv(a / "discharge.csv");
  ASSERT_GT(rows.size(), 2u);
  EXPECT_EQ(rows[0], (std::vector<std::string>{"time", "reinserted", "in_hopper"}));
  long before = 0, after = 0;
  for (std::size_t k = 1; k < rows.size(); ++k)
    (std::stod(rows[k][0]) <= kHopperT / 2 ? before : after) += std::stol(rows[k][1]);
  EXPECT_GT(before, 0) << "no reinsertion before T/2: retune kHopperScene";
  EXPECT_GT(after, 0) << "no reinsertion after T/2: retune kHopperScene";
  EXPECT_NE(slurp(a / "log.txt").find("orifice opened"), std::string::npos);
  EXPECT_EQ(checkpoint_step(a), kHopperSteps);
  // run.json names the build that wrote it, as `hopperflow --version` does.
  EXPECT_NE(
      slurp(a / "run.json").find(std::string("\"hopperflow_build\": \"") + hf::build_id() + "\""),
      std::string::npos);
}

// `run SCENE --out DIR --until T -q`.
static Exit run_until(const fs::path& scene, const fs::path& out, double t) {
  return cli({"run", scene.string(), "--out", out.string(), "-q", "--until", std::to_string(t)});
}

TEST(RunResume, UntilHalfThenResumeIsBitIdentical) {
  const fs::path& a = straight_run();
  const fs::path b = fresh("until_half");
  const Exit h = run_until(hopper_scene_file(), b, kHopperT / 2);
  ASSERT_TRUE(h.exited && h.code == 0) << h;
  ASSERT_EQ(checkpoint_step(b), kHopperSteps / 2);
  const Exit r = cli({"run", "--resume", b.string(), "--until", std::to_string(kHopperT), "-q"});
  ASSERT_TRUE(r.exited && r.code == 0) << r;
  expect_runs_identical(a, b);
}

// Two engines on one run directory interleave their rows (a restarted workflow whose old job
// still ran did that). While another process holds the directory's lock (here this test, in the
// child's place), a resume, a seal and a new run into it are refused with the holder's pid and
// change nothing; once the lock is released the resume goes on to the straight run's bits.
TEST(RunResume, LockedRunDirectoryIsRefusedUntilItsHolderEnds) {
  const fs::path& a = straight_run();
  const fs::path b = fresh("locked");
  ASSERT_EQ(run_until(hopper_scene_file(), b, kHopperT / 2).code, 0);
  const auto before = tree(b);
  const std::string holder = "pid " + std::to_string(::getpid());
  {
    const hf::durable::DirLock held(b.string());
    // In one process, a second lock on the directory is refused too (flock per open file).
    EXPECT_THROW(hf::durable::DirLock{b.string()}, hf::durable::DirBusy);
    const Exit r = cli({"run", "--resume", b.string(), "--until", std::to_string(kHopperT), "-q"});
    EXPECT_TRUE(r.exited && r.code == 2) << r;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;  // one line
    for (const std::string& s :
         {std::string("in use by another hopperflow"), holder, std::string("nothing was changed")})
      EXPECT_NE(r.err.find(s), std::string::npos) << "stderr lacks '" << s << "': " << r.err;
    EXPECT_EQ(cli({"seal", b.string()}).code, 2);
    EXPECT_TRUE(tree(b) == before) << "a refused command changed the run directory";

    const fs::path c = fresh("locked_new");
    fs::create_directories(c);
    const hf::durable::DirLock held_new(c.string());
    const Exit n = cli({"run", hopper_scene_file().string(), "--out", c.string(), "-q"});
    EXPECT_TRUE(n.exited && n.code == 2) << n;
    EXPECT_NE(n.err.find(holder), std::string::npos) << n.err;
    for (const auto& e : fs::directory_iterator(c))
      EXPECT_EQ(e.path().filename(), "run.lock") << "a refused new run wrote into the directory";
  }
  const Exit r = cli({"run", "--resume", b.string(), "--until", std::to_string(kHopperT), "-q"});
  ASSERT_TRUE(r.exited && r.code == 0) << r;
  expect_runs_identical(a, b);
  EXPECT_NE(slurp(b / "run.lock").find("--resume"), std::string::npos)
      << "run.lock does not name the command that last held it";
}

// A branch with the same dt and integrator is a resume in another directory: its snapshots,
// diagnostics and discharge record are those of the straight run. A branch with another dt and
// integrator starts from the same state with its step counts rescaled, and the source's rows.
TEST(RunBranch, SameSettingsReproduceTheStraightRunAndOtherSettingsRescale) {
  const fs::path& a = straight_run();
  const fs::path b = fresh("branch_src");
  const Exit h = run_until(hopper_scene_file(), b, kHopperT / 2);
  ASSERT_TRUE(h.exited && h.code == 0) << h;
  const fs::path c = fresh("branch_same");
  const Exit x = cli({"run", "--branch", b.string(), "--out", c.string(), "--until",
                      std::to_string(kHopperT), "-q"});
  ASSERT_TRUE(x.exited && x.code == 0) << x;
  const auto snaps = hf::list_snapshots(c.string());
  ASSERT_GE(snaps.size(), 3u);
  for (const std::string& s : snaps)
    expect_same_snapshot((a / "snapshots" / fs::path(s).filename()).string(), s);
  expect_same_text(a / "diagnostics.csv", c / "diagnostics.csv");
  expect_same_text(a / "discharge.csv", c / "discharge.csv");

  const fs::path d = fresh("branch_implicit");
  const Exit y =
      cli({"run", "--branch", b.string(), "--out", d.string(), "--dt", "1e-6", "--integrator",
           "implicit_damping", "--until", std::to_string(kHopperT), "-q"});
  ASSERT_TRUE(y.exited && y.code == 0) << y;
  EXPECT_EQ(checkpoint_step(d), 2 * kHopperSteps);  // the scene's dt is 2e-6 s
  const std::string src = slurp(b / "diagnostics.csv"), got = slurp(d / "diagnostics.csv");
  EXPECT_EQ(got.compare(0, src.size(), src), 0) << "the branch lost the source's rows";
  EXPECT_GT(got.size(), src.size());
  EXPECT_NE(slurp(d / "scene.toml").find("integrator = \"implicit_damping\""), std::string::npos);

  // A dt the checkpoint's time is not a whole number of, and options without --branch: exit 2.
  const fs::path e = fresh("branch_bad_dt");
  const Exit z = cli({"run", "--branch", b.string(), "--out", e.string(), "--dt", "7e-6", "-q"});
  EXPECT_TRUE(z.exited && z.code == 2) << z;
  EXPECT_NE(z.err.find("whole number of steps"), std::string::npos) << z.err;
  EXPECT_FALSE(fs::exists(e / "checkpoint.h5"));
  const Exit w = cli({"run", hopper_scene_file().string(), "--out", e.string(), "--dt", "1e-6"});
  EXPECT_TRUE(w.exited && w.code == 2) << w;
}

// The time step against the integrator's predicted limit: beyond it the run is refused before
// anything is written, naming the key, the limit and the way out; allow_unstable_dt runs it;
// between the safe step and the limit a warning.
TEST(RunTimeStep, BeyondLimitRefusedUnlessAllowedAndWarnedAboveSafe) {
  const fs::path beyond =
      write_file(base_dir() / "dt_beyond.toml", replace(kGoodHopper, "dt = 2e-6", "dt = 5e-6"));
  const fs::path out = fresh("dt_beyond");
  const Exit x = cli({"run", beyond.string(), "--out", out.string(), "-q"});
  EXPECT_TRUE(x.exited && x.code == 2) << x;
  for (const char* s : {"[scene] dt = 5e-06 s", "stability limit", "gear", "normal damping",
                        "implicit_damping", "allow_unstable_dt"})
    EXPECT_NE(x.err.find(s), std::string::npos) << "stderr lacks '" << s << "': " << x.err;
  EXPECT_FALSE(fs::exists(out));

  const fs::path allowed =
      write_file(base_dir() / "dt_allowed.toml",
                 replace(kGoodHopper, "dt = 2e-6", "dt = 5e-6\nallow_unstable_dt = true"));
  const Exit y = cli({"run", allowed.string(), "--out", fresh("dt_allowed").string(), "-q"});
  EXPECT_TRUE(y.exited && (y.code == 0 || y.code == 3)) << y;
  EXPECT_EQ(y.err.find("stability limit"), std::string::npos) << y.err;

  // 2e-6 s with Gear: above its safe step (1.9e-6 s for the paper's grains), below the limit.
  const fs::path warn = write_file(base_dir() / "dt_warn.toml", kGoodHopper);
  const Exit z = cli({"run", warn.string(), "--out", fresh("dt_warn").string(), "-q"});
  EXPECT_TRUE(z.exited && z.code == 0) << z;
  EXPECT_NE(z.err.find("warning: [scene] dt = 2e-06 s: above the safe step"), std::string::npos)
      << z.err;
  // The implicit damping at the same step: no warning.
  const fs::path quiet =
      write_file(base_dir() / "dt_implicit.toml",
                 replace(kGoodHopper, "dt = 2e-6", "dt = 2e-6\nintegrator = \"implicit_damping\""));
  const Exit q = cli({"run", quiet.string(), "--out", fresh("dt_implicit").string(), "-q"});
  EXPECT_TRUE(q.exited && q.code == 0) << q;
  EXPECT_EQ(q.err.find("warning"), std::string::npos) << q.err;
}

TEST(ConfigParse, PresetsSetIntegratorAndStepAndKeysOverrideThem) {
  const auto with = [](const std::string& extra) {
    return hf::parse_scene(replace(kGoodHopper, "dt = 2e-6\n", extra), "preset.toml");
  };
  const hf::SceneSpec paper = with("preset = \"paper\"\n");
  EXPECT_EQ(paper.engine.integrator, hf::Integrator::kGear);
  EXPECT_EQ(paper.engine.dt, 1e-6);
  const hf::SceneSpec fast = with("preset = \"fast\"\n");
  EXPECT_EQ(fast.engine.integrator, hf::Integrator::kImplicitDamping);
  EXPECT_EQ(fast.engine.dt, hf::kFastPresetDt);
  const hf::SceneSpec over = with("preset = \"fast\"\ndt = 5e-6\n");
  EXPECT_EQ(over.engine.integrator, hf::Integrator::kImplicitDamping);
  EXPECT_EQ(over.engine.dt, 5e-6);
  // The resolved scene round-trips.
  const hf::SceneSpec again = hf::parse_scene(hf::scene_to_toml(fast), "again.toml");
  EXPECT_EQ(again.engine.integrator, fast.engine.integrator);
  EXPECT_EQ(again.engine.dt, fast.engine.dt);
  EXPECT_THROW(with("preset = \"fastest\"\n"), hf::ConfigError);
}

// The implicit damping resumes to the bit too (its damping blocks are rebuilt each step; the
// checkpoint holds everything else): the same scene at the same dt, straight and split.
TEST(RunResume, ImplicitDampingUntilHalfThenResumeIsBitIdentical) {
  const std::string scene =
      replace(kHopperScene, "dt = 2e-6", "dt = 2e-6\nintegrator = \"implicit_damping\"");
  const fs::path file = write_file(base_dir() / "hopper_implicit.toml", scene);
  const fs::path a = fresh("implicit_straight"), b = fresh("implicit_half");
  const Exit x = cli({"run", file.string(), "--out", a.string(), "-q"});
  ASSERT_TRUE(x.exited && x.code == 0) << x;
  const Exit h = cli(
      {"run", file.string(), "--out", b.string(), "-q", "--until", std::to_string(kHopperT / 2)});
  ASSERT_TRUE(h.exited && h.code == 0) << h;
  const Exit r = cli({"run", "--resume", b.string(), "--until", std::to_string(kHopperT), "-q"});
  ASSERT_TRUE(r.exited && r.code == 0) << r;
  expect_runs_identical(a, b);
}

namespace {
// Interrupts a run with `sig` once it has written a few snapshots, then resumes it.
void interrupt_and_resume(int sig, const std::string& name) {
  const fs::path& a = straight_run();
  const fs::path b = fresh(name);
  const fs::path err = base_dir() / (name + "_stderr.txt");
  const pid_t pid = start({"run", hopper_scene_file().string(), "--out", b.string(), "-q"}, err);
  Exit x;
  bool done = false;
  const auto t0 = std::chrono::steady_clock::now();
  while (!(done = poll_exit(pid, err, &x)) && hf::list_snapshots(b.string()).size() < 4 &&
         std::chrono::steady_clock::now() - t0 < std::chrono::seconds(120))
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  ASSERT_FALSE(done) << "the run ended before it could be interrupted: " << x;
  ::kill(pid, sig);
  x = finish(pid, err);
  ASSERT_TRUE(x.exited && x.code == 130) << x;
  ASSERT_TRUE(exists_nonempty(b / "checkpoint.h5"));
  EXPECT_NE(slurp(b / "log.txt").find("interrupted (signal " + std::to_string(sig)),
            std::string::npos);
  const std::int64_t at = checkpoint_step(b);
  EXPECT_GT(at, 0);
  EXPECT_LT(at, kHopperSteps);
  EXPECT_FALSE(fs::exists(b / "summary.json")) << "an interrupted run wrote its summary";
  const Exit r = cli({"run", "--resume", b.string(), "-q"});
  ASSERT_TRUE(r.exited && r.code == 0) << r;
  expect_runs_identical(a, b);
}
}  // namespace

// Negative control: the comparison above is sharp enough to see a resume that loses the contact
// springs (friction histories) of the checkpoint.
TEST(RunResume, ComparisonCatchesAResumeThatLosesContactSprings) {
  const fs::path& a = straight_run();
  const fs::path b = fresh("lost_springs");
  const Exit h = run_until(hopper_scene_file(), b, kHopperT / 2);
  ASSERT_TRUE(h.exited && h.code == 0) << h;
  {
    const hf::SceneSpec s = hf::load_scene((b / "scene.toml").string());
    hf::Engine e;
    hf::build_structure(s, e);
    auto hc = hf::make_hopper_controller(s, e);
    hf::RunCounters c;
    const std::string path = (b / "checkpoint.h5").string();
    hf::read_checkpoint(path, e, &*hc, c);
    std::size_t springs = 0;
    for (Vec3& z : e.neighbors.zeta) {
      springs += !(z == Vec3{});
      z = Vec3{};
    }
    ASSERT_GT(springs, 10u) << "no contact springs to lose: friction is not exercised";
    ::unsetenv("HOPPERFLOW_TEST_CRASH_IN_CHECKPOINT");
    hf::write_checkpoint(path, e, &*hc, c);
  }
  const Exit r = cli({"run", "--resume", b.string(), "--until", std::to_string(kHopperT), "-q"});
  ASSERT_TRUE(r.exited && r.code == 0) << r;
  testing::TestPartResultArray failures;
  {
    testing::ScopedFakeTestPartResultReporter catcher(
        testing::ScopedFakeTestPartResultReporter::INTERCEPT_ONLY_CURRENT_THREAD, &failures);
    expect_runs_identical(a, b);
  }
  bool positions = false;
  for (int k = 0; k < failures.size(); ++k)
    positions |= std::string(failures.GetTestPartResult(k).message()).find("positions differ") !=
                 std::string::npos;
  EXPECT_TRUE(positions) << "a resume without contact springs went unnoticed (" << failures.size()
                         << " differences reported)";
}

TEST(RunResume, SigintWritesCheckpointExits130AndResumesBitIdentical) {
  interrupt_and_resume(SIGINT, "sigint");
}

TEST(RunResume, SigtermWritesCheckpointExits130AndResumesBitIdentical) {
  interrupt_and_resume(SIGTERM, "sigterm");
}

TEST(RunCrash, DeathDuringCheckpointWriteLosesNothing) {
  const fs::path& a = straight_run();
  const fs::path b = fresh("crash");
  const std::int64_t crash_step = 2 * kCheckpointSteps;  // the second periodic checkpoint
  const Exit x = cli({"run", hopper_scene_file().string(), "--out", b.string(), "-q"},
                     {"HOPPERFLOW_TEST_CRASH_IN_CHECKPOINT=" + std::to_string(crash_step)});
  ASSERT_TRUE(x.exited && x.code == 99) << x;
  // The crash left a half-written temporary file; the previous checkpoint is whole.
  EXPECT_TRUE(fs::exists(b / "checkpoint.h5.tmp")) << "the fault injection did not fire mid-write";
  ASSERT_EQ(checkpoint_step(b), kCheckpointSteps);
  // Every snapshot written before the crash reads back and equals the uninterrupted run's.
  const auto snaps = hf::list_snapshots(b.string());
  ASSERT_EQ(snaps.size(), static_cast<std::size_t>(crash_step / 2500 + 1));  // 0, 5 ms, ...
  for (const auto& f : snaps) expect_same_snapshot((a / "snapshots" / fs::path(f).filename()), f);
  // Resume ignores the temporary file and reaches the same final state.
  const Exit r = cli({"run", "--resume", b.string(), "-q"});
  ASSERT_TRUE(r.exited && r.code == 0) << r;
  EXPECT_FALSE(fs::exists(b / "checkpoint.h5.tmp")) << "stale temporary checkpoint left behind";
  expect_runs_identical(a, b);
}

TEST(RunCrash, Kill9AtRandomMomentsLeavesReadableFilesAndResumes) {
  const fs::path& a = straight_run();
  const fs::path b = fresh("kill9");
  std::random_device rd;
  const unsigned seed = rd();
  std::mt19937 rng(seed);
  SCOPED_TRACE("random seed " + std::to_string(seed));
  std::uniform_int_distribution<int> delay_ms(0, 900);
  const fs::path err = base_dir() / "kill9_stderr.txt";
  bool finished = false;
  for (int round = 0; round < 4 && !finished; ++round) {
    const bool first = round == 0;
    const pid_t pid =
        first ? start({"run", hopper_scene_file().string(), "--out", b.string(), "-q"}, err)
              : start({"run", "--resume", b.string(), "-q"}, err);
    Exit x;
    bool reaped = false;
    if (first) {  // a run killed before its first checkpoint cannot be resumed: wait for it
      const auto t0 = std::chrono::steady_clock::now();
      while (!fs::exists(b / "checkpoint.h5") && !(reaped = poll_exit(pid, err, &x)) &&
             std::chrono::steady_clock::now() - t0 < std::chrono::seconds(60))
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    const int ms = delay_ms(rng);
    SCOPED_TRACE("round " + std::to_string(round) + ", kill after " + std::to_string(ms) + " ms");
    if (!reaped) {
      std::this_thread::sleep_for(std::chrono::milliseconds(ms));
      ::kill(pid, SIGKILL);
      x = finish(pid, err);
    }
    if (x.exited) {
      ASSERT_EQ(x.code, 0) << x;
      finished = true;
    } else {
      ASSERT_EQ(x.sig, SIGKILL) << x;
    }
    // Whatever instant it died at, every file it left is whole.
    expect_snapshots_readable(b);
    ASSERT_TRUE(exists_nonempty(b / "checkpoint.h5"));
    EXPECT_NO_THROW(checkpoint_step(b));
  }
  if (!finished) {
    const Exit r = cli({"run", "--resume", b.string(), "-q"});
    ASSERT_TRUE(r.exited && r.code == 0) << r;
  }
  expect_runs_identical(a, b);
}

// =============================================================================================
// Export

TEST(SnapshotStorage, CompressedChecksummedAndSinglePrecisionRoundTrip) {
  // 2000 grains of a flowing-like state: positions in a 0.1 m box, speeds ~1 m/s.
  hf::Snapshot s;
  s.time = 1.25;
  s.step = 125000;
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1, 1);
  for (std::uint32_t k = 0; k < 2000; ++k) {
    s.id.push_back(k);
    s.radius.push_back(0.005 * (1 + 0.05 * u(rng)));
    s.position.push_back({0.1 * u(rng), 0.1 * u(rng), 0.2 + 0.1 * u(rng)});
    s.velocity.push_back({u(rng), u(rng), u(rng)});
    s.angular_velocity.push_back({100 * u(rng), 100 * u(rng), 100 * u(rng)});
  }
  const fs::path dir = fresh("snapshot_storage");
  fs::create_directories(dir);
  const std::string plain = (dir / "plain.h5").string(), packed = (dir / "packed.h5").string(),
                    single = (dir / "single.h5").string();
  hf::write_snapshot(plain, s, {false, 0});
  hf::write_snapshot(packed, s, {false, 9});
  hf::write_snapshot(single, s, {true, 4});
  // Double precision, compressed or not: the same bits back.
  for (const std::string& f : {plain, packed}) {
    const hf::Snapshot r = hf::read_snapshot(f);
    ASSERT_EQ(r.size(), s.size()) << f;
    EXPECT_EQ(first_diff(r.position, s.position), s.size()) << f;
    EXPECT_EQ(first_diff(r.velocity, s.velocity), s.size()) << f;
    EXPECT_EQ(first_diff(r.angular_velocity, s.angular_velocity), s.size()) << f;
    EXPECT_EQ(first_diff(r.radius, s.radius), s.size()) << f;
  }
  // Single: every value the nearest float.
  const hf::Snapshot r = hf::read_snapshot(single);
  for (std::size_t k = 0; k < s.size(); ++k) {
    EXPECT_EQ(r.position[k].x, static_cast<double>(static_cast<float>(s.position[k].x)));
    EXPECT_EQ(r.velocity[k].z, static_cast<double>(static_cast<float>(s.velocity[k].z)));
    EXPECT_EQ(r.radius[k], static_cast<double>(static_cast<float>(s.radius[k])));
  }
  // Sizes: the ids and the shuffled exponents compress; float32 halves the rest. (Random
  // mantissas are the worst case; a snapshot of the paper's hopper in discharge, 20000 grains,
  // measured 1.41 MB at level 4 against 1.68 MB plain, 0.84.)
  const double plain_b = static_cast<double>(fs::file_size(plain));
  EXPECT_LT(fs::file_size(packed), 0.95 * plain_b);
  EXPECT_LT(fs::file_size(single), 0.55 * plain_b);
  // A damaged byte inside the data is detected by the checksum (or the decompression), never
  // read as numbers: flip bytes at many offsets past the file's metadata.
  std::string bytes = slurp(packed);
  int detected = 0, tried = 0;
  for (std::size_t off = bytes.size() / 4; off < bytes.size() - 64; off += bytes.size() / 41) {
    std::string bad = bytes;
    bad[off] = static_cast<char>(bad[off] ^ 0x5a);
    const std::string f = (dir / "bad.h5").string();
    std::ofstream(f, std::ios::binary) << bad;
    ++tried;
    try {
      const hf::Snapshot b = hf::read_snapshot(f);
      // Read without error: then it must be the original (the flip hit unused padding).
      EXPECT_EQ(first_diff(b.position, s.position), s.size()) << "silently wrong at " << off;
      EXPECT_EQ(first_diff(b.velocity, s.velocity), s.size()) << "silently wrong at " << off;
    } catch (const hf::IoError&) {
      ++detected;
    }
  }
  EXPECT_GT(detected, tried / 2) << detected << " of " << tried;
}

TEST(RunExport, CsvHasHeaderAndEveryGrainOfEverySnapshotWithEqualValues) {
  const fs::path& a = straight_run();
  const fs::path csv = base_dir() / "export.csv";
  const Exit x = cli({"export", a.string(), "--csv", "--output", csv.string()});
  ASSERT_TRUE(x.exited && x.code == 0) << x;
  std::ifstream in(csv);
  std::string line;
  ASSERT_TRUE(std::getline(in, line));
  EXPECT_EQ(line, "t,id,x,y,z,vx,vy,vz,wx,wy,wz,r");
  const auto files = hf::list_snapshots(a.string());
  ASSERT_GT(files.size(), 5u);
  std::size_t rows = 0, mismatches = 0;
  for (const auto& f : files) {
    const hf::Snapshot s = hf::read_snapshot(f);
    for (std::size_t k = 0; k < s.size(); ++k) {
      ASSERT_TRUE(std::getline(in, line)) << "CSV ends early, in " << f << " row " << k;
      ++rows;
      std::vector<double> v;
      std::vector<std::string> cells;
      std::stringstream ss(line);
      std::string cell;
      while (std::getline(ss, cell, ',')) {
        cells.push_back(cell);
        v.push_back(std::strtod(cell.c_str(), nullptr));
      }
      ASSERT_EQ(v.size(), 12u) << line;
      const double want[12] = {s.time,
                               static_cast<double>(s.id[k]),
                               s.position[k].x,
                               s.position[k].y,
                               s.position[k].z,
                               s.velocity[k].x,
                               s.velocity[k].y,
                               s.velocity[k].z,
                               s.angular_velocity[k].x,
                               s.angular_velocity[k].y,
                               s.angular_velocity[k].z,
                               s.radius[k]};
      for (int c = 0; c < 12; ++c)
        if (v[c] != want[c] && mismatches++ < 5) {
          ADD_FAILURE() << f << " grain " << s.id[k] << " column " << c << ": CSV " << cells[c]
                        << " parses to " << v[c] << ", snapshot has "
                        << testing::PrintToString(want[c]) << " (line: " << line << ")";
        }
    }
  }
  EXPECT_EQ(mismatches, 0u) << "CSV values differ from the snapshot's";
  EXPECT_FALSE(std::getline(in, line)) << "extra CSV rows after the last snapshot: " << line;
  EXPECT_EQ(rows, files.size() * kHopperGrains);
}

// =============================================================================================
// Hopper: fill, opening, reinsertion, discharge record, clog.

TEST(HopperScene, LatticeFillInsideConeAboveOrificeAndOverlapFree) {
  for (double angle : {45.0, 60.0, 75.0}) {
    SCOPED_TRACE("angle " + std::to_string(angle));
    std::string toml = replace(kGoodHopper, "angle = 60", "angle = " + std::to_string(angle));
    toml = replace(toml, "grains = 50",
                   "grains = 400\nlattice_spacing = \"2.15R\"\nradius_spread = 0.05");
    toml = replace(toml, "height = 0.1", "height = 0.2");
    auto b = build(toml);
    const hf::ParticleArrays& P = b->e.particles;
    ASSERT_EQ(P.size(), 400u);
    const hf::ConeWall& cone = hopper_cone(b->e);
    const double z_o = cone.z_orifice();
    EXPECT_DOUBLE_EQ(z_o, b->hc->z_orifice());
    ASSERT_EQ(b->e.walls.planes.size(), 1u);
    EXPECT_TRUE(b->e.walls.planes[0].enabled) << "the orifice must start plugged";
    EXPECT_DOUBLE_EQ(b->e.walls.planes[0].point.z, z_o);
    double rmin = 1, rmax = 0;
    for (std::size_t k = 0; k < P.size(); ++k) {
      const Vec3 x = P.pos[k];
      const double r = P.radius[k];
      rmin = std::min(rmin, r);
      rmax = std::max(rmax, r);
      ASSERT_LT(std::hypot(x.x, x.y), cone.radius_at(x.z)) << "grain " << k << " outside";
      ASSERT_GE(hf::cone_gap(cone, x).d, r) << "grain " << k << " overlaps the cone wall";
      ASSERT_GE(x.z - z_o, r) << "grain " << k << " reaches below the orifice plane";
      ASSERT_LE(x.z + r, cone.z_top()) << "grain " << k << " sticks out of the top";
      for (std::size_t m = k + 1; m < P.size(); ++m)
        ASSERT_GE(hf::norm(P.pos[m] - x), r + P.radius[m]) << "grains " << k << ", " << m;
    }
    EXPECT_GE(rmin, 0.95 * 0.005 * (1 - 1e-12));
    EXPECT_LE(rmax, 1.05 * 0.005 * (1 + 1e-12));
    EXPECT_GT(rmax - rmin, 0.05 * 0.005) << "radius spread not applied";
    EXPECT_NO_THROW(b->e.check_health());
    const hf::Diagnostics d = b->e.diagnostics();
    EXPECT_EQ(d.contacts, 0u);
    EXPECT_EQ(d.wall_contacts, 0u);
  }
}

TEST(HopperScene, OpeningAtTimeZeroRemovesThePlug) {
  std::string toml = replace(kHopperScene, "opening_time = 0.002", "opening_time = 0");
  toml = replace(toml, "grains = 300", "grains = 100");
  auto b = build(toml);
  hf::Engine& e = b->e;
  const double z_o = b->hc->z_orifice();
  bool fell_through = false;
  for (int s = 0; s < 12500 && !fell_through; ++s) {  // 25 ms
    e.step();
    hf::HopperController::Event ev;
    b->hc->after_step(e, ev);
    if (s == 0 || b->hc->state().opened) {
      ASSERT_FALSE(e.walls.planes[0].enabled)
          << "opening_time = 0 but the plug is still in place after step " << e.step_count;
    }
    for (const Vec3& x : e.particles.pos) fell_through |= x.z < z_o - 0.0025;
  }
  EXPECT_TRUE(fell_through) << "no grain passed the orifice in 25 ms";
}

TEST(HopperReinsertion, EveryEventMatchesGrainsThatLeftAndPlacesThemCleanly) {
  auto b = build(kHopperScene);
  hf::Engine& e = b->e;
  hf::HopperController& hc = *b->hc;
  const double z_o = hc.z_orifice(), R = b->spec.hopper->radius;
  int events = 0, with_grains = 0;
  long total = 0;
  std::vector<std::uint32_t> pending;  // reinserted at the previous step
  std::ostringstream record;           // the discharge record, as the run driver writes it
  record << "time,reinserted,in_hopper\n";
  while (e.step_count < kHopperSteps) {
    e.step();
    if (!pending.empty()) {
      // One step later (the neighbour list was rebuilt): no old spring came back.
      const auto idx = e.particles.index_of_ids();
      std::vector<std::uint8_t> moved(e.particles.size(), 0);
      for (auto id : pending) moved[idx[id]] = 1;
      const hf::NeighborList& nl = e.neighbors;
      // A grain dropped onto moving material may touch it within the step: its spring is then
      // one step old, at most dt times the contact point's relative speed.
      const hf::ParticleArrays& P = e.particles;
      for (std::size_t p = 0; p < nl.pairs.size(); ++p)
        if (moved[nl.pairs[p].i] || moved[nl.pairs[p].j]) {
          const std::size_t i = nl.pairs[p].i, j = nl.pairs[p].j;
          const double v =
              hf::norm(P.vel[j] - P.vel[i]) +
              (P.radius[i] + P.radius[j]) * (hf::norm(P.omega[i]) + hf::norm(P.omega[j]));
          EXPECT_LE(hf::norm(nl.zeta[p]), e.settings.dt * v * 1.01 + 1e-15)
              << "a reinserted grain has an old pair spring";
        }
      const hf::WallContacts& W = e.wall_contacts;
      for (std::size_t c = 0; c < W.size(); ++c)
        if (moved[W.grain[c]]) {
          EXPECT_LT(hf::norm(W.zeta[c]), 1e-9);
        }
      pending.clear();
    }
    std::vector<std::uint32_t> left;
    for (std::size_t k = 0; k < e.particles.size(); ++k)
      if (e.particles.pos[k].z < z_o - 2 * R) left.push_back(e.particles.id[k]);
    hf::HopperController::Event ev;
    if (!hc.after_step(e, ev) || ev.opened_now) continue;
    record << std::setprecision(10) << ev.time << ',' << ev.reinserted << ',' << ev.in_hopper
           << '\n';
    ++events;
    ASSERT_EQ(ev.reinserted, static_cast<int>(left.size()))
        << "at t = " << ev.time << " the record says " << ev.reinserted << " but " << left.size()
        << " grains were more than a diameter below the orifice";
    std::size_t in = 0;
    for (const Vec3& x : e.particles.pos) in += x.z >= z_o;
    EXPECT_EQ(ev.in_hopper, in);
    expect_ids_intact(e.particles, kHopperGrains);
    if (left.empty()) continue;
    ++with_grains;
    total += ev.reinserted;
    SCOPED_TRACE("event at t = " + std::to_string(ev.time));
    expect_cleanly_reinserted(e, left, z_o);
    if (testing::Test::HasFailure()) return;
    pending = left;
  }
  EXPECT_GE(with_grains, 3) << "too few reinsertion events to mean anything";
  EXPECT_EQ(hc.state().discharged, total);
  // The binary runs the same scene through the same code: its discharge.csv is this record.
  EXPECT_EQ(slurp(straight_run() / "discharge.csv"), record.str())
      << "discharge.csv of the CLI run differs from the grains that left in-process";
  EXPECT_EQ(events, static_cast<int>((kHopperSteps - 1000) / 2000));
}

namespace {
// Opens the hopper of `scene` (`grains` in all), then four rounds of: the `count` lowest grains
// dropped below the orifice, one reinsertion event, the grains checked as cleanly reinserted
// (and by `also`, if given).
void reinsertion_rounds(
    const std::string& scene, std::size_t grains, int count,
    const std::function<void(const hf::Engine&, const std::vector<std::uint32_t>&)>& also = {}) {
  auto b = build(scene);
  hf::Engine& e = b->e;
  const double z_o = b->hc->z_orifice();
  hf::HopperController::Event ev;
  e.step();
  ASSERT_TRUE(b->hc->after_step(e, ev) && ev.opened_now);
  for (int round = 0; round < 4; ++round) {
    e.step();
    const auto ids = drop_below_orifice(e, z_o, count);
    ASSERT_TRUE(b->hc->after_step(e, ev));
    ASSERT_EQ(ev.reinserted, count);
    SCOPED_TRACE("round " + std::to_string(round));
    expect_cleanly_reinserted(e, ids, z_o);
    if (also) also(e, ids);
    expect_ids_intact(e.particles, grains);
    if (testing::Test::HasFailure()) return;
  }
}
}  // namespace

TEST(HopperReinsertion, SurfaceModeDropsEachGrainOntoTheMaterialBelowIt) {
  // A settled bed is not needed: the lattice's top layer is the material. Every grain lands on a
  // grain below it and overlaps nothing (expect_cleanly_reinserted).
  reinsertion_rounds(every_step_scene(60, "0.16", 300), 300, 30, expect_resting_on_material);
}

TEST(HopperReinsertion, TopModePlacesAboveTheHighestGrain) {
  auto b = build(every_step_scene(60, "0.16", 300, 3, "top"));
  hf::Engine& e = b->e;
  const double z_o = b->hc->z_orifice();
  hf::HopperController::Event ev;
  e.step();
  ASSERT_TRUE(b->hc->after_step(e, ev) && ev.opened_now);
  e.step();
  const auto ids = drop_below_orifice(e, z_o, 30);
  double z_top_grain = 0;
  for (const Vec3& x : e.particles.pos) z_top_grain = std::max(z_top_grain, x.z);
  ASSERT_TRUE(b->hc->after_step(e, ev));
  expect_cleanly_reinserted(e, ids, z_o);
  const auto idx = e.particles.index_of_ids();
  for (auto id : ids) EXPECT_GE(e.particles.pos[idx[id]].z, z_top_grain) << "grain " << id;
}

TEST(HopperReinsertion, ShallowConeKeepsReinsertedGrainsOffTheWall) {
  // At 30 degrees the wall leans far over: a spot 1.5 radii from it horizontally is only 0.75
  // radii from it along the normal.
  for (const char* mode : {"surface", "top"}) {
    SCOPED_TRACE(mode);
    reinsertion_rounds(every_step_scene(30, "0.08", 120, 3, mode), 120, 40);
  }
}

TEST(HopperReinsertion, UsesTheRoomLeftJustBelowTheTop) {
  // A hopper whose last lattice layer is half full and sits just below the top: reinserted grains
  // fit in the empty outer part of that layer, and must be put there instead of the run failing
  // with "no free place".
  const double R = 0.005, rmax = 1.05 * R, S = 2.4 * R;
  const double height = 2 * rmax + 12 * S + 0.2 * R;  // 13 layers, the top one 1.25 R below the top
  hf::ConeWall cone{60 * (M_PI / 180.0), 8 * R, height};  // as build_structure makes it
  std::size_t fit = 0;                                    // sites that fit in all
  for (std::size_t lo = 1, hi = 20000; lo <= hi;) {
    const std::size_t mid = (lo + hi) / 2;
    try {
      hf::cone_lattice(cone, S, rmax, mid);
      fit = mid;
      lo = mid + 1;
    } catch (const hf::GeometryError&) {
      hi = mid - 1;
    }
  }
  const auto sites = hf::cone_lattice(cone, S, rmax, fit);
  const double z_last = sites.back().z;
  ASSERT_NEAR(z_last, cone.z_top() - rmax - 0.2 * R, 1e-9);
  std::size_t below = 0;
  for (const Vec3& x : sites) below += x.z < z_last - 0.5 * S;
  const std::size_t grains = below + (fit - below) / 2;
  std::ostringstream h;
  h.precision(17);
  h << height;
  // "top" places in a band above the highest grain; "surface" drops onto the layer (below).
  auto b = build(every_step_scene(60, h.str(), static_cast<int>(grains), 3, "top"));
  hf::Engine& e = b->e;
  const double z_o = b->hc->z_orifice();
  hf::HopperController::Event ev;
  e.step();
  ASSERT_TRUE(b->hc->after_step(e, ev) && ev.opened_now);
  e.step();
  const auto ids = drop_below_orifice(e, z_o, 5);
  try {
    ASSERT_TRUE(b->hc->after_step(e, ev));
  } catch (const hf::GeometryError& g) {
    FAIL() << "reinsertion gave up although the top layer is half empty: " << g.what();
  }
  EXPECT_EQ(ev.reinserted, 5);
  expect_cleanly_reinserted(e, ids, z_o);
  expect_ids_intact(e.particles, grains);
}

TEST(HopperDischarge, RecordMatchesSummaryCheckpointAndSnapshots) {
  const fs::path& a = straight_run();
  const auto rows = read_csv(a / "discharge.csv");
  long sum = 0;
  for (std::size_t k = 1; k < rows.size(); ++k) {
    ASSERT_EQ(rows[k].size(), 3u);
    sum += std::stol(rows[k][1]);
    EXPECT_LE(std::stol(rows[k][2]), kHopperGrains);
  }
  // One row per reinsertion check: every 4 ms after the opening at 2 ms.
  EXPECT_EQ(rows.size() - 1, static_cast<std::size_t>((kHopperSteps - 1000) / 2000));
  const std::string summary = slurp(a / "summary.json");
  EXPECT_NE(summary.find("\"discharged_grains\": " + std::to_string(sum)), std::string::npos)
      << "summary.json disagrees with discharge.csv (sum " << sum << "):\n"
      << summary;
  // The last snapshot still holds every grain, ids 0..N-1.
  const hf::Snapshot last = hf::read_snapshot(hf::list_snapshots(a.string()).back());
  ASSERT_EQ(last.size(), static_cast<std::size_t>(kHopperGrains));
  for (std::size_t k = 0; k < last.size(); ++k) EXPECT_EQ(last.id[k], k);
}

TEST(HopperClog, NarrowOrificeWithFrictionClogsAndStopsWithExitFour) {
  // D = 2.2 R, just wider than the largest grain (2.1 R): a few grains get through, then an arch
  // blocks the orifice for good.
  std::string toml = replace(kHopperScene, "orifice = \"8R\"", "orifice = \"2.2R\"");
  toml = replace(toml, "clog_time = 1", "clog_time = 0.04");
  toml = replace(toml, "on_clog = \"continue\"", "on_clog = \"stop\"");
  toml = replace(toml, "duration = 0.05", "duration = 0.4");
  toml = replace(toml, "grains = 300", "grains = 150");
  const fs::path scene = write_file(base_dir() / "clog.toml", toml);
  const fs::path out = fresh("clog");
  const Exit x = cli({"run", scene.string(), "--out", out.string(), "-q"});
  ASSERT_TRUE(x.exited && x.code == 4) << x;
  const std::string log = slurp(out / "log.txt");
  EXPECT_NE(log.find("CLOG"), std::string::npos) << log;
  const std::string summary = slurp(out / "summary.json");
  EXPECT_NE(summary.find("\"stopped_by_clog\": true"), std::string::npos) << summary;
  // It stopped at the detection, long before the scene's duration, with the last 0.04 s silent.
  const auto rows = read_csv(out / "discharge.csv");
  ASSERT_GT(rows.size(), 10u);
  const double t_end = std::stod(rows.back()[0]);
  EXPECT_LT(t_end, 0.39);
  for (std::size_t k = rows.size() - 1; k > 0 && std::stod(rows[k][0]) > t_end - 0.04 + 1e-9; --k)
    EXPECT_EQ(rows[k][1], "0") << "a grain left during the clog window at t = " << rows[k][0];
  EXPECT_EQ(checkpoint_step(out, 150), std::llround(t_end / 2e-6));
}

TEST(HopperClog, WideOrificeDoesNotReportAClog) {
  // Control: the same scene with D = 8 R flows on; the clog detector stays quiet.
  std::string toml = replace(kHopperScene, "clog_time = 1", "clog_time = 0.03");
  toml = replace(toml, "on_clog = \"continue\"", "on_clog = \"stop\"");
  toml = replace(toml, "grains = 300", "grains = 150");
  const fs::path scene = write_file(base_dir() / "noclog.toml", toml);
  const fs::path out = fresh("noclog");
  const Exit x = cli({"run", scene.string(), "--out", out.string(), "-q"});
  ASSERT_TRUE(x.exited && x.code == 0) << x;
  EXPECT_EQ(slurp(out / "log.txt").find("CLOG"), std::string::npos);
}

// =============================================================================================
// Reliability: every damaged byte detected, a damaged checkpoint falls back to the previous one,
// a failed write (disk full) stops cleanly and resumes to the bit, numbers out of range refused.

namespace {

// `bytes` with `count` consecutive bytes from `at` changed (each XORed with a nonzero value).
std::string damaged_copy(std::string bytes, std::size_t at, std::size_t count, std::mt19937& rng) {
  std::uniform_int_distribution<int> nonzero(1, 255);
  for (std::size_t k = at; k < std::min(bytes.size(), at + count); ++k)
    bytes[k] = static_cast<char>(bytes[k] ^ nonzero(rng));
  return bytes;
}

Exit check_dir(const fs::path& dir) {
  return cli({"check", dir.string()});
}

// A copy of a run directory (for damaging it without touching the original).
fs::path copy_run(const fs::path& from, const std::string& name) {
  const fs::path to = fresh(name);
  fs::copy(from, to, fs::copy_options::recursive);
  return to;
}

}  // namespace

TEST(Reliability, EveryDamagedCheckpointOrSnapshotIsDetectedNeverRead) {
  const fs::path& a = straight_run();
  const std::string ckpt = slurp(a / "checkpoint.h5");
  const auto snaps = hf::list_snapshots(a.string());
  ASSERT_GE(snaps.size(), 3u);
  const std::string snap = slurp(snaps[2]);
  const hf::SceneSpec s = hf::load_scene((a / "scene.toml").string());
  std::random_device rd;
  const unsigned seed = rd();
  SCOPED_TRACE("random seed " + std::to_string(seed));
  std::mt19937 rng(seed);
  const fs::path bad = fresh("flip");
  fs::create_directories(bad);
  int tried = 0;
  for (int round = 0; round < 150; ++round) {
    // Anywhere in the file (the digest block, HDF5's metadata, the data, the end), 1 to 64
    // bytes, as the issue's fault (64 bytes) and single-byte rot.
    const bool is_ckpt = round % 2 == 0;
    const std::string& orig = is_ckpt ? ckpt : snap;
    std::uniform_int_distribution<std::size_t> at(0, orig.size() - 1);
    std::uniform_int_distribution<std::size_t> len(1, 64);
    const std::size_t off = at(rng), n = round % 3 == 0 ? 64 : len(rng);
    const std::string f = (bad / (is_ckpt ? "checkpoint.h5" : "snap.h5")).string();
    std::ofstream(f, std::ios::binary | std::ios::trunc) << damaged_copy(orig, off, n, rng);
    ++tried;
    SCOPED_TRACE((is_ckpt ? "checkpoint" : "snapshot") + std::string(", ") + std::to_string(n) +
                 " bytes at offset " + std::to_string(off) + " of " + std::to_string(orig.size()));
    if (is_ckpt) {
      hf::Engine e;
      hf::build_structure(s, e);
      auto hc = hf::make_hopper_controller(s, e);
      hf::RunCounters c;
      EXPECT_THROW(hf::read_checkpoint(f, e, &*hc, c), hf::IoError);
    } else {
      EXPECT_THROW(hf::read_snapshot(f), hf::IoError);
    }
  }
  // Truncated at any length, too.
  for (std::size_t keep :
       {std::size_t(0), std::size_t(100), std::size_t(600), ckpt.size() / 2, ckpt.size() - 1}) {
    const std::string f = (bad / "checkpoint.h5").string();
    std::ofstream(f, std::ios::binary | std::ios::trunc) << ckpt.substr(0, keep);
    hf::Engine e;
    hf::build_structure(s, e);
    auto hc = hf::make_hopper_controller(s, e);
    hf::RunCounters c;
    EXPECT_THROW(hf::read_checkpoint(f, e, &*hc, c), hf::IoError) << "kept " << keep << " bytes";
  }
  // Control: the undamaged bytes, written the same way, read.
  const std::string f = (bad / "checkpoint.h5").string();
  std::ofstream(f, std::ios::binary | std::ios::trunc) << ckpt;
  EXPECT_NO_THROW(checkpoint_step(bad.parent_path() / "straight"));
  EXPECT_GT(tried, 100);
}

// A file without the digest block (a plain HDF5 file: another program's, or a hopperflow from
// before digests) is refused everywhere it could be read, since its damage could not be seen.
// Control: the same HDF5 bytes sealed again read, so the refusal is the missing digest alone.
TEST(Reliability, FilesWithoutADigestAreRefusedAsUnverifiable) {
  const fs::path& a = straight_run();
  const hf::SceneSpec s = hf::load_scene((a / "scene.toml").string());
  const std::string ckpt = slurp(a / "checkpoint.h5");
  const std::string snap = slurp(hf::list_snapshots(a.string()).at(2));
  const fs::path d = fresh("no_digest");
  fs::create_directories(d);
  const auto write = [&](const std::string& name, const std::string& bytes) {
    std::ofstream((d / name).string(), std::ios::binary | std::ios::trunc) << bytes;
    return (d / name).string();
  };
  const auto plain = [](const std::string& sealed) {
    return sealed.substr(hf::durable::kUserBlock);
  };
  ASSERT_EQ(plain(ckpt).substr(1, 3), "HDF");  // what is left is HDF5's own file
  const auto expect_unverifiable = [](const std::function<void()>& read) {
    try {
      read();
      ADD_FAILURE() << "a file without a digest was read";
    } catch (const hf::IoError& e) {
      EXPECT_NE(std::string(e.what()).find("unverifiable"), std::string::npos) << e.what();
    }
  };
  const std::string c = write("checkpoint.h5", plain(ckpt));
  expect_unverifiable([&] {
    hf::Engine e;
    hf::build_structure(s, e);
    auto hc = hf::make_hopper_controller(s, e);
    hf::RunCounters rc;
    hf::read_checkpoint(c, e, &*hc, rc);
  });
  const std::string p = write("snap.h5", plain(snap));
  expect_unverifiable([&] { hf::read_snapshot(p); });
  // Sealed again, the same bytes are accepted.
  std::string resealed = std::string(hf::durable::kUserBlock, '\0') + plain(snap);
  hf::durable::seal(resealed);
  const std::string r = write("resealed.h5", resealed);
  EXPECT_NO_THROW(hf::read_snapshot(r));
}

// A checkpoint whose derivative has a row too few (what only a writer's bug could make, sealed
// as valid): the reader names the dataset and both counts.
TEST(Reliability, CheckpointDerivativeOfTheWrongLengthIsNamed) {
  const fs::path& a = straight_run();
  const hf::SceneSpec s = hf::load_scene((a / "scene.toml").string());
  const fs::path d = fresh("short_derivative");
  fs::create_directories(d);
  const fs::path c = d / "checkpoint.h5";
  fs::copy_file(a / "checkpoint.h5", c);
  std::uint64_t n = 0;
  {
    // HDF5 finds its superblock after the 512-byte digest block and keeps the block as it is.
    const hid_t f = H5Fopen(c.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    ASSERT_GE(f, 0);
    n = hf::h5::rows_of(f, "particles_jerk", 3);
    ASSERT_GT(n, 1u);
    const std::vector<double> rows(3 * (n - 1), 0.0);
    ASSERT_GE(H5Ldelete(f, "particles_jerk", H5P_DEFAULT), 0);
    hf::h5::write_array(f, "particles_jerk", H5T_NATIVE_DOUBLE, rows.data(), n - 1, 3);
    ASSERT_GE(H5Fclose(f), 0);
  }
  std::string bytes = slurp(c);
  hf::durable::seal(bytes);
  std::ofstream(c.string(), std::ios::binary | std::ios::trunc) << bytes;
  hf::Engine e;
  hf::build_structure(s, e);
  auto hc = hf::make_hopper_controller(s, e);
  hf::RunCounters rc;
  try {
    hf::read_checkpoint(c.string(), e, &*hc, rc);
    ADD_FAILURE() << "a checkpoint with a short particles_jerk was read";
  } catch (const hf::IoError& err) {
    const std::string want = "dataset particles_jerk has " + std::to_string(n - 1) + " rows for " +
                             std::to_string(n) + " grains";
    EXPECT_NE(std::string(err.what()).find(want), std::string::npos) << err.what();
  }
}

// A run written before digests (its HDF5 files plain): check names each file, seal gives them
// their digest block, and the sealed files are byte for byte those this hopperflow writes. A
// legacy file that does not read is left as it was, and seal exits 1.
TEST(Reliability, SealGivesALegacyRunItsDigestsByteIdentical) {
  const fs::path& a = straight_run();
  const fs::path b = copy_run(a, "legacy");
  std::vector<fs::path> h5 = {b / "checkpoint.h5", b / "checkpoint.prev.h5"};
  for (const auto& f : hf::list_snapshots(b.string())) h5.emplace_back(f);
  std::map<fs::path, std::string> sealed;
  for (const auto& f : h5) {
    sealed[f] = slurp(f);
    std::ofstream(f, std::ios::binary | std::ios::trunc)
        << sealed[f].substr(hf::durable::kUserBlock);
  }
  const fs::path report = base_dir() / "seal_out.txt";
  const auto run = [&](const std::string& cmd, const fs::path& dir) {
    const std::string line = std::string("'") + HOPPERFLOW_BINARY + "' " + cmd + " '" +
                             dir.string() + "' > '" + report.string() + "' 2>&1";
    return std::system(line.c_str()) >> 8;
  };
  EXPECT_EQ(run("check", b), 1);
  EXPECT_NE(slurp(report).find("unverifiable"), std::string::npos) << slurp(report);
  // One legacy snapshot cut short: seal refuses it and leaves it, and seals the rest.
  const std::string cut = sealed[h5[3]].substr(hf::durable::kUserBlock, 3000);
  std::ofstream(h5[3], std::ios::binary | std::ios::trunc) << cut;
  EXPECT_EQ(run("seal", b), 1);
  EXPECT_NE(slurp(report).find("DAMAGED  snapshots/" + h5[3].filename().string()),
            std::string::npos)
      << slurp(report);
  EXPECT_EQ(slurp(h5[3]), cut);
  // Restored, it seals; every file is then the one the run wrote, and check passes.
  std::ofstream(h5[3], std::ios::binary | std::ios::trunc)
      << sealed[h5[3]].substr(hf::durable::kUserBlock);
  EXPECT_EQ(run("seal", b), 0) << slurp(report);
  EXPECT_NE(slurp(report).find("1 sealed, " + std::to_string(h5.size() - 1) + " had a digest"),
            std::string::npos)
      << slurp(report);
  for (const auto& f : h5) EXPECT_EQ(slurp(f), sealed[f]) << f;
  EXPECT_EQ(run("check", b), 0) << slurp(report);
  EXPECT_EQ(run("seal", b), 0);  // nothing left to do
  for (const auto& e : fs::recursive_directory_iterator(b))
    EXPECT_NE(e.path().extension(), ".sealing") << e.path();
}

TEST(Reliability, CheckReportsSoundRunsAndNamesDamagedFiles) {
  const fs::path& a = straight_run();
  const Exit ok = check_dir(a);
  ASSERT_TRUE(ok.exited && ok.code == 0) << ok;
  // A damaged snapshot, a damaged row of the diagnostics record, a damaged previous checkpoint:
  // each named, exit 1.
  const fs::path b = copy_run(a, "check_damaged");
  const auto snaps = hf::list_snapshots(b.string());
  std::string bytes = slurp(snaps[3]);
  bytes[bytes.size() / 2] ^= 0x10;
  std::ofstream(snaps[3], std::ios::binary | std::ios::trunc) << bytes;
  std::string diag = slurp(b / "diagnostics.csv");
  diag[diag.size() / 3] = diag[diag.size() / 3] == '7' ? '8' : '7';
  std::ofstream(b / "diagnostics.csv", std::ios::binary | std::ios::trunc) << diag;
  std::string prev = slurp(b / "checkpoint.prev.h5");
  prev[2000] ^= 0x01;
  std::ofstream(b / "checkpoint.prev.h5", std::ios::binary | std::ios::trunc) << prev;
  fs::remove(hf::list_snapshots(b.string())[5]);
  // The report is on stdout (cli() discards it): through a shell.
  const std::string cmd = std::string("'") + HOPPERFLOW_BINARY + "' check '" + b.string() +
                          "' > '" + (base_dir() / "check_out.txt").string() + "' 2>&1";
  EXPECT_EQ(std::system(cmd.c_str()) >> 8, 1);
  const std::string report = slurp(base_dir() / "check_out.txt");
  EXPECT_NE(report.find("DAMAGED  " + ("snapshot " + snaps[3])), std::string::npos) << report;
  EXPECT_NE(report.find("DAMAGED  diagnostics.csv"), std::string::npos) << report;
  EXPECT_NE(report.find("DAMAGED  checkpoint.prev.h5"), std::string::npos) << report;
  EXPECT_NE(report.find("1 missing before"), std::string::npos) << report;
  EXPECT_NE(report.find("ok       checkpoint.h5"), std::string::npos) << report;
}

TEST(Reliability, DamagedLatestCheckpointFallsBackToThePreviousAndResumesBitIdentical) {
  const fs::path& a = straight_run();
  for (const bool truncate : {false, true}) {
    SCOPED_TRACE(truncate ? "truncated" : "64 bytes flipped");
    const fs::path b = fresh(truncate ? "fallback_truncated" : "fallback_flipped");
    const Exit h = run_until(hopper_scene_file(), b, kHopperT / 2);
    ASSERT_TRUE(h.exited && h.code == 0) << h;
    ASSERT_EQ(checkpoint_step(b), kHopperSteps / 2);
    std::string bytes = slurp(b / "checkpoint.h5");
    std::mt19937 rng(truncate ? 3 : 4);
    bytes = truncate ? bytes.substr(0, bytes.size() / 3)
                     : damaged_copy(bytes, bytes.size() / 2, 64, rng);
    std::ofstream(b / "checkpoint.h5", std::ios::binary | std::ios::trunc) << bytes;
    const Exit r = cli({"run", "--resume", b.string(), "--until", std::to_string(kHopperT), "-q"});
    ASSERT_TRUE(r.exited && r.code == 0) << r;
    EXPECT_NE(r.err.find("Resuming from the previous checkpoint"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("at t = 0.02 s"), std::string::npos) << r.err;
    EXPECT_EQ(r.err.find("HDF5-DIAG"), std::string::npos) << "HDF5's own stack was printed";
    EXPECT_TRUE(fs::exists(b / "checkpoint.damaged.h5"));
    expect_runs_identical(a, b);
    const Exit c = check_dir(b);
    EXPECT_TRUE(c.exited && c.code == 0) << c;
  }
  // Both checkpoints damaged: one line of error, exit 2, nothing changed.
  const fs::path d = fresh("fallback_both");
  ASSERT_TRUE(run_until(hopper_scene_file(), d, kHopperT / 2).code == 0);
  for (const char* f : {"checkpoint.h5", "checkpoint.prev.h5"}) {
    const std::string bytes = slurp(d / f);
    std::ofstream(d / f, std::ios::binary | std::ios::trunc) << bytes.substr(0, 1000);
  }
  const auto before = tree(d);
  const Exit r = cli({"run", "--resume", d.string(), "-q"});
  EXPECT_TRUE(r.exited && r.code == 2) << r;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;  // one line
  EXPECT_NE(r.err.find("checkpoint.prev.h5"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("HDF5-DIAG"), std::string::npos) << r.err;
  EXPECT_TRUE(tree(d) == before) << "a refused resume changed the run directory";
}

namespace {
// Runs the hopper scene with the write at `fault` ("site:N") failing as a full disk would; it must
// stop with exit 5 and one clear message, leave only sound files, and resume to the bit.
void write_failure_then_resume(const std::string& fault, const std::string& name) {
  SCOPED_TRACE("fault " + fault);
  const fs::path& a = straight_run();
  const fs::path b = fresh(name);
  const Exit x = cli({"run", hopper_scene_file().string(), "--out", b.string(), "-q"},
                     {"HOPPERFLOW_TEST_FAIL_WRITE=" + fault});
  ASSERT_TRUE(x.exited && x.code == 5) << x;
  EXPECT_NE(x.err.find("No space left on device"), std::string::npos) << x.err;
  EXPECT_EQ(x.err.find("HDF5-DIAG"), std::string::npos) << x.err;
  // No final name holds a partial file; a temporary file may not stay either.
  for (const auto& e : fs::recursive_directory_iterator(b))
    EXPECT_NE(e.path().extension(), ".tmp") << e.path();
  if (!fs::exists(b / "scene.toml")) {
    // The very first write failed: nothing of the run exists; it starts again.
    for (const auto& e : fs::directory_iterator(b))
      EXPECT_EQ(e.path().filename(), "run.lock") << "a run that could not write its scene left it";
    const Exit r = cli({"run", hopper_scene_file().string(), "--out", b.string(), "-q"});
    ASSERT_TRUE(r.exited && r.code == 0) << r;
  } else {
    if (fs::exists(b / "checkpoint.h5")) {
      const Exit c = check_dir(b);
      EXPECT_TRUE(c.exited && c.code == 0) << "damaged files after the failure: " << c;
      EXPECT_NE(slurp(b / "log.txt").find("No space left on device"), std::string::npos);
    }
    const Exit r = cli({"run", "--resume", b.string(), "-q"});
    ASSERT_TRUE(r.exited && r.code == 0) << r;
  }
  expect_runs_identical(a, b);
}
}  // namespace

TEST(Reliability, FailedWriteAtEachSiteStopsWithExitFiveAndResumesBitIdentical) {
  std::random_device rd;
  const unsigned seed = rd();
  SCOPED_TRACE("random seed " + std::to_string(seed));
  std::mt19937 rng(seed);
  auto pick = [&](int lo, int hi) { return std::uniform_int_distribution<int>(lo, hi)(rng); };
  // The straight run makes 11 snapshots, 6 checkpoints, ~50 diagnostics and ~12 discharge rows,
  // and 4 text files (scene.toml, run.json, diagnostics.csv's header, discharge.csv's header)
  // before summary.json.
  const std::vector<std::string> faults = {
      "text:1",        // scene.toml: before anything exists
      "text:3",        // a CSV header
      "text:5",        // summary.json, at the very end
      "checkpoint:1",  // the first checkpoint
      "checkpoint:" + std::to_string(pick(2, 6)),
      "snapshot:1",
      "snapshot:" + std::to_string(pick(2, 11)),
      "csv:" + std::to_string(pick(1, 60)),
      "any:" + std::to_string(pick(1, 80)),
  };
  for (std::size_t k = 0; k < faults.size(); ++k)
    write_failure_then_resume(faults[k], "wfail_" + std::to_string(k));
}

// A real full disk: a small tmpfs (where this process may mount one, i.e. as root), filled at a
// moment that depends on its size; then the space returns (remount, larger) and the run resumes.
TEST(Reliability, RealFullDiskStopsCleanlyAndResumesBitIdenticalOnceThereIsSpace) {
  const fs::path& a = straight_run();
  const fs::path mnt = fresh("tmpfs");
  fs::create_directories(mnt);
  std::uintmax_t run_bytes = 0;
  for (const auto& e : fs::recursive_directory_iterator(a))
    if (e.is_regular_file()) run_bytes += e.file_size();
  std::random_device rd;
  const unsigned seed = rd();
  SCOPED_TRACE("random seed " + std::to_string(seed));
  std::mt19937 rng(seed);
  // Somewhere between a fifth and four fifths of what the run needs.
  const std::uintmax_t size =
      std::uniform_int_distribution<std::uintmax_t>(run_bytes / 5, run_bytes * 4 / 5)(rng);
  const std::string mount = "mount -t tmpfs -o size=" + std::to_string(size) + " tmpfs '" +
                            mnt.string() + "' 2>/dev/null";
  if (std::system(mount.c_str()) != 0) GTEST_SKIP() << "cannot mount a tmpfs here (not root)";
  struct Unmount {
    fs::path m;
    ~Unmount() { std::system(("umount '" + m.string() + "' 2>/dev/null").c_str()); }
  } unmount{mnt};
  SCOPED_TRACE("tmpfs of " + std::to_string(size) + " bytes for a run of " +
               std::to_string(run_bytes));
  const fs::path b = mnt / "run";
  const Exit x = cli({"run", hopper_scene_file().string(), "--out", b.string(), "-q"});
  ASSERT_TRUE(x.exited && x.code == 5) << x;
  EXPECT_NE(x.err.find("No space left on device"), std::string::npos) << x.err;
  if (fs::exists(b / "checkpoint.h5")) {
    const Exit c = check_dir(b);
    EXPECT_TRUE(c.exited && c.code == 0) << c;
  }
  const std::string grow =
      "mount -o remount,size=" + std::to_string(4 * run_bytes) + " '" + mnt.string() + "'";
  ASSERT_EQ(std::system(grow.c_str()), 0);
  const Exit r = fs::exists(b / "scene.toml")
                     ? cli({"run", "--resume", b.string(), "-q"})
                     : cli({"run", hopper_scene_file().string(), "--out", b.string(), "-q"});
  ASSERT_TRUE(r.exited && r.code == 0) << r;
  expect_runs_identical(a, b);
}

TEST(Reliability, Kill9OnTwoThreadsAtAnyMomentIncludingTheFirstCheckpointResumes) {
  const fs::path& a = straight_run();  // one thread: two must give the same bits
  const fs::path b = fresh("kill9_2t");
  std::random_device rd;
  const unsigned seed = rd();
  std::mt19937 rng(seed);
  SCOPED_TRACE("random seed " + std::to_string(seed));
  const fs::path err = base_dir() / "kill9_2t_stderr.txt";
  bool finished = false;
  for (int round = 0; round < 5 && !finished; ++round) {
    // The first kill comes early (0-150 ms: often before or during the first checkpoint).
    const int ms = std::uniform_int_distribution<int>(0, round == 0 ? 150 : 900)(rng);
    SCOPED_TRACE("round " + std::to_string(round) + ", kill after " + std::to_string(ms) + " ms");
    const pid_t pid = fs::exists(b / "scene.toml")
                          ? start({"run", "--resume", b.string(), "-q", "--threads", "2"}, err)
                          : start({"run", hopper_scene_file().string(), "--out", b.string(), "-q",
                                   "--threads", "2"},
                                  err);
    std::this_thread::sleep_for(std::chrono::milliseconds(ms));
    ::kill(pid, SIGKILL);
    const Exit x = finish(pid, err);
    if (x.exited) {
      ASSERT_EQ(x.code, 0) << x;
      finished = true;
    } else {
      ASSERT_EQ(x.sig, SIGKILL) << x;
    }
    if (fs::exists(b / "checkpoint.h5")) {
      expect_snapshots_readable(b);
      EXPECT_NO_THROW(checkpoint_step(b));
    }
  }
  if (!finished) {
    const Exit r = fs::exists(b / "scene.toml")
                       ? cli({"run", "--resume", b.string(), "-q", "--threads", "2"})
                       : cli({"run", hopper_scene_file().string(), "--out", b.string(), "-q",
                              "--threads", "2"});
    ASSERT_TRUE(r.exited && r.code == 0) << r;
  }
  expect_runs_identical(a, b);
}

TEST(Reliability, DurationsIntervalsAndCountsOutOfRangeNameTheKey) {
  struct Case {
    std::string from, to, says;
  };
  const std::vector<Case> cases = {
      {"duration = 0.0005", "duration = 1e300", "[scene] duration = 1e+300 s"},
      {"duration = 0.0005", "duration = 2e4", "more than the limit of 1e+10"},
      {"snapshot_interval = 0.0001", "snapshot_interval = 1e300", "[output] snapshot_interval"},
      {"duration = 0.0005", "duration = 2000", "would write 2e+07 files"},
      {"[output]", "[output]\nvtk_interval = 1e-6", ""},  // control: allowed (500 files)
      {"count = 27", "count = 200000000", "more than the limit of 1e+08"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.to);
    const std::string toml = replace(kBoxScene, c.from, c.to);
    const fs::path scene = write_file(base_dir() / "range.toml", toml);
    const fs::path out = fresh("range_out");
    if (c.says.empty()) {
      EXPECT_NO_THROW(hf::load_scene(scene.string()));
      continue;
    }
    const Exit x = cli({"run", scene.string(), "--out", out.string(), "-q"});
    EXPECT_TRUE(x.exited && x.code == 2) << x;
    EXPECT_NE(x.err.find(c.says), std::string::npos) << x.err;
    EXPECT_FALSE(fs::exists(out)) << "a refused scene created its directory";
  }
  // --until beyond the limit names --until.
  const fs::path scene = write_file(base_dir() / "range.toml", kBoxScene);
  const fs::path out = fresh("range_until");
  const Exit x = cli({"run", scene.string(), "--out", out.string(), "-q", "--until", "1e300"});
  EXPECT_TRUE(x.exited && x.code == 2) << x;
  EXPECT_NE(x.err.find("--until = 1e+300 s"), std::string::npos) << x.err;
}

TEST(Reliability, AnalyzeRefusesADamagedDischargeRecord) {
  const fs::path& a = straight_run();
  const fs::path b = copy_run(a, "analyze_damaged");
  std::string rec = slurp(b / "discharge.csv");
  const std::size_t at = rec.find('\n', rec.size() / 2) - 1;  // the last digit of a row
  rec[at] = rec[at] == '1' ? '2' : '1';
  std::ofstream(b / "discharge.csv", std::ios::binary | std::ios::trunc) << rec;
  const Exit x = cli({"analyze", b.string()});
  EXPECT_TRUE(x.exited && x.code != 0) << x;
  EXPECT_NE(x.err.find("discharge.csv: damaged"), std::string::npos) << x;
  // Control: the undamaged copy passes this check (whatever the analysis says of so short a run).
  const fs::path c = copy_run(a, "analyze_sound");
  const Exit y = cli({"analyze", c.string()});
  EXPECT_EQ(y.err.find("damaged"), std::string::npos) << y;
}

// =============================================================================================
// Files users' tools open: the XDMF index, the end state.

TEST(RunFiles, EndStateIsWrittenAndXdmfIndexListsEverySnapshotWithItsTime) {
  // 0.00053 s is not a whole number of 0.0001 s snapshot intervals: the end state comes as one
  // more snapshot, at the last step.
  const std::string toml = replace(kBoxScene, "duration = 0.0005", "duration = 0.00053");
  const fs::path scene = write_file(base_dir() / "endstate.toml", toml);
  const fs::path out = fresh("endstate");
  const Exit x = cli({"run", scene.string(), "--out", out.string(), "-q"});
  ASSERT_TRUE(x.exited && x.code == 0) << x;
  const auto snaps = hf::list_snapshots(out.string());
  ASSERT_EQ(snaps.size(), 7u);  // 0, 0.1, ..., 0.5 ms and the end, 0.53 ms
  const hf::Snapshot last = hf::read_snapshot(snaps.back());
  EXPECT_EQ(last.step, 530);
  // The index: well-formed XML (Python's parser), one grid per snapshot file with its time.
  ASSERT_TRUE(fs::exists(out / "snapshots.xmf"));
  const fs::path listing = base_dir() / "xmf_listing.txt";
  const std::string py =
      "python3 -c \"import sys, xml.etree.ElementTree as E\n"
      "r = E.parse(sys.argv[1]).getroot()\n"
      "for g in r.iter('Grid'):\n"
      "  t = g.find('Time')\n"
      "  if t is None: continue\n"
      "  items = [d.text for d in g.iter('DataItem')]\n"
      "  print(t.get('Value'), g.find('Topology').get('NumberOfElements'), ' '.join(items))\n\" '" +
      (out / "snapshots.xmf").string() + "' > '" + listing.string() + "'";
  ASSERT_EQ(std::system(py.c_str()), 0) << "snapshots.xmf is not well-formed XML";
  std::istringstream in(slurp(listing));
  std::string line;
  std::size_t k = 0;
  while (std::getline(in, line)) {
    ASSERT_LT(k, snaps.size()) << line;
    const hf::Snapshot s = hf::read_snapshot(snaps[k]);
    std::istringstream ls(line);
    double t = 0;
    std::size_t n = 0;
    std::string pos, radius, id, vel, omega;
    ls >> t >> n >> pos >> radius >> id >> vel >> omega;
    EXPECT_EQ(t, s.time) << line;
    EXPECT_EQ(n, s.size()) << line;
    const std::string file = "snapshots/" + fs::path(snaps[k]).filename().string();
    EXPECT_EQ(pos, file + ":/position");
    EXPECT_EQ(radius, file + ":/radius");
    EXPECT_EQ(id, file + ":/id");
    EXPECT_EQ(vel, file + ":/velocity");
    EXPECT_EQ(omega, file + ":/angular_velocity");
    ++k;
  }
  EXPECT_EQ(k, snaps.size());
  // ParaView's own XDMF reader loads it (where ParaView is installed: Debian's paraview).
  if (std::system("command -v pvpython > /dev/null 2>&1") != 0) {
    std::cout << "[ note ] pvpython not installed: ParaView's reader not tried\n";
    return;
  }
  const std::string pv =
      "pvpython -c \"from paraview.simple import *\n"
      "r = XDMFReader(FileNames=['" +
      (out / "snapshots.xmf").string() +
      "'])\n"
      "r.UpdatePipeline(max(r.TimestepValues))\n"
      "d = servermanager.Fetch(r)\n"
      "import sys\n"
      "b = d.GetBlock(0) if d.IsA('vtkMultiBlockDataSet') else d\n"
      "print(len(r.TimestepValues), b.GetNumberOfPoints(),"
      " b.GetPointData().GetArray('velocity').GetNumberOfComponents())\n\" > '" +
      listing.string() + "' 2>/dev/null";
  ASSERT_EQ(std::system(pv.c_str()), 0) << "ParaView could not load snapshots.xmf";
  std::istringstream pin(slurp(listing));
  std::size_t steps = 0, points = 0, comps = 0;
  pin >> steps >> points >> comps;
  EXPECT_EQ(steps, snaps.size());
  EXPECT_EQ(points, last.size());
  EXPECT_EQ(comps, 3u);
}

// The program restarts itself once to set a bounded spin (src/cli/main.cpp). With OMP_PROC_BIND
// set, libgomp had already bound the first process to its first CPU, and the restarted program
// put both threads on that CPU (half the speed). Each thread must keep a place of its own.
TEST(RunThreads, BoundThreadsKeepDistinctCpusAcrossTheSpinRestart) {
  cpu_set_t mine;
  ASSERT_EQ(::sched_getaffinity(0, sizeof mine, &mine), 0);
  if (CPU_COUNT(&mine) < 2) GTEST_SKIP() << "needs two CPUs";
  const fs::path dir = fresh("bound");
  const fs::path scene = write_file(base_dir() / "bound.toml",
                                    replace(kHopperScene, "duration = 0.05", "duration = 0.0001"));
  const fs::path err = base_dir() / "bound.err";
  // No wait policy and no spin count, so the restart happens; libgomp prints each thread's CPUs.
  const std::string cmd =
      "env -u OMP_WAIT_POLICY -u GOMP_SPINCOUNT OMP_PROC_BIND=close OMP_PLACES=threads "
      "OMP_DISPLAY_AFFINITY=true OMP_AFFINITY_FORMAT='hf-affinity %n %A' '" +
      std::string(HOPPERFLOW_BINARY) + "' run '" + scene.string() + "' --out '" + dir.string() +
      "' -t 2 -q > /dev/null 2> '" + err.string() + "'";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << slurp(err);
  std::map<int, std::string> cpus;  // thread -> its CPUs, as first displayed
  std::istringstream in(slurp(err));
  for (std::string tag; in >> tag;) {
    if (tag != "hf-affinity") continue;
    int thread = -1;
    std::string set;
    in >> thread >> set;
    cpus.emplace(thread, set);
  }
  ASSERT_TRUE(cpus.count(0) && cpus.count(1)) << "no affinity shown for both threads:\n"
                                              << slurp(err);
  EXPECT_NE(cpus[0], cpus[1]) << "both threads run on CPUs " << cpus[0];
}
