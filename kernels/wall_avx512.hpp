// The wall contacts of a layer for CPUs with AVX-512, eight candidates per chunk in vector
// registers: the cone's gap (cone_gap, walls.hpp) and the contact law (wall_contact, forces.hpp)
// lane by lane, then each lane's force and torque taken from its grain in candidate order.
//
// As in the pair kernel (pair_avx512.hpp), every lane performs exactly the scalar operations in
// the same order and nothing is fused, so the result is bit-identical to wall_contact();
// tests/test_engine.cpp (EngineIsa) checks it on a hopper with its cone and plug. Lanes whose wall
// is not the scene's one cone (a plane, a second cone, a disabled wall) take the scalar gap.
// One-material scenes only. With kJac (the implicit-damping integrator) each lane's normal force
// takes the cell's damping coefficient (HertzNormal::cell_damping, the same operations as the
// pair kernel's) and its block c n n^T goes into the grain's damping sum, as wall_contact() with
// kJacobian does.
#pragma once

#if defined(__x86_64__) && defined(__GNUC__)
#pragma GCC diagnostic push
#if !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#include "pair_avx512.hpp"
#include "walls.hpp"

namespace hf::avx512 {

HF_TARGET_AVX512 HF_INLINE __m256d load_at(const Vec3* base, std::uint32_t k) {
  return _mm256_maskz_loadu_pd(0x7, &base[k].x);
}
// base[idx[l]] for 8 lanes, as x, y, z registers.
HF_TARGET_AVX512 HF_INLINE V3 load8_at(const Vec3* base, const std::uint32_t* idx) {
  return transpose8(load_at(base, idx[0]), load_at(base, idx[1]), load_at(base, idx[2]),
                    load_at(base, idx[3]), load_at(base, idx[4]), load_at(base, idx[5]),
                    load_at(base, idx[6]), load_at(base, idx[7]));
}
HF_TARGET_AVX512 HF_INLINE __m512d load8_at(const double* base, const std::uint32_t* idx) {
  return _mm512_setr_pd(base[idx[0]], base[idx[1]], base[idx[2]], base[idx[3]], base[idx[4]],
                        base[idx[5]], base[idx[6]], base[idx[7]]);
}

// One register as a group of one (brace-initialising the array member crashes GCC 12).
HF_TARGET_AVX512 HF_INLINE Vd<1> one(__m512d x) {
  Vd<1> r;
  r.v[0] = x;
  return r;
}

// cone_gap() for 8 grain centres: the unit normal towards the wall and the distance.
HF_TARGET_AVX512 HF_INLINE void cone_gap8(const ConeGapConsts& c, const V3& x, __m512d& nx,
                                          __m512d& ny, __m512d& nz, __m512d& d) {
  const __m512d zero = _mm512_setzero_pd();
  const __m512d r0 = _mm512_set1_pd(c.r0), z0 = _mm512_set1_pd(c.z0);
  const __m512d ur = _mm512_set1_pd(c.ur), uz = _mm512_set1_pd(c.uz), len = _mm512_set1_pd(c.len);
  const __m512d rr =
      _mm512_sqrt_pd(_mm512_add_pd(_mm512_mul_pd(x.x, x.x), _mm512_mul_pd(x.y, x.y)));
  const __mmask8 off_axis = _mm512_cmp_pd_mask(rr, _mm512_set1_pd(1e-300), _CMP_GT_OQ);
  const __m512d ex = _mm512_mask_blend_pd(off_axis, _mm512_set1_pd(1.0), _mm512_div_pd(x.x, rr));
  const __m512d ey = _mm512_mask_blend_pd(off_axis, zero, _mm512_div_pd(x.y, rr));
  __m512d t = _mm512_div_pd(_mm512_add_pd(_mm512_mul_pd(_mm512_sub_pd(rr, r0), ur),
                                          _mm512_mul_pd(_mm512_sub_pd(x.z, z0), uz)),
                            len);
  // t < 0 ? 0 : (t > len ? len : t); a NaN stays.
  const __mmask8 below = _mm512_cmp_pd_mask(t, zero, _CMP_LT_OQ);
  const __mmask8 above = _mm512_cmp_pd_mask(t, len, _CMP_GT_OQ);
  t = _mm512_mask_blend_pd(below, _mm512_mask_blend_pd(above, t, len), zero);
  const __m512d cr = _mm512_add_pd(r0, _mm512_div_pd(_mm512_mul_pd(t, ur), len));
  const __m512d cz = _mm512_add_pd(z0, _mm512_div_pd(_mm512_mul_pd(t, uz), len));
  const __m512d dr = _mm512_sub_pd(cr, rr), dz = _mm512_sub_pd(cz, x.z);
  d = _mm512_sqrt_pd(_mm512_add_pd(_mm512_mul_pd(dr, dr), _mm512_mul_pd(dz, dz)));
  const __mmask8 pos = _mm512_cmp_pd_mask(d, zero, _CMP_GT_OQ);
  const __m512d inv = _mm512_maskz_div_pd(pos, _mm512_set1_pd(1.0), d);
  const __m512d dri = _mm512_mul_pd(dr, inv);
  nx = _mm512_mul_pd(dri, ex);
  ny = _mm512_mul_pd(dri, ey);
  nz = _mm512_mul_pd(dz, inv);
}

// The wall contacts [c0, c1) (one layer's, in candidate order): their forces and torques taken
// from P.force and P.torque, and their histories updated, as wall_contact() does one by one;
// with kJac their damping blocks added into D (indexed by grain).
template <class Law, bool kJac = false>
HF_TARGET_AVX512 void wall_range(ParticleArrays& P, const WallSet& walls, WallContacts& W,
                                 const UniformMaterial& mat, double dt, std::size_t c0,
                                 std::size_t c1, Sym3* D = nullptr) {
  constexpr bool kDamped = Law::NormalLaw::kHasDamping;
  constexpr bool kBlocks = kJac && kDamped;  // damping blocks to add
  constexpr bool kFriction = Law::TangentialLaw::kHasFriction;
  const PairConsts k{mat.p.E_eff, mat.p.A,    mat.p.k_t, mat.p.gamma_t,
                     mat.p.mu_s,  mat.p.mu_d, dt,        -1.0 / mat.p.k_t};
  const int cone_w = static_cast<int>(walls.planes.size());
  const bool one_cone = walls.cones.size() == 1 && walls.cones[0].enabled;
  const ConeGapConsts* cg = one_cone ? &cone_gap_consts(walls.cones[0]) : nullptr;
  std::size_t c = c0;
  for (; c + 8 <= c1; c += 8) {
    const std::uint32_t* idx = W.grain.data() + c;
    const V3 x = load8_at(P.pos.data(), idx);
    const __m512d r = load8_at(P.radius.data(), idx);
    __mmask8 cone_lanes = 0;
    if (one_cone)
      for (int l = 0; l < 8; ++l) cone_lanes |= (W.wall[c + l] == cone_w ? 1 : 0) << l;
    Vd<1> nx = set1<1>(0.0), ny = nx, nz = nx, d = nx;
    if (cone_lanes) cone_gap8(*cg, x, nx.v[0], ny.v[0], nz.v[0], d.v[0]);
    if (cone_lanes != 0xff) {  // the other lanes' gaps, scalar
      alignas(64) double gx[8], gy[8], gz[8], gd[8];
      _mm512_store_pd(gx, nx.v[0]);
      _mm512_store_pd(gy, ny.v[0]);
      _mm512_store_pd(gz, nz.v[0]);
      _mm512_store_pd(gd, d.v[0]);
      for (int l = 0; l < 8; ++l) {
        if (cone_lanes >> l & 1) continue;
        const int w = W.wall[c + l];
        const WallGap g =
            walls.enabled(w) ? walls.gap(w, P.pos[idx[l]]) : WallGap{{}, P.radius[idx[l]]};
        gx[l] = g.n.x;
        gy[l] = g.n.y;
        gz[l] = g.n.z;
        gd[l] = g.d;
      }
      nx.v[0] = _mm512_load_pd(gx);
      ny.v[0] = _mm512_load_pd(gy);
      nz.v[0] = _mm512_load_pd(gz);
      d.v[0] = _mm512_load_pd(gd);
    }
    // In contact unless d >= r (a NaN counts as in contact, as in wall_contact).
    Mk<1> on;
    on.m[0] = _mm512_cmp_pd_mask(d.v[0], r, _CMP_NGE_UQ);
    std::uint8_t* touching = W.touching.data() + c;
    Vec3* zeta = W.zeta.data() + c;
    if (on.m[0] == 0) {  // none touches: end the histories
      for (int l = 0; l < 8; ++l)
        if (touching[l]) {
          touching[l] = kApart;
          zeta[l] = Vec3{};
        }
      continue;
    }
    const Vd<1> rv = one(r);
    const Vd<1> xi = sub(rv, d), a = sub(rv, xi);
    const Vd<1> sign = set1<1>(-0.0);
    const V3 vel = load8_at(P.vel.data(), idx);
    Vd<1> vx = bxor(one(vel.x), sign), vy = bxor(one(vel.y), sign), vz = bxor(one(vel.z), sign);
    if constexpr (kFriction) {
      const V3 om = load8_at(P.omega.data(), idx);
      const Vd<1> wx = mul(a, one(om.x)), wy = mul(a, one(om.y)), wz = mul(a, one(om.z));
      vx = sub(vx, sub(mul(wy, nz), mul(wz, ny)));
      vy = sub(vy, sub(mul(wz, nx), mul(wx, nz)));
      vz = sub(vz, sub(mul(wx, ny), mul(wy, nx)));
    }
    const Vd<1> vn = dot3(vx, vy, vz, nx, ny, nz);
    // HertzNormal::force with R_eff = r: s = kE sqrt(xi), kE = E_eff sqrt(r).
    const Vd<1> kE = mul(set1<1>(k.E), sqrt(rv)), rx = sqrt(xi);
    const Vd<1> s = mul(kE, rx);
    const Vd<1> xi_dot = bxor(vn, sign);
    Vd<1> f;
    Vd<1> cd = set1<1>(0.0);
    if constexpr (kBlocks) {
      // contact_force_implicit: the cell's damping coefficient (HertzNormal::cell_damping, the
      // same operations as in the pair kernel), with inv_meff = 1 / m of the grain.
      const Mk<1> fresh = state_is<1>(touching, kApart);
      const Vd<1> zero = set1<1>(0.0);
      const Vd<1> gg = mul(set1<1>((2.0 / 3.0) * k.A), kE);
      const Vd<1> hdt = set1<1>(0.5 * k.dt);
      const Vd<1> lo = sub(xi, mul(hdt, xi_dot));
      const Mk<1> lo_in = mandn(cmp<_CMP_GT_OQ>(lo, zero), fresh);
      const Vd<1> b = maskz(lo_in, sqrt(lo));
      const Vd<1> root_floor = max(rx, b);
      const Vd<1> fel = mul(s, xi);
      const Vd<1> inv_meff = one(load8_at(P.inv_mass.data(), idx));
      const Vd<1> c1 = cell_secant(gg, root_floor, lo, add(xi, mul(hdt, xi_dot)), b, lo_in);
      const Vd<1> f1 = add(fel, mul(c1, xi_dot));
      const Vd<1> du = div(mul(mul(set1<1>(k.dt), f1), inv_meff),
                           add(set1<1>(1.0), mul(mul(hdt, c1), inv_meff)));
      const Vd<1> u1 = blend(cmp<_CMP_GT_OQ>(f1, zero), xi_dot, sub(xi_dot, du));
      cd = cell_secant(gg, root_floor, lo, add(xi, mul(hdt, u1)), b, lo_in);
      f = add(fel, mul(cd, xi_dot));
    } else {
      f = kDamped ? mul(s, add(xi, mul(set1<1>(k.A), xi_dot))) : mul(s, xi);
    }
    const Vd<1> fn = max(f, set1<1>(0.0));
    Vd<1> Fx = mul(fn, nx), Fy = mul(fn, ny), Fz = mul(fn, nz);
    Vd<1> Tx, Ty, Tz;
    if constexpr (kFriction) {
      Vd<1> ftx, fty, ftz;
      cundall_strack<1>(k, nx, ny, nz, vx, vy, vz, vn, fn, on, zeta, touching, ftx, fty, ftz);
      Fx = add(Fx, ftx);
      Fy = add(Fy, fty);
      Fz = add(Fz, ftz);
      Tx = mul(a, sub(mul(ny, ftz), mul(nz, fty)));
      Ty = mul(a, sub(mul(nz, ftx), mul(nx, ftz)));
      Tz = mul(a, sub(mul(nx, fty), mul(ny, ftx)));
    } else {
      frictionless_states<1>(on, touching, zeta);
    }
    // Taken from the grains lane by lane, in candidate order (a grain may touch two walls).
    __m256d Fr[8], Tr[8];
    rows8(Fx.v[0], Fy.v[0], Fz.v[0], Fr);
    if constexpr (kFriction) rows8(Tx.v[0], Ty.v[0], Tz.v[0], Tr);
    // The damping blocks of the lanes whose clamped force is positive: add_outer(D, c, n)'s
    // products, as rows (xx, yy, zz, xy, xz, yz, 0, 0) added into the padded Sym3 sums.
    __m512d Dr[kBlocks ? 8 : 1];
    __mmask8 blocks = 0;
    if constexpr (kBlocks) {
      blocks = on.m[0] & _mm512_cmp_pd_mask(fn.v[0], _mm512_setzero_pd(), _CMP_GT_OQ);
      const __m512d cx = _mm512_mul_pd(cd.v[0], nx.v[0]), cy = _mm512_mul_pd(cd.v[0], ny.v[0]),
                    cz = _mm512_mul_pd(cd.v[0], nz.v[0]);
      const __m512d comp[8] = {_mm512_mul_pd(cx, nx.v[0]), _mm512_mul_pd(cy, ny.v[0]),
                               _mm512_mul_pd(cz, nz.v[0]), _mm512_mul_pd(cx, ny.v[0]),
                               _mm512_mul_pd(cx, nz.v[0]), _mm512_mul_pd(cy, nz.v[0]),
                               _mm512_setzero_pd(),        _mm512_setzero_pd()};
      transpose8x8(comp, Dr);
    }
    for (int l = 0; l < 8; ++l) {
      if constexpr (kBlocks) {
        if (blocks >> l & 1) {
          double* pd = &D[idx[l]].xx;
          _mm512_store_pd(pd, _mm512_add_pd(_mm512_load_pd(pd), Dr[l]));
        }
      }
      if (!(on.m[0] >> l & 1)) continue;
      double* pf = &P.force[idx[l]].x;
      _mm256_mask_storeu_pd(pf, 0x7, _mm256_sub_pd(_mm256_maskz_loadu_pd(0x7, pf), Fr[l]));
      if constexpr (kFriction) {
        double* pt = &P.torque[idx[l]].x;
        _mm256_mask_storeu_pd(pt, 0x7, _mm256_sub_pd(_mm256_maskz_loadu_pd(0x7, pt), Tr[l]));
      }
    }
  }
  for (; c < c1; ++c) {
    const std::uint32_t g = W.grain[c];
    wall_contact<Law, UniformMaterial, kJac>(P, walls, W, mat, dt, c, P.force[g], P.torque[g],
                                             kJac ? D + g : nullptr);
  }
}

}  // namespace hf::avx512

#pragma GCC diagnostic pop
#endif
