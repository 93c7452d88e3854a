// Force kernels: free functions over the SoA arrays, templated on the contact law (so disabled
// physics, damping or friction, costs nothing) and on how pair parameters are found (one material:
// constants; several: a table lookup). No virtual calls, no allocation, no locks, no atomics.
//
// A pair block adds each contact's force and torque into the two grains' accumulators (see
// neighbor.hpp: the up-side sum of the grain's own block, the down-side sum of the block below).
// take_sum() then adds a grain's two sums, and wall_contact() its wall contacts. They are shared
// by the step (finish.hpp) and by compute_pair_forces / compute_wall_forces, so every path
// evaluates the same expressions in the same order.
#pragma once

#include <cmath>
#include <type_traits>

#include "contact_law.hpp"
#include "neighbor.hpp"
#include "particles.hpp"
#include "walls.hpp"

namespace hf {

// Pair parameters when every grain is of one material: a constant, no per-pair lookup.
struct UniformMaterial {
  PairParams p;
  const PairParams& pair(std::uint8_t, std::uint8_t) const { return p; }
};
// Every grain of one material, walls of others (a wall-friction or wall-stiffness study): the
// grain-grain pairs take the constant `p`, as UniformMaterial does, so they can use the same
// kernels; wall contacts look theirs up.
struct GrainsUniform {
  PairParams p;  // t->get(m, m) for the grains' material m
  const ParamTable* t;
  const PairParams& pair(std::uint8_t a, std::uint8_t b) const { return t->get(a, b); }
};
// The policy the grain-grain kernels take: the constant for uniform grains.
template <class Mat>
HF_INLINE auto grain_policy(const Mat& mat) {
  if constexpr (std::is_same_v<Mat, GrainsUniform>)
    return UniformMaterial{mat.p};
  else
    return mat;
}
// Several materials: the dense table.
struct MaterialTable {
  const ParamTable* t;
  const PairParams& pair(std::uint8_t a, std::uint8_t b) const { return t->get(a, b); }
};

// Grain-grain contact of pair p: the force and torques of the law, added into the two grains'
// sums (the plain per-pair kernel; the chunked kernels reproduce it to the bit). j at or above
// `split` lies in the next layer: its sum from this block is its down-side one. With kJacobian
// (the implicit-damping integrator) the contact's damping block is added to both grains' too.
template <class Law, class Mat, bool kJacobian = false>
HF_INLINE void pair_one(ParticleArrays& P, NeighborList& nl, const Mat& mat, double dt,
                        std::uint32_t p, std::uint32_t split) {
  constexpr bool kFriction = Law::TangentialLaw::kHasFriction;
  const std::uint32_t i = nl.pairs[p].i, j = nl.pairs[p].j;
  const Vec3* pos = P.pos.data();
  const double* radius = P.radius.data();
  const Vec3 dx = pos[j] - pos[i];
  const double d2 = norm2(dx), rsum = radius[i] + radius[j];
  if (d2 >= rsum * rsum) {
    if (nl.touching[p]) {  // the contact has ended: its history goes with it
      nl.touching[p] = kApart;
      nl.zeta[p] = Vec3{};
    }
    return;
  }
  const double d = std::sqrt(d2);
  const Vec3 nrm = (1.0 / d) * dx;
  const double xi = rsum - d;
  const double ai = radius[i] - 0.5 * xi, aj = radius[j] - 0.5 * xi;
  Vec3 v_rel = P.vel[j] - P.vel[i];
  if constexpr (kFriction) v_rel -= cross(ai * P.omega[i] + aj * P.omega[j], nrm);
  const PairParams& pp = mat.pair(P.material[i], P.material[j]);
  double cd = 0.0;  // the damping coefficient of the implicit damping (kg/s)
  ContactForce c;
  if constexpr (kJacobian)
    c = contact_force_implicit<Law>(pp, nrm, xi, v_rel, nl.sqrt_reff[p], dt,
                                    P.inv_mass[i] + P.inv_mass[j], nl.zeta[p], nl.touching[p], cd);
  else
    c = contact_force<Law>(pp, nrm, xi, v_rel, nl.sqrt_reff[p], dt, nl.zeta[p], nl.touching[p]);
  Vec3a* acc_f = nl.acc.force.data();
  Vec3a* acc_t = nl.acc.torque.data();
  const std::size_t js = j + (j >= split ? P.size() : 0);
  acc_f[js] += c.force;
  acc_f[i] -= c.force;
  if constexpr (kFriction) {
    const Vec3 t = cross(nrm, c.ft);
    acc_t[i] -= ai * t;
    acc_t[js] -= aj * t;
  }
  if constexpr (kJacobian && Law::NormalLaw::kHasDamping) {
    if (c.fn > 0.0) {  // a clamped force does not depend on the velocity
      Sym3* D = nl.acc.damping.data();
      add_outer(D[i], cd * (1.0 + P.mass[i] * P.inv_mass[j]), nrm);
      add_outer(D[js], cd * (1.0 + P.mass[j] * P.inv_mass[i]), nrm);
    }
  }
}

// Grain-grain contacts of block b (pairs with the lower grain in layer b), one by one.
template <class Law, class Mat>
inline void pair_block(ParticleArrays& P, NeighborList& nl, const Mat& mat, double dt, int b) {
  const std::uint32_t split = nl.layer_begin[b + 1];
  for (std::uint32_t p = nl.block_begin[b]; p < nl.block_begin[b + 1]; ++p)
    pair_one<Law>(P, nl, mat, dt, p, split);
}

// The same with each contact's damping block (pair_one's kJacobian).
template <class Law, class Mat>
inline void pair_block_jacobian(ParticleArrays& P, NeighborList& nl, const Mat& mat, double dt,
                                int b) {
  const std::uint32_t split = nl.layer_begin[b + 1];
  for (std::uint32_t p = nl.block_begin[b]; p < nl.block_begin[b + 1]; ++p)
    pair_one<Law, Mat, true>(P, nl, mat, dt, p, split);
}

// Contact of grain k with wall candidate c; subtracts the wall's force and torque on the grain
// from F and T. R_eff is the grain's radius; the wall is static. With kJacobian the contact's
// damping block (weight 1: the wall does not move) is added to *D.
template <class Law, class Mat, bool kJacobian = false>
HF_INLINE void wall_contact(const ParticleArrays& P, const WallSet& walls, WallContacts& W,
                            const Mat& mat, double dt, std::size_t c, Vec3& F, Vec3& T,
                            Sym3* D = nullptr) {
  const std::uint32_t k = W.grain[c];
  const int w = W.wall[c];
  const double r = P.radius[k];
  const WallGap g = walls.enabled(w) ? walls.gap(w, P.pos[k]) : WallGap{{}, r};
  if (g.d >= r) {
    if (W.touching[c]) {  // contact ended
      W.touching[c] = kApart;
      W.zeta[c] = Vec3{};
    }
    return;
  }
  const double xi = r - g.d, a = r - xi;
  Vec3 v_rel = -P.vel[k];
  if constexpr (Law::TangentialLaw::kHasFriction) v_rel -= cross(a * P.omega[k], g.n);
  const PairParams& pp = mat.pair(P.material[k], static_cast<std::uint8_t>(walls.material(w)));
  double cd = 0.0;
  ContactForce cf;
  if constexpr (kJacobian)
    cf = contact_force_implicit<Law>(pp, g.n, xi, v_rel, std::sqrt(r), dt, P.inv_mass[k], W.zeta[c],
                                     W.touching[c], cd);
  else
    cf = contact_force<Law>(pp, g.n, xi, v_rel, std::sqrt(r), dt, W.zeta[c], W.touching[c]);
  F -= cf.force;
  if constexpr (Law::TangentialLaw::kHasFriction) T -= a * cross(g.n, cf.ft);
  if constexpr (kJacobian && Law::NormalLaw::kHasDamping) {
    if (cf.fn > 0.0) add_outer(*D, cd, g.n);
  }
}

// A grain's total from its two block sums (up + down), both cleared for the next step.
HF_INLINE Vec3 take_sum(Vec3a& up, Vec3a& down) {
  const Vec3 total = up + down;
  up = Vec3a{};
  down = Vec3a{};
  return total;
}
// The same sum, with the down half read from a copy that its writer clears (range_exchange.hpp).
HF_INLINE Vec3 take_up_sum(Vec3a& up, const Vec3a& down) {
  const Vec3 total = up + down;
  up = Vec3a{};
  return total;
}

// Every grain-grain contact (all blocks), then each grain's sum into P.force and P.torque
// (overwritten). Orphaned worksharing: inside a parallel region the blocks are shared, outside
// it runs serially.
template <class Law, class Mat>
void compute_pair_forces(ParticleArrays& P, NeighborList& nl, const Mat& mat, double dt) {
  const int nb = nl.blocks();
#pragma omp for schedule(dynamic, 1)
  for (int b = 0; b < nb; ++b) pair_block<Law>(P, nl, mat, dt, b);
  const std::size_t n = P.size();
  Vec3a* acc_f = nl.acc.force.data();
  Vec3a* acc_t = nl.acc.torque.data();
#pragma omp for schedule(static)
  for (std::size_t k = 0; k < n; ++k) {
    P.force[k] = take_sum(acc_f[k], acc_f[n + k]);
    P.torque[k] = take_sum(acc_t[k], acc_t[n + k]);
  }
}
template <class Law>
void compute_pair_forces(ParticleArrays& P, NeighborList& nl, const ParamTable& params, double dt) {
  compute_pair_forces<Law>(P, nl, MaterialTable{&params}, dt);
}

// Every wall candidate's contact, subtracted from P.force and P.torque (after the pair forces).
template <class Law, class Mat>
void compute_wall_forces(ParticleArrays& P, const WallSet& walls, WallContacts& W, const Mat& mat,
                         double dt) {
  const int nl = static_cast<int>(W.layer_begin.size()) - 1;
#pragma omp for schedule(dynamic, 1)
  for (int L = 0; L < nl; ++L)
    for (std::size_t c = W.layer_begin[L]; c < W.layer_begin[L + 1]; ++c)
      wall_contact<Law>(P, walls, W, mat, dt, c, P.force[W.grain[c]], P.torque[W.grain[c]]);
}
template <class Law>
void compute_wall_forces(ParticleArrays& P, const WallSet& walls, WallContacts& W,
                         const ParamTable& params, double dt) {
  compute_wall_forces<Law>(P, walls, W, MaterialTable{&params}, dt);
}

}  // namespace hf
