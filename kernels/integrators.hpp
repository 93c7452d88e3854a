// Time integrators per grain. The step fuses the end of one step with the start of the next
// (correct, then predict again, in one pass over a grain's state), which halves the memory
// traffic; the operations on each number are exactly those of two separate passes, so the bits
// are the same whether the passes are fused or not, and for any thread count.
#pragma once

#include <string>

#include "particles.hpp"
#include "vec3.hpp"

namespace hf {

enum class Integrator { kGear, kVerlet, kImplicitDamping };

// The scene key's names.
inline const char* integrator_name(Integrator i) {
  return i == Integrator::kGear ? "gear" : i == Integrator::kVerlet ? "verlet" : "implicit_damping";
}
inline Integrator integrator_from_name(const std::string& s) {
  return s == "gear"     ? Integrator::kGear
         : s == "verlet" ? Integrator::kVerlet
                         : Integrator::kImplicitDamping;
}

// Implicit damping ("implicit_damping"): velocity Verlet whose acceleration takes the normal
// dashpots at the end-of-step velocity. With F evaluated at the half-step velocity v_h and
// v_new = v_h + (dt/2) a, the dashpot force -D (v_new - v_h) linearised about v_h gives
//   (m I + (dt/2) D) a = F + m g,   D = sum over the grain's contacts of w c n n^T,
// c the contact's damping coefficient (0 where the force is clamped) and w = m_i (1/m_i + 1/m_j)
// (1 for a wall), which makes the pair's relative normal motion the trapezoidal (second-order)
// rule for the dashpot, and bounds the block-diagonal D from above so the dashpot part is
// stable at any step. c is not A E_eff sqrt(R_eff xi) sampled at the node but the secant of the
// dashpot's exact impulse G = (2/3) A E_eff sqrt(R_eff) xi^(3/2) over the step's cell
// (HertzNormal::cell_damping): at the onset of a fast contact, where sqrt(xi) rises steeply and
// the dashpot stops the grains within two steps of 1e-5 s, the node sample was 5 % off in
// restitution. The elastic, friction and tangential damping forces stay explicit (their time
// scales are far longer); rest states (F = 0) are exact.

// 4th-order Gear predictor-corrector (Poeschel & Schwager; Allen & Tildesley), five values per
// second-order equation: x, x', x'', x''', x''''. Predictor: Taylor series. Corrector with the
// coefficients (19/120, 3/4, 1, 1/2, 1/12) of the scaled derivatives x_k dt^k / k!, written
// here for unscaled derivatives. Rotation integrates the same way from omega up (a sphere's
// orientation enters no force, so its angle is not carried).
namespace gear {
HF_INLINE void predict_rate(Vec3& v, Vec3& a, Vec3& b, const Vec3& c, double dt) {
  const double h2 = dt * dt / 2, h3 = dt * dt * dt / 6;
  v += dt * a + h2 * b + h3 * c;
  a += dt * b + h2 * c;
  b += dt * c;
}
HF_INLINE void predict_one(Vec3& x, Vec3& v, Vec3& a, Vec3& b, const Vec3& c, double dt) {
  const double h2 = dt * dt / 2, h3 = dt * dt * dt / 6, h4 = dt * dt * dt * dt / 24;
  x += dt * v + h2 * a + h3 * b + h4 * c;
  predict_rate(v, a, b, c, dt);
}
HF_INLINE void correct_rate(Vec3& v, Vec3& a, Vec3& b, Vec3& c, Vec3 a_new, double dt) {
  const Vec3 da = a_new - a;  // corrector error in the 2nd derivative
  v += (3.0 / 8.0 * dt) * da;
  a = a_new;
  b += (1.5 / dt) * da;
  c += (1.0 / (dt * dt)) * da;
}
HF_INLINE void correct_one(Vec3& x, Vec3& v, Vec3& a, Vec3& b, Vec3& c, Vec3 a_new, double dt) {
  x += (19.0 / 240.0 * dt * dt) * (a_new - a);
  correct_rate(v, a, b, c, a_new, dt);
}
}  // namespace gear

namespace verlet {
// Velocity Verlet (kick-drift-kick). Forces are evaluated with the half-step velocity, as LAMMPS
// does; that makes velocity-dependent damping first-order accurate, the price of the cheaper
// scheme.
HF_INLINE void kick_drift_one(ParticleArrays& P, std::size_t k, double dt, bool rotation) {
  P.vel[k] += (0.5 * dt) * P.derivs.get(Deriv::kAcc, k);
  P.pos[k] += dt * P.vel[k];
  if (rotation) P.omega[k] += (0.5 * dt) * P.derivs.get(Deriv::kAlpha, k);
}
HF_INLINE void kick_one(ParticleArrays& P, std::size_t k, double dt, Vec3 gravity, bool rotation) {
  const Vec3 a = P.inv_mass[k] * P.force[k] + gravity;
  P.derivs.set(Deriv::kAcc, k, a);
  P.vel[k] += (0.5 * dt) * a;
  if (rotation) {
    const Vec3 al = P.inv_inertia[k] * P.torque[k];
    P.derivs.set(Deriv::kAlpha, k, al);
    P.omega[k] += (0.5 * dt) * al;
  }
}
}  // namespace verlet

// A grain's derivatives as Vec3 values for the per-grain functions below (the same numbers, so
// the same bits as the layer pass of finish.hpp), and back.
struct GrainDerivs {
  Vec3 v[kDerivs];
  GrainDerivs(const ParticleArrays& P, std::size_t k) {
    for (int d = 0; d < kDerivs; ++d) v[d] = P.derivs.get(static_cast<Deriv>(d), k);
  }
  Vec3& operator[](Deriv d) { return v[static_cast<int>(d)]; }
  void store(ParticleArrays& P, std::size_t k) const {
    for (int d = 0; d < kDerivs; ++d) P.derivs.set(static_cast<Deriv>(d), k, v[d]);
  }
};

// The start of a step for grain k: Gear prediction, or Verlet's kick and drift.
template <Integrator kInt, bool kRotation>
HF_INLINE void begin_step(ParticleArrays& P, std::size_t k, double dt) {
  if constexpr (kInt == Integrator::kGear) {
    GrainDerivs D(P, k);
    gear::predict_one(P.pos[k], P.vel[k], D[Deriv::kAcc], D[Deriv::kJerk], D[Deriv::kSnap], dt);
    if constexpr (kRotation)
      gear::predict_rate(P.omega[k], D[Deriv::kAlpha], D[Deriv::kAjerk], D[Deriv::kAsnap], dt);
    D.store(P, k);
  } else {
    verlet::kick_drift_one(P, k, dt, kRotation);
  }
}

// The end of a step for grain k, whose total force and torque are in P.force[k], P.torque[k]:
// Gear correction, or Verlet's second kick.
template <Integrator kInt, bool kRotation>
HF_INLINE void end_step(ParticleArrays& P, std::size_t k, double dt, Vec3 gravity) {
  static_assert(kInt != Integrator::kImplicitDamping, "needs the damping blocks: finish.hpp");
  if constexpr (kInt == Integrator::kGear) {
    GrainDerivs D(P, k);
    gear::correct_one(P.pos[k], P.vel[k], D[Deriv::kAcc], D[Deriv::kJerk], D[Deriv::kSnap],
                      P.inv_mass[k] * P.force[k] + gravity, dt);
    if constexpr (kRotation)
      gear::correct_rate(P.omega[k], D[Deriv::kAlpha], D[Deriv::kAjerk], D[Deriv::kAsnap],
                         P.inv_inertia[k] * P.torque[k], dt);
    D.store(P, k);
  } else {
    verlet::kick_one(P, k, dt, gravity, kRotation);
  }
}

}  // namespace hf
