// The grain-grain kernel in chunks of kLanes consecutive pairs: every stage of the contact law is
// a short loop over the lanes of a chunk, so the compiler turns it into SIMD (gathers, packed
// arithmetic, blends for the branches of the law), and even without SIMD the independent lanes
// overlap in the pipeline. It performs, lane by lane, exactly the operations of contact_force()
// and pair_block() in the same order (no reassociation, no fused multiply-add: the build sets
// -ffp-contract=off), so its results are bit-identical to the plain per-pair kernel; the tests
// check that on a flowing hopper. Branches become selects: both sides are computed and the one
// the scalar law takes is kept, so a lane the law would not compute (a pair apart, a new spring)
// may hold NaN that is never used.
//
// Accumulation stays scalar and in pair order, as in pair_block(), so every grain's sums are
// built in the same order.
#pragma once

#include <cmath>
#include <cstdint>
#include <type_traits>

#include "contact_law.hpp"
#include "forces.hpp"
#include "neighbor.hpp"
#include "particles.hpp"

namespace hf {

inline constexpr int kLanes = 8;

template <class Law, class Mat>
HF_INLINE void pair_chunk(ParticleArrays& P, NeighborList& nl, const Mat& mat, double dt,
                          std::uint32_t p0, int count, std::uint32_t split) {
  constexpr bool kFriction = Law::TangentialLaw::kHasFriction;
  constexpr bool kDamped = Law::NormalLaw::kHasDamping;
  constexpr bool kUniform = std::is_same_v<Mat, UniformMaterial>;
  constexpr int K = kLanes;
  const Pair* pairs = nl.pairs.data();
  const Vec3* pos = P.pos.data();
  const Vec3* vel = P.vel.data();
  const Vec3* omega = P.omega.data();
  const double* radius = P.radius.data();
  Vec3* zeta = nl.zeta.data();
  std::uint8_t* touching = nl.touching.data();
  Vec3a* acc_f = nl.acc.force.data();
  Vec3a* acc_t = nl.acc.torque.data();
  const std::size_t n = P.size();

  alignas(64) std::uint32_t I[K], J[K], PI[K];
  alignas(64) double E[K], A[K], KT[K], GT[K], MUS[K], MUD[K];  // per-lane parameters
  for (int l = 0; l < K; ++l) {  // lanes past the end repeat the last pair (never written back)
    PI[l] = p0 + static_cast<std::uint32_t>(l < count ? l : count - 1);
    I[l] = pairs[PI[l]].i;
    J[l] = pairs[PI[l]].j;
  }
  if constexpr (!kUniform)
    for (int l = 0; l < K; ++l) {
      const PairParams& pp = mat.pair(P.material[I[l]], P.material[J[l]]);
      E[l] = pp.E_eff, A[l] = pp.A, KT[l] = pp.k_t, GT[l] = pp.gamma_t;
      MUS[l] = pp.mu_s, MUD[l] = pp.mu_d;
    }
  auto par = [&](const double* arr, double PairParams::*m, int l) {
    if constexpr (kUniform)
      return mat.p.*m;
    else
      return arr[l];
  };

  // Geometry: dx = pos[j] - pos[i], d2 = |dx|^2, rsum.
  alignas(64) double dxx[K], dxy[K], dxz[K], d2[K], rsum[K], ri[K], rj[K], sr[K];
  alignas(64) double touch[K];  // 1 where the pair overlaps
#pragma omp simd
  for (int l = 0; l < K; ++l) {
    const Vec3 a = pos[I[l]], c = pos[J[l]];
    dxx[l] = c.x - a.x;
    dxy[l] = c.y - a.y;
    dxz[l] = c.z - a.z;
    d2[l] = dxx[l] * dxx[l] + dxy[l] * dxy[l] + dxz[l] * dxz[l];
    ri[l] = radius[I[l]];
    rj[l] = radius[J[l]];
    rsum[l] = ri[l] + rj[l];
    touch[l] = d2[l] >= rsum[l] * rsum[l] ? 0.0 : 1.0;
    sr[l] = nl.sqrt_reff[PI[l]];
  }
  bool any = false;
  for (int l = 0; l < count; ++l) any |= touch[l] != 0.0;
  if (!any) {  // a chunk of pairs apart (common at the skin's edge): end their histories
    for (int l = 0; l < count; ++l)
      if (touching[p0 + l]) {
        touching[p0 + l] = kApart;
        zeta[p0 + l] = Vec3{};
      }
    return;
  }

  // Normal, overlap, lever arms, relative velocity of the contact points.
  alignas(64) double nx[K], ny[K], nz[K], xi[K], ai[K], aj[K], vx[K], vy[K], vz[K], vn[K];
#pragma omp simd
  for (int l = 0; l < K; ++l) {
    const double d = std::sqrt(d2[l]);
    const double inv = 1.0 / d;
    nx[l] = inv * dxx[l];
    ny[l] = inv * dxy[l];
    nz[l] = inv * dxz[l];
    xi[l] = rsum[l] - d;
    ai[l] = ri[l] - 0.5 * xi[l];
    aj[l] = rj[l] - 0.5 * xi[l];
    const Vec3 va = vel[I[l]], vb = vel[J[l]];
    vx[l] = vb.x - va.x;
    vy[l] = vb.y - va.y;
    vz[l] = vb.z - va.z;
    if constexpr (kFriction) {
      const Vec3 wa = omega[I[l]], wb = omega[J[l]];
      const double wx = ai[l] * wa.x + aj[l] * wb.x, wy = ai[l] * wa.y + aj[l] * wb.y,
                   wz = ai[l] * wa.z + aj[l] * wb.z;
      vx[l] -= wy * nz[l] - wz * ny[l];
      vy[l] -= wz * nx[l] - wx * nz[l];
      vz[l] -= wx * ny[l] - wy * nx[l];
    }
    vn[l] = vx[l] * nx[l] + vy[l] * ny[l] + vz[l] * nz[l];
  }

  // Normal force (HertzNormal::force).
  alignas(64) double fn[K];
#pragma omp simd
  for (int l = 0; l < K; ++l) {
    const double s = par(E, &PairParams::E_eff, l) * sr[l] * std::sqrt(xi[l]);
    const double xi_dot = -vn[l];
    const double f = kDamped ? s * (xi[l] + par(A, &PairParams::A, l) * xi_dot) : s * xi[l];
    fn[l] = f > 0.0 ? f : 0.0;
  }

  // Tangential spring (CundallStrack::force).
  alignas(64) double ftx[K], fty[K], ftz[K], zx[K], zy[K], zz[K], sliding[K];
  if constexpr (kFriction) {
    alignas(64) double was_sliding[K];
    for (int l = 0; l < K; ++l) was_sliding[l] = touching[PI[l]] == kSliding ? 1.0 : 0.0;
#pragma omp simd
    for (int l = 0; l < K; ++l) {
      const Vec3 z0 = zeta[PI[l]];
      const double vtx = vx[l] - vn[l] * nx[l], vty = vy[l] - vn[l] * ny[l],
                   vtz = vz[l] - vn[l] * nz[l];
      // Keep the spring in the tangent plane at its length.
      const double old_len2 = z0.x * z0.x + z0.y * z0.y + z0.z * z0.z;
      const double dz = z0.x * nx[l] + z0.y * ny[l] + z0.z * nz[l];
      const double tx = z0.x - dz * nx[l], ty = z0.y - dz * ny[l], tz = z0.z - dz * nz[l];
      const double new_len2 = tx * tx + ty * ty + tz * tz;
      const double scale = std::sqrt(old_len2 / new_len2);
      const bool turn = old_len2 > 0.0, keep = new_len2 > 0.0;
      const double px = scale * tx, py = scale * ty, pz = scale * tz;  // computed in every lane
      const double qx = keep ? px : 0.0, qy = keep ? py : 0.0, qz = keep ? pz : 0.0;
      double sx = turn ? qx : z0.x, sy = turn ? qy : z0.y, sz = turn ? qz : z0.z;
      sx += dt * vtx;
      sy += dt * vty;
      sz += dt * vtz;
      const double kt = par(KT, &PairParams::k_t, l), gt = par(GT, &PairParams::gamma_t, l);
      const double f0x = -kt * sx - gt * vtx, f0y = -kt * sy - gt * vty, f0z = -kt * sz - gt * vtz;
      const double f0_len2 = f0x * f0x + f0y * f0y + f0z * f0z;
      const double mu_d = par(MUD, &PairParams::mu_d, l), mu_s = par(MUS, &PairParams::mu_s, l);
      const double limit = (was_sliding[l] != 0.0 ? mu_d : mu_s) * fn[l];
      const bool stick = f0_len2 <= limit * limit;
      // Sliding: |F_t| = mu_d F_n along f_0, spring shortened to match.
      const double f0_len = std::sqrt(f0_len2);
      const double c = mu_d * fn[l] / f0_len;
      const double gx = c * f0x, gy = c * f0y, gz = c * f0z;
      const double back = -1.0 / kt;
      const double bx = back * (gx + gt * vtx), by = back * (gy + gt * vty),
                   bz = back * (gz + gt * vtz);
      ftx[l] = stick ? f0x : gx;
      fty[l] = stick ? f0y : gy;
      ftz[l] = stick ? f0z : gz;
      zx[l] = stick ? sx : bx;
      zy[l] = stick ? sy : by;
      zz[l] = stick ? sz : bz;
      sliding[l] = stick ? 0.0 : 1.0;
    }
  }

  // Per lane: the force on j, and the torque terms of both grains; exactly zero for a pair
  // apart. Adding an exact +0 changes no sum: a sum that starts at +0 never becomes -0.
  alignas(64) double fx[K], fy[K], fz[K], tix[K], tiy[K], tiz[K], tjx[K], tjy[K], tjz[K];
#pragma omp simd
  for (int l = 0; l < K; ++l) {
    const bool on = touch[l] != 0.0;
    double Fx = fn[l] * nx[l], Fy = fn[l] * ny[l], Fz = fn[l] * nz[l];
    if constexpr (kFriction) {
      Fx += ftx[l];
      Fy += fty[l];
      Fz += ftz[l];
      const double tx = ny[l] * ftz[l] - nz[l] * fty[l], ty = nz[l] * ftx[l] - nx[l] * ftz[l],
                   tz = nx[l] * fty[l] - ny[l] * ftx[l];  // n x F_t
      const double ax = ai[l] * tx, ay = ai[l] * ty, az = ai[l] * tz;
      const double bx = aj[l] * tx, by = aj[l] * ty, bz = aj[l] * tz;
      tix[l] = on ? ax : 0.0;
      tiy[l] = on ? ay : 0.0;
      tiz[l] = on ? az : 0.0;
      tjx[l] = on ? bx : 0.0;
      tjy[l] = on ? by : 0.0;
      tjz[l] = on ? bz : 0.0;
    }
    fx[l] = on ? Fx : 0.0;
    fy[l] = on ? Fy : 0.0;
    fz[l] = on ? Fz : 0.0;
  }
  // Histories: a pair apart has none (its spring is zero while apart, so writing zero is what
  // the per-pair kernel leaves too).
  for (int l = 0; l < count; ++l) {
    const bool on = touch[l] != 0.0;
    if constexpr (kFriction) {
      zeta[p0 + l] = on ? Vec3{zx[l], zy[l], zz[l]} : Vec3{};
      touching[p0 + l] = on ? (sliding[l] != 0.0 ? kSliding : kSticking) : kApart;
    } else {
      touching[p0 + l] = on ? kSticking : kApart;
    }
  }
  // The sums, in pair order, each grain's in memory as pair_block() adds them. A lane apart adds
  // +0, which changes no sum (a sum that starts at +0 is never -0). No branch on the lower
  // grain: keeping i's run in registers cost a mispredicted branch at each change of i.
  for (int l = 0; l < count; ++l) {
    const std::uint32_t i = I[l], j = J[l];
    const std::size_t js = j + (j >= split ? n : 0);
    const Vec3 F{fx[l], fy[l], fz[l]};
    acc_f[js] += F;
    acc_f[i] -= F;
    if constexpr (kFriction) {
      acc_t[i] -= Vec3{tix[l], tiy[l], tiz[l]};
      acc_t[js] -= Vec3{tjx[l], tjy[l], tjz[l]};
    }
  }
}

// Block b in chunks (see pair_block for what a block is).
template <class Law, class Mat>
HF_INLINE void pair_block_chunked(ParticleArrays& P, NeighborList& nl, const Mat& mat, double dt,
                                  int b) {
  const std::uint32_t split = nl.layer_begin[b + 1];
  const std::uint32_t p1 = nl.block_begin[b + 1];
  for (std::uint32_t p0 = nl.block_begin[b]; p0 < p1; p0 += kLanes)
    pair_chunk<Law>(P, nl, mat, dt, p0, static_cast<int>(std::min<std::uint32_t>(kLanes, p1 - p0)),
                    split);
}

}  // namespace hf
