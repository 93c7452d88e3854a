// Tests of the engine machinery: energy conservation, integrator orders, thread determinism, the
// optimised kernels against the plain reference kernel, and the contact-history table.
//
// Material: the paper's (Model section): E = 1e8 Pa per material so E_eff = 5e7 Pa for equal
// materials, R = 5 mm (radii uniform within +-5 %), density 8000 kg/m^3, mu_s 0.8, mu_d 0.6,
// k_t 100 N/m, gamma_t 0.1 kg/s, A = 0.01 s, dt = 1e-6 s, g = 10 m/s^2.
// Measured numbers are printed as "[ measured ]" lines.
#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <map>
#include <numeric>
#include <random>
#include <unordered_map>
#include <utility>
#include <vector>

#include "engine.hpp"
#include "reference_forces.hpp"

namespace {

using namespace hf;

constexpr double kR = 0.005;      // m, mean grain radius
constexpr double kSpread = 0.05;  // radii uniform within +-5 %
constexpr double kRho = 8000.0;   // kg/m^3
constexpr double kDt = 1e-6;      // s

PairParams paper_pair() {
  return {5e7, 0.01, 100.0, 0.1, 0.8, 0.6};
}

ParamTable paper_table() {
  ParamTable t(1);
  t.set(0, 0, paper_pair());
  return t;
}

double uni(std::mt19937_64& g, double a, double b) {
  return std::uniform_real_distribution<double>(a, b)(g);
}

double paper_radius(std::mt19937_64& g) {
  return kR * (1.0 + uni(g, -kSpread, kSpread));
}

Vec3 random_vec(std::mt19937_64& g, double amp) {
  return {uni(g, -amp, amp), uni(g, -amp, amp), uni(g, -amp, amp)};
}

// Six planes enclosing [lo, hi], normals inwards.
void add_box(WallSet& w, Vec3 lo, Vec3 hi) {
  w.planes.push_back({lo, {1, 0, 0}});
  w.planes.push_back({lo, {0, 1, 0}});
  w.planes.push_back({lo, {0, 0, 1}});
  w.planes.push_back({hi, {-1, 0, 0}});
  w.planes.push_back({hi, {0, -1, 0}});
  w.planes.push_back({hi, {0, 0, -1}});
}

// Sets the OpenMP thread count for a scope. The small systems below run on one thread: with
// ~300 grains or a single grain a step is a few microseconds, and on a loaded 2-core machine the
// barriers of 2 threads cost 10x more than the work.
struct OmpThreads {
  int saved;
  explicit OmpThreads(int n) : saved(omp_get_max_threads()) { omp_set_num_threads(n); }
  ~OmpThreads() { omp_set_num_threads(saved); }
};

double total_energy(const Diagnostics& d) {
  return d.kinetic + d.elastic + d.potential;
}

template <class A>
bool all_finite(const std::vector<Vec3, A>& v) {
  for (const Vec3& a : v)
    if (!std::isfinite(a.x) || !std::isfinite(a.y) || !std::isfinite(a.z)) return false;
  return true;
}

template <class T, class A, class B>
bool same_bits(const std::vector<T, A>& a, const std::vector<T, B>& b) {
  return a.size() == b.size() &&
         (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0);
}

// Spring of the larger id relative to the smaller one (the ContactTable's convention), for every
// touching grain pair of the live list, and (id, wall) -> spring for the wall contacts.
using PairKey = std::pair<std::uint32_t, std::uint32_t>;
std::map<PairKey, Vec3> live_pair_springs(const Engine& e) {
  std::map<PairKey, Vec3> m;
  const auto& nl = e.neighbors;
  for (std::size_t p = 0; p < nl.pairs.size(); ++p) {
    if (!nl.touching[p]) continue;
    const auto a = e.particles.id[nl.pairs[p].i], b = e.particles.id[nl.pairs[p].j];
    if (a < b)
      m[{a, b}] = nl.zeta[p];
    else
      m[{b, a}] = -nl.zeta[p];
  }
  return m;
}
std::map<PairKey, Vec3> live_wall_springs(const Engine& e) {
  std::map<PairKey, Vec3> m;
  const WallContacts& W = e.wall_contacts;
  for (std::size_t c = 0; c < W.size(); ++c)
    if (W.touching[c]) m[{e.particles.id[W.grain[c]], std::uint32_t{W.wall[c]}}] = W.zeta[c];
  return m;
}

// ------------------------------------------------------------------------------------------------
// 1. Energy conservation without dissipation.
//
// A dense random gas (7^3 = 343 grains, paper radii, volume fraction ~0.3 in a closed box of six
// planes, gravity on), random speeds 0.5-1 m/s, no normal damping, no friction: total energy
// E = kinetic + elastic + potential (potential zero at the floor) over 1e5 steps of 1e-6 s.

struct EnergyRun {
  double max_rel_dev = 0;  // max_t |E(t) - E(0)| / E(0)
  double final_rel = 0;    // (E(end) - E(0)) / E(0)
  double e0 = 0, kin0 = 0;
  long rebuilds = 0;
  std::size_t max_contacts = 0;
};

EnergyRun energy_run(Integrator integ, long steps) {
  OmpThreads one(1);
  Engine e;
  e.params = paper_table();
  e.settings.dt = kDt;
  e.settings.gravity = {0, 0, -10};
  e.settings.integrator = integ;
  e.settings.normal_damping = false;
  e.settings.friction = false;
  const int n = 7;
  const double s = 2.4 * kR;  // site spacing: gap >= 1.5 mm before jitter
  const double L = n * s;
  add_box(e.walls, {0, 0, 0}, {L, L, L});
  std::mt19937_64 g(12345);
  std::uint32_t id = 0;
  for (int iz = 0; iz < n; ++iz)
    for (int iy = 0; iy < n; ++iy)
      for (int ix = 0; ix < n; ++ix) {
        const Vec3 x =
            Vec3{(ix + 0.5) * s, (iy + 0.5) * s, (iz + 0.5) * s} + random_vec(g, 0.1 * kR);
        Vec3 dir;
        do dir = random_vec(g, 1.0);
        while (norm2(dir) > 1.0 || norm2(dir) < 1e-4);
        const Vec3 v = (uni(g, 0.5, 1.0) / norm(dir)) * dir;
        e.particles.add(id++, x, v, {}, paper_radius(g), kRho, 0);
      }
  e.init();
  EnergyRun r;
  const Diagnostics d0 = e.diagnostics();
  EXPECT_EQ(d0.contacts + d0.wall_contacts, 0u) << "the gas must start without overlaps";
  r.e0 = total_energy(d0);
  r.kin0 = d0.kinetic;
  const long sample = 500;
  for (long done = 0; done < steps; done += sample) {
    e.run(sample);
    const Diagnostics d = e.diagnostics();
    const double rel = (total_energy(d) - r.e0) / r.e0;
    r.max_rel_dev = std::max(r.max_rel_dev, std::abs(rel));
    r.final_rel = rel;
    r.max_contacts = std::max(r.max_contacts, d.contacts + d.wall_contacts);
  }
  EXPECT_TRUE(all_finite(e.particles.pos));
  r.rebuilds = e.neighbors.rebuilds;
  return r;
}

// Measured: Gear max |dE|/E0 = 1.6e-8, Verlet 9.2e-8 (E0 = 1.03 J, KE0 = 0.42 J). The bound
// 1e-6 leaves a factor 60 (Gear) and 11 (Verlet); a sign or factor error anywhere in the force,
// the elastic energy or the potential breaks it by orders of magnitude.
constexpr double kEnergyBound = 1e-6;

TEST(EngineEnergy, GearConservesEnergyWithoutDissipation) {
  const EnergyRun r = energy_run(Integrator::kGear, 100000);
  std::printf(
      "[ measured ] Gear   energy: max |dE|/E0 = %.3e, final dE/E0 = %+.3e "
      "(E0 = %.4e J, KE0 = %.4e J, rebuilds %ld, max contacts %zu)\n",
      r.max_rel_dev, r.final_rel, r.e0, r.kin0, r.rebuilds, r.max_contacts);
  EXPECT_GT(r.rebuilds, 10) << "the gas must move enough to re-sort";
  EXPECT_GT(r.max_contacts, 10u) << "the gas must collide";
  EXPECT_LT(r.max_rel_dev, kEnergyBound);
}

TEST(EngineEnergy, VerletConservesEnergyWithoutDissipation) {
  const EnergyRun r = energy_run(Integrator::kVerlet, 100000);
  std::printf(
      "[ measured ] Verlet energy: max |dE|/E0 = %.3e, final dE/E0 = %+.3e "
      "(E0 = %.4e J, KE0 = %.4e J, rebuilds %ld, max contacts %zu)\n",
      r.max_rel_dev, r.final_rel, r.e0, r.kin0, r.rebuilds, r.max_contacts);
  EXPECT_GT(r.rebuilds, 10);
  EXPECT_GT(r.max_contacts, 10u);
  EXPECT_LT(r.max_rel_dev, kEnergyBound);
}

// ------------------------------------------------------------------------------------------------
// 2. Convergence order of the integrators.
//
// One grain in sustained Hertz contact with a plane under gravity (no damping, no friction): the
// plane sits at z = -R so that the centre height is minus the overlap, z = -xi, and positions
// stay small (round-off far below the errors measured). The force K xi^1.5 (K = E_eff sqrt(R)) is
// analytic while xi > 0, and every run checks the contact never opens. The error at a fixed time
// T = n0 dt0 (dt0 a power of two, so all runs end exactly at T) is the phase-space distance
// sqrt(dz^2 + (dv/omega)^2) to a Gear run with dt0/32 or dt0/64 started exactly, for dt0, dt0/2,
// dt0/4; omega is the linearised contact frequency at rest (~1700 rad/s, period ~3.7 ms).
//
// Theory of the 5-value Gear predictor-corrector (corrector 19/120, 3/4, 1, 1/2, 1/12 on the
// scaled derivatives) for x'' = f(x). On the linear test problem x'' = -omega^2 x the principal
// root of the step matrix deviates from exp(i omega dt) by O(dt^6) per step (computed: the local
// order is 6.00 for omega dt = 0.2 ... 0.0125, mostly an amplitude error |lambda| - 1), so the
// error accumulated over a time T is O(T dt^5). On top of that, the start-up transient leaves a
// one-off error: O(dt^4) when x, v, a and the jerk start right (a wrong snap alone does not lower
// it), but O(dt^2) when the jerk is wrong. Engine::init() sets x, v, a and leaves jerk = snap = 0:
// right for a grain starting at rest (the true jerk -k v / m is then zero), wrong for a grain
// starting with a velocity inside a contact. So at fixed T the observed order is ~4 over a short
// horizon (transient dominates), ~5 over a long one (accumulation dominates), and 2 from the
// engine's start with a velocity. Velocity Verlet: order 2. Measured orders are printed.

struct OscSetup {
  double m, K, g, xi_eq, omega;
};

OscSetup osc_setup() {
  OscSetup s;
  s.m = kRho * 4.0 / 3.0 * M_PI * kR * kR * kR;
  s.K = paper_pair().E_eff * std::sqrt(kR);
  s.g = 10.0;
  s.xi_eq = std::pow(s.m * s.g / s.K, 2.0 / 3.0);
  s.omega = std::sqrt(1.5 * s.K * std::sqrt(s.xi_eq) / s.m);
  return s;
}

struct OscState {
  double z, vz;
  bool kept_contact;
};

// Runs the grain from overlap xi0, vertical velocity v0, for nsteps of dt. exact_start: the Gear
// jerk and snap are set to their exact values after init() (analytic derivatives of K xi^1.5/m).
OscState run_oscillator(Integrator integ, double dt, long nsteps, double xi0, double v0,
                        bool exact_start) {
  const OscSetup s = osc_setup();
  Engine e;
  e.params = paper_table();
  e.settings.dt = dt;
  e.settings.gravity = {0, 0, -s.g};
  e.settings.integrator = integ;
  e.settings.normal_damping = false;
  e.settings.friction = false;
  e.walls.planes.push_back({{0, 0, -kR}, {0, 0, 1}});
  e.particles.add(0, {0, 0, -xi0}, {0, 0, v0}, {}, kR, kRho, 0);
  e.init();
  if (exact_start) {
    const double xi = xi0, xid = -v0;
    const double a = s.K * xi * std::sqrt(xi) / s.m - s.g;
    EXPECT_NEAR(e.particles.derivs.get(Deriv::kAcc, 0).z, a, 1e-9 * std::abs(a) + 1e-12)
        << "init() acceleration";
    const double xidd = -a;
    e.particles.derivs.set(Deriv::kJerk, 0, {0, 0, 1.5 * s.K * std::sqrt(xi) * xid / s.m});
    e.particles.derivs.set(
        Deriv::kSnap, 0,
        {0, 0, (0.75 * s.K * xid * xid / std::sqrt(xi) + 1.5 * s.K * std::sqrt(xi) * xidd) / s.m});
  }
  OscState r{0, 0, true};
  for (long k = 0; k < nsteps; ++k) {
    e.step();
    if (!e.wall_contacts.touching[0]) r.kept_contact = false;
  }
  r.z = e.particles.pos[0].z;
  r.vz = e.particles.vel[0].z;
  return r;
}

struct OrderResult {
  double err[3];
  double order[2];
};

OrderResult measure_order(Integrator integ, double xi0, double v0, bool exact_start, int dt0_log2,
                          long n0, long ref_factor) {
  OmpThreads one(1);
  const OscSetup s = osc_setup();
  const double dt0 = std::ldexp(1.0, dt0_log2);
  const OscState ref =
      run_oscillator(Integrator::kGear, dt0 / ref_factor, n0 * ref_factor, xi0, v0, true);
  EXPECT_TRUE(ref.kept_contact) << "the reference run must stay in contact";
  OrderResult r;
  for (int k = 0; k < 3; ++k) {
    const long f = 1L << k;
    const OscState o = run_oscillator(integ, dt0 / f, n0 * f, xi0, v0, exact_start);
    EXPECT_TRUE(o.kept_contact);
    r.err[k] = std::hypot(o.z - ref.z, (o.vz - ref.vz) / s.omega);
  }
  for (int k = 0; k < 2; ++k) r.order[k] = std::log2(r.err[k] / r.err[k + 1]);
  return r;
}

void print_order(const char* what, const OrderResult& r, int dt0_log2, long n0) {
  const OscSetup s = osc_setup();
  const double dt0 = std::ldexp(1.0, dt0_log2);
  std::printf(
      "[ measured ] %s (omega dt0 = %.3f, omega T = %.1f): err/xi_eq at dt0, dt0/2, "
      "dt0/4 = %.3e %.3e %.3e; orders %.3f %.3f\n",
      what, s.omega * dt0, s.omega * dt0 * n0, r.err[0] / s.xi_eq, r.err[1] / s.xi_eq,
      r.err[2] / s.xi_eq, r.order[0], r.order[1]);
}

void expect_orders(const OrderResult& r, double lo, double hi) {
  for (double p : r.order) {
    EXPECT_GT(p, lo);
    EXPECT_LT(p, hi);
  }
}

// Start inside the contact with a velocity: xi = xi_eq, v = 0.6 omega xi_eq (the overlap then
// swings between ~0.5 and ~1.6 xi_eq). From rest: xi = 1.8 xi_eq, v = 0.
constexpr double kMovingAmp = 0.6;
constexpr double kRestOverlap = 1.8;

TEST(EngineIntegratorOrder, GearStartTransientIsFourthOrder) {
  // Short horizon, omega T ~ 1: the start-up transient dominates; expected order 4.
  const OscSetup s = osc_setup();
  const int lg = -15;
  const long n0 = 19;
  const OrderResult exact =
      measure_order(Integrator::kGear, s.xi_eq, kMovingAmp * s.omega * s.xi_eq, true, lg, n0, 64);
  print_order("Gear, exact jerk/snap start, moving", exact, lg, n0);
  expect_orders(exact, 3.6, 4.4);
  const OrderResult rest =
      measure_order(Integrator::kGear, kRestOverlap * s.xi_eq, 0.0, false, lg, n0, 64);
  print_order("Gear, engine start (jerk=snap=0), from rest", rest, lg, n0);
  expect_orders(rest, 3.6, 4.4);
}

TEST(EngineIntegratorOrder, GearAccumulatedErrorIsFifthOrder) {
  // Long horizon, omega T ~ 200 (~32 periods): the O(T dt^5) accumulation dominates.
  const OscSetup s = osc_setup();
  const int lg = -14;
  const long n0 = 1929;
  const OrderResult exact =
      measure_order(Integrator::kGear, s.xi_eq, kMovingAmp * s.omega * s.xi_eq, true, lg, n0, 32);
  print_order("Gear, exact jerk/snap start, moving", exact, lg, n0);
  expect_orders(exact, 4.6, 5.4);
  const OrderResult rest =
      measure_order(Integrator::kGear, kRestOverlap * s.xi_eq, 0.0, false, lg, n0, 32);
  print_order("Gear, engine start (jerk=snap=0), from rest", rest, lg, n0);
  expect_orders(rest, 4.6, 5.4);
}

TEST(EngineIntegratorOrder, GearEngineStartWithVelocityIsSecondOrder) {
  // The start-up limitation, tested as what is true: zero initial jerk where the true jerk is
  // nonzero costs a one-off O(dt^2) error, so the global order drops to 2.
  const OscSetup s = osc_setup();
  const int lg = -15;
  const long n0 = 640;
  const OrderResult r =
      measure_order(Integrator::kGear, s.xi_eq, kMovingAmp * s.omega * s.xi_eq, false, lg, n0, 64);
  print_order("Gear, engine start (jerk=snap=0), moving", r, lg, n0);
  expect_orders(r, 1.8, 2.3);
}

TEST(EngineIntegratorOrder, VerletIsSecondOrder) {
  const OscSetup s = osc_setup();
  const int lg = -15;
  const long n0 = 640;
  const OrderResult r = measure_order(Integrator::kVerlet, s.xi_eq, kMovingAmp * s.omega * s.xi_eq,
                                      false, lg, n0, 64);
  print_order("Verlet, moving", r, lg, n0);
  expect_orders(r, 1.8, 2.2);
}

// ------------------------------------------------------------------------------------------------
// 3. Thread determinism.
//
// 2000 grains (10 x 10 x 20 cubic lattice, spacing 1.98 R, paper radii so neighbours overlap by
// up to 0.6 mm) in a box with room above, full paper law (friction, damping), random velocities
// and spins. 1000 steps on 1 thread and on 2 threads from the same start must agree to the bit.

// Two engines' grains (state, derivatives, forces) are the same to the bit.
void expect_same_grains(const Engine& a, const Engine& b) {
  EXPECT_TRUE(same_bits(a.particles.id, b.particles.id));
  EXPECT_TRUE(same_bits(a.particles.pos, b.particles.pos));
  EXPECT_TRUE(same_bits(a.particles.vel, b.particles.vel));
  for (int d = 0; d < kDerivs; ++d)
    EXPECT_TRUE(same_bits(a.particles.derivs.column(static_cast<Deriv>(d), a.particles.size()),
                          b.particles.derivs.column(static_cast<Deriv>(d), b.particles.size())))
        << "derivative " << d;
  EXPECT_TRUE(same_bits(a.particles.omega, b.particles.omega));
  EXPECT_TRUE(same_bits(a.particles.force, b.particles.force));
  EXPECT_TRUE(same_bits(a.particles.torque, b.particles.torque));
}

// Two engines' grains, springs and wall springs are the same to the bit.
void expect_same_state(const Engine& a, const Engine& b) {
  expect_same_grains(a, b);
  EXPECT_TRUE(same_bits(a.neighbors.zeta, b.neighbors.zeta));
  EXPECT_TRUE(same_bits(a.wall_contacts.zeta, b.wall_contacts.zeta));
}

void build_lattice_bed(Engine& e, std::uint64_t seed, double vel_amp, double spin_amp) {
  e.params = paper_table();
  e.settings.dt = kDt;
  e.settings.gravity = {0, 0, -10};
  const int nx = 10, ny = 10, nz = 20;
  const double s = 1.98 * kR;
  add_box(e.walls, {0, 0, 0}, {nx * s, ny * s, nz * s + 0.04});
  std::mt19937_64 g(seed);
  std::uint32_t id = 0;
  for (int iz = 0; iz < nz; ++iz)
    for (int iy = 0; iy < ny; ++iy)
      for (int ix = 0; ix < nx; ++ix)
        e.particles.add(id++, {(ix + 0.5) * s, (iy + 0.5) * s, (iz + 0.5) * s},
                        random_vec(g, vel_amp), random_vec(g, spin_amp), paper_radius(g), kRho, 0);
}

TEST(EngineThreads, OneAndTwoThreadsAgreeToTheBit) {
  const int saved = omp_get_max_threads();
  Engine a, b;
  for (Engine* e : {&a, &b}) {
    build_lattice_bed(*e, 777, 1.0, 100.0);
    e->settings.skin = 0.1 * kR;  // re-sorts every ~0.25 mm of motion
  }
  omp_set_num_threads(1);
  a.init();
  const long rebuilds0 = a.neighbors.rebuilds;
  a.run(1000);
  omp_set_num_threads(2);
  ASSERT_EQ(omp_get_max_threads(), 2);
  b.init();
  b.run(1000);
  omp_set_num_threads(saved);

  const Diagnostics d = a.diagnostics();
  std::printf(
      "[ measured ] threads: %zu grains, %d blocks, %ld rebuilds in 1000 steps, "
      "%zu contacts, %zu wall contacts, max speed %.3f m/s\n",
      a.particles.size(), a.neighbors.blocks(), a.neighbors.rebuilds - rebuilds0, d.contacts,
      d.wall_contacts, d.max_speed);
  EXPECT_GE(a.neighbors.blocks(), 4) << "too few blocks to exercise the colouring";
  EXPECT_GE(a.neighbors.rebuilds - rebuilds0, 2) << "the list must be rebuilt (re-sorted)";
  EXPECT_GT(d.contacts, 1000u);
  ASSERT_TRUE(all_finite(a.particles.pos) && all_finite(a.particles.vel));
  expect_same_state(a, b);
  EXPECT_EQ(a.neighbors.rebuilds, b.neighbors.rebuilds);
}

// The range boundary's copies (range_exchange.hpp): 2 threads with them, 2 threads without them
// and 1 thread agree to the bit over 1000 steps with re-sorts, the run split into three calls
// (each call's start refills the copies from the predicted state). The measured choice runs
// the first window (256 steps) with the copies and the second without, so the run switches.
TEST(EngineThreads, RangeExchangeSameBitsWithAndWithoutTheCopies) {
  Engine a, b, c;
  for (Engine* e : {&a, &b, &c}) {
    build_lattice_bed(*e, 781, 1.0, 100.0);
    e->settings.skin = 0.1 * kR;
  }
  if (a.settings.isa != Isa::kAvx512) GTEST_SKIP() << "the copies serve the AVX-512 kernels only";
  b.settings.range_exchange = false;
  {
    OmpThreads two(2);
    a.init();
    a.run(200);
    ASSERT_EQ(a.range_boundaries().size(), 1u) << "the copies must be in use";
    a.run(101);
    EXPECT_TRUE(a.range_boundaries().empty()) << "the second window runs without them";
    a.run(699);
    EXPECT_GE(a.exchange_steps(), 256);
    EXPECT_LT(a.exchange_steps(), 1000);
    EXPECT_GE(a.exchange_switches(), 1);
    b.init();
    b.run(1000);
    EXPECT_TRUE(b.range_boundaries().empty());
    EXPECT_EQ(b.exchange_steps(), 0);
  }
  {
    OmpThreads one(1);
    c.init();
    c.run(1000);
  }
  EXPECT_GE(a.neighbors.rebuilds, 3);
  EXPECT_GT(a.diagnostics().contacts, 1000u);
  expect_same_state(a, b);
  expect_same_state(a, c);
  EXPECT_EQ(a.neighbors.rebuilds, c.neighbors.rebuilds);
}

// stream_copy copies exactly cnt doubles, whatever the destination's alignment, and nothing
// when cnt is 0 (an empty layer).
TEST(EngineThreads, StreamCopyCopiesExactlyTheRange) {
  alignas(64) double src[24], dst[24];
  for (int off = 0; off < 2; ++off)
    for (std::size_t cnt = 0; cnt <= 9; ++cnt) {
      for (int k = 0; k < 24; ++k) {
        src[k] = 1.0 + k;
        dst[k] = -1.0;
      }
      stream_copy(dst + off, src, cnt);
      stream_fence();
      for (int k = 0; k < 24; ++k) {
        const bool inside = k >= off && k < off + static_cast<int>(cnt);
        EXPECT_EQ(dst[k], inside ? src[k - off] : -1.0) << "offset " << off << ", count " << cnt;
      }
    }
}

// The choice between the copies and none: a window with, one without, then the faster for kKeep
// windows; without measurements it keeps the copies.
TEST(EngineThreads, ExchangeChooserKeepsTheFasterAndTriesAgain) {
  ExchangeChooser c;
  auto window = [&c](double step_seconds) {
    for (int k = 0; k < 100; ++k) c.add(step_seconds);
  };
  EXPECT_FALSE(c.next_window());  // window 0: with the copies (as before the first)
  EXPECT_TRUE(c.use());
  window(1.0e-3);
  EXPECT_TRUE(c.next_window());  // window 1: without
  EXPECT_FALSE(c.use());
  window(0.9e-3);
  c.next_window();  // without was faster: kept
  EXPECT_FALSE(c.use());
  EXPECT_NEAR(c.median_on(), 1.0e-3, 1e-15);
  EXPECT_NEAR(c.median_off(), 0.9e-3, 1e-15);
  for (int w = 1; w < ExchangeChooser::kKeep; ++w) {
    window(0.5e-3);  // windows that keep do not change the means
    EXPECT_FALSE(c.next_window());
  }
  EXPECT_TRUE(c.next_window());  // a trial with the copies again
  EXPECT_TRUE(c.use());
  window(0.8e-3);
  EXPECT_TRUE(c.next_window());
  window(0.9e-3);
  EXPECT_TRUE(c.next_window());  // now the copies are faster
  EXPECT_TRUE(c.use());
  ExchangeChooser none;  // windows without a measured step (all rebuilt): keep the copies
  none.next_window();
  none.next_window();
  none.next_window();
  EXPECT_TRUE(none.use());
  // One stall of the machine in a trial window does not decide: the median, not the mean.
  ExchangeChooser m;
  m.next_window();
  for (int k = 0; k < 200; ++k) m.add(k < 60 ? 5.0e-3 : 1.0e-3);  // with: 60 steps stalled
  m.next_window();
  for (int k = 0; k < 200; ++k) m.add(1.05e-3);  // without: 5 % slower
  m.next_window();
  EXPECT_TRUE(m.use());
}

// The near list (neighbor.hpp): the kernels over the pairs within r_i + r_j + 2 delta of the last
// filter give the bits of the kernels over the whole Verlet list, through filters and re-sorts;
// the histories of the two lists (the near one expanded, as a checkpoint stores it) agree too.
void expect_near_list_agrees(Engine& a, Engine& b, long steps, long min_filters) {
  a.neighbors.near_list = true;
  b.neighbors.near_list = false;
  {
    OmpThreads two(2);
    a.init();
    const std::size_t listed = a.neighbors.listed_pairs(), near = a.neighbors.pairs.size();
    std::printf("[ measured ] near list: %zu of %zu listed pairs after the first build\n", near,
                listed);
    EXPECT_LT(near, listed) << "the near list must leave pairs out";
    a.run(steps);
  }
  {
    OmpThreads one(1);
    b.init();
    b.run(steps);
  }
  std::printf("[ measured ] near list: %ld filters, %ld rebuilds in %ld steps, %zu contacts\n",
              a.neighbors.filters, a.neighbors.rebuilds, steps, a.neighbors.active_contacts());
  EXPECT_GE(a.neighbors.filters - a.neighbors.rebuilds, min_filters) << "filters between builds";
  EXPECT_GE(a.neighbors.rebuilds, 2);
  EXPECT_EQ(b.neighbors.filters, 0);
  EXPECT_EQ(a.neighbors.rebuilds, b.neighbors.rebuilds);
  EXPECT_GT(a.neighbors.active_contacts(), 300u);
  expect_same_grains(a, b);
  const NeighborList::Listed la = a.neighbors.listed(), lb = b.neighbors.listed();
  EXPECT_TRUE(same_bits(la.zeta, lb.zeta));
  EXPECT_TRUE(same_bits(la.touching, lb.touching));
  EXPECT_TRUE(same_bits(la.block_begin, lb.block_begin));
  EXPECT_TRUE(same_bits(a.wall_contacts.zeta, b.wall_contacts.zeta));
  const Diagnostics da = a.diagnostics(), db = b.diagnostics();
  EXPECT_EQ(da.contacts, db.contacts);
  EXPECT_EQ(da.elastic, db.elastic);
}

TEST(NearList, LatticeBedSameBitsAsTheWholeList) {
  Engine a, b;
  for (Engine* e : {&a, &b}) {
    build_lattice_bed(*e, 779, 1.0, 100.0);
    e->settings.skin = 0.1 * kR;  // delta = 0.01 R: a filter every few tens of steps
  }
  expect_near_list_agrees(a, b, 1000, 5);
}

TEST(EngineThreads, ImplicitDampingOneAndTwoThreadsAgreeToTheBit) {
  // The implicit-damping step (damping blocks summed per block like the forces, then a 3x3 solve
  // per grain) at 10x the paper's step on the same moving bed.
  Engine a, b;
  for (Engine* e : {&a, &b}) {
    build_lattice_bed(*e, 778, 1.0, 100.0);
    e->settings.skin = 0.1 * kR;
    e->settings.integrator = Integrator::kImplicitDamping;
    e->settings.dt = 1e-5;
  }
  {
    OmpThreads one(1);
    a.init();
    a.run(300);
  }
  {
    OmpThreads two(2);
    b.init();
    b.run(300);
  }
  EXPECT_GE(a.neighbors.rebuilds, 3) << "the list must be rebuilt (re-sorted)";
  EXPECT_GT(a.diagnostics().contacts, 1000u);
  ASSERT_TRUE(all_finite(a.particles.pos) && all_finite(a.particles.vel));
  expect_same_state(a, b);
}

// ------------------------------------------------------------------------------------------------
// 4. The optimised kernels against the plain reference kernel (kernels/reference_forces.hpp).
//
// ~500 grains on a jittered lattice inside a 60-degree conical hopper above a plane plug, with
// overlaps between grains and with both walls, random velocities and spins, full paper law.

void build_hopper_packing(std::vector<Vec3>& pos, std::vector<double>& rad, WallSet& walls) {
  ConeWall cone;
  cone.alpha = M_PI / 3;
  cone.orifice = 6 * kR;
  cone.height = 0.1;
  walls.cones.push_back(cone);
  walls.planes.push_back({{0, 0, cone.z_orifice()}, {0, 0, 1}});
  std::mt19937_64 g(4242);
  const double s = 2.0 * kR;
  for (double z = cone.z_orifice() + 0.95 * kR; z < cone.z_top() - kR; z += s)
    for (double y = -0.08; y < 0.08; y += s)
      for (double x = -0.08; x < 0.08; x += s) {
        const Vec3 p = Vec3{x, y, z} + random_vec(g, 0.02 * kR);
        // Centre at least 0.95 R from the cone face (measured normal to it).
        if (std::hypot(p.x, p.y) > cone.radius_at(p.z) - 0.95 * kR / std::sin(cone.alpha)) continue;
        pos.push_back(p);
        rad.push_back(paper_radius(g));
      }
}

Engine hopper_engine(Integrator integ) {
  Engine e;
  e.params = paper_table();
  e.settings.dt = kDt;
  e.settings.integrator = integ;
  std::vector<Vec3> pos;
  std::vector<double> rad;
  build_hopper_packing(pos, rad, e.walls);
  std::mt19937_64 g(99);
  for (std::size_t k = 0; k < pos.size(); ++k)
    e.particles.add(static_cast<std::uint32_t>(k), pos[k], random_vec(g, 0.5), random_vec(g, 100.0),
                    rad[k], kRho, 0);
  return e;
}

TEST(NearList, HopperImplicitDampingSameBitsAsTheWholeList) {
  Engine a = hopper_engine(Integrator::kImplicitDamping),
         b = hopper_engine(Integrator::kImplicitDamping);
  for (Engine* e : {&a, &b}) {
    e->settings.dt = 1e-5;
    e->settings.skin = 0.2 * kR;
  }
  expect_near_list_agrees(a, b, 400, 3);
}

// The AVX-512 pair kernel and finish passes against the portable ones (kernels/pair_avx512.hpp,
// pair_chunked.hpp): same operations in the same order, so the same bits. Run on the hopper
// packing (cone and plug walls, random motion, several re-sorts) for each contact law the engine
// instantiates; AVX-512 on 2 threads against portable on 1, so both claims are checked at once.
void isa_agree(bool friction, bool damping, Integrator integ = Integrator::kGear) {
  if (detect_isa() != Isa::kAvx512) GTEST_SKIP() << "this CPU has no AVX-512";
  Engine a = hopper_engine(integ), b = hopper_engine(integ);
  for (Engine* e : {&a, &b}) {
    if (integ == Integrator::kImplicitDamping) e->settings.dt = 1e-5;
    e->settings.skin = 0.05 * kR;
    e->settings.friction = friction;
    e->settings.normal_damping = damping;
  }
  a.settings.isa = Isa::kGeneric;
  b.settings.isa = Isa::kAvx512;
  {
    OmpThreads one(1);
    a.init();
    a.run(400);
  }
  {
    OmpThreads two(2);
    b.init();
    b.run(400);
  }
  std::printf("[ measured ] isa: %zu grains, %zu contacts, %zu wall contacts, %ld rebuilds\n",
              a.particles.size(), a.neighbors.active_contacts(), a.wall_contacts.active(),
              a.neighbors.rebuilds);
  EXPECT_GE(a.neighbors.rebuilds, 3);
  EXPECT_GT(a.neighbors.active_contacts(), 300u);
  expect_same_state(a, b);
}

// Grains of one material, walls of another (E_eff and friction halved, as in the wall
// experiments of the paper study): the one-material pair kernels with the walls looked up
// (GrainsUniform, default ISA, 2 threads) against the general table on the portable kernels
// (1 thread), to the bit. The wall contacts must matter: the same run with the grains' own
// wall material must end elsewhere.
void wall_material_agree(Integrator integ) {
  const auto make = [&](bool other_walls) {
    Engine e = hopper_engine(integ);
    ParamTable t(2);
    PairParams w = paper_pair();
    w.E_eff *= 0.5;
    w.mu_s *= 0.5;
    w.mu_d *= 0.5;
    t.set(0, 0, paper_pair());
    t.set(0, 1, other_walls ? w : paper_pair());
    t.set(1, 1, w);
    e.params = t;
    for (auto& c : e.walls.cones) c.material = 1;
    for (auto& pl : e.walls.planes) pl.material = 1;
    if (integ == Integrator::kImplicitDamping) e.settings.dt = 1e-5;
    e.settings.skin = 0.05 * kR;
    return e;
  };
  Engine a = make(true), b = make(true), c = make(false);
  a.settings.isa = Isa::kGeneric;
  a.settings.uniform_grain_kernels = false;
  {
    OmpThreads one(1);
    a.init();
    a.run(400);
    c.init();
    c.run(400);
  }
  {
    OmpThreads two(2);
    b.init();
    b.run(400);
  }
  EXPECT_GE(a.neighbors.rebuilds, 3);
  EXPECT_GT(a.wall_contacts.active(), 10u);
  expect_same_state(a, b);
  // The walls' material must matter: the same run with the grains' own wall parameters (c)
  // ends elsewhere (compared by id: the storage orders differ).
  std::vector<Vec3> pos_c(c.particles.size());
  for (std::size_t k = 0; k < c.particles.size(); ++k)
    pos_c[c.particles.id[k]] = c.particles.pos[k];
  double moved = 0;
  for (std::size_t k = 0; k < a.particles.size(); ++k)
    moved = std::max(moved, norm(a.particles.pos[k] - pos_c[a.particles.id[k]]));
  std::printf("[ measured ] wall material: %zu wall contacts, largest shift from it %.3g m\n",
              a.wall_contacts.active(), moved);
  EXPECT_GT(moved, 1e-9);
  // A grain of the walls' material dropped onto the top grain after the step was chosen: the
  // engine must leave the one-material kernels (b), or it would give the new contact the grains'
  // parameters; the table (a) has it right.
  const double dt = a.settings.dt, v0 = 1.0;
  const double t_run = 200 * dt;
  for (Engine* e : {&a, &b}) {
    const ParticleArrays& P = e->particles;
    std::size_t top = 0;
    for (std::size_t k = 1; k < P.size(); ++k)
      if (P.pos[k].z > P.pos[top].z) top = k;
    const Vec3 x = P.pos[top] + Vec3{0, 0, P.radius[top] + kR + 0.05 * v0 * t_run};
    e->particles.add(static_cast<std::uint32_t>(P.size()), x, {0, 0, -v0}, {}, kR, kRho, 1);
    e->invalidate_neighbors();
  }
  {
    OmpThreads one(1);
    a.run(200);
  }
  {
    OmpThreads two(2);
    b.run(200);
  }
  expect_same_state(a, b);
  std::size_t added = 0;
  for (std::size_t k = 0; k < a.particles.size(); ++k)
    if (a.particles.material[k] == 1) added = k;
  // Free fall would give v_z = -v0 - g t; the contact must have changed it.
  const double free_vz = -v0 + a.settings.gravity.z * t_run;
  std::printf("[ measured ] added grain: v_z %.4f m/s against %.4f in free fall\n",
              a.particles.vel[added].z, free_vz);
  EXPECT_GT(std::abs(a.particles.vel[added].z - free_vz), 0.05);
}
TEST(EngineIsa, WallMaterialOneGrainMaterialAgreesWithTableToTheBit) {
  wall_material_agree(Integrator::kGear);
}
TEST(EngineIsa, WallMaterialOneGrainMaterialAgreesWithTableToTheBitImplicitDamping) {
  wall_material_agree(Integrator::kImplicitDamping);
}

TEST(EngineIsa, Avx512AgreesWithPortableToTheBitPaperLaw) {
  isa_agree(true, true);
}
TEST(EngineIsa, Avx512AgreesWithPortableToTheBitNoDamping) {
  isa_agree(true, false);
}
// The implicit damping: the AVX-512 kernel's damping blocks against the plain per-pair kernel's.
TEST(EngineIsa, Avx512AgreesWithPlainToTheBitImplicitDamping) {
  isa_agree(true, true, Integrator::kImplicitDamping);
}
TEST(EngineIsa, Avx512AgreesWithPlainToTheBitImplicitDampingFrictionless) {
  isa_agree(false, true, Integrator::kImplicitDamping);
}
TEST(EngineIsa, Avx512AgreesWithPortableToTheBitFrictionless) {
  isa_agree(false, true);
}

// The AVX-512 wall kernel (kernels/wall_avx512.hpp) against wall_contact() one candidate at a
// time, on the same input: 3000 grains scattered across the cone's face, its orifice rim and the
// plug, with random motion, each a candidate of the cone and some also of the plug or of a
// disabled plane, and random histories (apart, sticking, sliding). Forces, torques, springs and
// states must agree to the bit. The candidates go in uneven ranges so that chunk tails are
// covered too. kJac: the implicit-damping integrator's wall contacts (at its step, 1e-5 s), whose
// damping blocks must agree to the bit as well.
template <class Law, bool kJac = false>
void wall_kernel_agrees() {
#if defined(__x86_64__) && defined(__GNUC__)
  if (detect_isa() != Isa::kAvx512) GTEST_SKIP() << "this CPU has no AVX-512";
  WallSet walls;
  const double alpha = 60.0 * M_PI / 180.0, D = 0.04;
  walls.cones.push_back({alpha, D, 0.3});
  const double z_o = walls.cones[0].z_orifice();
  walls.planes.push_back({{0, 0, z_o}, {0, 0, 1}});
  walls.planes.push_back({{0, 0, 0.1}, {0, 0, -1}, 0, false});  // disabled
  std::mt19937_64 g(2024);
  ParticleArrays P;
  WallContacts W;
  const std::uint16_t cone = 2;
  for (std::uint32_t k = 0; k < 3000; ++k) {
    const double r = paper_radius(g), phi = uni(g, 0, 2 * M_PI);
    // Heights from below the rim to well up the face. Half the grains overlap the face by
    // 1e-8 to 1e-4 m (log-uniform), half stand up to r / 2 off it; the face normal has a
    // radial part sin(alpha), and near the rim the gap is the edge's, whatever it is.
    const double z = z_o + uni(g, -2 * kR, 0.05);
    const double xi = uni(g, 0, 1) < 0.5 ? std::pow(10.0, uni(g, -8, -4)) : -uni(g, 0, 0.5 * r);
    const double rho =
        std::max(0.0, walls.cones[0].radius_at(std::max(z, z_o)) - (r - xi) / std::sin(alpha));
    P.add(k, {rho * std::cos(phi), rho * std::sin(phi), z}, random_vec(g, 0.5),
          random_vec(g, 100.0), r, kRho, 0);
    const int extra = static_cast<int>(uni(g, 0, 4));  // 0, 1: cone only; 2: + plug; 3: + disabled
    const std::uint16_t ws[3] = {0, 1, cone};
    for (std::uint16_t w : ws) {
      if ((w == 0 && extra != 2) || (w == 1 && extra != 3)) continue;
      W.grain.push_back(k);
      W.wall.push_back(w);
      const int st = static_cast<int>(uni(g, 0, 3));
      W.touching.push_back(static_cast<std::uint8_t>(st));
      // springs of 1e-7 to 1e-3 m, so that some contacts slide at once
      W.zeta.push_back(st == kApart ? Vec3{} : std::pow(10.0, uni(g, -7, -3)) * random_vec(g, 1.0));
    }
  }
  const UniformMaterial mat{paper_pair()};
  const double dt = kJac ? 1e-5 : 1e-6;
  ParticleArrays A = P, B = P;
  WallContacts WA = W, WB = W;
  std::vector<Sym3> DA(P.size()), DB(P.size());
  for (std::size_t c = 0; c < WA.size(); ++c) {
    const std::uint32_t k = WA.grain[c];
    wall_contact<Law, UniformMaterial, kJac>(A, walls, WA, mat, dt, c, A.force[k], A.torque[k],
                                             &DA[k]);
  }
  std::size_t c0 = 0;
  for (std::size_t len : {5u, 8u, 13u, 64u, 77u, 200u}) {
    const std::size_t stop = len < 200 ? c0 + WB.size() / 10 : WB.size();
    while (c0 + len + 1 <= WB.size() && c0 < stop) {
      avx512::wall_range<Law, kJac>(B, walls, WB, mat, dt, c0, c0 + len, DB.data());
      avx512::wall_range<Law, kJac>(B, walls, WB, mat, dt, c0 + len, c0 + len + 1, DB.data());
      c0 += len + 1;
    }
  }
  avx512::wall_range<Law, kJac>(B, walls, WB, mat, dt, c0, WB.size(), DB.data());
  std::size_t touching = 0, sliding = 0, plug = 0;
  for (std::size_t c = 0; c < WA.size(); ++c) {
    touching += WA.touching[c] != kApart;
    sliding += WA.touching[c] == kSliding;
    plug += WA.touching[c] != kApart && WA.wall[c] == 0;
  }
  std::printf(
      "[ measured ] wall kernel: %zu candidates, %zu touching (%zu sliding, %zu on the plug)\n",
      WA.size(), touching, sliding, plug);
  EXPECT_GT(touching, WA.size() / 5);
  EXPECT_GT(plug, 20u);
  if (Law::TangentialLaw::kHasFriction) {
    EXPECT_GT(sliding, 50u);
  }
  EXPECT_TRUE(same_bits(A.force, B.force));
  EXPECT_TRUE(same_bits(A.torque, B.torque));
  EXPECT_TRUE(same_bits(WA.zeta, WB.zeta));
  EXPECT_TRUE(WA.touching == WB.touching);
  EXPECT_EQ(std::memcmp(DA.data(), DB.data(), DA.size() * sizeof(Sym3)), 0);
  std::size_t blocks = 0;
  for (const Sym3& d : DA) blocks += d.xx + d.yy + d.zz > 0.0;
  if (kJac && Law::NormalLaw::kHasDamping) {
    EXPECT_GT(blocks, WA.size() / 10);  // the damping blocks are there to compare
  } else {
    EXPECT_EQ(blocks, 0u);
  }
  double fmax = 0;
  for (const Vec3& f : A.force) fmax = std::max(fmax, norm(f));
  EXPECT_GT(fmax, 0.0);
#else
  GTEST_SKIP() << "x86-64 only";
#endif
}
TEST(EngineIsa, WallKernelAgreesWithScalarToTheBitPaperLaw) {
  wall_kernel_agrees<PaperLaw>();
}
TEST(EngineIsa, WallKernelAgreesWithScalarToTheBitNoDamping) {
  wall_kernel_agrees<ContactLaw<HertzNormal<false>, CundallStrack>>();
}
TEST(EngineIsa, WallKernelAgreesWithScalarToTheBitFrictionless) {
  wall_kernel_agrees<ContactLaw<HertzNormal<true>, Frictionless>>();
}
TEST(EngineIsa, WallKernelAgreesWithScalarToTheBitImplicitDamping) {
  wall_kernel_agrees<PaperLaw, true>();
}
TEST(EngineIsa, WallKernelAgreesWithScalarToTheBitImplicitDampingFrictionless) {
  wall_kernel_agrees<ContactLaw<HertzNormal<true>, Frictionless>, true>();
}
TEST(EngineIsa, WallKernelAgreesWithScalarToTheBitImplicitNoDamping) {
  wall_kernel_agrees<ContactLaw<HertzNormal<false>, CundallStrack>, true>();
}

// max_k |a_k - b_k| / max_k |b_k|, matching by id.
double rel_dev(const ParticleArrays& A, const Vec3Array& a, const ParticleArrays& B,
               const Vec3Array& b) {
  const auto idx = B.index_of_ids();
  double dmax = 0, scale = 0;
  for (std::size_t k = 0; k < A.size(); ++k) {
    const std::size_t kb = static_cast<std::size_t>(idx[A.id[k]]);
    dmax = std::max(dmax, norm(a[k] - b[kb]));
    scale = std::max(scale, norm(b[kb]));
  }
  return dmax / scale;
}

TEST(EngineReferenceKernel, ForcesAndTorquesMatchOnOneEvaluation) {
  Engine e = hopper_engine(Integrator::kGear);
  e.init();  // builds the list (Morton order) and evaluates forces with dt = 0, serially
  // The reference on a copy of the same state, fresh (empty) histories like the engine's.
  ParticleArrays R = e.particles;
  ReferenceHistory H;
  reference_forces<PaperLaw>(R, e.walls, e.params, 0.0, H);
  const double f0 = rel_dev(e.particles, e.particles.force, R, R.force);
  const double t0 = rel_dev(e.particles, e.particles.torque, R, R.torque);

  // One more evaluation with dt (the springs advance by dt v_t in both), this time with the
  // kernels' worksharing loops shared by two threads, as inside Engine::step().
  {
    OmpThreads two(2);
#pragma omp parallel
    {
      compute_pair_forces<PaperLaw>(e.particles, e.neighbors, e.params, kDt);
      compute_wall_forces<PaperLaw>(e.particles, e.walls, e.wall_contacts, e.params, kDt);
    }
  }
  reference_forces<PaperLaw>(R, e.walls, e.params, kDt, H);
  const double f1 = rel_dev(e.particles, e.particles.force, R, R.force);
  const double t1 = rel_dev(e.particles, e.particles.torque, R, R.torque);
  std::printf(
      "[ measured ] kernel vs reference, %zu grains, %zu pair + %zu wall contacts "
      "(cone %zu): rel. dev. force %.2e / %.2e, torque %.2e / %.2e (dt = 0 / dt)\n",
      e.particles.size(), H.pairs.size(), H.walls.size(),
      static_cast<std::size_t>(std::count_if(H.walls.begin(), H.walls.end(),
                                             [&](const auto& kv) { return kv.first.second == 1; })),
      f0, f1, t0, t1);
  EXPECT_GT(H.pairs.size(), 500u);
  EXPECT_GE(H.walls.size(), 10u);
  EXPECT_GE(std::count_if(H.walls.begin(), H.walls.end(),
                          [](const auto& kv) { return kv.first.second == 1; }),
            5)
      << "contacts with the cone";
  EXPECT_LT(f0, 1e-12);
  EXPECT_LT(t0, 1e-12);
  EXPECT_LT(f1, 1e-12);
  EXPECT_LT(t1, 1e-12);
  // Same contacts, same springs (each contact's arithmetic is identical up to sign, so exactly).
  EXPECT_EQ(e.neighbors.active_contacts(), H.pairs.size());
  EXPECT_EQ(e.wall_contacts.active(), H.walls.size());
  const auto live = live_pair_springs(e);
  ASSERT_EQ(live.size(), H.pairs.size());
  for (const auto& [key, z] : live) {
    const auto it = H.pairs.find(key);
    ASSERT_NE(it, H.pairs.end());
    EXPECT_TRUE(z == it->second.zeta);
  }
  for (const auto& [key, z] : live_wall_springs(e)) {
    const auto it = H.walls.find({key.first, static_cast<int>(key.second)});
    ASSERT_NE(it, H.walls.end());
    EXPECT_TRUE(z == it->second.zeta);
  }
}

// Advances the reference the way Engine::init()/step() advance the engine, with the same
// integrator, but with reference_forces and no neighbour list.
void reference_run(ParticleArrays& R, const Engine& e, ReferenceHistory& H, long steps) {
  const EngineSettings& s = e.settings;
  reference_forces<PaperLaw>(R, e.walls, e.params, 0.0, H);
  for (std::size_t k = 0; k < R.size(); ++k) {
    R.derivs.set(Deriv::kAcc, k, R.inv_mass[k] * R.force[k] + s.gravity);
    R.derivs.set(Deriv::kAlpha, k, R.inv_inertia[k] * R.torque[k]);
  }
  for (long n = 0; n < steps; ++n) {
    for (std::size_t k = 0; k < R.size(); ++k)
      if (s.integrator == Integrator::kGear)
        begin_step<Integrator::kGear, true>(R, k, s.dt);
      else
        begin_step<Integrator::kVerlet, true>(R, k, s.dt);
    reference_forces<PaperLaw>(R, e.walls, e.params, s.dt, H);
    for (std::size_t k = 0; k < R.size(); ++k)
      if (s.integrator == Integrator::kGear)
        end_step<Integrator::kGear, true>(R, k, s.dt, s.gravity);
      else
        end_step<Integrator::kVerlet, true>(R, k, s.dt, s.gravity);
  }
}

// threads: the engine's (the reference is serial); EngineThreads shows the count changes no bit.
void trajectories_agree(Integrator integ, const char* name, int threads) {
  OmpThreads nt(threads);
  Engine e = hopper_engine(integ);
  e.settings.skin = 0.05 * kR;     // several re-sorts within the run
  ParticleArrays R = e.particles;  // unsorted, id order: the reference never re-sorts
  ReferenceHistory H;
  e.init();
  const long steps = 500;
  e.run(steps);
  reference_run(R, e, H, steps);
  double dx = 0, dv = 0, dw = 0, vmax = 0, wmax = 0, zmax = 0, dz = 0;
  const auto idx = R.index_of_ids();
  const ParticleArrays& P = e.particles;
  for (std::size_t k = 0; k < P.size(); ++k) {
    const std::size_t r = static_cast<std::size_t>(idx[P.id[k]]);
    dx = std::max(dx, norm(P.pos[k] - R.pos[r]));
    dv = std::max(dv, norm(P.vel[k] - R.vel[r]));
    dw = std::max(dw, norm(P.omega[k] - R.omega[r]));
    vmax = std::max(vmax, norm(R.vel[r]));
    wmax = std::max(wmax, norm(R.omega[r]));
  }
  // Springs of the touching contacts, by id.
  const auto live = live_pair_springs(e);
  std::size_t missing = 0;
  for (const auto& [key, z] : live) {
    const auto it = H.pairs.find(key);
    if (it == H.pairs.end()) {
      ++missing;
      continue;
    }
    dz = std::max(dz, norm(z - it->second.zeta));
    zmax = std::max(zmax, norm(it->second.zeta));
  }
  const double ff = rel_dev(P, P.force, R, R.force), tt = rel_dev(P, P.torque, R, R.torque);
  std::printf(
      "[ measured ] %s trajectories vs reference after %ld steps (%ld rebuilds): "
      "max |dx|/R %.2e, |dv|/vmax %.2e, |dw|/wmax %.2e, spring %.2e, force %.2e, "
      "torque %.2e\n",
      name, steps, e.neighbors.rebuilds, dx / kR, dv / vmax, dw / wmax, dz / zmax, ff, tt);
  EXPECT_GE(e.neighbors.rebuilds, 3);
  EXPECT_EQ(missing, 0u);
  EXPECT_EQ(live.size(), H.pairs.size());
  EXPECT_EQ(e.wall_contacts.active(), H.walls.size());
  // Only round-off separates the two (summation order). Measured: |dx|/R 3.5e-16 (Gear) and
  // 8e-18 (Verlet), velocities <= 1.6e-14, springs <= 2.8e-12, forces <= 4.6e-14, torques
  // <= 1.9e-12 (relative to the largest). Chaotic growth over 500 steps and a rare flip of a
  // contact between the static and the dynamic regime at the threshold stay below these bounds.
  EXPECT_LT(dx / kR, 1e-12);
  EXPECT_LT(dv / vmax, 1e-10);
  EXPECT_LT(dw / wmax, 1e-10);
  EXPECT_LT(dz / zmax, 1e-10);
  EXPECT_LT(ff, 1e-10);
  EXPECT_LT(tt, 1e-10);
}

TEST(EngineReferenceKernel, GearTrajectoriesStayTogether) {
  trajectories_agree(Integrator::kGear, "Gear", 2);
}

TEST(EngineReferenceKernel, VerletTrajectoriesStayTogether) {
  trajectories_agree(Integrator::kVerlet, "Verlet", 1);
}

// ------------------------------------------------------------------------------------------------
// 5. The contact table.

TEST(EngineContactTable, InsertFindOverwriteClear) {
  ContactTable t;
  EXPECT_EQ(t.find(pair_key(1, 2)), nullptr) << "an empty, unreserved table finds nothing";
  EXPECT_THROW(t.insert(pair_key(1, 2), {1, 2, 3}), std::logic_error) << "insert needs reserve";
  t.reserve(4);
  EXPECT_GE(t.capacity(), 4u);
  t.insert(pair_key(1, 2), {1, 2, 3});
  t.insert(pair_key(2, 1), {4, 5, 6});  // (a, b) and (b, a) are different keys
  t.insert(pair_key(7, kWallKeyBase + 3), {-1, 0, 0});
  EXPECT_EQ(t.size(), 3u);
  ASSERT_NE(t.find(pair_key(1, 2)), nullptr);
  EXPECT_TRUE(t.find(pair_key(1, 2))->zeta == (Vec3{1, 2, 3}));
  EXPECT_TRUE(t.find(pair_key(2, 1))->zeta == (Vec3{4, 5, 6}));
  EXPECT_TRUE(t.find(pair_key(7, kWallKeyBase + 3))->zeta == (Vec3{-1, 0, 0}));
  EXPECT_EQ(t.find(pair_key(7, kWallKeyBase + 2)), nullptr);
  EXPECT_EQ(t.find(pair_key(1, 3)), nullptr);
  t.insert(pair_key(1, 2), {9, 9, 9});  // overwrite does not grow
  EXPECT_EQ(t.size(), 3u);
  EXPECT_TRUE(t.find(pair_key(1, 2))->zeta == (Vec3{9, 9, 9}));
  const std::size_t cap = t.capacity();
  t.clear();
  EXPECT_EQ(t.size(), 0u);
  EXPECT_EQ(t.capacity(), cap) << "clear keeps the storage";
  EXPECT_EQ(t.find(pair_key(1, 2)), nullptr);
  t.insert(pair_key(1, 2), {1, 1, 1});
  EXPECT_EQ(t.size(), 1u);
  // Filling to the stated capacity works; one more than that needs a reserve.
  t.clear();
  const std::size_t c = t.capacity();
  for (std::size_t k = 0; k < c; ++k) t.insert(pair_key(0, static_cast<std::uint32_t>(k)), {});
  EXPECT_EQ(t.size(), c);
  EXPECT_THROW(t.insert(pair_key(1, 0), {}), std::logic_error);
  for (std::size_t k = 0; k < c; ++k)
    EXPECT_NE(t.find(pair_key(0, static_cast<std::uint32_t>(k))), nullptr);
}

TEST(EngineContactTable, ManyEntriesAndGrowthAgainstStdMap) {
  std::mt19937_64 g(2024);
  ContactTable t;
  std::unordered_map<std::uint64_t, Vec3> ref;
  // Dense small ids (the engine's case), wall keys, and keys differing only in high bits.
  std::vector<std::uint64_t> keys;
  for (std::uint32_t a = 0; a < 300; ++a)
    for (std::uint32_t b = a + 1; b < a + 40; ++b) keys.push_back(pair_key(a, b));
  for (std::uint32_t a = 0; a < 2000; ++a) keys.push_back(pair_key(a, kWallKeyBase + a % 7));
  for (std::uint32_t a = 0; a < 2000; ++a) keys.push_back(std::uint64_t{a} << 40);
  std::shuffle(keys.begin(), keys.end(), g);
  // Grow in stages between inserts (the engine reserves between steps, never inside one).
  std::size_t done = 0;
  for (std::size_t stage : {std::size_t{10}, std::size_t{1000}, keys.size()}) {
    t.reserve(stage);
    for (; done < stage; ++done) {
      const Vec3 v = random_vec(g, 1e-4);
      t.insert(keys[done], v);
      ref[keys[done]] = v;
    }
    ASSERT_EQ(t.size(), ref.size());
    for (const auto& [k, v] : ref) {  // reserve() kept every earlier entry
      const ContactHistory* f = t.find(k);
      ASSERT_NE(f, nullptr);
      ASSERT_TRUE(f->zeta == v);
    }
  }
  EXPECT_GE(t.capacity(), keys.size());
  // for_each visits every entry exactly once.
  std::size_t visits = 0;
  bool all_match = true;
  t.for_each([&](std::uint64_t k, const ContactHistory& v) {
    ++visits;
    const auto it = ref.find(k);
    all_match = all_match && it != ref.end() && it->second == v.zeta;
  });
  EXPECT_EQ(visits, ref.size());
  EXPECT_TRUE(all_match);
  // Overwrite half, look up absent keys.
  for (std::size_t k = 0; k < keys.size(); k += 2) {
    t.insert(keys[k], {1, 2, 3});
    ref[keys[k]] = {1, 2, 3};
  }
  EXPECT_EQ(t.size(), ref.size());
  for (const auto& [k, v] : ref) ASSERT_TRUE(t.find(k)->zeta == v);
  std::size_t false_hits = 0;
  for (std::uint32_t a = 0; a < 5000; ++a)
    if (t.find(pair_key(a + 100000, a))) ++false_hits;
  EXPECT_EQ(false_hits, 0u);
  // A smaller reserve never shrinks or drops anything.
  const std::size_t cap = t.capacity();
  t.reserve(5);
  EXPECT_EQ(t.capacity(), cap);
  EXPECT_EQ(t.size(), ref.size());
}

// A sheared bed with touching contacts and sticking/sliding springs: ~500 grains (8 x 8 x 8
// lattice at spacing 1.98 R) with a shear velocity v_x = 1.5 m/s * (z - z_mid) / H plus noise,
// random spins, full paper law, 300 steps.
Engine sheared_bed() {
  OmpThreads one(1);
  Engine e;
  e.params = paper_table();
  e.settings.dt = kDt;
  e.settings.gravity = {0, 0, -10};
  const int n = 8;
  const double s = 1.98 * kR, H = n * s;
  add_box(e.walls, {0, 0, 0}, {n * s, n * s, H + 0.02});
  std::mt19937_64 g(31337);
  std::uint32_t id = 0;
  for (int iz = 0; iz < n; ++iz)
    for (int iy = 0; iy < n; ++iy)
      for (int ix = 0; ix < n; ++ix) {
        const double z = (iz + 0.5) * s;
        const Vec3 v = Vec3{1.5 * (z - 0.5 * H) / H, 0, 0} + random_vec(g, 0.1);
        e.particles.add(id++, {(ix + 0.5) * s, (iy + 0.5) * s, z}, v, random_vec(g, 50.0),
                        paper_radius(g), kRho, 0);
      }
  e.init();
  e.run(300);
  return e;
}

// Permutes the storage AND the live list/wall slots consistently (new index k holds old
// order[k]), as if the engine had kept this order: the list stays valid, only unsorted.
void scramble(Engine& e, std::mt19937_64& g) {
  const std::size_t n = e.particles.size();
  std::vector<std::uint32_t> order(n);
  std::iota(order.begin(), order.end(), 0u);
  std::shuffle(order.begin(), order.end(), g);
  std::vector<std::uint32_t> inv(n);
  for (std::size_t k = 0; k < n; ++k) inv[order[k]] = static_cast<std::uint32_t>(k);
  e.particles.permute(order);
  for (Pair& p : e.neighbors.pairs) p = {inv[p.i], inv[p.j]};
  for (std::uint32_t& k : e.wall_contacts.grain) k = inv[k];
}

void expect_springs_equal(const std::map<PairKey, Vec3>& want, const std::map<PairKey, Vec3>& got,
                          const char* what) {
  EXPECT_EQ(got.size(), want.size()) << what;
  std::size_t missing = 0, differ = 0;
  for (const auto& [k, z] : want) {
    const auto it = got.find(k);
    if (it == got.end())
      ++missing;
    else if (!(it->second == z))
      ++differ;
  }
  EXPECT_EQ(missing, 0u) << what;
  EXPECT_EQ(differ, 0u) << what;
}

// The wall-candidate rule (neighbor.hpp): every grain that could touch a wall before the next
// rebuild (within radius + skin/2 of it at the build) is listed with that wall, once.
void expect_every_wall_contact_possible_is_a_candidate(const Engine& e) {
  const ParticleArrays& P = e.particles;
  const WallContacts& W = e.wall_contacts;
  std::size_t near = 0, missing = 0;
  for (std::size_t k = 0; k < P.size(); ++k)
    for (int w = 0; w < e.walls.count(); ++w) {
      if (!e.walls.enabled(w) ||
          e.walls.gap(w, e.neighbors.ref_pos[k]).d >= P.radius[k] + 0.5 * e.settings.skin)
        continue;
      ++near;
      missing += W.find(static_cast<std::uint32_t>(k), w) < 0;
    }
  EXPECT_GT(near, 0u) << "no grain near a wall: the check says nothing";
  EXPECT_EQ(missing, 0u) << "grains that can touch a wall but are not wall candidates";
  EXPECT_TRUE(std::is_sorted(W.grain.begin(), W.grain.end()));
}

TEST(EngineContactTable, HistoriesSurviveShuffledRebuildToTheBit) {
  OmpThreads one(1);  // small systems: see OmpThreads
  Engine a = sheared_bed();
  Engine b = sheared_bed();
  const auto pairs0 = live_pair_springs(b), walls0 = live_wall_springs(b);
  std::size_t nonzero = 0;
  for (const auto& kv : pairs0) nonzero += norm2(kv.second) > 0;
  ASSERT_GT(pairs0.size(), 500u);
  ASSERT_GT(walls0.size(), 50u);
  EXPECT_GT(nonzero, pairs0.size() * 9 / 10) << "the shear must load the springs";

  // a: plain rebuild. b: random storage order first, then the same rebuild.
  std::mt19937_64 g(5);
  scramble(b, g);
  ASSERT_FALSE(same_bits(a.particles.id, b.particles.id));
  a.neighbors.build(a.particles, a.walls, a.wall_contacts, a.table);
  b.neighbors.build(b.particles, b.walls, b.wall_contacts, b.table);

  // Every history found again, equal, in the table's (larger id relative to smaller) sense.
  expect_springs_equal(pairs0, live_pair_springs(b), "grain-grain springs after the rebuild");
  expect_springs_equal(walls0, live_wall_springs(b), "grain-wall springs after the rebuild");
  EXPECT_EQ(b.table.size(), pairs0.size() + walls0.size());
  for (const auto& [k, z] : pairs0) {
    const ContactHistory* f = b.table.find(pair_key(k.first, k.second));
    ASSERT_NE(f, nullptr);
    EXPECT_TRUE(f->zeta == z);
    EXPECT_EQ(b.table.find(pair_key(k.second, k.first)), nullptr) << "keyed (smaller, larger)";
  }
  for (const auto& [k, z] : walls0) {
    const ContactHistory* f = b.table.find(pair_key(k.first, kWallKeyBase + k.second));
    ASSERT_NE(f, nullptr);
    EXPECT_TRUE(f->zeta == z);
  }
  // The re-sort depends on the state only: a and b are now the same to the bit, and stay so.
  EXPECT_TRUE(same_bits(a.particles.id, b.particles.id));
  EXPECT_TRUE(same_bits(a.neighbors.zeta, b.neighbors.zeta));
  EXPECT_TRUE(same_bits(a.neighbors.touching, b.neighbors.touching));
  EXPECT_TRUE(same_bits(a.wall_contacts.zeta, b.wall_contacts.zeta));
  a.run(200);
  b.run(200);
  EXPECT_TRUE(same_bits(a.particles.pos, b.particles.pos));
  EXPECT_TRUE(same_bits(a.particles.omega, b.particles.omega));
  EXPECT_TRUE(same_bits(a.neighbors.zeta, b.neighbors.zeta));
  std::printf("[ measured ] shuffled rebuild: %zu pair + %zu wall springs carried (%zu nonzero)\n",
              pairs0.size(), walls0.size(), nonzero);
}

TEST(EngineContactTable, HistoriesRestoredFromTableIntoFreshListAfterShuffle) {
  OmpThreads one(1);  // small systems: see OmpThreads
  // The restart path: the table alone carries the histories into an empty list and fresh wall
  // slots, after the storage order was shuffled.
  Engine e = sheared_bed();
  const auto pairs0 = live_pair_springs(e), walls0 = live_wall_springs(e);
  ContactTable T;
  e.neighbors.save_histories(e.particles, e.wall_contacts, T);
  EXPECT_EQ(T.size(), pairs0.size() + walls0.size());
  std::vector<std::uint32_t> order(e.particles.size());
  std::iota(order.begin(), order.end(), 0u);
  std::mt19937_64 g(6);
  std::shuffle(order.begin(), order.end(), g);
  e.particles.permute(order);
  NeighborList fresh;
  fresh.skin = e.settings.skin;
  WallContacts W;
  fresh.build(e.particles, e.walls, W, T);
  e.neighbors = fresh;
  e.wall_contacts = W;
  expect_springs_equal(pairs0, live_pair_springs(e), "grain-grain springs from the table");
  expect_springs_equal(walls0, live_wall_springs(e), "grain-wall springs from the table");
}

TEST(EngineContactTable, EntriesFollowContactsStartingAndEnding) {
  OmpThreads one(1);  // small systems: see OmpThreads
  // Three grains, no gravity, friction on, damping off (elastic, so the collision ends), and
  // gamma_t = 0 so that the spring points along the slip from the first step (with gamma_t > 0
  // the sliding rule zeta = -(F_t + gamma_t v_t) / k_t sets it against the slip while F_n is
  // still small).
  // Grains 0 and 1 collide head-on along z with a tangential slip of grain (larger id) relative
  // to (smaller id) in +x; grain 2 sits beside 0 inside the skin and never touches anyone.
  // Run once with the larger id above and once below, so both storage senses occur.
  for (bool larger_above : {true, false}) {
    SCOPED_TRACE(larger_above ? "larger id above" : "larger id below");
    Engine e;
    e.params = paper_table();
    PairParams p = paper_pair();
    p.gamma_t = 0;
    e.params.set(0, 0, p);
    e.settings.dt = kDt;
    e.settings.gravity = {0, 0, 0};
    e.settings.normal_damping = false;
    e.settings.skin = 0.2 * kR;
    const double gap = 2e-6, vz = 0.1, vx = 0.005;
    const Vec3 lower{0, 0, 0}, upper{0, 0, 2 * kR + gap};
    // Grain (larger id) moves +x relative to (smaller id).
    const std::uint32_t lo_id = larger_above ? 0 : 1, up_id = larger_above ? 1 : 0;
    const double sx = larger_above ? 1.0 : -1.0;
    e.particles.add(lo_id, lower, {-0.5 * sx * vx, 0, vz}, {}, kR, kRho, 0);
    e.particles.add(up_id, upper, {0.5 * sx * vx, 0, -vz}, {}, kR, kRho, 0);
    e.particles.add(2, {0, 2 * kR + 0.3 * e.settings.skin, -0.3 * kR}, {}, {}, kR, kRho, 0);
    e.init();
    ASSERT_EQ(e.neighbors.listed_pairs(), 2u) << "pairs (0, 1) and (lower, 2) inside the cutoff";
    EXPECT_EQ(e.table.size(), 0u);
    long steps = 0;
    while (e.neighbors.active_contacts() == 0 && steps < 1000) e.step(), ++steps;
    ASSERT_EQ(e.neighbors.active_contacts(), 1u) << "grains 0 and 1 meet";
    e.run(200);
    ASSERT_EQ(e.neighbors.active_contacts(), 1u) << "still in contact";
    const auto live = live_pair_springs(e);
    ASSERT_EQ(live.size(), 1u);
    const Vec3 z01 = live.begin()->second;
    EXPECT_EQ(live.begin()->first, PairKey(0, 1));
    EXPECT_GT(z01.x, 0.0) << "spring of the larger id relative to the smaller, along its slip";
    e.invalidate_neighbors();
    e.step();  // rebuild: the table is refilled from the live contacts
    EXPECT_EQ(e.table.size(), 1u);
    const ContactHistory* t01 = e.table.find(pair_key(0, 1));
    ASSERT_NE(t01, nullptr);
    EXPECT_TRUE(t01->zeta == z01);
    EXPECT_EQ(e.table.find(pair_key(1, 0)), nullptr);
    EXPECT_EQ(e.table.find(pair_key(0, 2)), nullptr) << "never touched: no history";
    EXPECT_EQ(e.table.find(pair_key(1, 2)), nullptr) << "never touched: no history";
    // Run until the collision ends, then rebuild: the history is gone.
    while (e.neighbors.active_contacts() > 0 && steps < 20000) e.step(), ++steps;
    ASSERT_EQ(e.neighbors.active_contacts(), 0u) << "the elastic collision ends";
    for (std::size_t p = 0; p < e.neighbors.pairs.size(); ++p)
      EXPECT_TRUE(e.neighbors.zeta[p] == Vec3{}) << "the live list dropped the spring";
    e.invalidate_neighbors();
    e.step();
    EXPECT_EQ(e.table.size(), 0u);
    EXPECT_EQ(e.table.find(pair_key(0, 1)), nullptr) << "a pair that separated has no history";
  }
}

TEST(EngineContactTable, WallEntryFollowsContactStartingAndEnding) {
  OmpThreads one(1);  // small systems: see OmpThreads
  // One grain thrown obliquely onto a floor (friction on, damping off): while it touches, a
  // rebuild stores its wall spring; once it has bounced off, a rebuild must leave the table
  // empty (the table holds exactly the contacts touching now). gamma_t = 0 as above.
  Engine e;
  e.params = paper_table();
  PairParams p = paper_pair();
  p.gamma_t = 0;
  e.params.set(0, 0, p);
  e.settings.dt = kDt;
  e.settings.gravity = {0, 0, -10};
  e.settings.normal_damping = false;
  e.walls.planes.push_back({{0, 0, 0}, {0, 0, 1}});
  e.particles.add(7, {0, 0, kR + 1e-6}, {0.01, 0, -0.1}, {}, kR, kRho, 0);
  e.init();
  long steps = 0;
  while (e.wall_contacts.active() == 0 && steps < 1000) e.step(), ++steps;
  ASSERT_EQ(e.wall_contacts.active(), 1u);
  e.run(100);
  ASSERT_EQ(e.wall_contacts.active(), 1u);
  const Vec3 zw = e.wall_contacts.zeta[0];
  EXPECT_LT(zw.x, 0.0) << "wall spring: the wall relative to the grain moving +x";
  e.invalidate_neighbors();
  e.step();
  EXPECT_EQ(e.table.size(), 1u);
  const ContactHistory* f = e.table.find(pair_key(7, kWallKeyBase + 0));
  ASSERT_NE(f, nullptr);
  EXPECT_TRUE(f->zeta == zw);
  while (e.wall_contacts.active() > 0 && steps < 20000) e.step(), ++steps;
  ASSERT_EQ(e.wall_contacts.active(), 0u) << "the grain bounces off";
  e.run(10);
  e.invalidate_neighbors();
  e.step();
  EXPECT_EQ(e.table.size(), 0u) << "stale wall history kept after the contact ended";
  EXPECT_EQ(e.table.find(pair_key(7, kWallKeyBase + 0)), nullptr);
}

}  // namespace

namespace {

TEST(EngineContactTable, GrainsAddedByHandKeepEveryHistory) {
  OmpThreads one(1);  // small systems: see OmpThreads
  // Engine::invalidate_neighbors() is documented for grains moved or added by hand: add grains to
  // a running bed (the wall slots still have the old size), rebuild, and every history of the
  // old contacts must be carried, nothing invented for the new grains.
  Engine e = sheared_bed();
  const auto pairs0 = live_pair_springs(e), walls0 = live_wall_springs(e);
  const std::uint32_t n0 = static_cast<std::uint32_t>(e.particles.size());
  for (std::uint32_t k = 0; k < 64; ++k)  // a layer of free grains high above the bed
    e.particles.add(n0 + k, {(k % 8 + 0.5) * 2.2 * kR, (k / 8 + 0.5) * 2.2 * kR, 0.09}, {}, {}, kR,
                    kRho, 0);
  e.invalidate_neighbors();
  e.step();
  EXPECT_EQ(e.table.size(), pairs0.size() + walls0.size());
  for (const auto& [k, z] : pairs0) {
    const ContactHistory* f = e.table.find(pair_key(k.first, k.second));
    ASSERT_NE(f, nullptr);
    EXPECT_TRUE(f->zeta == z);
  }
  for (const auto& [k, z] : walls0) {
    const ContactHistory* f = e.table.find(pair_key(k.first, kWallKeyBase + k.second));
    ASSERT_NE(f, nullptr);
    EXPECT_TRUE(f->zeta == z);
  }
  std::size_t new_entries = 0;
  e.table.for_each([&](std::uint64_t key, const ContactHistory&) {
    const std::uint64_t a = key >> 32, b = key & 0xFFFFFFFFu;
    new_entries += a >= n0 || (b >= n0 && b < kWallKeyBase);
  });
  EXPECT_EQ(new_entries, 0u);
  expect_every_wall_contact_possible_is_a_candidate(e);
}

// The step schedule (schedule.hpp): each thread takes its own range from the costlier end,
// thieves take from the cheaper end of the range with the most left, and every block of a step
// is handed out exactly once, whatever the interleaving of the claims.
TEST(EngineSchedule, OwnersStartCostlyThievesTakeCheapEveryBlockOnce) {
  // Cost rising then falling, as the vertical slabs of a hopper: 8 blocks, 2 threads.
  const std::vector<double> cost = {1, 2, 4, 8, 8, 4, 2, 1};
  StepSchedule s;
  s.plan(cost, 2);
  // Thread 0 owns 0-3 (cheap at the bottom): it starts at 3; thread 1 owns 4-7 and starts at
  // its bottom too, but with its first two blocks swapped (5, then 4), so that it completes the
  // layer the two share (4) and finishes it at every step.
  EXPECT_EQ(s.first_block(0), 3);
  EXPECT_EQ(s.first_block(1), 5);
  EXPECT_EQ(s.boundaries(), std::vector<int>{3});
  EXPECT_EQ(s.claim(0, 0), 3);
  EXPECT_EQ(s.claim(0, 1), 5);
  EXPECT_EQ(s.claim(0, 1), 4);
  EXPECT_EQ(s.claim(0, 1), 6);
  EXPECT_EQ(s.claim(0, 1), 7);
  // Thread 1's range is empty: it steals thread 0's cheapest block, 0, then 1.
  EXPECT_EQ(s.claim(0, 1), 0);
  EXPECT_EQ(s.claim(0, 1), 1);
  EXPECT_EQ(s.claim(0, 0), 2);
  EXPECT_EQ(s.claim(0, 0), -1);
  EXPECT_EQ(s.claim(0, 1), -1);
  // The other parity is untouched, and a reset makes this one whole again.
  EXPECT_EQ(s.claim(1, 1), 5);
  s.reset_claims(0);
  EXPECT_EQ(s.claim(0, 0), 3);
  // One thread climbs from the bottom whatever the costs.
  StepSchedule one;
  one.plan({1, 2, 4, 8}, 1);
  for (int b = 0; b < 4; ++b) EXPECT_EQ(one.claim(0, 0), b);
  EXPECT_EQ(one.claim(0, 0), -1);

  // Any interleaving of 3 threads over random costs: each block exactly once per step.
  std::mt19937 rng(7);
  for (int trial = 0; trial < 200; ++trial) {
    std::vector<double> c(1 + rng() % 40);
    for (double& x : c) x = rng() % 100;
    const int nt = 1 + static_cast<int>(rng() % 3);
    StepSchedule q;
    q.plan(c, nt);
    std::vector<int> seen(c.size(), 0);
    std::vector<bool> done(nt, false);
    for (int left = nt; left > 0;) {
      const int t = static_cast<int>(rng() % nt);
      if (done[t]) continue;
      const int b = q.claim(0, t);
      if (b < 0) {
        done[t] = true;
        --left;
      } else {
        ASSERT_LT(b, static_cast<int>(c.size()));
        ++seen[b];
      }
    }
    for (std::size_t b = 0; b < c.size(); ++b) ASSERT_EQ(seen[b], 1) << "block " << b;
  }
}

// The derivatives' blocks (GearDerivs, particles.hpp): a re-sort carries every grain's six
// derivatives with it, serially and shared by 2 threads, and the layer pass of finish.hpp
// (integrate_flat: whole blocks as vectors, the partial blocks at a layer's ends lane by lane)
// gives the bits of the per-grain end_step() + begin_step() on every grain of the layer and
// leaves every other grain alone, for layers that start and end anywhere in a block.
ParticleArrays random_grains(std::size_t n, std::mt19937_64& g) {
  ParticleArrays P;
  for (std::uint32_t k = 0; k < n; ++k) {
    P.add(k, random_vec(g, 0.1), random_vec(g, 0.5), random_vec(g, 100.0), paper_radius(g), kRho,
          0);
    for (int d = 0; d < kDerivs; ++d)
      P.derivs.set(static_cast<Deriv>(d), k, random_vec(g, std::pow(10.0, 2 * d % 6)));
    P.force[k] = random_vec(g, 1e-2);
    P.torque[k] = random_vec(g, 1e-6);
  }
  return P;
}

// The flat state arrays start on a cache line, also when they are large enough for glibc to
// mmap them (it returns such blocks 16 bytes past a page) and after a re-sort swapped in the
// scratch arrays: the layer pass's whole blocks of 8 components are then one line each.
TEST(ParticleArraysLayout, StateArraysStartOnACacheLine) {
  ParticleArrays P;
  const std::size_t n = 20000;  // 480 kB per Vec3 array, above glibc's mmap threshold
  for (std::size_t k = 0; k < n; ++k)
    P.add(static_cast<std::uint32_t>(k), {0.001 * k, 0, 0}, {}, {}, 0.001, 2500, 0);
  auto on_line = [](const void* p) { return reinterpret_cast<std::uintptr_t>(p) % 64 == 0; };
  auto check = [&](const char* when) {
    EXPECT_TRUE(on_line(P.pos.data())) << when;
    EXPECT_TRUE(on_line(P.vel.data())) << when;
    EXPECT_TRUE(on_line(P.omega.data())) << when;
    EXPECT_TRUE(on_line(P.force.data())) << when;
    EXPECT_TRUE(on_line(P.derivs.blocks.data())) << when;
  };
  check("after adding");
  std::vector<std::uint32_t> order(n);
  for (std::size_t k = 0; k < n; ++k) order[k] = static_cast<std::uint32_t>(n - 1 - k);
  P.permute(order);
  check("after a re-sort");
  EXPECT_EQ(P.pos[0].x, 0.001 * (n - 1));
}

TEST(GearDerivs, ResortCarriesEveryDerivative) {
  std::mt19937_64 g(7);
  for (int threads : {1, 2}) {
    ParticleArrays P = random_grains(37, g);
    const ParticleArrays before = P;
    std::vector<std::uint32_t> order(P.size());
    std::iota(order.begin(), order.end(), 0u);
    std::shuffle(order.begin(), order.end(), g);
#pragma omp parallel num_threads(threads)
    P.permute(order);
    ASSERT_EQ(P.derivs.blocks.size(), GearDerivs::blocks_for(P.size()));
    for (std::size_t k = 0; k < P.size(); ++k)
      for (int d = 0; d < kDerivs; ++d)
        ASSERT_TRUE(P.derivs.get(static_cast<Deriv>(d), k) ==
                    before.derivs.get(static_cast<Deriv>(d), order[k]))
            << threads << " threads, grain " << k << ", derivative " << d;
  }
}

template <Integrator kInt>
void layer_pass_matches_per_grain() {
  std::mt19937_64 g(11);
  const double dt = 1e-6;
  const Vec3 grav{0, 0, -9.81};
  for (auto [k0, k1] :
       {std::pair<std::size_t, std::size_t>{0, 40}, {3, 22}, {8, 16}, {5, 6}, {13, 40}, {1, 39}}) {
    ParticleArrays P = random_grains(40, g);
    ParticleArrays R = P;
    std::vector<Vec3> a_new(k1 - k0), w_new(k1 - k0);
    for (std::size_t k = k0; k < k1; ++k) {
      a_new[k - k0] = P.inv_mass[k] * P.force[k] + grav;
      w_new[k - k0] = P.inv_inertia[k] * P.torque[k];
    }
    const IntegratorArrays arr{&a_new[0].x,      &w_new[0].x,
                               flat(P.pos, 0),   flat(P.vel, 0),
                               flat(P.omega, 0), P.derivs.blocks.data(),
                               3 * k0,           3 * k1};
    integrate_flat<kInt, true, true>(arr, dt);
    for (std::size_t k = k0; k < k1; ++k) {
      end_step<kInt, true>(R, k, dt, grav);
      begin_step<kInt, true>(R, k, dt);
    }
    const std::size_t n = P.size();
    EXPECT_TRUE(same_bits(P.pos, R.pos)) << k0 << ".." << k1;
    EXPECT_TRUE(same_bits(P.vel, R.vel)) << k0 << ".." << k1;
    EXPECT_TRUE(same_bits(P.omega, R.omega)) << k0 << ".." << k1;
    for (int d = 0; d < kDerivs; ++d)
      EXPECT_TRUE(same_bits(P.derivs.column(static_cast<Deriv>(d), n),
                            R.derivs.column(static_cast<Deriv>(d), n)))
          << k0 << ".." << k1 << ", derivative " << d;
  }
}
TEST(GearDerivs, LayerPassMatchesPerGrainGear) {
  layer_pass_matches_per_grain<Integrator::kGear>();
}
TEST(GearDerivs, LayerPassMatchesPerGrainVerlet) {
  layer_pass_matches_per_grain<Integrator::kVerlet>();
}

}  // namespace
