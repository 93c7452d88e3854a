// Google Benchmark of the hot loop on the paper's production case, 20000 grains (E = 1e8 Pa per
// material so E_eff = 5e7 Pa, mu_s 0.8, mu_d 0.6, k_t 100 N/m, gamma_t 0.1 kg/s, A = 0.01 s,
// density 8000 kg/m^3, R = 5 mm +- 5 %) in a 60-degree cone with D = 8R, gravity 10 m/s^2 down,
// Gear integrator, dt = 1e-6 s, in two states:
//   packed   the bed settled with the orifice closed by a plane at z_o (at rest);
//   flowing  the same bed 0.1 s after the plug was removed, discharging, with the paper's
//            reinsertion on top every 0.1 s (HopperController): what users run.
//
//   BM_FlowingStep/T   Engine::run(20) on the flowing state: 20 whole steps in one parallel
//                      region (predict, rebuild when due, pair blocks, walls, correct), as the
//                      run loop gives them. T = OpenMP threads. perf-ab's default.
//   BM_FullStep/T      the same on the packed bed.
//   BM_PairForces/T    the grain-grain pass alone (every pair block with the kernel the step
//                      uses, AVX-512 where the CPU has it), flowing state.
//   BM_NeighborRebuild/T   one full NeighborList::build() (history save, sort by layer and
//                      cell, pair and wall-candidate listing, history restore), flowing state.
// Every benchmark reports particle_steps_per_s (grain-steps per second of wall time; for the
// single passes, grains per second) so scripts/perf-ab and bench/baseline.json compare them.
// Each timed iteration calls hf_bench_inject_delay() first (bench/inject_delay.hpp: nothing in
// a normal build; a known busy-wait in the deliberately slowed build perf-ab's test uses).
// The baseline was recorded with
//   OMP_WAIT_POLICY=passive build/hf_bench --benchmark_min_time=2 --benchmark_repetitions=3
//     --benchmark_report_aggregates_only=true --benchmark_out=bench/baseline.json
//     --benchmark_out_format=json       (one command line)
// Passive waiting because on a busy machine spinning OpenMP threads made a 2-thread step 10x
// slower; the JSON's context gives the load average it was recorded at.
//
// Both states are made once and cached. The packed bed (see settle()): lattice fill (cone_lattice,
// spacing 3R) + add_hopper_grains, settling under gravity at dt = 1e-5 s with A lowered to
// 1e-3 s until the kinetic energy is small, then 10 ms at the paper's A and dt; kept as a
// snapshot at HF_BENCH_CACHE (default build/bench_cache/packed_hopper_20000.h5). The flowing
// state: the packed bed, plug removed, 0.1 s (1e5 steps) at the paper's dt with reinsertion, kept
// as a full checkpoint beside it (..._flowing.ckpt.h5, springs and Gear derivatives included),
// so every benchmark starts from the same flowing state to the bit. Delete them to regenerate.
#include <benchmark/benchmark.h>
#include <omp.h>
#include <signal.h>
#include <spawn.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "engine.hpp"
#include "forces.hpp"
#include "io/checkpoint.hpp"
#include "io/snapshot_io.hpp"
#include "scene/config.hpp"
#include "scene/hopper_fill.hpp"
#include "scene/scene.hpp"

namespace {

constexpr std::size_t kGrains = 20000;
constexpr double kR = 0.005;           // m
constexpr double kSpread = 0.05;       // relative
constexpr double kDensity = 8000;      // kg/m^3
constexpr double kAlpha = M_PI / 3.0;  // 60 degrees from the horizontal
constexpr double kOrifice = 8 * kR;    // m
constexpr double kHeight = 0.60;       // m above the orifice: the 3R lattice of 20000 needs 0.58
constexpr double kSpacing = 3 * kR;    // m
constexpr double kVelAmp = 0.05;       // m/s, "small random velocities"
constexpr std::uint64_t kSeed = 20240601;
// E_eff, A, k_t, gamma_t, mu_s, mu_d
constexpr hf::PairParams kPaperMaterial{5e7, 0.01, 100, 0.1, 0.8, 0.6};
constexpr double kDtPaper = 1e-6;        // s
constexpr long kStepsPerIteration = 20;  // one run() call: a parallel region of 20 steps
constexpr long kWarmupSteps = 100;       // time_steps(): at most, before timing
constexpr double kFlowTime = 0.1;        // s of discharge before the flowing state is cached

// The paper's hopper, grains on the lattice, not yet initialised.
hf::Engine make_filled(double dt) {
  hf::Engine e;
  e.params = hf::ParamTable(1);
  // E_eff = (1/E + 1/E)^-1 = 5e7 Pa; walls use the same material (paper: "the other material
  // parameters are equal to those of collisions between grains").
  e.params.set(0, 0, kPaperMaterial);
  hf::ConeWall cone;
  cone.alpha = kAlpha;
  cone.orifice = kOrifice;
  cone.height = kHeight;
  e.walls.planes.push_back({{0, 0, cone.z_orifice()}, {0, 0, 1}, 0, true});  // orifice plug
  e.walls.cones.push_back(cone);
  e.settings.dt = dt;
  e.settings.gravity = {0, 0, -10};
  e.settings.integrator = hf::Integrator::kGear;
  const auto sites = hf::cone_lattice(cone, kSpacing, kR * (1 + kSpread), kGrains);
  hf::add_hopper_grains(e, sites, kR, kSpread, kDensity, kVelAmp, kSeed, 0);
  return e;
}

std::string cache_path() {
  if (const char* p = std::getenv("HF_BENCH_CACHE")) return p;
  std::error_code ec;
  const auto exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  const auto dir = ec ? std::filesystem::current_path() : exe.parent_path();
  return (dir / "bench_cache" / ("packed_hopper_" + std::to_string(kGrains) + ".h5")).string();
}

// Settling. At the paper's dt = 1e-6 s the 0.5 s the fill needs are 5e5 steps, so it is done in
// two phases:
//  1. dt = 1e-5 s with the normal damping constant lowered to A = 1e-3 s (all else the paper's),
//     under gravity until the kinetic energy is small (below).
//  2. The paper's material and dt = 1e-6 s for 10 ms, so the cached bed is at rest under the
//     paper's law at the paper's dt (the damping term vanishes at rest: the switch kicks nothing).
// Why phase 1 is safe: the Hertz collision time at 1-3 m/s (the fastest grains after the fall)
// is ~0.6 ms, 60 steps. What limits dt is the paper's very strong damping (A = 0.01 s, 15 collision
// times): its per-contact coefficient c = E_eff sqrt(R_eff xi) A must keep c dt / m well below 1
// summed over a grain's contacts, or the explicit step overshoots. With A = 0.01 s coarse steps
// fail: a grain hitting a wall at 3 m/s rebounds with 11 % of its energy at dt = 1e-5 s (none at
// 1e-7 s), and this fill blew up at t = 0.094 s with dt = 1e-5 s and at t = 0.139 s with
// dt = 5e-6 s (velocities of the dense lower bed oscillating with growing amplitude at overlaps
// of only 0.01-0.02 R). Phase 1 keeps A dt = 1e-8 s^2, the same as the paper's run, so c dt / m
// is the same as in production, and impacts stay resolved: restitution at A = 1e-3 s agrees
// between dt = 1e-5 s and 1e-7 s to 3 digits (normal impacts still lose 98-99 % of their
// energy). Engine::check_health (finite state, overlap < 0.2 R, < 0.1 R per step) runs every
// 0.01 s. Only the packed end state matters; phase 2 and the benchmark then run the paper's
// parameters.
constexpr double kDtSettle = 1e-5;   // s
constexpr double kASettle = 1e-3;    // s
constexpr long kRelaxSteps = 10000;  // phase 2, at kDtPaper

hf::Diagnostics settle_report(const hf::Engine& e, const char* phase, double t,
                              std::chrono::steady_clock::time_point t0, double* ke_out) {
  const hf::ParticleArrays& P = e.particles;
  double mgR = 0, ke_t = 0;  // mean m g R, the energy scale of a grain resting on another
  for (std::size_t k = 0; k < P.size(); ++k) {
    mgR += P.mass[k] * 10 * kR / P.size();
    ke_t += 0.5 * P.mass[k] * hf::norm2(P.vel[k]);
  }
  const hf::Diagnostics d = e.diagnostics();
  const double ke = d.kinetic / P.size() / mgR;
  double ztop = P.pos[0].z;
  for (const hf::Vec3& x : P.pos) ztop = std::max(ztop, x.z);
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::fprintf(stderr,
               "%s: t = %.3f s  dt %g s  KE/grain %.3g m g R (translation %.0f %%)  max speed "
               "%.3g m/s  contacts %zu  wall contacts %zu  max overlap %.3g R  top z %.3f m  "
               "rebuilds %ld  (%.0f s)\n",
               phase, t, e.settings.dt, ke, d.kinetic > 0 ? 100 * ke_t / d.kinetic : 0.0,
               d.max_speed, d.contacts, d.wall_contacts, d.max_overlap_rel, ztop, d.rebuilds, wall);
  *ke_out = ke;
  return d;
}

void settle(hf::Engine& e) {
  const auto t0 = std::chrono::steady_clock::now();
  hf::PairParams soft = kPaperMaterial;
  soft.A = kASettle;
  e.params.set(0, 0, soft);
  e.settings.dt = kDtSettle;
  e.init();
  double t = 0, ke = 0;  // s (settings.dt changes, so Engine::time() does not apply)
  for (;;) {
    const long block = std::lround(0.01 / e.settings.dt);  // 0.01 s
    e.run(block);
    t += block * e.settings.dt;
    e.check_health();
    settle_report(e, "settle", t, t0, &ke);
    // Small: mean kinetic energy below 1e-2 m g R (rms speed ~ 3 cm/s), and not before the
    // paper's own 0.5 s of filling; at most 2 s. (It does not go to zero: without rolling
    // resistance a few grains keep rolling or spinning on the free surface and in cages, and a
    // stricter bound was still unmet at 0.6 s with KE flat at 4e-3 m g R.)
    if ((t >= 0.5 - 1e-9 && ke < 1e-2) || t >= 2.0) break;
  }
  e.params.set(0, 0, kPaperMaterial);
  e.settings.dt = kDtPaper;
  for (long s = 0; s < kRelaxSteps; s += 1000) {
    e.run(1000);
    t += 1000 * e.settings.dt;
    e.check_health();
    settle_report(e, "relax at the paper's A and dt", t, t0, &ke);
  }
}

void make_cache(const std::string& path) {
  std::fprintf(stderr, "settling %zu grains (cached afterwards in %s)\n", kGrains, path.c_str());
  hf::Engine s = make_filled(kDtSettle);
  settle(s);
  std::filesystem::create_directories(std::filesystem::path(path).parent_path());
  hf::write_snapshot(path, hf::snapshot_of(s.particles, 0.0, s.step_count));
}

// Settles in a child process (this executable with --hf_settle) so that OMP_WAIT_POLICY=passive
// can be set for it: libgomp reads it at start-up, and on a shared, oversubscribed machine
// spinning threads made the settling 10x slower. The benchmark itself keeps the caller's
// environment. Falls back to settling here if the child cannot be started.
void make_cache_in_child(const std::string& path) {
  std::vector<std::string> env_s;
  bool user_policy = false;
  for (char** v = environ; *v; ++v) {
    env_s.emplace_back(*v);
    user_policy |= env_s.back().rfind("OMP_WAIT_POLICY=", 0) == 0;
  }
  if (!user_policy) env_s.emplace_back("OMP_WAIT_POLICY=passive");
  std::vector<char*> env;
  for (auto& v : env_s) env.push_back(v.data());
  env.push_back(nullptr);
  std::string exe = "/proc/self/exe", arg0 = "hf_bench", arg1 = "--hf_settle";
  char* argv[] = {arg0.data(), arg1.data(), nullptr};
  pid_t pid;
  int status = 0;
  if (posix_spawn(&pid, exe.c_str(), nullptr, nullptr, argv, env.data()) != 0) {
    std::fprintf(stderr, "cannot start a settling child process; settling here\n");
    make_cache(path);
    return;
  }
  if (waitpid(pid, &status, 0) != pid || !WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    std::fprintf(stderr, "settling failed (see above)\n");
    std::exit(1);
  }
}

// Copies the cached state into e (filled by make_filled); false if missing or not this fill.
bool load_cache(hf::Engine& e, const std::string& path) {
  if (!std::filesystem::exists(path)) return false;
  try {
    const hf::Snapshot s = hf::read_snapshot(path);
    // The fill is deterministic: the cache is valid if ids and radii are those of the fill.
    bool ok = s.size() == e.particles.size();
    for (std::size_t k = 0; ok && k < s.size(); ++k)
      ok = s.id[k] == e.particles.id[k] && s.radius[k] == e.particles.radius[k];
    if (!ok) {
      std::fprintf(stderr, "bench cache %s does not match the fill; regenerating\n", path.c_str());
      return false;
    }
    for (std::size_t k = 0; k < s.size(); ++k) {
      e.particles.pos[k] = s.position[k];
      e.particles.vel[k] = s.velocity[k];
      e.particles.omega[k] = s.angular_velocity[k];
    }
    return true;
  } catch (const hf::IoError& err) {
    std::fprintf(stderr, "bench cache unreadable (%s); regenerating\n", err.what());
    return false;
  }
}

// The packed bed at the paper's dt, initialised (neighbour list built, accelerations from the
// contact forces). Made once per process.
const hf::Engine& packed() {
  static std::unique_ptr<hf::Engine> eng;
  if (eng) return *eng;
  const std::string path = cache_path();
  hf::Engine e = make_filled(kDtPaper);
  if (!load_cache(e, path)) {
    make_cache_in_child(path);
    if (!load_cache(e, path)) {
      std::fprintf(stderr, "cannot make the bench cache %s\n", path.c_str());
      std::exit(1);
    }
  }
  // The snapshot keeps no tangential springs or Gear derivatives: init() rebuilds the list and
  // takes the accelerations from the contact forces.
  e.invalidate_neighbors();
  e.init();
  eng = std::make_unique<hf::Engine>(std::move(e));
  return *eng;
}

std::string flowing_cache_path() {
  std::string p = cache_path();
  const auto dot = p.rfind(".h5");
  if (dot != std::string::npos && dot + 3 == p.size()) p.erase(dot);
  return p + "_flowing.ckpt.h5";
}

// The hopper procedure of the scene builder for the bench's hopper: opening at the first step,
// reinsertion every 0.1 s (the paper's), grains more than 2R below the orifice back on top.
hf::HopperController flowing_controller() {
  hf::SceneSpec s;
  s.seed = kSeed;
  s.engine.dt = kDtPaper;
  hf::HopperSpec h;
  h.alpha_deg = kAlpha * 180 / M_PI;
  h.orifice = kOrifice;
  h.height = kHeight;
  h.grains = kGrains;
  h.radius = kR;
  h.radius_spread = kSpread;
  h.lattice_spacing = kSpacing;
  h.opening_time = 0;
  h.reinsertion_interval = 0.1;
  h.clog_time = 1.0;
  h.stop_on_clog = false;
  s.hopper = h;
  return hf::HopperController(s, 0, 1);  // walls: plane 0 the plug, then the cone
}

void make_flowing_cache(const std::string& path, const hf::Engine& bed) {
  const auto t0 = std::chrono::steady_clock::now();
  std::fprintf(stderr, "making the flowing state: %.2f s of discharge (cached afterwards in %s)\n",
               kFlowTime, path.c_str());
  hf::Engine e = bed;
  hf::HopperController hc = flowing_controller();
  const long end = std::lround(kFlowTime / kDtPaper);
  hf::HopperController::Event ev;
  long reinserted = 0;
  while (e.step_count < end) {
    const long next = std::min<long>(std::min<long>(end, hc.next_event_step(e.step_count)),
                                     (e.step_count / 10000 + 1) * 10000);  // a report each 0.01 s
    e.run(next - e.step_count);
    if (hc.after_step(e, ev)) reinserted += ev.reinserted;
    if (e.step_count % 10000 == 0) {
      e.check_health();
      double ke = 0;
      settle_report(e, "discharge", e.time(), t0, &ke);
    }
  }
  e.check_health();
  std::fprintf(stderr, "flowing state: %zu grains, %ld reinserted, %zu in the hopper\n",
               e.particles.size(), reinserted, hc.grains_in_hopper(e));
  std::filesystem::create_directories(std::filesystem::path(path).parent_path());
  hf::write_checkpoint(path, e, &hc, hf::RunCounters{});
}

// The flowing hopper (made from the packed bed, once per process).
const hf::Engine& flowing() {
  static std::unique_ptr<hf::Engine> eng;
  if (eng) return *eng;
  const std::string path = flowing_cache_path();
  const hf::Engine& bed = packed();
  for (int attempt = 0; attempt < 2; ++attempt) {
    if (std::filesystem::exists(path)) {
      try {
        hf::Engine e = make_filled(kDtPaper);
        hf::HopperController hc = flowing_controller();
        hf::RunCounters c;
        hf::read_checkpoint(path, e, &hc, c);
        e.settings.skin = bed.settings.skin;  // the run's scene.toml keeps it; here: the bed's
        e.resume();
        eng = std::make_unique<hf::Engine>(std::move(e));
        return *eng;
      } catch (const std::exception& err) {
        std::fprintf(stderr, "flowing-state cache unreadable (%s); regenerating\n", err.what());
      }
    }
    make_flowing_cache(path, bed);
  }
  std::fprintf(stderr, "cannot make the flowing-state cache %s\n", path.c_str());
  std::exit(1);
}

void common_counters(benchmark::State& state, const hf::Engine& e, long steps_per_iteration) {
  state.counters["particle_steps_per_s"] =
      benchmark::Counter(static_cast<double>(e.particles.size()) *
                             static_cast<double>(state.iterations() * steps_per_iteration),
                         benchmark::Counter::kIsRate);
  state.counters["grains"] = static_cast<double>(e.particles.size());
  state.counters["pairs"] = static_cast<double>(e.neighbors.listed_pairs());     // the Verlet list
  state.counters["near_pairs"] = static_cast<double>(e.neighbors.pairs.size());  // the kernels'
  state.counters["contacts"] = static_cast<double>(e.neighbors.active_contacts());
  state.counters["wall_contacts"] = static_cast<double>(e.wall_contacts.active());
  state.counters["threads"] = static_cast<double>(state.range(0));
}

void time_steps(benchmark::State& state, const hf::Engine& start) {
  omp_set_num_threads(static_cast<int>(state.range(0)));
  hf::Engine e = start;
  // Untimed warm-up: the first steps of a fresh copy (its first run() plans the schedule, and the
  // flowing state is due for a list rebuild within 40 steps) cost about 50 ms on 1 thread. Timed,
  // they halved the rate of a repetition of 2 iterations (40 steps) against one of 4; at perf-ab's
  // 0.1 s Google Benchmark's choice between the two flipped between builds, and an unchanged step
  // read as a 0.52-0.63x regression on 1 thread (2026-12-21). The next rebuild is ~400 steps on,
  // so short runs time steps only. A bed at rest never rebuilds: at most kWarmupSteps.
  for (const long r0 = e.neighbors.rebuilds;
       e.step_count - start.step_count < kWarmupSteps && e.neighbors.rebuilds == r0;)
    e.run(5);
  const long rebuilds0 = e.neighbors.rebuilds, filters0 = e.neighbors.filters;
  for (auto _ : state) {
    hf_bench_inject_delay();
    e.run(kStepsPerIteration);
  }
  benchmark::DoNotOptimize(e.particles.pos.data());
  common_counters(state, e, kStepsPerIteration);
  const auto per_1000_steps = [&](long count) {
    return 1000.0 * static_cast<double>(count) /
           static_cast<double>(std::max<long>(1, state.iterations() * kStepsPerIteration));
  };
  state.counters["rebuilds_per_1000_steps"] = per_1000_steps(e.neighbors.rebuilds - rebuilds0);
  state.counters["filters_per_1000_steps"] = per_1000_steps(e.neighbors.filters - filters0);
}

void BM_FlowingStep(benchmark::State& state) {
  time_steps(state, flowing());
}

void BM_FullStep(benchmark::State& state) {
  time_steps(state, packed());
}

void BM_PairForces(benchmark::State& state) {
  omp_set_num_threads(static_cast<int>(state.range(0)));
  hf::Engine e = flowing();
  hf::ParticleArrays& P = e.particles;
  hf::NeighborList& nl = e.neighbors;
  const hf::UniformMaterial mat{e.params.get(0, 0)};
  const bool avx512 = e.settings.isa == hf::Isa::kAvx512;
  for (auto _ : state) {
    hf_bench_inject_delay();
#pragma omp parallel for schedule(dynamic, 1)
    for (int b = 0; b < nl.blocks(); ++b) {
#if defined(__x86_64__) && defined(__GNUC__)
      if (avx512) {
        hf::pair_block_avx512<hf::PaperLaw>(P, nl, mat, kDtPaper, b, nullptr);
        continue;
      }
#endif
      hf::pair_block_generic<hf::PaperLaw>(P, nl, mat, kDtPaper, b);
    }
    benchmark::ClobberMemory();
  }
  common_counters(state, e, 1);
  state.counters["pairs_per_s"] = benchmark::Counter(
      static_cast<double>(nl.pairs.size()) * static_cast<double>(state.iterations()),
      benchmark::Counter::kIsRate);
  state.SetLabel(avx512 ? "avx512" : "generic");
}

void BM_NeighborRebuild(benchmark::State& state) {
  omp_set_num_threads(static_cast<int>(state.range(0)));
  hf::Engine e = flowing();
  for (auto _ : state) {
    hf_bench_inject_delay();
#pragma omp parallel
    e.neighbors.build(e.particles, e.walls, e.wall_contacts, e.table);
    benchmark::ClobberMemory();
  }
  common_counters(state, e, 1);
}

// Scale: a dense bed of N grains of the same material in a taller and wider cone of the same
// angle and orifice (plug closed), made at once (no settling, so 1e6 grains are affordable): a
// simple cubic lattice at spacing 1.99 R, so with radii R +- 5 % about 60 % of the lattice
// neighbours overlap (by < 0.06 R) and the list holds ~3 pairs per grain (the flowing state: 3.9
// pairs, 2.7 contacts per grain). Timed like BM_FlowingStep, after 40 steps of warm-up.
// rss_bytes_per_grain: resident memory the bed added to the process, per grain (/proc/self/statm
// before the fill and after init(); one size per process, as scripts/scale_study.py runs it).
long resident_bytes() {
  long pages = 0, rss = 0;
  if (FILE* f = std::fopen("/proc/self/statm", "r")) {
    if (std::fscanf(f, "%ld %ld", &pages, &rss) != 2) rss = 0;
    std::fclose(f);
  }
  return rss * sysconf(_SC_PAGESIZE);
}

struct ScaleBed {
  hf::Engine e;
  double bytes_per_grain = 0;
  double height = 0;  // m
};

const ScaleBed& scale_bed(std::size_t n) {
  static std::map<std::size_t, std::unique_ptr<ScaleBed>> beds;
  auto& slot = beds[n];
  if (slot) return *slot;
  const long rss0 = resident_bytes();
  auto bed = std::make_unique<ScaleBed>();
  hf::Engine& e = bed->e;
  e.params = hf::ParamTable(1);
  e.params.set(0, 0, kPaperMaterial);
  hf::ConeWall cone;
  cone.alpha = kAlpha;
  cone.orifice = kOrifice;
  const double spacing = 1.99 * kR;
  std::vector<hf::Vec3> sites;
  for (double h = 0.1;; h *= 1.15) {
    cone.height = h;
    try {
      sites = hf::cone_lattice(cone, spacing, 0.5 * spacing, n);
      break;
    } catch (const hf::GeometryError&) {
    }
  }
  bed->height = cone.height;
  e.walls.planes.push_back({{0, 0, cone.z_orifice()}, {0, 0, 1}, 0, true});
  e.walls.cones.push_back(cone);
  e.settings.dt = kDtPaper;
  e.settings.gravity = {0, 0, -10};
  hf::add_hopper_grains(e, sites, kR, kSpread, kDensity, kVelAmp, kSeed, 0);
  e.init();
  e.run(40);
  bed->bytes_per_grain = static_cast<double>(resident_bytes() - rss0) / static_cast<double>(n);
  slot = std::move(bed);
  return *slot;
}

void BM_Scale(benchmark::State& state) {
  const ScaleBed& bed = scale_bed(static_cast<std::size_t>(state.range(0)));
  omp_set_num_threads(static_cast<int>(state.range(1)));
  hf::Engine e = bed.e;
  for (auto _ : state) {
    hf_bench_inject_delay();
    e.run(kStepsPerIteration);
  }
  common_counters(state, e, kStepsPerIteration);
  state.counters["threads"] = static_cast<double>(state.range(1));
  state.counters["rss_bytes_per_grain"] = bed.bytes_per_grain;
  state.counters["cone_height_m"] = bed.height;
}

BENCHMARK(BM_FlowingStep)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_FullStep)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_PairForces)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_NeighborRebuild)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);
}  // namespace

int main(int argc, char** argv) {
  if (argc == 2 && std::string(argv[1]) == "--hf_settle") {  // child of make_cache_in_child()
    prctl(PR_SET_PDEATHSIG, SIGTERM);                        // dies with the parent
    make_cache(cache_path());
    return 0;
  }
  // The scale study (scripts/scale_study.py) only when asked: its large beds take minutes.
  if (const char* v = std::getenv("HF_BENCH_SCALE"); v && *v && *v != '0')
    benchmark::RegisterBenchmark("BM_Scale", BM_Scale)
        ->ArgsProduct({{2000, 20000, 200000, 1000000}, {1, 2}})
        ->UseRealTime()
        ->Unit(benchmark::kMillisecond);
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  flowing();  // settle/discharge or load before any timing, so it never leaks into a measurement
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
