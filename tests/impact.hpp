// The head-on impact of two of the paper's grains (or of one on a plane): the independent
// high-accuracy reference (Boost.odeint, Dormand-Prince 5(4) at 1e-13) and the engine's run of
// the same impact. Shared by the contact-physics tests and by the trade table
// (bench/impact_table.cpp).
#pragma once

#include <algorithm>
#include <array>
#include <boost/numeric/odeint.hpp>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "engine.hpp"

namespace hf_impact {

using hf::Vec3;

// ---- The paper's material -------------------------------------------------------------------
constexpr double kE = 1e8;          // Pa, E_i of every material
constexpr double kEeff = 0.5 * kE;  // Pa, (1/E_i + 1/E_j)^-1 for two equal materials
constexpr double kR = 0.005;        // m
constexpr double kRho = 8000;       // kg/m^3
constexpr double kMuS = 0.8, kMuD = 0.6;
constexpr double kKt = 100;      // N/m
constexpr double kGammaT = 0.1;  // kg/s
constexpr double kA = 0.01;      // s
constexpr double kDt = 1e-6;     // s
constexpr double kG = 10;        // m/s^2

inline double grain_mass() {
  return kRho * 4.0 / 3.0 * M_PI * kR * kR * kR;
}
inline double grain_inertia() {
  return 0.4 * grain_mass() * kR * kR;
}

inline hf::PairParams paper_pair(double A = kA, double mu_s = kMuS, double mu_d = kMuD) {
  return {kEeff, A, kKt, kGammaT, mu_s, mu_d};
}

// A one-material engine (grains and walls share material 0), paper settings unless changed.
inline hf::Engine make_engine(const hf::PairParams& p) {
  hf::Engine e;
  e.params = hf::ParamTable(1);
  e.params.set(0, 0, p);
  e.settings.dt = kDt;
  e.settings.gravity = {0, 0, -kG};
  return e;
}

// Storage index of the grain with persistent id `id` (the neighbour list re-sorts the arrays).
inline std::size_t index_of(const hf::ParticleArrays& P, std::uint32_t id) {
  for (std::size_t k = 0; k < P.size(); ++k)
    if (P.id[k] == id) return k;
  throw std::runtime_error("grain id " + std::to_string(id) + " not found");
}

// ---- Hertz analytics ------------------------------------------------------------------------
// Elastic impact at speed v for F = E_eff sqrt(R_eff) xi^(3/2): energy conservation,
// m_eff v^2 / 2 = (2/5) E_eff sqrt(R_eff) xi_max^(5/2), gives the peak overlap
inline double hertz_xi_max(double m_eff, double r_eff, double v) {
  return std::pow(5.0 * m_eff * v * v / (4.0 * kEeff * std::sqrt(r_eff)), 0.4);
}
// and the contact time t_c = C xi_max / v with C = 2 int_0^1 dx / sqrt(1 - x^(5/2)).
// Closed form of the integral: int_0^1 (1 - x^a)^(-1/2) dx = Gamma(1 + 1/a) Gamma(1/2) /
// Gamma(1/a + 1/2), a = 5/2.
inline double hertz_tc_constant_gamma() {
  return 2.0 * std::tgamma(1.4) * std::sqrt(M_PI) / std::tgamma(0.9);
}
// The same integral by quadrature (independent of the Gamma identity): with x = 1 - s^2 it
// becomes 2 int_0^1 2 s ds / sqrt(1 - (1 - s^2)^(5/2)), a smooth integrand (-> 2/sqrt(5/2) at
// s = 0), integrated by composite Simpson.
inline double hertz_tc_constant_quadrature() {
  auto f = [](double s) {
    if (s < 1e-8) return 2.0 / std::sqrt(2.5);
    return 2.0 * s / std::sqrt(1.0 - std::pow(1.0 - s * s, 2.5));
  };
  const int n = 20000;  // even
  const double h = 1.0 / n;
  double sum = f(0.0) + f(1.0);
  for (int k = 1; k < n; ++k) sum += (k % 2 ? 4.0 : 2.0) * f(k * h);
  return 2.0 * sum * h / 3.0;
}

// ---- Independent reference for the viscoelastic impact ----------------------------------------
// The two-body equation m_eff xi'' = -max(0, E_eff sqrt(R_eff) sqrt(xi) (xi + A xi')),
// xi(0) = 0, xi'(0) = v, scaled by the elastic xi_max (length) and xi_max / v (time):
//   x'' = -(5/4) max(0, sqrt(x) (x + a x')),  x(0) = 0, x'(0) = 1,  a = A v / xi_max.
// Integrated with Boost.odeint's Dormand-Prince 5(4) with dense output at 1e-13 tolerances; the
// end of contact (x back to 0) and the peak (x' = 0) are located by bisection on the dense
// output. Returns restitution e = -x'(end), scaled duration and scaled peak overlap.
struct ReferenceImpact {
  double e = 0, tau_c = 0, x_max = 0;
};

inline ReferenceImpact reference_impact(double a) {
  namespace odeint = boost::numeric::odeint;
  using State = std::array<double, 2>;
  auto rhs = [a](const State& s, State& ds, double) {
    const double x = std::max(s[0], 0.0);
    const double f = std::sqrt(x) * (x + a * s[1]);
    ds[0] = s[1];
    ds[1] = -1.25 * std::max(0.0, f);
  };
  auto stepper = odeint::make_dense_output(1e-13, 1e-13, odeint::runge_kutta_dopri5<State>());
  stepper.initialize(State{0.0, 1.0}, 0.0, 1e-6);
  // Bisection on the dense output for the first root of component c in (t0, t1].
  auto root = [&](double t0, double t1, int c) {
    State s;
    for (int it = 0; it < 200 && t1 - t0 > 1e-15 * t1; ++it) {
      const double tm = 0.5 * (t0 + t1);
      stepper.calc_state(tm, s);
      (s[c] > 0 ? t0 : t1) = tm;
    }
    return 0.5 * (t0 + t1);
  };
  ReferenceImpact r;
  bool peaked = false;
  for (int steps = 0; steps < 10000000; ++steps) {
    const auto [t0, t1] = stepper.do_step(rhs);
    const State s = stepper.current_state();
    if (!peaked && s[1] <= 0) {
      State p;
      stepper.calc_state(root(t0, t1, 1), p);
      r.x_max = p[0];
      peaked = true;
    }
    if (s[0] <= 0) {
      r.tau_c = root(t0, t1, 0);
      State q;
      stepper.calc_state(r.tau_c, q);
      r.e = -q[1];
      return r;
    }
  }
  throw std::runtime_error("reference impact did not end");
}

// ---- Engine impacts ---------------------------------------------------------------------------
struct EngineImpact {
  double e = 0;          // separation speed / approach speed
  double t_contact = 0;  // s, first touch to separation, interpolated between steps
  double xi_max = 0;     // m, peak overlap (parabola through the three largest samples)
  bool separated = false;
};

enum class Target { kGrain, kPlane };

// Head-on impact at approach speed v without gravity: two equal grains (m_eff = m/2,
// R_eff = R/2) or one grain on a plane (m_eff = m, R_eff = R). phase in [0, 1): where between
// two steps the first touch falls (the gap closes in 20 + phase steps).
inline EngineImpact engine_impact(Target target, double v, const hf::PairParams& p,
                                  hf::Integrator integrator, double dt, bool damping, bool friction,
                                  double phase = 0.5) {
  hf::Engine e = make_engine(p);
  e.settings.dt = dt;
  e.settings.gravity = {0, 0, 0};
  e.settings.integrator = integrator;
  e.settings.normal_damping = damping;
  e.settings.friction = friction;
  const double gap0 = (20.0 + phase) * v * dt;  // first touch after about 20 steps
  if (target == Target::kGrain) {
    e.particles.add(0, {-kR - 0.5 * gap0, 0, 0}, {0.5 * v, 0, 0}, {}, kR, kRho, 0);
    e.particles.add(1, {kR + 0.5 * gap0, 0, 0}, {-0.5 * v, 0, 0}, {}, kR, kRho, 0);
  } else {
    e.walls.planes.push_back({{0, 0, 0}, {1, 0, 0}, 0, true});
    e.particles.add(0, {kR + gap0, 0, 0}, {-v, 0, 0}, {}, kR, kRho, 0);
  }
  e.init();
  const hf::ParticleArrays& P = e.particles;
  auto overlap = [&] {
    if (target == Target::kPlane) return kR - P.pos[0].x;
    return 2 * kR - (P.pos[index_of(P, 1)].x - P.pos[index_of(P, 0)].x);
  };
  auto separation_speed = [&] {
    if (target == Target::kPlane) return P.vel[0].x;
    return P.vel[index_of(P, 1)].x - P.vel[index_of(P, 0)].x;
  };
  EngineImpact r;
  std::vector<double> xi;
  double prev = overlap(), t_start = 0;
  bool touched = false;
  for (long s = 0; s < 2000000; ++s) {
    e.step();
    const double now = overlap();
    if (!touched && now > 0) {
      touched = true;
      t_start = e.time() - dt * now / (now - prev);
    }
    if (touched) xi.push_back(now);
    if (touched && now <= 0) {
      r.t_contact = e.time() - dt * now / (now - prev) - t_start;
      r.separated = true;
      break;
    }
    prev = now;
  }
  r.e = separation_speed() / v;
  const auto k = static_cast<std::size_t>(std::max_element(xi.begin(), xi.end()) - xi.begin());
  r.xi_max = xi.empty() ? 0 : xi[k];
  if (k > 0 && k + 1 < xi.size()) {
    const double ym = xi[k - 1], y0 = xi[k], yp = xi[k + 1];
    const double d = ym - 2 * y0 + yp;
    if (d < 0) r.xi_max = y0 - (ym - yp) * (ym - yp) / (8 * d);
  }
  return r;
}

// Two grains (radius R, 8000 kg/m^3, k_t = 100 N/m, gamma_t = 0.1 kg/s, mu = 0.5, E, A) meeting
// head-on at speed v without gravity: the stability map's closed scene.
inline hf::Engine stability_engine(hf::Integrator integ, double E, double A, double R, double v,
                                   double dt, double k_t = 100, double mu = 0.5, double v_t = 0) {
  hf::Engine e;
  e.params = hf::ParamTable(1);
  e.params.set(0, 0, {0.5 * E, A, k_t, 0.1, mu, mu});
  e.settings.dt = dt;
  e.settings.integrator = integ;
  e.settings.gravity = {0, 0, 0};
  e.settings.normal_damping = A > 0;
  const double gap = 20.5 * v * dt;
  // v_t: a tangential (y) relative velocity, for an oblique impact that loads the spring.
  e.particles.add(0, {-R - 0.5 * gap, 0, 0}, {0.5 * v, 0.5 * v_t, 0}, {0, 0, 0}, R, 8000, 0);
  e.particles.add(1, {R + 0.5 * gap, 0, 0}, {-0.5 * v, -0.5 * v_t, 0}, {0, 0, 0}, R, 8000, 0);
  e.init();
  return e;
}

inline double total_energy(const hf::Engine& e) {
  const hf::Diagnostics d = e.diagnostics();
  return d.kinetic + d.elastic;
}

// Runs the impact to separation (or 3 contact times, at most 2e5 steps); true when the state
// stays finite, check_health() passes and the energy never rises 1e-3 above its start.
inline bool impact_stays_physical(hf::Integrator integ, double E, double A, double R, double v,
                                  double dt, double k_t = 100, double mu = 0.5, double v_t = 0) {
  hf::Engine e = stability_engine(integ, E, A, R, v, dt, k_t, mu, v_t);
  const double tc = e.hertz_contact_time(v);
  // Overdamped contacts last ~A; cap the work at 2e5 steps.
  const double span = std::min(3.0 * std::max(tc, std::min(A, 0.02)) + 40 * dt, 2e5 * dt);
  const double e0 = total_energy(e);
  bool touched = false;
  const long n = std::lround(span / dt);
  for (long s = 0; s < n; s += 10) {
    e.run(10);
    try {
      e.check_health();
    } catch (const hf::NumericalBlowup&) {
      return false;
    }
    if (total_energy(e) > e0 * (1 + 1e-3)) return false;
    const double sep = hf::norm(e.particles.pos[1] - e.particles.pos[0]);
    if (sep < 2 * R) touched = true;
    if (touched && sep > 2 * R) return true;  // separated
  }
  return true;
}

}  // namespace hf_impact
