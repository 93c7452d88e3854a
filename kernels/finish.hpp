// Finishing a layer's grains at the end of a step: total force and torque (the two block sums,
// then the wall contacts), the end of the step (Gear correction or Verlet's second kick) and,
// when another step follows, its start (prediction or kick-drift) and the skin check.
//
// Three passes over the layer's contiguous grains: (A) forces (block sums, then wall contacts)
// and the new accelerations into a small per-thread buffer; (B) the integrator over the layer's
// state as flat arrays of doubles, the same operations on every component, so the compiler
// vectorises it; (C) per grain, the skin check. Every number gets exactly the operations of
// end_step() and begin_step() (integrators.hpp), so the bits are those of the per-grain functions.
#pragma once

#include <cstdint>
#include <type_traits>

#include "forces.hpp"
#include "integrators.hpp"
#include "neighbor.hpp"
#include "particles.hpp"
#include "step_profile.hpp"
#include "wall_avx512.hpp"
#include "walls.hpp"

namespace hf {

static_assert(sizeof(Vec3) == 3 * sizeof(double), "Vec3 arrays are read as flat doubles");

// A Vec3 array from element k on as doubles (a plain pointer, so the vectoriser sees a flat
// array, not a struct member indexed past itself).
inline double* flat(std::vector<Vec3>& v, std::size_t k) {
  return reinterpret_cast<double*>(v.data() + k);
}
inline const double* flat(const Vec3* v) {
  return reinterpret_cast<const double*>(v);
}

// The layer's state as flat double arrays (x, y, z of every grain in turn), and the new
// accelerations.
struct IntegratorArrays {
  const double *A, *Wn;
  double *x, *v, *a, *b, *s, *w, *al, *aj, *as;
};

// out[k] = up[k] + down[k] for count grains, both sums cleared (take_sum, forces.hpp).
HF_INLINE void sum_and_clear(Vec3* out, Vec3a* up, Vec3a* down, std::size_t count) {
  for (std::size_t k = 0; k < count; ++k) out[k] = take_sum(up[k], down[k]);
}

// end_step() and, if kNext, begin_step() on every component (integrators.hpp, the same
// operations in the same order).
template <Integrator kInt, bool kRot, bool kNext>
HF_INLINE void integrate_flat(const IntegratorArrays& r, std::size_t m, double dt) {
  const double* A = r.A;
  double *x = r.x, *v = r.v, *a = r.a;
  if constexpr (kInt == Integrator::kGear) {
    const double c0 = 19.0 / 240.0 * dt * dt, c1 = 3.0 / 8.0 * dt, c3 = 1.5 / dt,
                 c4 = 1.0 / (dt * dt);
    const double h2 = dt * dt / 2, h3 = dt * dt * dt / 6, h4 = dt * dt * dt * dt / 24;
    double *b = r.b, *s = r.s;
#pragma omp simd
    for (std::size_t q = 0; q < m; ++q) {
      const double da = A[q] - a[q];
      x[q] += c0 * da;
      v[q] += c1 * da;
      a[q] = A[q];
      b[q] += c3 * da;
      s[q] += c4 * da;
      if constexpr (kNext) {
        x[q] += dt * v[q] + h2 * a[q] + h3 * b[q] + h4 * s[q];
        v[q] += dt * a[q] + h2 * b[q] + h3 * s[q];
        a[q] += dt * b[q] + h2 * s[q];
        b[q] += dt * s[q];
      }
    }
    if constexpr (kRot) {
      const double* Wn = r.Wn;
      double *w = r.w, *al = r.al, *aj = r.aj, *as = r.as;
#pragma omp simd
      for (std::size_t q = 0; q < m; ++q) {
        const double da = Wn[q] - al[q];
        w[q] += c1 * da;
        al[q] = Wn[q];
        aj[q] += c3 * da;
        as[q] += c4 * da;
        if constexpr (kNext) {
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
      if constexpr (kNext) {
        v[q] += hdt * a[q];
        x[q] += dt * v[q];
      }
    }
    if constexpr (kRot) {
      const double* Wn = r.Wn;
      double *w = r.w, *al = r.al;
#pragma omp simd
      for (std::size_t q = 0; q < m; ++q) {
        al[q] = Wn[q];
        w[q] += hdt * al[q];
        if constexpr (kNext) w[q] += hdt * al[q];
      }
    }
  }
}

// kSimdWalls: the wall contacts through the AVX-512 wall kernel (wall_avx512.hpp) where it
// applies (one material); the caller is compiled for AVX-512.
template <class Law, Integrator kInt, class Mat, bool kSimdWalls = false>
HF_INLINE int finish_layer_body(ParticleArrays& P, NeighborList& nl, const WallSet& walls,
                                WallContacts& W, const Mat& mat, double dt, Vec3 g, int L,
                                bool next, Vec3* a_new, Vec3* w_new, StepProfile::Thread* prof) {
  constexpr bool kRot = Law::TangentialLaw::kHasFriction;
  const std::size_t k0 = nl.layer_begin[L], k1 = nl.layer_begin[L + 1], n = P.size();
  double t = prof ? StepProfile::now() : 0.0;
  // (A) forces: each grain's two block sums (cleared for the next step), then the layer's wall
  // contacts in candidate order (grain by grain, wall by wall), then the new accelerations
  // (Gear and Verlet take them with the sums, and again for the grains with wall candidates).
  const std::size_t m = 3 * (k1 - k0);
  if constexpr (kInt == Integrator::kImplicitDamping) {
    sum_and_clear(P.force.data() + k0, nl.acc.force.data() + k0, nl.acc.force.data() + n + k0,
                  k1 - k0);
    if constexpr (kRot)
      sum_and_clear(P.torque.data() + k0, nl.acc.torque.data() + k0, nl.acc.torque.data() + n + k0,
                    k1 - k0);
    profile_mark(prof, StepProfile::kSums, t);
    // The damping blocks: the two block sums into the up half, then the walls' (integrators.hpp).
    Sym3* D = nl.acc.damping.data();
    for (std::size_t k = k0; k < k1; ++k) {
      D[k] = D[k] + D[n + k];
      D[n + k] = Sym3{};
    }
#if defined(__x86_64__) && defined(__GNUC__)
    if constexpr (kSimdWalls && std::is_same_v<Mat, UniformMaterial>)
      avx512::wall_range<Law, true>(P, walls, W, mat, dt, W.layer_begin[L], W.layer_begin[L + 1],
                                    D);
    else
#endif
      for (std::size_t c = W.layer_begin[L]; c < W.layer_begin[L + 1]; ++c)
        wall_contact<Law, Mat, true>(P, walls, W, mat, dt, c, P.force[W.grain[c]],
                                     P.torque[W.grain[c]], &D[W.grain[c]]);
    profile_mark(prof, StepProfile::kWalls, t);
    for (std::size_t k = k0; k < k1; ++k) {
      a_new[k - k0] = solve_shifted(D[k], 0.5 * dt * P.inv_mass[k], P.inv_mass[k] * P.force[k] + g);
      D[k] = Sym3{};
      if constexpr (kRot) w_new[k - k0] = P.inv_inertia[k] * P.torque[k];
    }
  } else {
    // The sums and the new accelerations in one pass over the layer; the few grains with wall
    // candidates get theirs again after the walls, from the same expressions (the same bits as
    // sums, then walls, then every grain's acceleration).
    Vec3a *sum_f = nl.acc.force.data(), *sum_t = nl.acc.torque.data();  // up at k, down at n + k
    for (std::size_t k = k0; k < k1; ++k) {
      P.force[k] = take_sum(sum_f[k], sum_f[n + k]);
      a_new[k - k0] = P.inv_mass[k] * P.force[k] + g;
      if constexpr (kRot) {
        P.torque[k] = take_sum(sum_t[k], sum_t[n + k]);
        w_new[k - k0] = P.inv_inertia[k] * P.torque[k];
      }
    }
    profile_mark(prof, StepProfile::kSums, t);
#if defined(__x86_64__) && defined(__GNUC__)
    if constexpr (kSimdWalls && std::is_same_v<Mat, UniformMaterial>)
      avx512::wall_range<Law>(P, walls, W, mat, dt, W.layer_begin[L], W.layer_begin[L + 1]);
    else
#endif
      for (std::size_t c = W.layer_begin[L]; c < W.layer_begin[L + 1]; ++c)
        wall_contact<Law>(P, walls, W, mat, dt, c, P.force[W.grain[c]], P.torque[W.grain[c]]);
    for (std::size_t c = W.layer_begin[L]; c < W.layer_begin[L + 1]; ++c) {
      const std::size_t k = W.grain[c];
      a_new[k - k0] = P.inv_mass[k] * P.force[k] + g;
      if constexpr (kRot) w_new[k - k0] = P.inv_inertia[k] * P.torque[k];
    }
    profile_mark(prof, StepProfile::kWalls, t);
  }
  // (B) the integrator, component by component (one loop with the next step's start and one
  // without: a loop-invariant branch inside stops the vectoriser).
  IntegratorArrays arr{flat(a_new),       flat(w_new),       flat(P.pos, k0),  flat(P.vel, k0),
                       flat(P.acc, k0),   flat(P.jerk, k0),  flat(P.snap, k0), flat(P.omega, k0),
                       flat(P.alpha, k0), flat(P.ajerk, k0), flat(P.asnap, k0)};
  if (next)
    integrate_flat<kInt, kRot, true>(arr, m, dt);
  else
    integrate_flat<kInt, kRot, false>(arr, m, dt);
  // (C) the skin check of the next step.
  int over = 0;
  if (next) {
    const double lim2 = 0.25 * nl.skin * nl.skin;
    for (std::size_t k = k0; k < k1; ++k) over |= norm2(P.pos[k] - nl.ref_pos[k]) > lim2 ? 1 : 0;
  }
  profile_mark(prof, StepProfile::kIntegrate, t);
  return over;
}

}  // namespace hf
