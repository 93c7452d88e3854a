// The engine: particle state, walls, parameters, neighbour list and contact histories, and one
// time step. The step is a template instantiated per (contact law, integrator); the choice is
// made once at setup (a function pointer), so nothing inside the step dispatches at run time.
#pragma once

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "contact_law.hpp"
#include "contact_table.hpp"
#include "finish.hpp"
#include "forces.hpp"
#include "integrators.hpp"
#include "neighbor.hpp"
#include "pair_avx512.hpp"
#include "pair_chunked.hpp"
#include "particles.hpp"
#include "range_exchange.hpp"
#include "schedule.hpp"
#include "step_profile.hpp"
#include "walls.hpp"

namespace hf {

// Instruction sets the pair kernel is compiled for. The default build stays portable (x86-64
// baseline); the AVX-512 variant of the same source is chosen at run time when the CPU has it.
// Both evaluate the same operations in the same order (no contraction into FMA: the build sets
// -ffp-contract=off), so they give the same bits; HOPPERFLOW_ISA=generic forces the portable one.
enum class Isa { kGeneric, kAvx512 };

inline Isa detect_isa() {
  if (const char* e = std::getenv("HOPPERFLOW_ISA"); e && std::string(e) == "generic")
    return Isa::kGeneric;
#if defined(__x86_64__) && defined(__GNUC__)
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq") &&
      __builtin_cpu_supports("avx512vl") && __builtin_cpu_supports("avx512bw"))
    return Isa::kAvx512;
#endif
  return Isa::kGeneric;
}

template <class Law, class Mat>
void pair_block_generic(ParticleArrays& P, NeighborList& nl, const Mat& mat, double dt, int b) {
  pair_block_chunked<Law>(P, nl, grain_policy(mat), dt, b);
}
#if defined(__x86_64__) && defined(__GNUC__)
template <class Law, class Mat, bool kJac = false>
HF_TARGET_AVX512 void pair_block_avx512(ParticleArrays& P, NeighborList& nl, const Mat& mat,
                                        double dt, int b, const UpperState* up) {
  if constexpr (std::is_same_v<Mat, UniformMaterial> || std::is_same_v<Mat, GrainsUniform>)
    avx512::pair_block<Law, kJac>(P, nl, grain_policy(mat), dt, b, up);
  else if constexpr (kJac)
    pair_block_jacobian<Law>(P, nl, mat, dt, b);
  else
    pair_block_chunked<Law>(P, nl, mat, dt, b);
}
#endif

template <class Law, Integrator kInt, class Mat>
int finish_layer_generic(ParticleArrays& P, NeighborList& nl, const WallSet& walls, WallContacts& W,
                         const Mat& mat, double dt, Vec3 g, int L, bool next, Vec3* a_new,
                         Vec3* w_new, StepProfile::Thread* prof, const Vec3a* down_f,
                         const Vec3a* down_t) {
  return finish_layer_body<Law, kInt>(P, nl, walls, W, mat, dt, g, L, next, a_new, w_new, prof,
                                      down_f, down_t);
}
#if defined(__x86_64__) && defined(__GNUC__)
template <class Law, Integrator kInt, class Mat>
HF_TARGET_AVX512 int finish_layer_avx512(ParticleArrays& P, NeighborList& nl, const WallSet& walls,
                                         WallContacts& W, const Mat& mat, double dt, Vec3 g, int L,
                                         bool next, Vec3* a_new, Vec3* w_new,
                                         StepProfile::Thread* prof, const Vec3a* down_f,
                                         const Vec3a* down_t) {
  return finish_layer_body<Law, kInt, Mat, true>(P, nl, walls, W, mat, dt, g, L, next, a_new, w_new,
                                                 prof, down_f, down_t);
}
#endif

struct EngineSettings {
  double dt = 1e-6;         // s
  Vec3 gravity{0, 0, -10};  // m/s^2
  double skin = 0;          // m; 0 = 0.2 x the mean radius
  Integrator integrator = Integrator::kGear;
  bool normal_damping = true;  // the A term of the normal force
  bool friction = true;        // tangential force, torques and rotation
  Isa isa = detect_isa();      // instruction set of the pair kernel (same results either way)
  // Grains all of one material but walls of others: the one-material pair kernels (same
  // results either way; false takes the general table, for the tests that show it).
  bool uniform_grain_kernels = true;
  // Copies for what two threads pass each other at their ranges' boundaries (range_exchange.hpp;
  // AVX-512 kernels, Gear and Verlet). Same results either way; false for the tests that show it.
  bool range_exchange = true;
};

// Thrown when the state stops being physical (NaN, or overlaps beyond what Hertz contact at this
// step can mean).
struct NumericalBlowup : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct Diagnostics {
  double time = 0;       // s
  double kinetic = 0;    // J, translation + rotation
  double elastic = 0;    // J, Hertz energy + tangential springs (k_t zeta^2 / 2), grains and walls
  double potential = 0;  // J, -sum m g.x
  std::size_t contacts = 0;  // touching grain-grain pairs
  std::size_t wall_contacts = 0;
  double max_overlap = 0;      // m
  double max_overlap_rel = 0;  // max overlap / radius of the smaller grain
  double max_speed = 0;        // m/s
  long rebuilds = 0;
};

class Engine {
 public:
  // Below this many grains a step runs on one thread: fork/join would cost more than it saves.
  static constexpr std::size_t kParallelMin = 256;

  ParticleArrays particles;
  WallSet walls;
  ParamTable params;
  EngineSettings settings;
  NeighborList neighbors;
  ContactTable table;
  WallContacts wall_contacts;
  long step_count = 0;

  double time() const { return static_cast<double>(step_count) * settings.dt; }

  // Prepares a fresh start: picks the step, builds the neighbour list and evaluates the initial
  // accelerations (with dt = 0 so no spring is advanced).
  void init() {
    select_step();
    if (settings.skin <= 0) {
      double rsum = 0;
      for (double r : particles.radius) rsum += r;
      settings.skin = particles.size() ? 0.2 * rsum / particles.size() : 1e-3;
    }
    neighbors.skin = settings.skin;
    neighbors.build(particles, walls, wall_contacts, table);
    eval_forces_(*this, 0.0);  // outside a parallel region the kernels run serially
    const bool rot = settings.friction;
    for (std::size_t k = 0; k < particles.size(); ++k) {
      particles.derivs.set(Deriv::kAcc, k,
                           particles.inv_mass[k] * particles.force[k] + settings.gravity);
      if (rot)
        particles.derivs.set(Deriv::kAlpha, k, particles.inv_inertia[k] * particles.torque[k]);
    }
  }

  // Re-attaches after a checkpoint restored the particles (in storage order), the neighbour
  // list with its reference positions and histories, and the wall candidates: nothing is
  // rebuilt, so the run continues to the bit as if it had never stopped.
  void resume() {
    select_step();
    neighbors.skin = settings.skin;
    neighbors.derive_constants(particles);
  }

  // Forces the next step to rebuild (after grains were moved or added by hand).
  void invalidate_neighbors() { neighbors.invalidate(); }

  // Ends every contact history of the flagged grains (indexed by storage order) and forces a
  // rebuild: for grains moved by hand.
  void forget_grains(const std::vector<std::uint8_t>& moved) {
    neighbors.forget_grains(moved, wall_contacts);
    invalidate_neighbors();
  }

  void step() { run(1); }

  // The blocks whose upper layer goes through the range boundary copies (range_exchange.hpp).
  const std::vector<int>& range_boundaries() const { return exchange_.boundaries(); }
  // Steps run with those copies, and how often the measured choice switched them on or off.
  long exchange_steps() const { return exchange_steps_; }
  long exchange_switches() const { return exchange_switches_; }
  const ExchangeChooser& exchange_choice() const { return exchange_choice_; }

  // nsteps steps in one parallel region. Between calls the state is that after a whole step.
  void run(long nsteps) {
    if (nsteps > 0) run_fn_(*this, nsteps);
  }

  // Per-phase wall time of the steps while `on` (see step_profile.hpp).
  struct {
    bool on = false;
    StepProfile data;
  } profile;

  // Throws NumericalBlowup if the state is no longer physical. Cheap enough for every output.
  void check_health() const { check_health(diagnostics()); }
  void check_health(const Diagnostics& d) const;

  // Whether a contact's tangential spring can exert a force. Without friction (mu_s = mu_d = 0)
  // the contact always slides with F_t = 0 and the spring is only the sliding rule's
  // bookkeeping, zeta = -gamma_t v_t / k_t: it stores no energy (counting it made a frictionless
  // oblique impact look as if its energy rose at its first contact).
  static bool can_grip(const PairParams& pp) { return pp.mu_s > 0 || pp.mu_d > 0; }
  Diagnostics diagnostics() const;

  // Hertz collision time (s) of two typical grains meeting at speed v (m/s).
  double hertz_contact_time(double v) const;

  // The cause-and-remedy sentence of a blow-up message (safe time step included).
  std::string blowup_advice(double vmax) const;

  // Time-step limits (s) of the integrator in use, for the scene's most demanding grain-grain
  // contact (its smallest grain, each material pair) at impact speed v (m/s): `limit` the
  // predicted largest stable step, `safe` the step to advise; `cause` says what sets them.
  struct StepLimits {
    double limit = 0, safe = 0;
    std::string cause;
  };
  StepLimits step_limits(double v) const;

  // Mean grain radius (m) and mass (kg), for the time-scale estimates.
  std::pair<double, double> mean_radius_and_mass() const {
    double r = 0, m = 0;
    for (std::size_t k = 0; k < particles.size(); ++k) {
      r += particles.radius[k];
      m += particles.mass[k];
    }
    const double n = static_cast<double>(std::max<std::size_t>(1, particles.size()));
    return {r / n, m / n};
  }

 private:
  using RunFn = void (*)(Engine&, long);
  using ForceFn = void (*)(Engine&, double);
  RunFn run_fn_ = nullptr;
  ForceFn eval_forces_ = nullptr;
  StepSchedule schedule_;
  RangeExchange exchange_;
  ExchangeChooser exchange_choice_;
  long exchange_steps_ = 0, exchange_switches_ = 0;
  // Per thread and step parity: did a grain of this thread move more than skin/2 (one cache
  // line per thread, so flags of different threads never share one).
  struct alignas(64) MovedFlag {
    int v[2] = {0, 0};
  };
  std::vector<MovedFlag> moved_;
  // Per thread: the new accelerations of the layer being finished (finish.hpp). A layer's
  // component q is put at double q mod 8 of a line (see at()), so the integrator's whole blocks
  // of 8 components read one aligned line of each, as they do of positions and velocities.
  struct LayerScratch {
    Vec3Array a_new, w_new;  // 3 spare grains for the shift
    static Vec3* at(Vec3Array& v, std::size_t k0) {
      return reinterpret_cast<Vec3*>(reinterpret_cast<double*>(v.data()) + (3 * k0 & 7));
    }
  };
  std::vector<LayerScratch> scratch_;
  std::uint8_t grain_material_ = 0;  // every grain's, when GrainsUniform is chosen
  std::size_t grains_selected_ = 0;  // how many grains there were when the step was chosen
  long planned_for_ = -1;            // the list (neighbors.version) the schedule was planned for

  template <class Law, class Mat>
  static void eval_forces(Engine& e, double dt) {
    const Mat mat = e.material_policy<Mat>();
    compute_pair_forces<Law>(e.particles, e.neighbors, mat, dt);
    compute_wall_forces<Law>(e.particles, e.walls, e.wall_contacts, mat, dt);
  }

  template <class Mat>
  Mat material_policy() const {
    if constexpr (std::is_same_v<Mat, UniformMaterial>)
      return UniformMaterial{params.get(0, 0)};
    else if constexpr (std::is_same_v<Mat, GrainsUniform>)
      return GrainsUniform{params.get(grain_material_, grain_material_), &params};
    else
      return MaterialTable{&params};
  }

  // Block costs for the schedule: pairs, grains and wall candidates, weighted by their measured
  // relative costs in a flowing hopper.
  void plan_schedule(int nthreads) {
    const NeighborList& nl = neighbors;
    std::vector<double> cost(nl.blocks());
    for (int b = 0; b < nl.blocks(); ++b)
      cost[b] = (nl.block_begin[b + 1] - nl.block_begin[b]) +
                1.0 * (nl.layer_begin[b + 1] - nl.layer_begin[b]) +
                1.0 * (wall_contacts.layer_begin[b + 1] - wall_contacts.layer_begin[b]);
    schedule_.plan(cost, nthreads);
    planned_for_ = nl.version;
    if (moved_.size() < std::size_t(nthreads)) moved_.resize(nthreads);
    std::size_t widest = 1;
    for (int b = 0; b < nl.blocks(); ++b)
      widest = std::max<std::size_t>(widest, nl.layer_begin[b + 1] - nl.layer_begin[b]);
    scratch_.resize(std::max<std::size_t>(scratch_.size(), nthreads));
    for (LayerScratch& sc : scratch_)
      if (sc.a_new.size() < widest + 3) {
        sc.a_new.resize(widest + 3);
        sc.w_new.resize(widest + 3);
      }
  }

  // Finishes layer L (finish.hpp) with this thread's scratch; ORs the skin check into `moved`.
  template <class Law, Integrator kInt, class Mat>
  static void finish_layer(Engine& e, const Mat& mat, int L, bool next, int tid, int& moved,
                           StepProfile::Thread* prof) {
    LayerScratch& sc = e.scratch_[tid];
    const std::size_t k0 = e.neighbors.layer_begin[L];
    Vec3* const a_new = LayerScratch::at(sc.a_new, k0);
    Vec3* const w_new = LayerScratch::at(sc.w_new, k0);
    const Vec3a *down_f = e.exchange_.down_force(L), *down_t = e.exchange_.down_torque(L);
#if defined(__x86_64__) && defined(__GNUC__)
    if (e.settings.isa == Isa::kAvx512)
      moved |= finish_layer_avx512<Law, kInt>(e.particles, e.neighbors, e.walls, e.wall_contacts,
                                              mat, e.settings.dt, e.settings.gravity, L, next,
                                              a_new, w_new, prof, down_f, down_t);
    else
#endif
      moved |= finish_layer_generic<Law, kInt>(e.particles, e.neighbors, e.walls, e.wall_contacts,
                                               mat, e.settings.dt, e.settings.gravity, L, next,
                                               a_new, w_new, prof, down_f, down_t);
    e.exchange_.after_finish(e.particles, e.neighbors, L);
  }

  // Whether the range boundary copies can serve this step: the AVX-512 pair kernel reads them,
  // and the implicit-damping finish would need its damping blocks' down halves copied too.
  template <Integrator kInt>
  bool exchange_applies(int nthreads) const {
    return settings.range_exchange && settings.isa == Isa::kAvx512 &&
           kInt != Integrator::kImplicitDamping && nthreads > 1;
  }
  // After a plan, at each run's start and when the measured choice changes (one thread, the
  // others not in the step): the copies on or off, filled from the arrays.
  template <Integrator kInt>
  void setup_exchange(int nthreads) {
    const bool on = exchange_applies<kInt>(nthreads) && exchange_choice_.use() &&
                    schedule_.threads() == nthreads && planned_for_ == neighbors.version;
    schedule_.set_swap(on);
    exchange_.setup(particles, neighbors, on ? schedule_.boundaries() : std::vector<int>{});
  }

  // nsteps steps in one parallel region: the first step starts with a prediction pass; each
  // step then rebuilds the list if a grain moved too far, and runs the blocks and layer finishes
  // through the schedule (which also starts the next step); one barrier ends each step.
  template <class Law, Integrator kInt, class Mat>
  static void run_impl(Engine& e, long nsteps) {
    constexpr bool rot = Law::TangentialLaw::kHasFriction;
    ParticleArrays& P = e.particles;
    NeighborList& nl = e.neighbors;
    const double dt = e.settings.dt;
    const std::size_t n = P.size();
    if constexpr (std::is_same_v<Mat, GrainsUniform>)
      if (n != e.grains_selected_) {  // grains added since: they may be of another material
        e.select_step();
        e.run_fn_(e, nsteps);
        return;
      }
    const Mat mat = e.material_policy<Mat>();
    const bool have_ref = nl.ref_pos.size() == n;
    const double lim2 = nl.rebuild_lim2();
    const bool have_near = nl.filtered() && nl.filter_pos.size() == n;
    const double near2 = nl.refilter_lim2();
#pragma omp parallel if (n >= kParallelMin)
    {
      const int tid = omp_get_thread_num(), nt = omp_get_num_threads();
#pragma omp single
      {
        if (e.moved_.size() < std::size_t(nt)) e.moved_.resize(nt);
        if (e.profile.on && int(e.profile.data.threads.size()) != nt) e.profile.data.reset(nt);
      }
      StepProfile::Thread* prof = e.profile.on ? &e.profile.data.threads[tid] : nullptr;
      double t = prof ? StepProfile::now() : 0.0;
      // The skin check's bits (NeighborList::kRebuild, kRefilter).
      int over = (have_ref ? 0 : NeighborList::kRebuild) |
                 (have_near || !nl.near_list ? 0 : NeighborList::kRefilter);
#pragma omp for schedule(static) nowait
      for (std::size_t k = 0; k < n; ++k) {
        begin_step<kInt, rot>(P, k, dt);
        if (have_ref) over |= nl.moved_past_skin(k, P.pos[k], lim2);
        if (have_near) over |= nl.moved_past_near(k, P.pos[k], near2);
      }
      e.moved_[tid].v[0] = over;
      if (tid == 0 && e.schedule_.threads() == nt && e.planned_for_ == nl.version)
        e.schedule_.reset_claims(0);  // step 0's
      profile_mark(prof, StepProfile::kPredict, t);
#pragma omp barrier
#pragma omp single
      e.setup_exchange<kInt>(nt);  // the prediction changed the state the copies hold
      profile_mark(prof, StepProfile::kWait, t);
      const bool choose = e.exchange_applies<kInt>(nt);
      double step_start = 0;  // thread 0's, for the exchange's choice
      bool step_counts = false;
      for (long s = 0; s < nsteps; ++s) {
        const int par = static_cast<int>(s & 1);
        int rebuild = 0;
        for (int q = 0; q < nt; ++q) rebuild |= e.moved_[q].v[par];
        if (choose) {  // thread 0 times the steps and, at a window's start, makes the choice
          const bool window = (e.step_count + s) % ExchangeChooser::kWindow == 0;
          if (tid == 0) {
            const double now = StepProfile::now();
            if (step_counts) e.exchange_choice_.add(now - step_start);
            step_start = now;
            if (window && e.exchange_choice_.next_window()) {
              e.setup_exchange<kInt>(nt);
              ++e.exchange_switches_;
            }
            step_counts = rebuild == 0 && !window;  // a window's first step may copy
          }
          if (window) {  // the same s on every thread
#pragma omp barrier
          }
        }
        if (rebuild & NeighborList::kRebuild)
          nl.build(P, e.walls, e.wall_contacts, e.table);
        else if (rebuild & NeighborList::kRefilter)
          nl.refilter(P);
        if (rebuild || e.schedule_.threads() != nt || e.planned_for_ != nl.version) {
#pragma omp barrier
#pragma omp single
          {
            e.plan_schedule(nt);
            e.setup_exchange<kInt>(nt);
          }
          profile_mark(prof, StepProfile::kRebuild, t);
        } else if (tid == 0) {
          e.schedule_.reset_claims(par ^ 1);  // used at step s + 1, after this step's barrier
        }
        const bool next = s + 1 < nsteps;
        int moved = 0;
        for (int b; (b = e.schedule_.claim(par, tid)) >= 0;) {
          // The implicit damping adds each contact's damping block: the AVX-512 kernel does,
          // else the plain per-pair kernel (the portable chunked kernel has no such variant).
          constexpr bool kJac = kInt == Integrator::kImplicitDamping;
#if defined(__x86_64__) && defined(__GNUC__)
          if (e.settings.isa == Isa::kAvx512)
            pair_block_avx512<Law, Mat, kJac>(P, nl, mat, dt, b, e.exchange_.upper_state(b));
          else
#endif
              if constexpr (kJac)
            pair_block_jacobian<Law>(P, nl, mat, dt, b);
          else
            pair_block_generic<Law>(P, nl, mat, dt, b);
          e.exchange_.after_block(nl, n, b);  // before arrive(): the finish of b + 1 reads it
          profile_mark(prof, StepProfile::kPairs, t);
          if (e.schedule_.arrive(b)) finish_layer<Law, kInt>(e, mat, b, next, tid, moved, prof);
          if (b + 1 < nl.blocks() && e.schedule_.arrive(b + 1))
            finish_layer<Law, kInt>(e, mat, b + 1, next, tid, moved, prof);
          if (prof) t = StepProfile::now();
        }
        e.moved_[tid].v[par ^ 1] = moved;
        if (next) e.exchange_.prefetch(nl, e.schedule_.first_block(tid));
        if (choose && tid == 0) e.exchange_steps_ += e.exchange_.active();
#pragma omp barrier
        profile_mark(prof, StepProfile::kWait, t);
      }
    }
    if (e.profile.on) e.profile.data.steps += nsteps;
    e.step_count += nsteps;
  }

  template <class Law, class Mat>
  static RunFn run_for(Integrator i) {
    switch (i) {
      case Integrator::kGear:
        return &run_impl<Law, Integrator::kGear, Mat>;
      case Integrator::kVerlet:
        return &run_impl<Law, Integrator::kVerlet, Mat>;
      case Integrator::kImplicitDamping:
        return &run_impl<Law, Integrator::kImplicitDamping, Mat>;
    }
    return nullptr;
  }

  template <class Law>
  void select_for_law() {
    grains_selected_ = particles.size();
    const auto& m = particles.material;
    if (params.materials() <= 1) {
      eval_forces_ = &eval_forces<Law, UniformMaterial>;
      run_fn_ = run_for<Law, UniformMaterial>(settings.integrator);
    } else if (settings.uniform_grain_kernels && !m.empty() &&
               std::all_of(m.begin(), m.end(), [&](std::uint8_t x) { return x == m[0]; })) {
      grain_material_ = m[0];
      eval_forces_ = &eval_forces<Law, GrainsUniform>;
      run_fn_ = run_for<Law, GrainsUniform>(settings.integrator);
    } else {
      eval_forces_ = &eval_forces<Law, MaterialTable>;
      run_fn_ = run_for<Law, MaterialTable>(settings.integrator);
    }
  }

  // Picks the step's kernels. It takes the address of every variant (laws x materials x
  // integrators x instruction sets), so it is compiled in one translation unit only,
  // kernels/engine_dispatch.cpp (library hf_engine): a file that includes this header does not
  // instantiate the kernels unless it calls them itself.
  void select_step();
};

#ifdef HOPPERFLOW_ENGINE_DISPATCH
void Engine::select_step() {
  neighbors.acc.with_damping = settings.integrator == Integrator::kImplicitDamping;
  if (settings.friction) {
    if (settings.normal_damping)
      select_for_law<ContactLaw<HertzNormal<true>, CundallStrack>>();
    else
      select_for_law<ContactLaw<HertzNormal<false>, CundallStrack>>();
  } else {
    if (settings.normal_damping)
      select_for_law<ContactLaw<HertzNormal<true>, Frictionless>>();
    else
      select_for_law<ContactLaw<HertzNormal<false>, Frictionless>>();
  }
}
#endif

inline Diagnostics Engine::diagnostics() const {
  const ParticleArrays& P = particles;
  Diagnostics d;
  d.time = time();
  d.rebuilds = neighbors.rebuilds;
  for (std::size_t k = 0; k < P.size(); ++k) {
    d.kinetic += 0.5 * P.mass[k] * norm2(P.vel[k]) + 0.5 * norm2(P.omega[k]) / P.inv_inertia[k];
    d.potential -= P.mass[k] * dot(settings.gravity, P.pos[k]);
    d.max_speed = std::max(d.max_speed, norm(P.vel[k]));
  }
  // Over the whole Verlet list: the corrected positions seen here are not the predicted ones
  // the near list was checked against.
  neighbors.for_each_listed([&](Pair q, Vec3 zeta, std::uint8_t) {
    const auto [i, j] = q;
    const double rsum = P.radius[i] + P.radius[j];
    const double xi = rsum - norm(P.pos[j] - P.pos[i]);
    if (xi <= 0) return;
    ++d.contacts;
    const PairParams& pp = params.get(P.material[i], P.material[j]);
    d.elastic += HertzNormal<false>::energy(pp, xi, std::sqrt(P.radius[i] * P.radius[j] / rsum));
    if (can_grip(pp)) d.elastic += 0.5 * pp.k_t * norm2(zeta);
    d.max_overlap = std::max(d.max_overlap, xi);
    d.max_overlap_rel = std::max(d.max_overlap_rel, xi / std::min(P.radius[i], P.radius[j]));
  });
  // Only wall candidates can touch a wall (neighbor.hpp); the margin of a whole skin covers the
  // corrected positions seen here as well as the predicted ones the step uses.
  const WallContacts& W = wall_contacts;
  for (std::size_t c = 0; c < W.size(); ++c) {
    const std::size_t k = W.grain[c];
    const int w = W.wall[c];
    if (!walls.enabled(w)) continue;
    const double xi = P.radius[k] - walls.gap(w, P.pos[k]).d;
    if (xi <= 0) continue;
    ++d.wall_contacts;
    const PairParams& pp = params.get(P.material[k], walls.material(w));
    d.elastic += HertzNormal<false>::energy(pp, xi, std::sqrt(P.radius[k]));
    if (can_grip(pp)) d.elastic += 0.5 * pp.k_t * norm2(W.zeta[c]);
    d.max_overlap = std::max(d.max_overlap, xi);
    d.max_overlap_rel = std::max(d.max_overlap_rel, xi / P.radius[k]);
  }
  return d;
}

inline double Engine::hertz_contact_time(double v) const {
  // Two grains of the mean radius and mass; E_eff of material 0 with itself.
  const auto [r, m] = mean_radius_and_mass();
  const double m_eff = 0.5 * m, r_eff = 0.5 * r, E = params.get(0, 0).E_eff;
  // For F = E_eff sqrt(R_eff) xi^1.5: t_c = 2.9433 xi_max / v with
  // xi_max = (5 m_eff v^2 / (4 E_eff sqrt(R_eff)))^(2/5), i.e.
  // t_c = 2.9433 (5/4)^(2/5) (m_eff^2 / (R_eff E_eff^2 v))^(1/5) = 3.218 (...)^(1/5).
  // (Landau-Lifshitz's 2.87 belongs to F = (4/3) E* sqrt(R) xi^1.5; the paper's E_eff already
  // holds the 4/3.)
  return 3.2181 * std::pow(m_eff * m_eff / (r_eff * E * E * std::max(v, 1e-3)), 0.2);
}

inline void Engine::check_health(const Diagnostics& d) const {
  const ParticleArrays& P = particles;
  double vmax = 0, rmin = 1e300;
  std::size_t bad = P.size();
  for (std::size_t k = 0; k < P.size(); ++k) {
    const double v = norm(P.vel[k]);
    if (!std::isfinite(v) || !std::isfinite(norm(P.pos[k]))) {
      bad = k;
      break;
    }
    vmax = std::max(vmax, v);
    rmin = std::min(rmin, P.radius[k]);
  }
  const double worst = bad == P.size() ? d.max_overlap_rel : 0.0;
  // A grain that moves more than a tenth of the smallest radius in one step can pass through
  // contacts: no integrator is meaningful then.
  const bool too_fast = bad == P.size() && vmax * settings.dt > 0.1 * rmin;
  if (bad == P.size() && worst < 0.2 && !too_fast) return;
  std::ostringstream m;
  m << "numerical blow-up at t = " << time() << " s (step " << step_count << "): ";
  if (bad != P.size())
    m << "grain id " << P.id[bad] << " has a non-finite position or velocity";
  else if (worst >= 0.2)
    m << "an overlap reached " << worst << " of a grain radius";
  else
    m << "a grain moves at " << vmax << " m/s, more than 0.1 radius per step";
  throw NumericalBlowup(m.str() + blowup_advice(vmax));
}

// The limits come from two time scales of a contact of the smallest grain (mass m, radius r;
// m_eff = m / 2, R_eff = r / 2), per material pair:
//  - the dashpot's, q = m_eff / c with c = A E_eff sqrt(R_eff xi) at xi = 1 % of r, the overlaps
//    of a dense bed of the paper's grains (scaled as E_eff^(-2/3) for other stiffnesses). Explicit
//    schemes need dt below a fraction of q: on the flowing paper hopper (q = 1.2e-5 s) Gear runs at
//    2e-6 s and blows up at 3e-6 s (limit 0.25 q), velocity Verlet runs at 1e-5 s and blows up at
//    2e-5 s (limit 1.5 q). The implicit damping has no such limit.
//  - the tangential spring's, 1 / omega_t with omega_t = sqrt(k_t / (2/7 m_eff)) (a sphere's
//    contact point; explicit in every integrator): limit 1 / omega_t, safe 0.2 / omega_t;
//  - the Hertz collision time t_c(v): every integrator must resolve the collision; beyond
//    t_c / 10 the onset of a contact at speed v is crossed in too few steps (the implicit damping
//    blows up at 5e-5 s in a head-on paper collision at 1 m/s, t_c = 5.7e-4 s).
// Safe steps: 0.16 q (Gear), 0.8 q (Verlet), and t_c / 50 (t_c / 25 for the implicit damping,
// whose restitution is within 2 % of the exact one there).
inline Engine::StepLimits Engine::step_limits(double v) const {
  double rmin = 1e300, m = 0;
  for (std::size_t k = 0; k < particles.size(); ++k)
    if (particles.radius[k] < rmin) {
      rmin = particles.radius[k];
      m = particles.mass[k];
    }
  StepLimits out;
  if (particles.size() == 0 || params.materials() == 0) {
    out.limit = out.safe = 1e300;
    out.cause = "no grains";
    return out;
  }
  const double m_eff = 0.5 * m, r_eff = 0.5 * rmin;
  double q = 1e300, tc = 1e300, wt = 0;
  // Only the pairs that can touch: a grain material with a grain or a wall material (a stiff
  // wall material's wall-wall pair never occurs and must not set the step). Without grains yet,
  // every pair.
  const int nm = params.materials();
  std::vector<char> grain_mat(nm, 0), wall_mat(nm, 0);
  for (const std::uint8_t m : particles.material)
    if (m < nm) grain_mat[m] = 1;
  for (int w = 0; w < walls.count(); ++w)
    if (walls.material(w) >= 0 && walls.material(w) < nm) wall_mat[walls.material(w)] = 1;
  const bool any_grain = particles.size() > 0;
  for (int a = 0; a < nm; ++a)
    for (int b = 0; b < nm; ++b) {
      if (any_grain && !(grain_mat[a] && (grain_mat[b] || wall_mat[b]))) continue;
      const PairParams& pp = params.get(a, b);
      // The overlap of a loaded contact: 1 % of r in a bed of the paper's grains (E_eff =
      // 5e7 Pa), scaling as Hertz's static overlap, E_eff^(-2/3), for other stiffnesses.
      const double xi_rel =
          std::clamp(0.01 * std::pow(5e7 / std::max(pp.E_eff, 1.0), 2.0 / 3.0), 1e-4, 0.05);
      const double c = pp.E_eff * std::sqrt(r_eff * xi_rel * rmin) * pp.A;
      if (settings.normal_damping && c > 0) q = std::min(q, m_eff / c);
      // The tangential spring at the contact point of two spheres: effective mass 2/7 m_eff.
      if (settings.friction && pp.k_t > 0) wt = std::max(wt, std::sqrt(3.5 * pp.k_t / m_eff));
      if (pp.E_eff > 0)
        tc = std::min(
            tc, 3.2181 * std::pow(m_eff * m_eff / (r_eff * pp.E_eff * pp.E_eff * std::max(v, 1e-3)),
                                  0.2));
    }
  double fq_limit = 0, fq_safe = 0, tc_safe = tc / 50;
  switch (settings.integrator) {
    case Integrator::kGear:
      fq_limit = 0.25, fq_safe = 0.16;
      break;
    case Integrator::kVerlet:
      fq_limit = 1.5, fq_safe = 0.8;
      break;
    case Integrator::kImplicitDamping:
      tc_safe = tc / 25;
      break;
  }
  const double q_limit = fq_limit > 0 ? fq_limit * q : 1e300;
  const double q_safe = fq_safe > 0 ? fq_safe * q : 1e300;
  // Every integrator treats the tangential spring explicitly: dt omega_t below 1 (limit), 0.2
  // (safe). For the paper's k_t = 100 N/m, 1 / omega_t = 2.4 ms: never binding.
  const double t_limit = wt > 0 ? 1.0 / wt : 1e300, t_safe = wt > 0 ? 0.2 / wt : 1e300;
  out.limit = std::min({q_limit, tc / 10, t_limit});
  out.safe = std::min({q_safe, tc_safe, t_safe});
  std::ostringstream cause;
  if (t_limit <= std::min(q_limit, tc / 10))
    cause << "the tangential spring (k_t = " << params.get(0, 0).k_t
          << " N/m, 1 / omega_t = " << t_limit << " s)";
  else if (q_limit < tc / 10)
    cause << "the normal damping (m_eff / c = " << q
          << " s at 1 % overlap, A = " << params.get(0, 0).A << " s), which the "
          << integrator_name(settings.integrator) << " integrator treats explicitly";
  else
    cause << "the contact stiffness (Hertz collision time " << tc << " s at " << v << " m/s)";
  out.cause = cause.str();
  return out;
}

// Cause and remedy, appended to every blow-up message.
inline std::string Engine::blowup_advice(double vmax) const {
  const double v = std::min(std::max(vmax, 1.0), 10.0);
  const StepLimits L = step_limits(v);
  std::ostringstream out;
  out << ". Likely cause: the time step dt = " << settings.dt << " s is too large for the "
      << integrator_name(settings.integrator) << " integrator with these contacts (predicted limit "
      << L.limit << " s, set by " << L.cause
      << "), or grains were placed overlapping. A safe time step is about " << L.safe << " s"
      << (settings.integrator == Integrator::kImplicitDamping
              ? "."
              : "; the implicit_damping integrator allows larger steps with the paper's damping.");
  return out.str();
}

}  // namespace hf
