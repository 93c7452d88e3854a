// Finishing a layer's grains at the end of a step: total force and torque (the two block sums,
// then the wall contacts), the end of the step (Gear correction or Verlet's second kick) and,
// when another step follows, its start (prediction or kick-drift) and the skin check.
//
// Three passes over the layer's contiguous grains: (A) per grain, forces and the new
// accelerations into a small per-thread buffer; (B) the integrator over the layer's state as flat
// arrays of doubles, the same operations on every component, so the compiler vectorises it;
// (C) per grain, the skin check. Every number gets exactly the operations of end_step() and
// begin_step() (integrators.hpp), so the bits are those of the per-grain functions.
#pragma once

#include <cstdint>

#include "forces.hpp"
#include "integrators.hpp"
#include "neighbor.hpp"
#include "particles.hpp"
#include "walls.hpp"

namespace hf {

static_assert(sizeof(Vec3) == 3 * sizeof(double), "Vec3 arrays are read as flat doubles");

inline double* flat(std::vector<Vec3>& v, std::size_t k) {
  return &v[k].x;
}

template <class Law, Integrator kInt, class Mat>
HF_INLINE int finish_layer_body(ParticleArrays& P, NeighborList& nl, const WallSet& walls,
                                WallContacts& W, const Mat& mat, double dt, Vec3 g, int L,
                                bool next, Vec3* a_new, Vec3* w_new) {
  constexpr bool kRot = Law::TangentialLaw::kHasFriction;
  const std::size_t k0 = nl.layer_begin[L], k1 = nl.layer_begin[L + 1];
  // (A) forces and new accelerations.
  std::size_t c = W.layer_begin[L];
  const std::size_t c_end = W.layer_begin[L + 1];
  for (std::size_t k = k0; k < k1; ++k) {
    grain_force<Law>(P, nl, walls, W, mat, dt, k, c, c_end, P.force[k], P.torque[k]);
    a_new[k - k0] = P.inv_mass[k] * P.force[k] + g;
    if constexpr (kRot) w_new[k - k0] = P.inv_inertia[k] * P.torque[k];
  }
  // (B) the integrator, component by component.
  const std::size_t m = 3 * (k1 - k0);
  const double* A = &a_new[0].x;
  double* x = flat(P.pos, k0);
  double* v = flat(P.vel, k0);
  double* a = flat(P.acc, k0);
  if constexpr (kInt == Integrator::kGear) {
    const double c0 = 19.0 / 240.0 * dt * dt, c1 = 3.0 / 8.0 * dt, c3 = 1.5 / dt,
                 c4 = 1.0 / (dt * dt);
    const double h2 = dt * dt / 2, h3 = dt * dt * dt / 6, h4 = dt * dt * dt * dt / 24;
    double* b = flat(P.jerk, k0);
    double* s = flat(P.snap, k0);
#pragma omp simd
    for (std::size_t q = 0; q < m; ++q) {
      const double da = A[q] - a[q];
      x[q] += c0 * da;
      v[q] += c1 * da;
      a[q] = A[q];
      b[q] += c3 * da;
      s[q] += c4 * da;
      if (next) {
        x[q] += dt * v[q] + h2 * a[q] + h3 * b[q] + h4 * s[q];
        v[q] += dt * a[q] + h2 * b[q] + h3 * s[q];
        a[q] += dt * b[q] + h2 * s[q];
        b[q] += dt * s[q];
      }
    }
    if constexpr (kRot) {
      const double* Wn = &w_new[0].x;
      double* w = flat(P.omega, k0);
      double* al = flat(P.alpha, k0);
      double* aj = flat(P.ajerk, k0);
      double* as = flat(P.asnap, k0);
#pragma omp simd
      for (std::size_t q = 0; q < m; ++q) {
        const double da = Wn[q] - al[q];
        w[q] += c1 * da;
        al[q] = Wn[q];
        aj[q] += c3 * da;
        as[q] += c4 * da;
        if (next) {
          w[q] += dt * al[q] + h2 * aj[q] + h3 * as[q];
          al[q] += dt * aj[q] + h2 * as[q];
          aj[q] += dt * as[q];
        }
      }
    }
  } else {
    const double hdt = 0.5 * dt;
#pragma omp simd
    for (std::size_t q = 0; q < m; ++q) {
      a[q] = A[q];
      v[q] += hdt * a[q];
      if (next) {
        v[q] += hdt * a[q];
        x[q] += dt * v[q];
      }
    }
    if constexpr (kRot) {
      const double* Wn = &w_new[0].x;
      double* w = flat(P.omega, k0);
      double* al = flat(P.alpha, k0);
#pragma omp simd
      for (std::size_t q = 0; q < m; ++q) {
        al[q] = Wn[q];
        w[q] += hdt * al[q];
        if (next) w[q] += hdt * al[q];
      }
    }
  }
  // (C) the skin check of the next step.
  int over = 0;
  if (next) {
    const double lim2 = 0.25 * nl.skin * nl.skin;
    for (std::size_t k = k0; k < k1; ++k) over |= norm2(P.pos[k] - nl.ref_pos[k]) > lim2 ? 1 : 0;
  }
  return over;
}

}  // namespace hf
