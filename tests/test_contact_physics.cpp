// Validation of the contact physics against analytic results and an independent reference.
//
// The laws under test are the paper's (Model section of the reference paper), implemented in
// kernels/contact_law.hpp and applied by kernels/forces.hpp, with the geometry of
// kernels/walls.hpp and the integrators of kernels/integrators.hpp:
//   normal      f_n = E_eff sqrt(R_eff) sqrt(xi) (xi + A dxi/dt),  F_n = max(0, f_n)
//   tangential  f_0 = -k_t zeta - gamma_t v_t, static while |f_0| <= mu_s F_n,
//               else |F_t| = mu_d F_n along f_0 with the spring cut back to match.
// The material is the paper's: E = 1e8 Pa for every material, so E_eff = (1/E + 1/E)^-1 = E/2
// for grain-grain and for grain-wall pairs; R = 5 mm, density 8000 kg/m^3, mu_s = 0.8,
// mu_d = 0.6, k_t = 100 N/m, gamma_t = 0.1 kg/s, A = 0.01 s, dt = 1e-6 s, g = 10 m/s^2.
// Every tolerance below comes with the reason for its size.

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <boost/numeric/odeint.hpp>
#include <cmath>
#include <cstdio>
#include <initializer_list>
#include <utility>
#include <vector>

#include "contact_law.hpp"
#include "contact_table.hpp"
#include "engine.hpp"
#include "forces.hpp"
#include "impact.hpp"
#include "neighbor.hpp"
#include "particles.hpp"
#include "walls.hpp"

namespace {

using hf::Vec3;

using namespace hf_impact;

}  // namespace

// ============================================================================================
// 1. Elastic Hertz impact: A = 0, no damping term, no friction.
// ============================================================================================

TEST(ContactPhysicsHertz, ContactTimeConstant) {
  // The constant of t_c = C xi_max / v two independent ways (Gamma identity and quadrature)
  // and against the reference integrator with a = 0. Quadrature with 2e4 Simpson panels of a
  // smooth integrand and the 1e-13 ODE tolerances are both good to better than 1e-9.
  const double c_gamma = hertz_tc_constant_gamma();
  const double c_quad = hertz_tc_constant_quadrature();
  const ReferenceImpact ref = reference_impact(0.0);
  std::printf("C: Gamma %.10f quadrature %.10f ODE %.10f; ODE e %.12f x_max %.12f\n", c_gamma,
              c_quad, ref.tau_c, ref.e, ref.x_max);
  EXPECT_NEAR(c_gamma, 2.9432, 1e-4);  // the value quoted for this force law
  EXPECT_NEAR(c_quad / c_gamma - 1, 0, 1e-9);
  EXPECT_NEAR(ref.tau_c / c_gamma - 1, 0, 1e-9);
  EXPECT_NEAR(ref.e, 1.0, 1e-9);
  EXPECT_NEAR(ref.x_max, 1.0, 1e-9);
}

TEST(ContactPhysicsHertz, ElasticImpactGrainGrainAndGrainPlane) {
  const hf::PairParams p = paper_pair(0.0);
  const double m = grain_mass(), c = hertz_tc_constant_gamma();
  struct Case {
    Target target;
    double v, m_eff, r_eff;
    const char* name;
  };
  const Case cases[] = {{Target::kGrain, 1.0, 0.5 * m, 0.5 * kR, "grain-grain 1 m/s"},
                        {Target::kGrain, 0.05, 0.5 * m, 0.5 * kR, "grain-grain 0.05 m/s"},
                        {Target::kPlane, 0.3, m, kR, "grain-plane 0.3 m/s"}};
  for (const Case& k : cases) {
    const EngineImpact r =
        engine_impact(k.target, k.v, p, hf::Integrator::kGear, kDt, /*damping=*/false,
                      /*friction=*/false);
    ASSERT_TRUE(r.separated) << k.name;
    const double xi_max = hertz_xi_max(k.m_eff, k.r_eff, k.v), t_c = c * xi_max / k.v;
    std::printf(
        "%s: xi_max %.6e (analytic %.6e, rel %.2e), t_c %.6e s (analytic %.6e, rel "
        "%.2e), e - 1 = %.2e, steps in contact %.0f\n",
        k.name, r.xi_max, xi_max, r.xi_max / xi_max - 1, r.t_contact, t_c, r.t_contact / t_c - 1,
        r.e - 1, t_c / kDt);
    // Tolerance 1e-6 relative: 4th-order Gear with 750 to 1400 steps per contact lands within
    // 2e-8 of the analytic values (4e-9 at dt/2, so it converges to them); 1e-6 leaves a factor
    // 50 and still catches any error in the force law's prefactor or exponent (a 0.01% change
    // of E_eff moves xi_max and t_c by 4e-5).
    EXPECT_NEAR(r.xi_max / xi_max - 1, 0, 1e-6) << k.name;
    EXPECT_NEAR(r.t_contact / t_c - 1, 0, 1e-6) << k.name;
    // Elastic: the energy must come back. Gear is not symplectic, but over one contact it
    // loses or gains < 5e-8 of the speed here; bound 1e-6.
    EXPECT_NEAR(r.e, 1.0, 1e-6) << k.name;
  }
}

TEST(ContactPhysicsHertz, EngineContactTimeEstimate) {
  // Engine::hertz_contact_time(v) (used for the safe-time-step hint of check_health) must give
  // the Hertz contact time of two typical grains for this force law. Tolerance 1e-4: it is a
  // closed-form expression, so only the rounding of a quoted constant may differ.
  hf::Engine e = make_engine(paper_pair());
  e.particles.add(0, {0, 0, 0}, {}, {}, kR, kRho, 0);
  e.particles.add(1, {0.1, 0, 0}, {}, {}, kR, kRho, 0);
  for (double v : {0.1, 1.0, 3.0}) {
    const double t_c =
        hertz_tc_constant_gamma() * hertz_xi_max(0.5 * grain_mass(), 0.5 * kR, v) / v;
    EXPECT_NEAR(e.hertz_contact_time(v) / t_c - 1, 0, 1e-4) << "v = " << v;
  }
}

// ============================================================================================
// 2. Viscoelastic impact: restitution against impact speed versus the odeint reference.
// ============================================================================================

namespace {
struct RestitutionCase {
  double A, v;
  double tol_e;   // absolute, on the restitution coefficient
  double tol_tc;  // relative, on the contact duration
};

void check_restitution(const RestitutionCase& k, hf::Integrator integrator, const char* tag) {
  // Two grains head-on, gravity off, the paper's full law (damping and friction on; head-on the
  // tangential velocity is zero).
  const double m_eff = 0.5 * grain_mass(), r_eff = 0.5 * kR;
  const double xi_max = hertz_xi_max(m_eff, r_eff, k.v);
  const ReferenceImpact ref = reference_impact(k.A * k.v / xi_max);
  const EngineImpact r = engine_impact(Target::kGrain, k.v, paper_pair(k.A), integrator, kDt,
                                       /*damping=*/true, /*friction=*/true);
  ASSERT_TRUE(r.separated) << tag << " A = " << k.A << " v = " << k.v;
  // Damping rate at the peak overlap, c / m_eff with c = A E_eff sqrt(R_eff xi), times dt.
  const double c_dt = k.A * kEeff * std::sqrt(r_eff * ref.x_max * xi_max) / m_eff * kDt;
  const double t_ref = ref.tau_c * xi_max / k.v;
  std::printf(
      "%s A = %g v = %4.2f (a = %.3g, c dt / m_eff = %.3f): e %.6f (reference %.6f, "
      "diff %+.2e, tol %.0e); t_c %.5e s (reference %.5e, rel %+.1e, tol %.0e)\n",
      tag, k.A, k.v, k.A * k.v / xi_max, c_dt, r.e, ref.e, r.e - ref.e, k.tol_e, r.t_contact, t_ref,
      r.t_contact / t_ref - 1, k.tol_tc);
  EXPECT_NEAR(r.e, ref.e, k.tol_e) << tag << " A = " << k.A << " v = " << k.v;
  // The duration too: it checks the clamp max(0, f_n), which decides when the force stops.
  EXPECT_NEAR(r.t_contact / t_ref, 1.0, k.tol_tc) << tag << " A = " << k.A << " v = " << k.v;
}
}  // namespace

TEST(ContactPhysicsRestitution, GearWeakDamping) {
  // A = 1e-5 s: e falls from 0.981 to 0.941 over the speed range (1 - e grows as v^(1/5)).
  // Gear at dt = 1e-6 (600 to 1900 steps per contact) is within 1.4e-6 of the reference
  // (4e-7 at dt/2: it converges to it). Tolerance 1e-5 absolute, about 2e-4 of the dissipated
  // fraction 1 - e, so even a 0.1% error in the damping term fails; 2e-5 relative on t_c
  // (measured < 3e-7).
  for (double v : {0.01, 0.03, 0.1, 0.3, 1.0, 3.0})
    check_restitution({1e-5, v, 1e-5, 2e-5}, hf::Integrator::kGear, "Gear");
}

TEST(ContactPhysicsRestitution, GearPaperDamping) {
  // The paper's A = 0.01 s is far beyond critical damping for these grains (a = A v / xi_max
  // = 16 to 49): the grains stop inside the contact and creep apart; the force ends when
  // xi + A xi' = 0 and they coast out at v_out = xi / A, so e is small (0.011 at 0.01 m/s down
  // to 0.0017 at 3 m/s) but not zero, and the contact lasts ~A = 10 ms whatever the speed.
  // Near-zero e calls for an absolute tolerance: 5e-6 (0.05% of e at 0.01 m/s, 0.3% at
  // 3 m/s). Gear at dt = 1e-6 is within 1.5e-6 of the reference; the error is discretisation
  // (it drops by 2.8x at dt/2), largest at 3 m/s where the damping rate reaches
  // c dt / m_eff = 0.09; dt = 1e-6 is kept, since it is accurate enough. t_c to 2e-5
  // (measured < 7e-6).
  for (double v : {0.01, 0.03, 0.1, 0.3, 1.0, 3.0})
    check_restitution({kA, v, 5e-6, 2e-5}, hf::Integrator::kGear, "Gear");
}

namespace {
// e / e_ref of the implicit-damping integrator, grain-grain and grain-plane, at step dt, for
// first touches at each of `phases` of a step.
void check_implicit_restitution(double A, double dt, std::initializer_list<double> speeds,
                                double tol_rel_slow, double tol_rel_fast,
                                std::initializer_list<double> phases = {0.5}) {
  for (Target tgt : {Target::kGrain, Target::kPlane})
    for (double v : speeds) {
      const double m_eff = (tgt == Target::kGrain ? 0.5 : 1.0) * grain_mass();
      const double r_eff = (tgt == Target::kGrain ? 0.5 : 1.0) * kR;
      const double xi_max = hertz_xi_max(m_eff, r_eff, v);
      const ReferenceImpact ref = reference_impact(A * v / xi_max);
      for (double phase : phases) {
        const EngineImpact r =
            engine_impact(tgt, v, paper_pair(A), hf::Integrator::kImplicitDamping, dt,
                          /*damping=*/true, /*friction=*/true, phase);
        const double tol = v <= 0.1 ? tol_rel_slow : tol_rel_fast;
        std::printf(
            "implicit_damping %s A = %g dt = %g v = %4.2f phase %.2f: e / e_ref %.5f (tol %.3f)\n",
            tgt == Target::kGrain ? "grain-grain" : "grain-plane", A, dt, v, phase, r.e / ref.e,
            tol);
        ASSERT_TRUE(r.separated);
        EXPECT_NEAR(r.e / ref.e, 1.0, tol)
            << "A = " << A << " dt = " << dt << " v = " << v << " phase = " << phase;
      }
    }
}
}  // namespace

TEST(ContactPhysicsRestitution, ImplicitDampingPaperDamping) {
  // The paper's A = 0.01 s (c dt / m_eff up to 0.9 at dt = 1e-5 s, where explicit schemes are
  // near their limit). The dashpot's impulse is taken exactly over each step's cell
  // (HertzNormal::cell_damping). Measured e / e_ref at 0.01, 0.1, 1, 3 m/s, grain-grain: 1.0000
  // at 1e-6 s; 1.0000-1.0004 at 5e-6 s; 1.0001, 1.0002, 1.0010, 1.0029 at 1e-5 s (grain-plane
  // up to 1.0016). Before (the coefficient sampled at the node) 0.974 and 0.952 at 1 and
  // 3 m/s at 1e-5 s. Tolerances: 1e-3 at 1e-6 s, 2e-3 at 5e-6 s, 6e-3 at 1e-5 s.
  check_implicit_restitution(kA, 1e-6, {0.01, 0.1, 1.0, 3.0}, 1e-3, 1e-3);
  check_implicit_restitution(kA, 5e-6, {0.01, 0.1, 1.0, 3.0}, 2e-3, 2e-3);
  check_implicit_restitution(kA, 1e-5, {0.01, 0.1, 1.0, 3.0}, 6e-3, 6e-3);
}

TEST(ContactPhysicsRestitution, ImplicitDampingPaperDampingAnyOnsetPhase) {
  // Where in a step the first touch falls matters most at 1e-5 s and 3 m/s, when the dashpot
  // stops the grains in about two steps. Ten phases: measured within 5e-3 (the node-sampled
  // coefficient was 0.935-1.074 over the phases at 3 m/s). Tolerance 1 %.
  check_implicit_restitution(kA, 1e-5, {1.0, 3.0}, 0.01, 0.01,
                             {0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9});
}

TEST(ContactPhysicsRestitution, ImplicitDampingWeakDampingAtLargeSteps) {
  // A = 1e-5 s, nearly elastic (e 0.94-0.98): the step is set by the Hertz collision time
  // alone; at 5e-5 s (9-29 steps per collision) e is within 2e-3 of the reference (measured
  // <= 9e-4).
  check_implicit_restitution(1e-5, 5e-5, {0.01, 0.1, 1.0, 3.0}, 2e-3, 2e-3);
}

TEST(ContactPhysicsRestitution, VerletOnce) {
  // Velocity Verlet evaluates the damping with the half-step velocity, a first-order error
  // (it halves at dt/2): at 1 m/s it is off by 1.6e-6 (A = 1e-5) and 3.7e-5 (A = 0.01, 1.5%
  // of e) in e and by 4e-4 in t_c. Its own looser tolerances: 1e-4 absolute on e, 1e-3 on t_c.
  check_restitution({1e-5, 1.0, 1e-4, 1e-3}, hf::Integrator::kVerlet, "Verlet");
  check_restitution({kA, 1.0, 1e-4, 1e-3}, hf::Integrator::kVerlet, "Verlet");
}

// ============================================================================================
// 3. A sphere on an incline: a horizontal plane z = 0 with gravity tilted by theta,
//    g = 10 (sin theta, 0, -cos theta). The grain rolls along +x.
// ============================================================================================

namespace {
struct InclineResult {
  double a = 0;                    // m/s^2, fitted mean dv_x/dt over the window
  double alpha = 0;                // rad/s^2, fitted mean d(omega_y)/dt over the window
  double max_ratio = 0;            // max |F_t| / F_n over the window
  double v_end = 0, slip_end = 0;  // m/s: v_x and v_x - omega_y l at the end
  double lever = 0;  // m, l = R - xi_static: the kernel's lever arm of the wall contact
};

// Least-squares slope of y(t).
double ls_slope(const std::vector<double>& t, const std::vector<double>& y) {
  double n = 0, st = 0, sy = 0, stt = 0, sty = 0;
  for (std::size_t k = 0; k < t.size(); ++k) {
    n += 1;
    st += t[k];
    sy += y[k];
    stt += t[k] * t[k];
    sty += t[k] * y[k];
  }
  return (n * sty - st * sy) / (n * stt - st * st);
}

InclineResult run_incline(double theta, const hf::PairParams& p, double t_fit0, double t_fit1) {
  hf::Engine e = make_engine(p);
  e.settings.gravity = {kG * std::sin(theta), 0, -kG * std::cos(theta)};
  e.walls.planes.push_back({{0, 0, 0}, {0, 0, 1}, 0, true});
  const double m = grain_mass();
  // Start at rest at the static Hertz overlap under the normal load m g cos(theta).
  const double xi_s = std::pow(m * kG * std::cos(theta) / (kEeff * std::sqrt(kR)), 2.0 / 3.0);
  e.particles.add(0, {0, 0, kR - xi_s}, {}, {}, kR, kRho, 0);
  e.init();
  InclineResult r;
  r.lever = kR - xi_s;
  std::vector<double> ts, vs, ws;
  const long n_end = std::lround(t_fit1 / kDt);
  for (long s = 1; s <= n_end; ++s) {
    e.step();
    const double t = e.time();
    if (t < t_fit0) continue;
    const Vec3 f = e.particles.force[0];  // the wall force (the only contact)
    r.max_ratio = std::max(r.max_ratio, std::hypot(f.x, f.y) / f.z);
    if (s % 10 == 0) {
      ts.push_back(t);
      vs.push_back(e.particles.vel[0].x);
      ws.push_back(e.particles.omega[0].y);
    }
  }
  r.a = ls_slope(ts, vs);
  r.alpha = ls_slope(ts, ws);
  r.v_end = e.particles.vel[0].x;
  r.slip_end = r.v_end - e.particles.omega[0].y * r.lever;
  return r;
}
}  // namespace

TEST(ContactPhysicsIncline, RollsWithoutSlippingBelowThreshold) {
  // theta = 30 deg: tan(theta) = 0.577 < 7/2 mu_s = 2.8, so the grain must roll without
  // slipping. Rigid rolling with the contact point at the kernel's lever arm l = R - xi_static
  // gives a = g sin(theta) / (1 + I / (m l^2)) and omega' = a / l; with l = R this is the
  // textbook 5/7 g sin(theta) (l differs from R by xi/R = 9.4e-4, which moves a by 5.4e-4).
  // k_t = 100 N/m is soft: from rest the spring rings at omega_d = 285 rad/s (period 22 ms)
  // and decays at gamma_t / (2 m_t) = 41.5 1/s (m_t = (1/m + l^2/I)^-1), so the fit window is
  // 0.1 - 0.2 s, after 4 decay times.
  const double theta = 30 * M_PI / 180;
  const InclineResult r = run_incline(theta, paper_pair(), 0.1, 0.2);
  const double m = grain_mass(), I = grain_inertia(), l = r.lever;
  const double a = kG * std::sin(theta) / (1 + I / (m * l * l));
  std::printf(
      "rolling 30 deg: a %.6f (analytic %.6f, rel %+.1e; 5/7 g sin %.6f), alpha l %.6f "
      "(rel %+.1e), max |Ft|/Fn %.3f, slip at end %.2e m/s of v %.3f m/s\n",
      r.a, a, r.a / a - 1, 5.0 / 7.0 * kG * std::sin(theta), r.alpha * l, r.alpha * l / a - 1,
      r.max_ratio, r.slip_end, r.v_end);
  // Tolerance 3e-4 relative: the left-over ringing (1.6% of its initial amplitude at 0.1 s)
  // biases a 4.5-period linear fit by about 1e-4 (measured 4e-5 on v, 1.1e-4 on omega).
  // That separates rolling from any sliding, a wrong moment of inertia (2/3 m R^2 instead of
  // 2/5 would change a by 12%) or a wrong lever arm in the torque.
  EXPECT_NEAR(r.a / a - 1, 0, 3e-4);
  EXPECT_NEAR(r.alpha * l / a - 1, 0, 3e-4);  // rolling: omega l = v
  // No slip: the friction stays in the static cone, and the contact point's velocity is only
  // the spring's left-over ringing, < 1e-3 of v.
  EXPECT_LT(r.max_ratio, kMuS);
  EXPECT_LT(std::abs(r.slip_end), 1e-3 * r.v_end);
}

TEST(ContactPhysicsIncline, SlidesWithDynamicFrictionAboveThreshold) {
  // theta = 75 deg with mu_s = mu_d = 0.6 (plain Coulomb friction, so the slip rule has no
  // static/dynamic hysteresis): tan(theta) = 3.73 > 7/2 mu = 2.1, the grain slides with
  // a = g (sin(theta) - mu cos(theta)) and spins up with omega' = mu m g cos(theta) l / I.
  // The spring saturates after ~12 ms; window 0.02 - 0.07 s.
  const double theta = 75 * M_PI / 180, mu = kMuD;
  const InclineResult r = run_incline(theta, paper_pair(kA, mu, mu), 0.02, 0.07);
  const double m = grain_mass(), I = grain_inertia(), l = r.lever;
  const double a = kG * (std::sin(theta) - mu * std::cos(theta));
  const double alpha = mu * m * kG * std::cos(theta) * l / I;
  std::printf(
      "sliding 75 deg mu %.1f: a %.6f (analytic %.6f, rel %+.1e), alpha %.4f (analytic "
      "%.4f, rel %+.1e), omega l / v at end %.3f\n",
      mu, r.a, a, r.a / a - 1, r.alpha, alpha, r.alpha / alpha - 1, 1 - r.slip_end / r.v_end);
  // Tolerance 1e-6 relative: once sliding, the force is constant (mu F_n) and both velocities
  // are linear in time, which Gear integrates exactly; the grain starts at the static normal
  // overlap, so F_n = m g cos(theta) throughout (measured error ~1e-12).
  EXPECT_NEAR(r.a / a - 1, 0, 1e-6);
  EXPECT_NEAR(r.alpha / alpha - 1, 0, 1e-6);
  EXPECT_GT(r.slip_end, 0.3 * r.v_end);  // sliding: omega l < v, by a wide margin
}

TEST(ContactPhysicsIncline, PaperFrictionSlidesAtDynamicFriction) {
  // The paper's mu_s = 0.8, mu_d = 0.6 at theta = 75 deg (tan(theta) > 7/2 mu_s = 2.8): once the
  // contact slides it stays in the sliding state (contact_law.hpp: the limit is mu_d while
  // sliding), so the friction is exactly mu_d F_n and a = g (sin - mu_d cos) = 8.106 m/s^2.
  // (Without the sliding state the contact re-sticks after every spring cut-back and slides at
  // (mu_s + mu_d)/2 on average: a = 7.848 m/s^2. This test tells the two apart.)
  const double theta = 75 * M_PI / 180;
  const InclineResult r = run_incline(theta, paper_pair(), 0.02, 0.1);
  const double m = grain_mass(), I = grain_inertia(), l = r.lever;
  const double fn = m * kG * std::cos(theta);
  const double mu_eff = (std::sin(theta) - r.a / kG) / std::cos(theta);
  const double mu_eff_rot = r.alpha * I / (fn * l);
  std::printf(
      "sliding 75 deg paper mu: a %.6f (g(sin-mu_d cos) %.6f, g(sin-(mu_s+mu_d)/2 cos) "
      "%.6f), mu_eff from v %.5f, from omega %.5f\n",
      r.a, kG * (std::sin(theta) - kMuD * std::cos(theta)),
      kG * (std::sin(theta) - 0.5 * (kMuS + kMuD) * std::cos(theta)), mu_eff, mu_eff_rot);
  // Tolerance 5e-4 on mu: the fit's accuracy over the window (the saw-tooth mean would be 0.7).
  EXPECT_NEAR(mu_eff, kMuD, 5e-4);
  EXPECT_NEAR(mu_eff_rot, mu_eff, 5e-4);  // the same friction force turns the grain
  EXPECT_GT(r.slip_end, 0.3 * r.v_end);
}

// ============================================================================================
// 4. The tangential spring (Cundall-Strack with static and dynamic friction).
// ============================================================================================

namespace {
Vec3 unit(Vec3 a) {
  return (1.0 / hf::norm(a)) * a;
}
double dist(Vec3 a, Vec3 b) {
  return hf::norm(a - b);
}
}  // namespace

TEST(ContactPhysicsTangential, LawStaticProjectionAndSlip) {
  // Direct unit test of CundallStrack::force with hand-computed expectations.
  // Tolerances 1e-12 relative: a handful of flops per quantity.
  const hf::PairParams p = paper_pair();
  const Vec3 n = unit({2, 1, 2});
  const Vec3 e1 = unit(hf::cross(n, {0, 0, 1})), e2 = hf::cross(n, e1);
  const double dt = kDt, fn = 0.05;  // N
  {  // Static, spring already in the plane: zeta += dt v_t, F = -k_t zeta - gamma_t v_t.
    Vec3 zeta = 2e-5 * e1 + 1e-5 * e2;
    const Vec3 v_t = 0.03 * e1 - 0.01 * e2;
    const Vec3 z_expect = zeta + dt * v_t;
    std::uint8_t state = hf::kSticking;
    const Vec3 f = hf::CundallStrack::force(p, n, v_t, fn, dt, zeta, state);
    EXPECT_EQ(state, hf::kSticking);
    const Vec3 f_expect = -kKt * z_expect - kGammaT * v_t;
    EXPECT_LT(dist(zeta, z_expect), 1e-12 * hf::norm(z_expect));
    EXPECT_LT(dist(f, f_expect), 1e-12 * hf::norm(f_expect));
    EXPECT_LE(hf::norm(f), kMuS * fn);  // it was indeed static
  }
  {  // A spring with a normal component (the contact turned) is projected on the tangent
     // plane and rescaled to its old length: 3e-4 e1 + 4e-4 n -> 5e-4 e1.
    Vec3 zeta = 3e-4 * e1 + 4e-4 * n;
    std::uint8_t state = hf::kSticking;
    const Vec3 f = hf::CundallStrack::force(p, n, {}, 1.0, dt, zeta, state);
    EXPECT_LT(dist(zeta, 5e-4 * e1), 1e-12 * 5e-4);
    EXPECT_LT(dist(f, -kKt * 5e-4 * e1), 1e-12 * kKt * 5e-4);
    Vec3 along_n = 1e-4 * n;  // entirely normal: nothing is left in the plane
    hf::CundallStrack::force(p, n, {}, 1.0, dt, along_n, state);
    EXPECT_EQ(hf::norm(along_n), 0.0);
  }
  {  // Dynamic: |f_0| > mu_s f_n. f_0 is not parallel to v_t here (spring and velocity point
     // different ways), so "along f_0" is tested, not "against v_t".
    Vec3 zeta = 8e-4 * e1;  // k_t |zeta| = 0.08 N > mu_s f_n = 0.04 N
    const Vec3 v_t = 0.2 * e2;
    const Vec3 f0 = -kKt * (zeta + dt * v_t) - kGammaT * v_t;
    ASSERT_GT(hf::norm(f0), kMuS * fn);
    std::uint8_t state = hf::kSticking;
    const Vec3 f = hf::CundallStrack::force(p, n, v_t, fn, dt, zeta, state);
    EXPECT_EQ(state, hf::kSliding);
    const Vec3 f_expect = (kMuD * fn / hf::norm(f0)) * f0;
    EXPECT_LT(dist(f, f_expect), 1e-12 * kMuD * fn);
    EXPECT_NEAR(hf::norm(f), kMuD * fn, 1e-12 * kMuD * fn);
    // The documented rule: the spring is shortened so the static formula gives F_t.
    const Vec3 z_expect = (-1.0 / kKt) * (f_expect + kGammaT * v_t);
    EXPECT_LT(dist(zeta, z_expect), 1e-12 * hf::norm(z_expect));
  }
}

namespace {
// Two grains in contact along a generic normal, held in place, for kernel-level tests of
// compute_pair_forces with imposed velocities (the kernel reads positions and velocities
// independently, so the contact geometry stays fixed while a relative motion is imposed).
struct PairRig {
  hf::ParticleArrays P;
  hf::NeighborList nl;
  hf::WallSet walls;
  hf::WallContacts W;
  hf::ContactTable T;
  hf::ParamTable params{1};
  std::size_t i = 0, j = 0;  // storage indices of ids 0 and 1
  PairRig(Vec3 xi_pos, Vec3 xj_pos, const hf::PairParams& p) {
    params.set(0, 0, p);
    P.add(0, xi_pos, {}, {}, kR, kRho, 0);
    P.add(1, xj_pos, {}, {}, kR, kRho, 0);
    nl.skin = 1e-3;
    nl.build(P, walls, W, T);
    i = index_of(P, 0);
    j = index_of(P, 1);
  }
  void eval(double dt) {
    for (std::size_t k = 0; k < P.size(); ++k) P.force[k] = P.torque[k] = Vec3{};
    hf::compute_pair_forces<hf::PaperLaw>(P, nl, params, dt);  // serial outside a parallel region
  }
};
}  // namespace

TEST(ContactPhysicsTangential, KernelStaticThenSlidingWithHysteresis) {
  // Grain i translates tangentially and both grains spin about tangential axes, at constant
  // rates, with the geometry held fixed. The relative velocity of the contact points, worked
  // out by hand in the tangent basis (e1, e2, n) with lever arms a = R - xi/2, is
  //   v_t = (a w_i - u_i) e2 - a w_j e1,
  // for v_i = u_i e2, omega_i = w_i e1, omega_j = w_j e2. With v_t constant the spring grows
  // along v_t and the law reduces to a scalar recursion for |F_t| (along -v_t):
  //   static  |F_t| = (k_t n dt + gamma_t) |v_t|   until it first exceeds mu_s F_n (step n1),
  //   slip    |F_t| = mu_d F_n, spring cut to (mu_d F_n - gamma_t |v_t|) / k_t, and the
  //           contact keeps sliding at exactly mu_d F_n while the motion goes on (the trial
  //           force mu_d F_n + k_t dt |v_t| exceeds the sliding limit mu_d F_n);
  //   stop    v_t = 0: the trial force is mu_d F_n - gamma_t |v_t| < mu_d F_n: it sticks.
  // with n1 = floor((mu_s F_n / |v_t| - gamma_t) / (k_t dt)) + 1.
  // dt = 1e-4 s here (only the spring increment per call; no integration), so the first slip
  // comes after ~1000 calls. Tolerances: 1e-12 relative (the spring sums ~1e3 increments).
  const hf::PairParams p = paper_pair();
  const Vec3 n = unit({2, 1, 2});
  const Vec3 e1 = unit(hf::cross(n, {0, 0, 1})), e2 = hf::cross(n, e1);
  const double xi0 = 2e-5;
  PairRig rig({0, 0, 0}, (2 * kR - xi0) * n, p);
  hf::ParticleArrays& P = rig.P;
  const double xi = 2 * kR - dist(P.pos[rig.i], P.pos[rig.j]);
  const double a = kR - 0.5 * xi;
  const double fn = kEeff * std::sqrt(0.5 * kR) * std::pow(xi, 1.5);  // Hertz, R_eff = R/2
  const double u_i = 0.004, w_i = 2.0, w_j = 3.0;                     // m/s, rad/s, rad/s
  P.vel[rig.i] = u_i * e2;
  P.omega[rig.i] = w_i * e1;
  P.omega[rig.j] = w_j * e2;
  const Vec3 v_t = (a * w_i - u_i) * e2 - a * w_j * e1;
  const double v = hf::norm(v_t), dt = 1e-4;
  const Vec3 dir = (-1.0 / v) * v_t;  // direction of F_t on j
  const double x1 = (kMuS * fn / v - kGammaT) / (kKt * dt);
  // Away from a tie, so the predicted slip step is unambiguous.
  ASSERT_GT(std::abs(x1 - std::round(x1)), 1e-3);
  const long n1 = static_cast<long>(std::floor(x1)) + 1, M = 278;
  std::printf("F_n %.4f N, |v_t| %.4f m/s: first slip at call %ld\n", fn, v, n1);
  int slips = 0;
  for (long s = 1; s <= n1 + 4 * M + 3; ++s) {
    rig.eval(dt);
    double ft_expect;
    if (s < n1) {
      ft_expect = (kKt * s * dt + kGammaT) * v;
    } else {
      ft_expect = kMuD * fn;  // sliding on: never back up towards mu_s F_n
      ++slips;
    }
    ASSERT_EQ(rig.nl.touching[0], s < n1 ? hf::kSticking : hf::kSliding) << "call " << s;
    const Vec3 F = P.force[rig.j];
    const Vec3 ft = F - hf::dot(F, n) * n;
    ASSERT_NEAR(hf::dot(F, n), fn, 1e-12 * fn) << "call " << s;
    ASSERT_LT(dist(ft, ft_expect * dir), 1e-12 * fn) << "call " << s;
    ASSERT_LE(hf::norm(ft), kMuS * fn * (1 + 1e-12)) << "call " << s;
    // Newton's third law and the torques -a n x F_t on both grains.
    ASSERT_EQ(hf::norm(P.force[rig.i] + F), 0.0) << "call " << s;
    const Vec3 tq = -a * hf::cross(n, ft_expect * dir);
    ASSERT_LT(dist(P.torque[rig.j], tq), 1e-12 * a * fn) << "call " << s;
    ASSERT_LT(dist(P.torque[rig.i], tq), 1e-12 * a * fn) << "call " << s;
  }
  EXPECT_EQ(slips, 4 * M + 4);
  // The motion stops: the contact sticks again with the spring it had, |F_t| = mu_d F_n -
  // gamma_t |v_t| (hysteresis: below mu_d F_n it is static, no longer sliding).
  P.vel[rig.i] = P.omega[rig.i] = P.omega[rig.j] = Vec3{};
  rig.eval(dt);
  const Vec3 F = P.force[rig.j];
  const Vec3 ft = F - hf::dot(F, n) * n;
  EXPECT_EQ(rig.nl.touching[0], hf::kSticking);
  EXPECT_LT(dist(ft, (kMuD * fn - kGammaT * v) * dir), 1e-12 * fn);
}

TEST(ContactPhysicsTangential, KernelSpringTurnsWithRigidlyRotatingContact) {
  // Build a static spring with an imposed tangential motion, then rotate the pair as a rigid
  // body about z (positions, velocities Omega x r and spins Omega): the contact points do not
  // move relative to each other (v_t = 0 exactly), so F_t = -k_t zeta must keep its length and
  // turn with the contact. Two springs: in the rotation plane (the projection-and-rescale rule
  // turns it exactly) and tilted out of it, where per step of angle d the rule maps the tilt
  // psi (from z) to tan(psi') = cos(d) tan(psi): after N steps the direction differs from the
  // rigid rotation by O(N d^2), the rule's first-order error in the step angle.
  const hf::PairParams p = paper_pair();
  for (int tilted = 0; tilted < 2; ++tilted) {
    const double xi0 = 2e-5, d = 2 * kR - xi0;
    PairRig rig({-0.5 * d, 0, 0}, {0.5 * d, 0, 0}, p);
    hf::ParticleArrays& P = rig.P;
    const double dt = 1e-4;
    // Phase 1: 300 calls with grain j translating along (0, 1, tilted) at 5 mm/s.
    const Vec3 u = tilted ? Vec3{0, 0.004, 0.003} : Vec3{0, 0.005, 0};
    P.vel[rig.j] = u;
    for (int s = 0; s < 300; ++s) rig.eval(dt);
    const Vec3 zeta0 = (300 * dt) * u;  // static all along: k_t |zeta| = 0.15 mN << mu_s F_n
    // Phase 2: rigid rotation by pi/2 in N calls.
    const int N = 1000;
    const double omega = 0.5 * M_PI / (N * dt), step = 0.5 * M_PI / N;
    double max_len_err = 0, max_normal = 0;
    Vec3 ft;
    for (int s = 1; s <= N; ++s) {
      const double phi = s * step;
      const Vec3 nn{std::cos(phi), std::sin(phi), 0};
      P.pos[rig.i] = -0.5 * d * nn;
      P.pos[rig.j] = 0.5 * d * nn;
      P.vel[rig.i] = hf::cross({0, 0, omega}, P.pos[rig.i]);
      P.vel[rig.j] = hf::cross({0, 0, omega}, P.pos[rig.j]);
      P.omega[rig.i] = P.omega[rig.j] = {0, 0, omega};
      rig.eval(dt);
      const Vec3 F = P.force[rig.j];
      ft = F - hf::dot(F, nn) * nn;
      max_len_err = std::max(max_len_err, std::abs(hf::norm(ft) / (kKt * hf::norm(zeta0)) - 1));
      max_normal = std::max(max_normal, std::abs(hf::dot(ft, nn)) / hf::norm(ft));
    }
    // Rigid rotation of -k_t zeta0 by pi/2 about z: (x, y, z) -> (-y, x, z).
    const Vec3 rigid = -kKt * Vec3{-zeta0.y, zeta0.x, zeta0.z};
    // The rule's own prediction: in-plane part along e_phi, tilt from tan(psi) cos^N(step).
    const double len = kKt * hf::norm(zeta0);
    const double psi = std::atan(std::tan(std::atan2(std::hypot(zeta0.x, zeta0.y), zeta0.z)) *
                                 std::pow(std::cos(step), N));
    const Vec3 rule = -len * Vec3{-std::sin(psi), 0, std::cos(psi)};
    const double rel_rigid = dist(ft, rigid) / len, rel_rule = dist(ft, rule) / len;
    std::printf(
        "%s spring: |F_t| error %.1e, normal part %.1e, vs rigid rotation %.2e (bound "
        "%.2e), vs rule %.1e\n",
        tilted ? "tilted" : "in-plane", max_len_err, max_normal, rel_rigid, 0.5 * N * step * step,
        rel_rule);
    // Tolerances: 1e-12 for the length and the normal part (rescaling is exact up to rounding
    // of ~1e3 updates); 1e-9 against the rule's closed form and, in the plane, against the
    // rigid rotation; out of the plane the rigid rotation is met to the rule's bound
    // (1/2) N step^2 = 1.2e-3.
    EXPECT_LT(max_len_err, 1e-12);
    EXPECT_LT(max_normal, 1e-12);
    EXPECT_LT(rel_rule, 1e-9);
    EXPECT_LT(rel_rigid, tilted ? 0.5 * N * step * step : 1e-9);
  }
}

// ============================================================================================
// 5. Grains at rest on the conical hopper wall: on the face, and on the orifice rim edge.
// ============================================================================================

namespace {
struct RestResult {
  Vec3 wall_force;  // N, the contact force on the grain after settling
  Vec3 pos, vel;    // final state
  Vec3 drift;       // m, displacement from the start
};

// One grain, one cone wall, gravity g_vec; settles for t_settle with the paper's law.
RestResult settle_on_cone(const hf::ConeWall& cone, Vec3 x0, Vec3 g_vec, double t_settle,
                          hf::Integrator integ, double dt) {
  hf::Engine e = make_engine(paper_pair());
  e.settings.gravity = g_vec;
  e.settings.integrator = integ;
  e.settings.dt = dt;
  e.walls.cones.push_back(cone);
  e.particles.add(0, x0, {}, {}, kR, kRho, 0);
  e.init();
  e.run(std::lround(t_settle / dt));
  return {e.particles.force[0], e.particles.pos[0], e.particles.vel[0], e.particles.pos[0] - x0};
}
// The rest state is the integrator's fixed point: Gear at the paper's step, and the implicit
// damping at ten times it (its rest state is exact, F = 0, whatever the step).
struct RestCase {
  hf::Integrator integ;
  double dt;
};
constexpr RestCase kRestCases[] = {{hf::Integrator::kGear, kDt},
                                   {hf::Integrator::kImplicitDamping, 1e-5}};
}  // namespace

TEST(ContactPhysicsCone, GrainRestsOnConeFace) {
  for (const RestCase rc : kRestCases) {
    SCOPED_TRACE(hf::integrator_name(rc.integ));
    // A sphere cannot rest on an inclined face under vertical gravity: with no rolling
    // resistance in the model it rolls (tan(alpha) < mu_s only stops a sliding block). So gravity
    // is set along the face's contact normal, here for the paper's alpha = 60 deg, D = 12 R, at
    // azimuth 0: n = (sin(alpha), 0, -cos(alpha)) from the grain (inside the hopper) to the face.
    // The grain starts 10 um off the face at rest, falls and settles; the paper's damping
    // (A = 0.01 s) makes the normal motion overdamped, slowest mode ~6 ms, so 0.1 s is > 15
    // decay times. The overlap is measured from the geometry directly (signed distance of the
    // centre from the face line in its meridian plane), not through cone_gap.
    const double alpha = 60 * M_PI / 180;
    const hf::ConeWall cone{alpha, 12 * kR, 0.2, 0, true};
    const double r0 = 0.5 * cone.orifice, z0 = r0 * std::tan(alpha);
    const Vec3 face{r0 + 0.05 * std::cos(alpha), 0, z0 + 0.05 * std::sin(alpha)};  // 5 cm up
    const Vec3 n{std::sin(alpha), 0, -std::cos(alpha)};
    const RestResult r = settle_on_cone(cone, face - (kR + 1e-5) * n, kG * n, 0.1, rc.integ, rc.dt);
    const double m = grain_mass();
    const double rr = std::hypot(r.pos.x, r.pos.y);
    const double gap = r.pos.z * std::cos(alpha) - rr * std::sin(alpha);  // centre to face line
    const double xi = kR - gap;
    const double xi_static = std::pow(m * kG / (kEeff * std::sqrt(kR)), 2.0 / 3.0);
    const Vec3 residual = r.wall_force + m * kG * n;
    std::printf(
        "cone face: |F_wall + m g| / (m g) %.1e, overlap %.6e (static Hertz %.6e, rel "
        "%+.1e), drift %.1e m, |v| %.1e m/s\n",
        hf::norm(residual) / (m * kG), xi, xi_static, xi / xi_static - 1, hf::norm(r.drift),
        hf::norm(r.vel));
    // Tolerances: the overdamped relaxation leaves < 1e-6 of the initial offset after 0.1 s
    // (measured: force balance 2e-9, overlap 2e-7 low, the grain still creeping at 1e-10 m/s, so
    // A xi' carries part of the load); 1e-5 relative on both covers that with margin, and a 0.1%
    // error in E_eff would already move the overlap by 7e-4.
    EXPECT_LT(hf::norm(residual), 1e-5 * m * kG);
    EXPECT_NEAR(xi / xi_static - 1, 0, 1e-5);
    // Gravity is along the normal, so nothing moves the grain along the face.
    EXPECT_LT(hf::norm(r.drift - hf::dot(r.drift, n) * n), 1e-9);
  }
}

TEST(ContactPhysicsCone, GrainRestsOnOrificeRimEdge) {
  for (const RestCase rc : kRestCases) {
    SCOPED_TRACE(hf::integrator_name(rc.integ));
    // The grain leans on the rim edge (r0, z0) of a cone with alpha = 60 deg, D = 6 R from
    // inside the orifice: its centre is at rim + (R + gap) u with u = (-cos(beta), 0,
    // sin(beta)), beta = 15 deg. u . (cos(alpha), sin(alpha)) < 0, so the nearest point of the
    // wall segment is its lower end, the rim: only the edge touches. Gravity along the rim's
    // contact normal -u. With R_eff = R for walls, the static overlap is the Hertz
    // (m g / (E_eff sqrt(R)))^(2/3); the overlap is measured as R - |centre - rim|.
    const double alpha = 60 * M_PI / 180, beta = 15 * M_PI / 180;
    const hf::ConeWall cone{alpha, 6 * kR, 0.2, 0, true};
    const double r0 = 0.5 * cone.orifice, z0 = r0 * std::tan(alpha);
    const Vec3 rim{r0, 0, z0};
    const Vec3 u{-std::cos(beta), 0, std::sin(beta)};
    ASSERT_LT(u.x * std::cos(alpha) + u.z * std::sin(alpha), 0);  // the rim is the nearest point
    const RestResult r = settle_on_cone(cone, rim + (kR + 1e-5) * u, -kG * u, 0.1, rc.integ, rc.dt);
    const double m = grain_mass();
    const double xi = kR - dist(r.pos, rim);
    const double xi_static = std::pow(m * kG / (kEeff * std::sqrt(kR)), 2.0 / 3.0);
    const Vec3 residual = r.wall_force - m * kG * u;
    std::printf(
        "rim edge: |F_wall + m g| / (m g) %.1e, overlap %.6e (static Hertz %.6e, rel "
        "%+.1e), drift %.1e m, |v| %.1e m/s\n",
        hf::norm(residual) / (m * kG), xi, xi_static, xi / xi_static - 1, hf::norm(r.drift),
        hf::norm(r.vel));
    // Same tolerances and reasons as on the face.
    EXPECT_LT(hf::norm(residual), 1e-5 * m * kG);
    EXPECT_NEAR(xi / xi_static - 1, 0, 1e-5);
    EXPECT_LT(hf::norm(r.drift - hf::dot(r.drift, u) * u), 1e-9);
  }
}

// ============================================================================================
// 6. Extremes of the scene, for every integrator: a single grain falling freely with gravity
//    along x, a grain at rest without gravity, and a grain of a tenth the radius resting on a
//    large one (size ratio 10), against the exact results.
// ============================================================================================

namespace {
struct ExtremeCase {
  hf::Integrator integ;
  double dt;
};
constexpr ExtremeCase kExtremeCases[] = {{hf::Integrator::kGear, 1e-6},
                                         {hf::Integrator::kVerlet, 5e-6},
                                         {hf::Integrator::kImplicitDamping, 1e-5}};
// The paper's material with the case's integrator and step.
hf::Engine extreme_engine(const ExtremeCase& c) {
  hf::Engine e = make_engine(paper_pair());
  e.settings.integrator = c.integ;
  e.settings.dt = c.dt;
  return e;
}
}  // namespace

TEST(SceneExtremes, SingleGrainFallsExactlyWithGravityAlongX) {
  // No contact: x(t) = x0 + v0 t + g t^2 / 2 is a polynomial of degree 2, which Gear's predictor
  // and Verlet's kick-drift integrate exactly up to rounding (tolerance 1e-12 m on 0.45 m).
  for (const ExtremeCase c : kExtremeCases) {
    SCOPED_TRACE(hf::integrator_name(c.integ));
    hf::Engine e = extreme_engine(c);
    e.settings.gravity = {kG, 0, 0};
    e.particles.add(0, {0, 0, 0}, {0, 0.1, 0}, {}, kR, kRho, 0);
    e.init();
    const double t = 0.3;
    e.run(std::lround(t / c.dt));
    EXPECT_NEAR(e.particles.pos[0].x, 0.5 * kG * t * t, 1e-12);
    EXPECT_NEAR(e.particles.pos[0].y, 0.1 * t, 1e-12);
    EXPECT_NEAR(e.particles.vel[0].x, kG * t, 1e-10);  // 3e5 roundings of 3 m/s
  }
}

TEST(SceneExtremes, GrainAtRestWithoutGravityStaysExactly) {
  for (const ExtremeCase c : kExtremeCases) {
    SCOPED_TRACE(hf::integrator_name(c.integ));
    hf::Engine e = extreme_engine(c);
    e.settings.gravity = {0, 0, 0};
    e.particles.add(0, {0.01, 0.02, 0.03}, {}, {}, kR, kRho, 0);
    e.init();
    e.run(1000);
    EXPECT_EQ(e.particles.pos[0].x, 0.01);
    EXPECT_EQ(e.particles.pos[0].y, 0.02);
    EXPECT_EQ(e.particles.pos[0].z, 0.03);
  }
}

TEST(SceneExtremes, SmallGrainRestsOnLargeOneWithHertzOverlapOrTheStepIsRefused) {
  // A grain of radius R/10 on top of a grain of radius R held by a plane below it, gravity -z.
  // The small grain's dashpot time m_eff / c is 100 times shorter than the large one's (q ~ r^2):
  // with the paper's A, Gear and Verlet at their usual steps are far beyond their limit for it
  // (measured: they settle to 38 % and 50 % of the Hertz overlap, the grain chattering), and a
  // run is refused before it starts (the limit checked here is the one `run` applies); so is
  // the implicit damping at 1e-5 s (the small grains' collision time). At its advised step it
  // gives the static overlap
  // (m_s g / (E_eff sqrt(R_eff)))^(2/3), R_eff = R r / (R + r), to 1e-4 relative.
  for (const ExtremeCase c : kExtremeCases) {
    SCOPED_TRACE(hf::integrator_name(c.integ));
    hf::Engine e = extreme_engine(c);
    const double r = 0.1 * kR;
    e.walls.planes.push_back({{0, 0, 0}, {0, 0, 1}, 0, true});
    e.particles.add(0, {0, 0, kR}, {}, {}, kR, kRho, 0);
    e.particles.add(1, {0, 0, 2 * kR + r + 1e-6}, {}, {}, r, kRho, 0);
    e.init();
    const hf::Engine::StepLimits L = e.step_limits(3.0);
    EXPECT_GT(c.dt, L.limit) << "a run at the usual step would not be refused";
    if (c.integ != hf::Integrator::kImplicitDamping) continue;  // their safe steps: ~1e-8 s
    // The implicit damping at its advised step for these grains (the small ones' collision).
    e.settings.dt = L.safe;
    e.init();
    e.run(std::lround(0.3 / L.safe));
    const std::size_t b = index_of(e.particles, 0), s = index_of(e.particles, 1);
    const double xi = kR + r - hf::norm(e.particles.pos[s] - e.particles.pos[b]);
    const double m_s = kRho * 4.0 / 3.0 * M_PI * r * r * r;
    const double r_eff = kR * r / (kR + r);
    const double xi_static = std::pow(m_s * kG / (kEeff * std::sqrt(r_eff)), 2.0 / 3.0);
    std::printf("%s: small-on-large overlap %.6e (Hertz %.6e, rel %+.1e)\n",
                hf::integrator_name(c.integ), xi, xi_static, xi / xi_static - 1);
    EXPECT_NEAR(xi / xi_static, 1.0, 1e-4);
  }
}

TEST(SceneExtremes, SettledColumnCarriesItsWeightWithHertzOverlaps) {
  // Ten grains stacked on a plane under gravity (a single-file column, exactly vertical, so no
  // lateral force arises): after settling, the plane carries 10 m g and the contact k-th from the
  // top carries k m g, so its overlap is Hertz's (k m g / (E_eff sqrt(R_eff)))^(2/3) with
  // R_eff = R/2 (R for the plane). Tolerance 1e-4 relative on every overlap, i.e. on every
  // contact's load (measured: 5e-9 or better).
  constexpr int kN = 10;
  for (const ExtremeCase c : kExtremeCases) {
    SCOPED_TRACE(hf::integrator_name(c.integ));
    hf::Engine e = extreme_engine(c);
    e.walls.planes.push_back({{0, 0, 0}, {0, 0, 1}, 0, true});
    for (int k = 0; k < kN; ++k)
      e.particles.add(k, {0, 0, kR + k * (2 * kR + 1e-7)}, {}, {}, kR, kRho, 0);
    e.init();
    e.run(std::lround(0.3 / c.dt));
    const double m = grain_mass();
    double worst = 0;
    for (int k = 0; k < kN; ++k) {
      const std::size_t a = index_of(e.particles, k);
      const double below =
          k == 0 ? e.particles.pos[a].z  // to the plane
                 : e.particles.pos[a].z - e.particles.pos[index_of(e.particles, k - 1)].z - kR;
      const double xi = kR - below;
      const double load = (kN - k) * m * kG;
      const double r_eff = k == 0 ? kR : 0.5 * kR;
      const double want = std::pow(load / (kEeff * std::sqrt(r_eff)), 2.0 / 3.0);
      worst = std::max(worst, std::fabs(xi / want - 1));
    }
    std::printf("%s: column overlaps within %.1e of Hertz\n", hf::integrator_name(c.integ), worst);
    EXPECT_LT(worst, 1e-4);
  }
}

TEST(SceneExtremes, GrainAtTheConeVertexFallsFreely) {
  // Below the orifice the truncated cone has no wall: a grain at its vertex region (on the axis,
  // one radius above the apex, far from the rim: alpha = 60 deg, D = 8 R puts the rim 7.1 R
  // away) touches nothing and falls as z0 - g t^2 / 2, for every integrator.
  const double alpha = 60 * M_PI / 180;
  for (const ExtremeCase c : kExtremeCases) {
    SCOPED_TRACE(hf::integrator_name(c.integ));
    hf::Engine e = extreme_engine(c);
    e.walls.cones.push_back(hf::ConeWall{alpha, 8 * kR, 0.2, 0, true});
    e.particles.add(0, {0, 0, kR}, {}, {}, kR, kRho, 0);
    e.init();
    EXPECT_EQ(e.wall_contacts.active(), 0u);
    const double t = 0.05;
    e.run(std::lround(t / c.dt));
    EXPECT_NEAR(e.particles.pos[0].z, kR - 0.5 * kG * t * t, 1e-12);
    EXPECT_EQ(e.particles.pos[0].x, 0.0);
    EXPECT_EQ(e.particles.pos[0].y, 0.0);
    EXPECT_EQ(e.diagnostics().wall_contacts, 0u);
  }
}
