// Finishing a layer's grains at the end of a step: total force and torque (the two block sums,
// then the wall contacts), the end of the step (Gear correction or Verlet's second kick) and,
// when another step follows, its start (prediction or kick-drift) and the skin check.
//
// Three passes over the layer's contiguous grains: (A) forces (block sums, then wall contacts)
// and the new accelerations into a small per-thread buffer; (B) the integrator over the layer's
// state as flat arrays of doubles (positions, velocities, spins) and blocks of 8 components of
// the six derivatives (particles.hpp), the same operations on every component, so the compiler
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

// A Vec3 array from element k on as doubles (a plain pointer, so the vectoriser sees a flat
// array, not a struct member indexed past itself; flat() of a pointer is vec3.hpp's).
inline double* flat(Vec3Array& v, std::size_t k) {
  return flat(v.data() + k);
}

// The components a layer pass works on: positions, velocities and angular velocities as flat
// arrays (component q at [q]), the derivatives in their blocks (particles.hpp), and the new
// accelerations of the layer (component q at [q - q_begin]).
struct IntegratorArrays {
  const double *A, *Wn;
  double *x, *v, *w;
  DerivBlock* blocks;
  std::size_t q_begin, q_end;
};

// out[k] = up[k] + down[k] for count grains, both sums cleared (take_sum, forces.hpp).
HF_INLINE void sum_and_clear(Vec3* out, Vec3a* up, Vec3a* down, std::size_t count) {
  for (std::size_t k = 0; k < count; ++k) out[k] = take_sum(up[k], down[k]);
}

// end_step() and, if kNext, begin_step() on lanes l0 .. l1 of the block of components from q0
// on (integrators.hpp, the same operations in the same order). x, v, w point at component q0,
// A and Wn at component q0 + l0.
template <Integrator kInt, bool kRot, bool kNext>
HF_INLINE void integrate_lanes(DerivBlock& B, double* x, double* v, double* w, const double* A,
                               const double* Wn, int l0, int l1, double dt) {
  double *a = B.f[0], *al = B.f[3];
  if constexpr (kInt == Integrator::kGear) {
    const double c0 = 19.0 / 240.0 * dt * dt, c1 = 3.0 / 8.0 * dt, c3 = 1.5 / dt,
                 c4 = 1.0 / (dt * dt);
    const double h2 = dt * dt / 2, h3 = dt * dt * dt / 6, h4 = dt * dt * dt * dt / 24;
    double *b = B.f[1], *s = B.f[2], *aj = B.f[4], *as = B.f[5];
#pragma omp simd
    for (int l = l0; l < l1; ++l) {
      const double da = A[l - l0] - a[l];
      x[l] += c0 * da;
      v[l] += c1 * da;
      a[l] = A[l - l0];
      b[l] += c3 * da;
      s[l] += c4 * da;
      if constexpr (kNext) {
        x[l] += dt * v[l] + h2 * a[l] + h3 * b[l] + h4 * s[l];
        v[l] += dt * a[l] + h2 * b[l] + h3 * s[l];
        a[l] += dt * b[l] + h2 * s[l];
        b[l] += dt * s[l];
      }
      if constexpr (kRot) {
        const double dw = Wn[l - l0] - al[l];
        w[l] += c1 * dw;
        al[l] = Wn[l - l0];
        aj[l] += c3 * dw;
        as[l] += c4 * dw;
        if constexpr (kNext) {
          w[l] += dt * al[l] + h2 * aj[l] + h3 * as[l];
          al[l] += dt * aj[l] + h2 * as[l];
          aj[l] += dt * as[l];
        }
      }
    }
  } else {
    const double hdt = 0.5 * dt;
#pragma omp simd
    for (int l = l0; l < l1; ++l) {
      a[l] = A[l - l0];
      v[l] += hdt * a[l];
      if constexpr (kNext) {
        v[l] += hdt * a[l];
        x[l] += dt * v[l];
      }
      if constexpr (kRot) {
        al[l] = Wn[l - l0];
        w[l] += hdt * al[l];
        if constexpr (kNext) w[l] += hdt * al[l];
      }
    }
  }
}

// The layer's components block by block: whole blocks with a fixed count of 8 lanes (one vector
// per operation), the partial blocks at the layer's two ends lane by lane.
template <Integrator kInt, bool kRot, bool kNext>
HF_INLINE void integrate_flat(const IntegratorArrays& r, double dt) {
  const std::size_t qs = r.q_begin, qe = r.q_end;
  for (std::size_t q0 = qs & ~std::size_t{7}; q0 < qe; q0 += 8) {
    const int l0 = q0 < qs ? static_cast<int>(qs - q0) : 0;
    const int l1 = q0 + 8 <= qe ? 8 : static_cast<int>(qe - q0);
    DerivBlock& B = r.blocks[q0 >> 3];
    const std::size_t o = q0 + l0 - qs;  // the first lane's index in A and Wn
    if (l0 == 0 && l1 == 8)
      integrate_lanes<kInt, kRot, kNext>(B, r.x + q0, r.v + q0, r.w + q0, r.A + o, r.Wn + o, 0, 8,
                                         dt);
    else
      integrate_lanes<kInt, kRot, kNext>(B, r.x + q0, r.v + q0, r.w + q0, r.A + o, r.Wn + o, l0, l1,
                                         dt);
  }
}

// kSimdWalls: the wall contacts through the AVX-512 wall kernel (wall_avx512.hpp) where it
// applies (one material); the caller is compiled for AVX-512.
template <class Law, Integrator kInt, class Mat, bool kSimdWalls = false>
HF_INLINE int finish_layer_body(ParticleArrays& P, NeighborList& nl, const WallSet& walls,
                                WallContacts& W, const Mat& mat, double dt, Vec3 g, int L,
                                bool next, Vec3* a_new, Vec3* w_new, StepProfile::Thread* prof,
                                const Vec3a* down_f = nullptr, const Vec3a* down_t = nullptr) {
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
    // A layer above a range boundary takes its down sums from the exchange's copy (down_f,
    // down_t, by grain), which only the block below writes; it must not clear it.
    Vec3a *sum_f = nl.acc.force.data(), *sum_t = nl.acc.torque.data();  // up at k, down at n + k
    // own_down: the down half is the accumulators' (cleared). Inlined: the caller may be AVX-512.
    auto sums = [&](auto own_down) __attribute__((always_inline)) {
      for (std::size_t k = k0; k < k1; ++k) {
        P.force[k] = own_down ? take_sum(sum_f[k], sum_f[n + k]) : take_up_sum(sum_f[k], down_f[k]);
        a_new[k - k0] = P.inv_mass[k] * P.force[k] + g;
        if constexpr (kRot) {
          P.torque[k] =
              own_down ? take_sum(sum_t[k], sum_t[n + k]) : take_up_sum(sum_t[k], down_t[k]);
          w_new[k - k0] = P.inv_inertia[k] * P.torque[k];
        }
      }
    };
    if (down_f)
      sums(std::false_type{});
    else
      sums(std::true_type{});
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
  IntegratorArrays arr{flat(a_new),    flat(w_new),      flat(P.pos, 0),
                       flat(P.vel, 0), flat(P.omega, 0), P.derivs.blocks.data(),
                       3 * k0,         3 * k0 + m};
  if (next)
    integrate_flat<kInt, kRot, true>(arr, dt);
  else
    integrate_flat<kInt, kRot, false>(arr, dt);
  // (C) the skin check of the next step.
  // NeighborList::kRebuild and kRefilter bits.
  int over = 0;
  if (next) {
    const double lim2 = nl.rebuild_lim2();
    if (nl.filtered()) {
      const double near2 = nl.refilter_lim2();
      for (std::size_t k = k0; k < k1; ++k)
        over |= nl.moved_past_skin(k, P.pos[k], lim2) | nl.moved_past_near(k, P.pos[k], near2);
    } else {
      for (std::size_t k = k0; k < k1; ++k) over |= nl.moved_past_skin(k, P.pos[k], lim2);
    }
  }
  profile_mark(prof, StepProfile::kIntegrate, t);
  return over;
}

}  // namespace hf
