// The grain-grain kernel for CPUs with AVX-512, eight pairs per chunk in vector registers:
// gathers of the grains' state by index, the contact law lane by lane with masks for its
// branches, and the chunk's forces added into the grains' sums in pair order.
//
// Every lane performs exactly the operations of pair_one() (forces.hpp) and contact_force()
// (contact_law.hpp), in the same order: IEEE add, sub, mul, div and sqrt round the same in a
// vector lane as in a scalar register, and nothing is fused (-ffp-contract=off). So the result
// is bit-identical to the plain per-pair kernel; tests/test_engine.cpp checks it on a hopper.
// Only one-material scenes use this path (the pair parameters are constants in registers);
// several materials take the portable chunked kernel.
#pragma once

#if defined(__x86_64__) && defined(__GNUC__)
// GCC 12 warns about its own _mm512_undefined_pd() inside the intrinsics (GCC bug 105593).
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <immintrin.h>

#include <cstdint>

#include "contact_law.hpp"
#include "forces.hpp"
#include "neighbor.hpp"
#include "pair_chunked.hpp"
#include "particles.hpp"

#define HF_TARGET_AVX512 \
  __attribute__((target("avx512f,avx512dq,avx512vl,avx512bw,prefer-vector-width=512")))

namespace hf::avx512 {

struct V3 {
  __m512d x, y, z;
};

// Gathers are slow on many CPUs (microcode mitigations make a vgatherdpd cost ~40 cycles), so
// the grains' vectors are loaded one lane at a time as 256-bit loads (x, y, z; the fourth
// element masked off) and transposed into x, y, z registers with shuffles.
HF_TARGET_AVX512 HF_INLINE V3 transpose8(__m256d r0, __m256d r1, __m256d r2, __m256d r3, __m256d r4,
                                         __m256d r5, __m256d r6, __m256d r7) {
  const __m512d a0 = _mm512_insertf64x4(_mm512_castpd256_pd512(r0), r4, 1);
  const __m512d a1 = _mm512_insertf64x4(_mm512_castpd256_pd512(r1), r5, 1);
  const __m512d a2 = _mm512_insertf64x4(_mm512_castpd256_pd512(r2), r6, 1);
  const __m512d a3 = _mm512_insertf64x4(_mm512_castpd256_pd512(r3), r7, 1);
  const __m512d lo01 = _mm512_unpacklo_pd(a0, a1), hi01 = _mm512_unpackhi_pd(a0, a1);
  const __m512d lo23 = _mm512_unpacklo_pd(a2, a3), hi23 = _mm512_unpackhi_pd(a2, a3);
  const __m512i even = _mm512_setr_epi64(0, 1, 8, 9, 4, 5, 12, 13);
  const __m512i odd = _mm512_setr_epi64(2, 3, 10, 11, 6, 7, 14, 15);
  return {_mm512_permutex2var_pd(lo01, even, lo23), _mm512_permutex2var_pd(hi01, even, hi23),
          _mm512_permutex2var_pd(lo01, odd, lo23)};
}
// base[pairs[l].i] (kSideI) or base[pairs[l].j] for the 8 pairs of a chunk.
// (Lambdas do not inherit a function's target attribute, hence the plain helpers.)
template <bool kSideI>
HF_TARGET_AVX512 HF_INLINE __m256d load_one(const Vec3* base, const Pair* pp, int l) {
  return _mm256_maskz_loadu_pd(0x7, &base[kSideI ? pp[l].i : pp[l].j].x);
}
template <bool kSideI>
HF_TARGET_AVX512 HF_INLINE V3 load8(const Vec3* base, const Pair* pp) {
  return transpose8(load_one<kSideI>(base, pp, 0), load_one<kSideI>(base, pp, 1),
                    load_one<kSideI>(base, pp, 2), load_one<kSideI>(base, pp, 3),
                    load_one<kSideI>(base, pp, 4), load_one<kSideI>(base, pp, 5),
                    load_one<kSideI>(base, pp, 6), load_one<kSideI>(base, pp, 7));
}
template <bool kSideI>
HF_TARGET_AVX512 HF_INLINE __m512d load8(const double* base, const Pair* pp) {
  const auto at = [](const double* b, const Pair* q, int l) { return b[kSideI ? q[l].i : q[l].j]; };
  return _mm512_setr_pd(at(base, pp, 0), at(base, pp, 1), at(base, pp, 2), at(base, pp, 3),
                        at(base, pp, 4), at(base, pp, 5), at(base, pp, 6), at(base, pp, 7));
}
// The springs of 8 consecutive pairs (24 doubles in memory) as x, y, z registers, and back.
HF_TARGET_AVX512 HF_INLINE V3 load_springs(const Vec3* z) {
  const double* b = &z->x;
  const __m512d l0 = _mm512_loadu_pd(b), l1 = _mm512_loadu_pd(b + 8), l2 = _mm512_loadu_pd(b + 16);
  const __m512d tx = _mm512_permutex2var_pd(l0, _mm512_setr_epi64(0, 3, 6, 9, 12, 15, 0, 0), l1);
  const __m512d ty = _mm512_permutex2var_pd(l0, _mm512_setr_epi64(1, 4, 7, 10, 13, 0, 0, 0), l1);
  const __m512d tz = _mm512_permutex2var_pd(l0, _mm512_setr_epi64(2, 5, 8, 11, 14, 0, 0, 0), l1);
  return {_mm512_permutex2var_pd(tx, _mm512_setr_epi64(0, 1, 2, 3, 4, 5, 10, 13), l2),
          _mm512_permutex2var_pd(ty, _mm512_setr_epi64(0, 1, 2, 3, 4, 8, 11, 14), l2),
          _mm512_permutex2var_pd(tz, _mm512_setr_epi64(0, 1, 2, 3, 4, 9, 12, 15), l2)};
}
HF_TARGET_AVX512 HF_INLINE void store_springs(Vec3* z, __m512d x, __m512d y, __m512d w) {
  double* b = &z->x;
  const __m512d t0 = _mm512_permutex2var_pd(x, _mm512_setr_epi64(0, 8, 0, 1, 9, 0, 2, 10), y);
  const __m512d t1 = _mm512_permutex2var_pd(x, _mm512_setr_epi64(0, 3, 11, 0, 4, 12, 0, 5), y);
  const __m512d t2 = _mm512_permutex2var_pd(y, _mm512_setr_epi64(5, 0, 14, 6, 0, 15, 7, 0), x);
  _mm512_storeu_pd(b, _mm512_permutex2var_pd(t0, _mm512_setr_epi64(0, 1, 8, 3, 4, 9, 6, 7), w));
  _mm512_storeu_pd(b + 8,
                   _mm512_permutex2var_pd(t1, _mm512_setr_epi64(10, 1, 2, 11, 4, 5, 12, 7), w));
  _mm512_storeu_pd(b + 16,
                   _mm512_permutex2var_pd(t2, _mm512_setr_epi64(0, 13, 2, 3, 14, 5, 6, 15), w));
}
HF_TARGET_AVX512 HF_INLINE __m512d add(__m512d a, __m512d b) {
  return _mm512_add_pd(a, b);
}
HF_TARGET_AVX512 HF_INLINE __m512d sub(__m512d a, __m512d b) {
  return _mm512_sub_pd(a, b);
}
HF_TARGET_AVX512 HF_INLINE __m512d mul(__m512d a, __m512d b) {
  return _mm512_mul_pd(a, b);
}
// a.x*b.x + a.y*b.y + a.z*b.z, summed left to right as dot() does.
HF_TARGET_AVX512 HF_INLINE __m512d dot3(__m512d ax, __m512d ay, __m512d az, __m512d bx, __m512d by,
                                        __m512d bz) {
  return add(add(mul(ax, bx), mul(ay, by)), mul(az, bz));
}

struct PairConsts {
  double E, A, kt, gt, mus, mud, dt;
  double back;  // -1 / k_t, as CundallStrack computes it
};

// One full chunk of 8 pairs starting at p0.
template <bool kDamped, bool kFriction>
HF_TARGET_AVX512 HF_INLINE void chunk8(ParticleArrays& P, NeighborList& nl, const PairConsts& k,
                                       std::uint32_t p0, std::uint32_t split, LowerGrainSums& run) {
  const __m512d zero = _mm512_setzero_pd();
  const Pair* pp = nl.pairs.data() + p0;
  const V3 xa = load8<true>(P.pos.data(), pp), xb = load8<false>(P.pos.data(), pp);
  const __m512d dxx = sub(xb.x, xa.x), dxy = sub(xb.y, xa.y), dxz = sub(xb.z, xa.z);
  const __m512d d2 = dot3(dxx, dxy, dxz, dxx, dxy, dxz);
  const __m512d ri = load8<true>(P.radius.data(), pp), rj = load8<false>(P.radius.data(), pp);
  const __m512d rsum = add(ri, rj);
  // In contact unless d2 >= rsum^2 (a NaN counts as in contact, as in pair_one).
  const __mmask8 on = _mm512_cmp_pd_mask(d2, mul(rsum, rsum), _CMP_NGE_UQ);
  std::uint8_t* touching = nl.touching.data() + p0;
  Vec3* zeta = nl.zeta.data() + p0;
  if (on == 0) {  // all apart: end their histories
    for (int l = 0; l < kLanes; ++l)
      if (touching[l]) {
        touching[l] = kApart;
        zeta[l] = Vec3{};
      }
    return;
  }

  const __m512d d = _mm512_sqrt_pd(d2);
  const __m512d inv = _mm512_div_pd(_mm512_set1_pd(1.0), d);
  const __m512d nx = mul(inv, dxx), ny = mul(inv, dxy), nz = mul(inv, dxz);
  const __m512d xi = sub(rsum, d);
  const __m512d half = _mm512_set1_pd(0.5);
  const __m512d ai = sub(ri, mul(half, xi)), aj = sub(rj, mul(half, xi));
  const V3 va = load8<true>(P.vel.data(), pp), vb = load8<false>(P.vel.data(), pp);
  __m512d vx = sub(vb.x, va.x), vy = sub(vb.y, va.y), vz = sub(vb.z, va.z);
  if constexpr (kFriction) {
    const V3 wa = load8<true>(P.omega.data(), pp), wb = load8<false>(P.omega.data(), pp);
    const __m512d wx = add(mul(ai, wa.x), mul(aj, wb.x));
    const __m512d wy = add(mul(ai, wa.y), mul(aj, wb.y));
    const __m512d wz = add(mul(ai, wa.z), mul(aj, wb.z));
    vx = sub(vx, sub(mul(wy, nz), mul(wz, ny)));
    vy = sub(vy, sub(mul(wz, nx), mul(wx, nz)));
    vz = sub(vz, sub(mul(wx, ny), mul(wy, nx)));
  }
  const __m512d vn = dot3(vx, vy, vz, nx, ny, nz);

  // HertzNormal::force: s = E_eff sqrt(R_eff) sqrt(xi); f = s (xi + A xi_dot); F_n = max(f, 0).
  const __m512d sr = _mm512_loadu_pd(nl.sqrt_reff.data() + p0);
  const __m512d s = mul(mul(_mm512_set1_pd(k.E), sr), _mm512_sqrt_pd(xi));
  const __m512d xi_dot = _mm512_xor_pd(vn, _mm512_set1_pd(-0.0));
  const __m512d f = kDamped ? mul(s, add(xi, mul(_mm512_set1_pd(k.A), xi_dot))) : mul(s, xi);
  const __m512d fn = _mm512_max_pd(f, zero);  // (f > 0 ? f : 0), NaN and -0 give +0

  __m512d Fx = mul(fn, nx), Fy = mul(fn, ny), Fz = mul(fn, nz);
  alignas(64) double tix[kLanes], tiy[kLanes], tiz[kLanes], tjx[kLanes], tjy[kLanes], tjz[kLanes];
  if constexpr (kFriction) {
    // CundallStrack::force.
    const __m512d vtx = sub(vx, mul(vn, nx)), vty = sub(vy, mul(vn, ny)),
                  vtz = sub(vz, mul(vn, nz));
    const V3 z0 = load_springs(zeta);
    const __m512d old_len2 = dot3(z0.x, z0.y, z0.z, z0.x, z0.y, z0.z);
    const __m512d dz = dot3(z0.x, z0.y, z0.z, nx, ny, nz);
    const __m512d tx = sub(z0.x, mul(dz, nx)), ty = sub(z0.y, mul(dz, ny)),
                  tz = sub(z0.z, mul(dz, nz));
    const __m512d new_len2 = dot3(tx, ty, tz, tx, ty, tz);
    const __m512d scale = _mm512_sqrt_pd(_mm512_div_pd(old_len2, new_len2));
    const __mmask8 turn = _mm512_cmp_pd_mask(old_len2, zero, _CMP_GT_OQ);
    const __mmask8 keep = _mm512_cmp_pd_mask(new_len2, zero, _CMP_GT_OQ);
    const __m512d dtv = _mm512_set1_pd(k.dt);
    // turn ? (keep ? scale t : 0) : zeta, then + dt v_t.
    const __m512d sx = add(
        _mm512_mask_blend_pd(turn, z0.x, _mm512_maskz_mov_pd(keep, mul(scale, tx))), mul(dtv, vtx));
    const __m512d sy = add(
        _mm512_mask_blend_pd(turn, z0.y, _mm512_maskz_mov_pd(keep, mul(scale, ty))), mul(dtv, vty));
    const __m512d sz = add(
        _mm512_mask_blend_pd(turn, z0.z, _mm512_maskz_mov_pd(keep, mul(scale, tz))), mul(dtv, vtz));
    const __m512d nkt = _mm512_set1_pd(-k.kt), gt = _mm512_set1_pd(k.gt);
    const __m512d f0x = sub(mul(nkt, sx), mul(gt, vtx)), f0y = sub(mul(nkt, sy), mul(gt, vty)),
                  f0z = sub(mul(nkt, sz), mul(gt, vtz));
    const __m512d f0_len2 = dot3(f0x, f0y, f0z, f0x, f0y, f0z);
    const __m128i st8 = _mm_loadl_epi64(reinterpret_cast<const __m128i*>(touching));
    const __mmask8 was_sliding =
        _mm512_cmpeq_epi64_mask(_mm512_cvtepu8_epi64(st8), _mm512_set1_epi64(kSliding));
    const __m512d mud = _mm512_set1_pd(k.mud);
    const __m512d limit = mul(_mm512_mask_blend_pd(was_sliding, _mm512_set1_pd(k.mus), mud), fn);
    const __mmask8 stick = _mm512_cmp_pd_mask(f0_len2, mul(limit, limit), _CMP_LE_OQ);
    const __m512d c = _mm512_div_pd(mul(mud, fn), _mm512_sqrt_pd(f0_len2));
    const __m512d gx = mul(c, f0x), gy = mul(c, f0y), gz = mul(c, f0z);
    const __m512d back = _mm512_set1_pd(k.back);
    const __m512d ftx = _mm512_mask_blend_pd(stick, gx, f0x);
    const __m512d fty = _mm512_mask_blend_pd(stick, gy, f0y);
    const __m512d ftz = _mm512_mask_blend_pd(stick, gz, f0z);
    const __m512d zx = _mm512_mask_blend_pd(stick, mul(back, add(gx, mul(gt, vtx))), sx);
    const __m512d zy = _mm512_mask_blend_pd(stick, mul(back, add(gy, mul(gt, vty))), sy);
    const __m512d zz = _mm512_mask_blend_pd(stick, mul(back, add(gz, mul(gt, vtz))), sz);
    Fx = add(Fx, ftx);
    Fy = add(Fy, fty);
    Fz = add(Fz, ftz);
    // n x F_t, times the lever arms; exactly zero for pairs apart.
    const __m512d cx = sub(mul(ny, ftz), mul(nz, fty)), cy = sub(mul(nz, ftx), mul(nx, ftz)),
                  cz = sub(mul(nx, fty), mul(ny, ftx));
    _mm512_store_pd(tix, _mm512_maskz_mov_pd(on, mul(ai, cx)));
    _mm512_store_pd(tiy, _mm512_maskz_mov_pd(on, mul(ai, cy)));
    _mm512_store_pd(tiz, _mm512_maskz_mov_pd(on, mul(ai, cz)));
    _mm512_store_pd(tjx, _mm512_maskz_mov_pd(on, mul(aj, cx)));
    _mm512_store_pd(tjy, _mm512_maskz_mov_pd(on, mul(aj, cy)));
    _mm512_store_pd(tjz, _mm512_maskz_mov_pd(on, mul(aj, cz)));
    // Histories: the new spring and state in contact, none apart.
    store_springs(zeta, _mm512_maskz_mov_pd(on, zx), _mm512_maskz_mov_pd(on, zy),
                  _mm512_maskz_mov_pd(on, zz));
    const __m512i state = _mm512_maskz_mov_epi64(
        on,
        _mm512_mask_blend_epi64(stick, _mm512_set1_epi64(kSliding), _mm512_set1_epi64(kSticking)));
    _mm_storel_epi64(reinterpret_cast<__m128i*>(touching), _mm512_cvtepi64_epi8(state));
  } else {
    const __m512i state = _mm512_maskz_mov_epi64(on, _mm512_set1_epi64(kSticking));
    _mm_storel_epi64(reinterpret_cast<__m128i*>(touching), _mm512_cvtepi64_epi8(state));
  }
  alignas(64) double fx[kLanes], fy[kLanes], fz[kLanes];
  _mm512_store_pd(fx, _mm512_maskz_mov_pd(on, Fx));
  _mm512_store_pd(fy, _mm512_maskz_mov_pd(on, Fy));
  _mm512_store_pd(fz, _mm512_maskz_mov_pd(on, Fz));

  // The sums in pair order (see pair_chunk): i's in registers over its run, j's in memory.
  Vec3* acc_f = nl.acc.force.data();
  Vec3* acc_t = nl.acc.torque.data();
  const std::size_t n = P.size();
  for (int l = 0; l < kLanes; ++l) {
    if (pp[l].i != run.i) {
      run.flush(acc_f, acc_t);
      run.i = pp[l].i;
      run.f = acc_f[run.i];
      run.t = acc_t[run.i];
    }
    const std::uint32_t j = pp[l].j;
    const std::size_t js = j + (j >= split ? n : 0);
    const Vec3 F{fx[l], fy[l], fz[l]};
    acc_f[js] += F;
    run.f -= F;
    if constexpr (kFriction) {
      run.t -= Vec3{tix[l], tiy[l], tiz[l]};
      acc_t[js] -= Vec3{tjx[l], tjy[l], tjz[l]};
    }
  }
}

// Block b: full chunks in vector registers, the remainder pair by pair.
template <class Law>
HF_TARGET_AVX512 void pair_block(ParticleArrays& P, NeighborList& nl, const UniformMaterial& mat,
                                 double dt, int b) {
  constexpr bool kDamped = Law::NormalLaw::kHasDamping;
  constexpr bool kFriction = Law::TangentialLaw::kHasFriction;
  const PairConsts k{mat.p.E_eff, mat.p.A,    mat.p.k_t, mat.p.gamma_t,
                     mat.p.mu_s,  mat.p.mu_d, dt,        -1.0 / mat.p.k_t};
  const std::uint32_t split = nl.layer_begin[b + 1];
  const std::uint32_t p1 = nl.block_begin[b + 1];
  std::uint32_t p0 = nl.block_begin[b];
  LowerGrainSums run;
  for (; p0 + kLanes <= p1; p0 += kLanes) chunk8<kDamped, kFriction>(P, nl, k, p0, split, run);
  run.flush(nl.acc.force.data(), nl.acc.torque.data());
  for (; p0 < p1; ++p0) pair_one<Law>(P, nl, mat, dt, p0, split);
}

}  // namespace hf::avx512

#pragma GCC diagnostic pop
#endif
