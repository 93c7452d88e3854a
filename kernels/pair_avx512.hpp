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
#if !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#include <immintrin.h>

#include <cstdint>

#include "contact_law.hpp"
#include "forces.hpp"
#include "neighbor.hpp"
#include "particles.hpp"
#include "range_exchange.hpp"

#if defined(__clang__)
// clang (the fuzz and ThreadSanitizer builds) has no prefer-vector-width in a target attribute.
#define HF_TARGET_AVX512 __attribute__((target("avx512f,avx512dq,avx512vl,avx512bw")))
#else
#define HF_TARGET_AVX512 \
  __attribute__((target("avx512f,avx512dq,avx512vl,avx512bw,prefer-vector-width=512")))
#endif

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
// 8 consecutive Vec3 (24 doubles in memory: the springs of 8 pairs, or 8 grains) as x, y, z
// registers, and back.
HF_TARGET_AVX512 HF_INLINE V3 load_vec3x8(const Vec3* z) {
  const double* b = &z->x;
  const __m512d l0 = _mm512_loadu_pd(b), l1 = _mm512_loadu_pd(b + 8), l2 = _mm512_loadu_pd(b + 16);
  const __m512d tx = _mm512_permutex2var_pd(l0, _mm512_setr_epi64(0, 3, 6, 9, 12, 15, 0, 0), l1);
  const __m512d ty = _mm512_permutex2var_pd(l0, _mm512_setr_epi64(1, 4, 7, 10, 13, 0, 0, 0), l1);
  const __m512d tz = _mm512_permutex2var_pd(l0, _mm512_setr_epi64(2, 5, 8, 11, 14, 0, 0, 0), l1);
  return {_mm512_permutex2var_pd(tx, _mm512_setr_epi64(0, 1, 2, 3, 4, 5, 10, 13), l2),
          _mm512_permutex2var_pd(ty, _mm512_setr_epi64(0, 1, 2, 3, 4, 8, 11, 14), l2),
          _mm512_permutex2var_pd(tz, _mm512_setr_epi64(0, 1, 2, 3, 4, 9, 12, 15), l2)};
}
HF_TARGET_AVX512 HF_INLINE void store_vec3x8(Vec3* z, __m512d x, __m512d y, __m512d w) {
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
// G groups of 8 lanes processed together: every operation is applied to all groups in turn,
// so the long dependency chains of the law (two square roots and a division deep) of
// independent groups overlap in the out-of-order window.
template <int G>
struct Vd {
  __m512d v[G];
};
template <int G>
struct Mk {
  __mmask8 m[G];
};
#define HF_AVX512_MAP2(NAME, INTRIN)                                      \
  template <int G>                                                        \
  HF_TARGET_AVX512 HF_INLINE Vd<G> NAME(const Vd<G>& a, const Vd<G>& b) { \
    Vd<G> r;                                                              \
    for (int g = 0; g < G; ++g) r.v[g] = INTRIN(a.v[g], b.v[g]);          \
    return r;                                                             \
  }
HF_AVX512_MAP2(add, _mm512_add_pd)
HF_AVX512_MAP2(sub, _mm512_sub_pd)
HF_AVX512_MAP2(mul, _mm512_mul_pd)
HF_AVX512_MAP2(div, _mm512_div_pd)
HF_AVX512_MAP2(max, _mm512_max_pd)  // max(f, 0) is (f > 0 ? f : 0): NaN and -0 give +0
HF_AVX512_MAP2(min, _mm512_min_pd)  // min(a, b) is (a < b ? a : b)
HF_AVX512_MAP2(bxor, _mm512_xor_pd)
#undef HF_AVX512_MAP2
template <int G>
HF_TARGET_AVX512 HF_INLINE Vd<G> sqrt(const Vd<G>& a) {
  Vd<G> r;
  for (int g = 0; g < G; ++g) r.v[g] = _mm512_sqrt_pd(a.v[g]);
  return r;
}
template <int G>
HF_TARGET_AVX512 HF_INLINE Vd<G> set1(double x) {
  Vd<G> r;
  for (int g = 0; g < G; ++g) r.v[g] = _mm512_set1_pd(x);
  return r;
}
template <int kCmp, int G>
HF_TARGET_AVX512 HF_INLINE Mk<G> cmp(const Vd<G>& a, const Vd<G>& b) {
  Mk<G> r;
  for (int g = 0; g < G; ++g) r.m[g] = _mm512_cmp_pd_mask(a.v[g], b.v[g], kCmp);
  return r;
}
// k ? b : a, lane by lane.
template <int G>
HF_TARGET_AVX512 HF_INLINE Vd<G> blend(const Mk<G>& k, const Vd<G>& a, const Vd<G>& b) {
  Vd<G> r;
  for (int g = 0; g < G; ++g) r.v[g] = _mm512_mask_blend_pd(k.m[g], a.v[g], b.v[g]);
  return r;
}
// k ? a : 0.
template <int G>
HF_TARGET_AVX512 HF_INLINE Vd<G> maskz(const Mk<G>& k, const Vd<G>& a) {
  Vd<G> r;
  for (int g = 0; g < G; ++g) r.v[g] = _mm512_maskz_mov_pd(k.m[g], a.v[g]);
  return r;
}
// a.x*b.x + a.y*b.y + a.z*b.z, summed left to right as dot() does.
template <int G>
HF_TARGET_AVX512 HF_INLINE Vd<G> dot3(const Vd<G>& ax, const Vd<G>& ay, const Vd<G>& az,
                                      const Vd<G>& bx, const Vd<G>& by, const Vd<G>& bz) {
  return add(add(mul(ax, bx), mul(ay, by)), mul(az, bz));
}
template <int G>
struct V3G {
  Vd<G> x, y, z;
};
template <bool kSideI, int G>
HF_TARGET_AVX512 HF_INLINE V3G<G> load(const Vec3* base, const Pair* pp) {
  V3G<G> r;
  for (int g = 0; g < G; ++g) {
    const V3 q = load8<kSideI>(base, pp + 8 * g);
    r.x.v[g] = q.x;
    r.y.v[g] = q.y;
    r.z.v[g] = q.z;
  }
  return r;
}
template <bool kSideI, int G>
HF_TARGET_AVX512 HF_INLINE Vd<G> load(const double* base, const Pair* pp) {
  Vd<G> r;
  for (int g = 0; g < G; ++g) r.v[g] = load8<kSideI>(base, pp + 8 * g);
  return r;
}

// The lower grains of a group of 8 pairs are non-decreasing (the list is sorted by i), about
// four pairs per grain. When they span fewer than 8 grains, the 8 consecutive grains from the
// first are loaded as whole vectors and each lane picks its own with a permutation: 3 loads
// instead of 8 per vector field, the same values, so the same bits.
template <int G>
struct ISpan {
  __m512i lane[G];  // i - i0 of each lane, in its low bits
  std::uint32_t i0[G];
  bool ok[G];
};
template <int G>
HF_TARGET_AVX512 HF_INLINE ISpan<G> i_span(const Pair* pp, std::size_t n) {
  ISpan<G> s;
  for (int g = 0; g < G; ++g) {
    const Pair* q = pp + 8 * g;
    s.i0[g] = q[0].i;
    s.ok[g] = q[7].i - q[0].i < 8 && std::size_t{q[0].i} + 8 <= n;
    // Pair is {i, j}: the low 32 bits of each 64-bit element are its i.
    const __m512i ij = _mm512_loadu_si512(q);
    s.lane[g] = _mm512_sub_epi64(_mm512_and_si512(ij, _mm512_set1_epi64(0xffffffff)),
                                 _mm512_set1_epi64(q[0].i));
  }
  return s;
}
template <int G>
HF_TARGET_AVX512 HF_INLINE V3G<G> load_i(const Vec3* base, const Pair* pp, const ISpan<G>& s) {
  V3G<G> r;
  for (int g = 0; g < G; ++g) {
    V3 q;
    if (s.ok[g]) {
      const V3 c = load_vec3x8(base + s.i0[g]);  // x, y, z of grains i0 .. i0 + 7
      q = {_mm512_permutexvar_pd(s.lane[g], c.x), _mm512_permutexvar_pd(s.lane[g], c.y),
           _mm512_permutexvar_pd(s.lane[g], c.z)};
    } else {
      q = load8<true>(base, pp + 8 * g);
    }
    r.x.v[g] = q.x;
    r.y.v[g] = q.y;
    r.z.v[g] = q.z;
  }
  return r;
}
template <int G>
HF_TARGET_AVX512 HF_INLINE Vd<G> load_i(const double* base, const Pair* pp, const ISpan<G>& s) {
  Vd<G> r;
  for (int g = 0; g < G; ++g)
    r.v[g] = s.ok[g] ? _mm512_permutexvar_pd(s.lane[g], _mm512_loadu_pd(base + s.i0[g]))
                     : load8<true>(base, pp + 8 * g);
  return r;
}

template <int G>
HF_TARGET_AVX512 HF_INLINE void store(double* out, const Vd<G>& a) {
  for (int g = 0; g < G; ++g) _mm512_store_pd(out + 8 * g, a.v[g]);
}

// x, y, z of 8 lanes as 8 rows (x, y, z, 0), one 256-bit register per lane: the inverse of
// transpose8, for adding a lane's vector into a padded Vec3a sum in one operation.
HF_TARGET_AVX512 HF_INLINE void rows8(__m512d x, __m512d y, __m512d z, __m256d* r) {
  const __m512d w = _mm512_setzero_pd();
  const __m512d t0 = _mm512_unpacklo_pd(x, y), t1 = _mm512_unpackhi_pd(x, y);
  const __m512d t2 = _mm512_unpacklo_pd(z, w), t3 = _mm512_unpackhi_pd(z, w);
  const __m512i lo = _mm512_setr_epi64(0, 1, 8, 9, 2, 3, 10, 11);
  const __m512i hi = _mm512_setr_epi64(4, 5, 12, 13, 6, 7, 14, 15);
  const __m512d r02 = _mm512_permutex2var_pd(t0, lo, t2), r46 = _mm512_permutex2var_pd(t0, hi, t2);
  const __m512d r13 = _mm512_permutex2var_pd(t1, lo, t3), r57 = _mm512_permutex2var_pd(t1, hi, t3);
  r[0] = _mm512_castpd512_pd256(r02);
  r[1] = _mm512_castpd512_pd256(r13);
  r[2] = _mm512_extractf64x4_pd(r02, 1);
  r[3] = _mm512_extractf64x4_pd(r13, 1);
  r[4] = _mm512_castpd512_pd256(r46);
  r[5] = _mm512_castpd512_pd256(r57);
  r[6] = _mm512_extractf64x4_pd(r46, 1);
  r[7] = _mm512_extractf64x4_pd(r57, 1);
}
template <int G>
HF_TARGET_AVX512 HF_INLINE void rows(const Vd<G>& x, const Vd<G>& y, const Vd<G>& z, __m256d* r) {
  for (int g = 0; g < G; ++g) rows8(x.v[g], y.v[g], z.v[g], r + 8 * g);
}

// 8 vectors of 8 lanes to 8 rows: out[l] = (a[0][l], ..., a[7][l]).
HF_TARGET_AVX512 HF_INLINE void transpose8x8(const __m512d* a, __m512d* out) {
  __m512d t[8];
  for (int k = 0; k < 4; ++k) {
    t[2 * k] = _mm512_unpacklo_pd(a[2 * k], a[2 * k + 1]);      // lanes 0, 2, 4, 6
    t[2 * k + 1] = _mm512_unpackhi_pd(a[2 * k], a[2 * k + 1]);  // lanes 1, 3, 5, 7
  }
  const __m512i even = _mm512_setr_epi64(0, 1, 8, 9, 4, 5, 12, 13);
  const __m512i odd = _mm512_setr_epi64(2, 3, 10, 11, 6, 7, 14, 15);
  const __m512i lo = _mm512_setr_epi64(0, 1, 2, 3, 8, 9, 10, 11);
  const __m512i hi = _mm512_setr_epi64(4, 5, 6, 7, 12, 13, 14, 15);
  // u: components 0-3, v: components 4-7; [0] lanes 0|4, [1] 2|6, [2] 1|5, [3] 3|7.
  const __m512d u[4] = {
      _mm512_permutex2var_pd(t[0], even, t[2]), _mm512_permutex2var_pd(t[0], odd, t[2]),
      _mm512_permutex2var_pd(t[1], even, t[3]), _mm512_permutex2var_pd(t[1], odd, t[3])};
  const __m512d v[4] = {
      _mm512_permutex2var_pd(t[4], even, t[6]), _mm512_permutex2var_pd(t[4], odd, t[6]),
      _mm512_permutex2var_pd(t[5], even, t[7]), _mm512_permutex2var_pd(t[5], odd, t[7])};
  const int lane_lo[4] = {0, 2, 1, 3};
  for (int k = 0; k < 4; ++k) {
    out[lane_lo[k]] = _mm512_permutex2var_pd(u[k], lo, v[k]);
    out[lane_lo[k] + 4] = _mm512_permutex2var_pd(u[k], hi, v[k]);
  }
}

// a & b and a & ~b, lane by lane.
template <int G>
HF_TARGET_AVX512 HF_INLINE Mk<G> mand(const Mk<G>& a, const Mk<G>& b) {
  Mk<G> r;
  for (int g = 0; g < G; ++g) r.m[g] = a.m[g] & b.m[g];
  return r;
}
template <int G>
HF_TARGET_AVX512 HF_INLINE Mk<G> mandn(const Mk<G>& a, const Mk<G>& b) {
  Mk<G> r;
  for (int g = 0; g < G; ++g) r.m[g] = a.m[g] & static_cast<__mmask8>(~b.m[g]);
  return r;
}

// The lanes whose contact state (one byte per pair from `touching`) is `state`.
template <int G>
HF_TARGET_AVX512 HF_INLINE Mk<G> state_is(const std::uint8_t* touching, std::uint8_t state) {
  Mk<G> r;
  for (int g = 0; g < G; ++g) {
    const __m128i st8 = _mm_loadl_epi64(reinterpret_cast<const __m128i*>(touching + 8 * g));
    r.m[g] = _mm512_cmpeq_epi64_mask(_mm512_cvtepu8_epi64(st8), _mm512_set1_epi64(state));
  }
  return r;
}

// HertzNormal::cell_secant, lane by lane (the same operations).
template <int G>
HF_TARGET_AVX512 HF_INLINE Vd<G> cell_secant(const Vd<G>& g, const Vd<G>& root_floor,
                                             const Vd<G>& lo, const Vd<G>& hi, const Vd<G>& b,
                                             const Mk<G>& lo_in) {
  const Vd<G> zero = set1<G>(0.0);
  const Mk<G> hi_in = cmp<_CMP_GT_OQ>(hi, zero);
  const Vd<G> a = maskz(hi_in, sqrt(hi));
  const Vd<G> aa = mul(a, a), bb = mul(b, b);
  const Vd<G> rw = mul(g, div(add(add(aa, mul(a, b)), bb), add(a, b)));
  const Vd<G> rp = mul(g, div(sub(mul(aa, a), mul(bb, b)), sub(hi, lo)));
  const Vd<G> r = max(blend(mand(lo_in, hi_in), rp, rw), zero);
  return min(r, mul(mul(set1<G>(3.0), g), max(a, root_floor)));
}

struct PairConsts {
  double E, A, kt, gt, mus, mud, dt;
  double back;      // -1 / k_t, as CundallStrack computes it
  UpperState up{};  // where the pair kernel reads its upper grains' state (range_exchange.hpp)
};

// CundallStrack::force for 8 G contacts (the same operations): the tangential force F_t of the
// lanes in contact (on), and their new springs and states written back to zeta and touching,
// both zero for lanes apart. Shared by the pair and wall kernels.
template <int G>
HF_TARGET_AVX512 HF_INLINE void cundall_strack(const PairConsts& k, const Vd<G>& nx,
                                               const Vd<G>& ny, const Vd<G>& nz, const Vd<G>& vx,
                                               const Vd<G>& vy, const Vd<G>& vz, const Vd<G>& vn,
                                               const Vd<G>& fn, const Mk<G>& on, Vec3* zeta,
                                               std::uint8_t* touching, Vd<G>& ftx, Vd<G>& fty,
                                               Vd<G>& ftz) {
  const Vd<G> zero = set1<G>(0.0);
  const Vd<G> vtx = sub(vx, mul(vn, nx)), vty = sub(vy, mul(vn, ny)), vtz = sub(vz, mul(vn, nz));
  V3G<G> z0;
  for (int g = 0; g < G; ++g) {
    const V3 q = load_vec3x8(zeta + 8 * g);
    z0.x.v[g] = q.x;
    z0.y.v[g] = q.y;
    z0.z.v[g] = q.z;
  }
  const Vd<G> old_len2 = dot3(z0.x, z0.y, z0.z, z0.x, z0.y, z0.z);
  const Vd<G> dz = dot3(z0.x, z0.y, z0.z, nx, ny, nz);
  const Vd<G> tx = sub(z0.x, mul(dz, nx)), ty = sub(z0.y, mul(dz, ny)), tz = sub(z0.z, mul(dz, nz));
  const Vd<G> new_len2 = dot3(tx, ty, tz, tx, ty, tz);
  const Vd<G> scale = sqrt(div(old_len2, new_len2));
  const Mk<G> turn = cmp<_CMP_GT_OQ>(old_len2, zero), keep = cmp<_CMP_GT_OQ>(new_len2, zero);
  const Vd<G> dtv = set1<G>(k.dt);
  // turn ? (keep ? scale t : 0) : zeta, then + dt v_t.
  const Vd<G> sx = add(blend(turn, z0.x, maskz(keep, mul(scale, tx))), mul(dtv, vtx));
  const Vd<G> sy = add(blend(turn, z0.y, maskz(keep, mul(scale, ty))), mul(dtv, vty));
  const Vd<G> sz = add(blend(turn, z0.z, maskz(keep, mul(scale, tz))), mul(dtv, vtz));
  const Vd<G> nkt = set1<G>(-k.kt), gt = set1<G>(k.gt);
  const Vd<G> f0x = sub(mul(nkt, sx), mul(gt, vtx)), f0y = sub(mul(nkt, sy), mul(gt, vty)),
              f0z = sub(mul(nkt, sz), mul(gt, vtz));
  const Vd<G> f0_len2 = dot3(f0x, f0y, f0z, f0x, f0y, f0z);
  const Mk<G> was_sliding = state_is<G>(touching, kSliding);
  const Vd<G> mud = set1<G>(k.mud);
  const Vd<G> limit = mul(blend(was_sliding, set1<G>(k.mus), mud), fn);
  const Mk<G> stick = cmp<_CMP_LE_OQ>(f0_len2, mul(limit, limit));
  const Vd<G> c = div(mul(mud, fn), sqrt(f0_len2));
  const Vd<G> gx = mul(c, f0x), gy = mul(c, f0y), gz = mul(c, f0z);
  const Vd<G> back = set1<G>(k.back);
  ftx = blend(stick, gx, f0x);
  fty = blend(stick, gy, f0y);
  ftz = blend(stick, gz, f0z);
  const Vd<G> zx = blend(stick, mul(back, add(gx, mul(gt, vtx))), sx);
  const Vd<G> zy = blend(stick, mul(back, add(gy, mul(gt, vty))), sy);
  const Vd<G> zz = blend(stick, mul(back, add(gz, mul(gt, vtz))), sz);
  // Histories: the new spring and state in contact, none apart.
  const Vd<G> ox = maskz(on, zx), oy = maskz(on, zy), oz = maskz(on, zz);
  for (int g = 0; g < G; ++g) {
    store_vec3x8(zeta + 8 * g, ox.v[g], oy.v[g], oz.v[g]);
    const __m512i state = _mm512_maskz_mov_epi64(
        on.m[g], _mm512_mask_blend_epi64(stick.m[g], _mm512_set1_epi64(kSliding),
                                         _mm512_set1_epi64(kSticking)));
    _mm_storel_epi64(reinterpret_cast<__m128i*>(touching + 8 * g), _mm512_cvtepi64_epi8(state));
  }
}
// Frictionless::force: the state of each lane, sticking in contact and apart otherwise; a
// contact that ends loses its spring, as in the scalar kernels (a frictionless scene can start
// from a frictional one's histories).
template <int G>
HF_TARGET_AVX512 HF_INLINE void frictionless_states(const Mk<G>& on, std::uint8_t* touching,
                                                    Vec3* zeta) {
  const Mk<G> apart = state_is<G>(touching, kApart);
  for (int g = 0; g < G; ++g) {
    const unsigned ended = 0xffu & ~(on.m[g] | apart.m[g]);
    for (int l = 0; l < 8; ++l)
      if (ended >> l & 1) zeta[8 * g + l] = Vec3{};
  }
  for (int g = 0; g < G; ++g) {
    const __m512i state = _mm512_maskz_mov_epi64(on.m[g], _mm512_set1_epi64(kSticking));
    _mm_storel_epi64(reinterpret_cast<__m128i*>(touching + 8 * g), _mm512_cvtepi64_epi8(state));
  }
}

// One chunk of 8 G consecutive pairs starting at p0; kUpper: the upper grains' state from k.up
// (a range boundary's block, range_exchange.hpp), else from P like the lower grains'.
template <bool kDamped, bool kFriction, bool kJac, int G, bool kUpper>
HF_TARGET_AVX512 HF_INLINE void chunk(ParticleArrays& P, NeighborList& nl, const PairConsts& k,
                                      std::uint32_t p0, std::uint32_t split) {
  constexpr int kN = 8 * G;
  const Vd<G> zero = set1<G>(0.0);
  const Pair* pp = nl.pairs.data() + p0;
  const ISpan<G> is = i_span<G>(pp, P.size());
  const V3G<G> xa = load_i<G>(P.pos.data(), pp, is),
               xb = load<false, G>(kUpper ? k.up.pos : P.pos.data(), pp);
  const Vd<G> dxx = sub(xb.x, xa.x), dxy = sub(xb.y, xa.y), dxz = sub(xb.z, xa.z);
  const Vd<G> d2 = dot3(dxx, dxy, dxz, dxx, dxy, dxz);
  const Vd<G> ri = load_i<G>(P.radius.data(), pp, is), rj = load<false, G>(P.radius.data(), pp);
  const Vd<G> rsum = add(ri, rj);
  // In contact unless d2 >= rsum^2 (a NaN counts as in contact, as in pair_one).
  const Mk<G> on = cmp<_CMP_NGE_UQ>(d2, mul(rsum, rsum));
  std::uint8_t* touching = nl.touching.data() + p0;
  Vec3* zeta = nl.zeta.data() + p0;
  int any = 0;
  for (int g = 0; g < G; ++g) any |= on.m[g];
  if (any == 0) {  // all apart: end their histories
    for (int l = 0; l < kN; ++l)
      if (touching[l]) {
        touching[l] = kApart;
        zeta[l] = Vec3{};
      }
    return;
  }

  const Vd<G> d = sqrt(d2);
  const Vd<G> inv = div(set1<G>(1.0), d);
  const Vd<G> nx = mul(inv, dxx), ny = mul(inv, dxy), nz = mul(inv, dxz);
  const Vd<G> xi = sub(rsum, d);
  const Vd<G> half = set1<G>(0.5);
  const Vd<G> ai = sub(ri, mul(half, xi)), aj = sub(rj, mul(half, xi));
  const V3G<G> va = load_i<G>(P.vel.data(), pp, is),
               vb = load<false, G>(kUpper ? k.up.vel : P.vel.data(), pp);
  Vd<G> vx = sub(vb.x, va.x), vy = sub(vb.y, va.y), vz = sub(vb.z, va.z);
  if constexpr (kFriction) {
    const V3G<G> wa = load_i<G>(P.omega.data(), pp, is),
                 wb = load<false, G>(kUpper ? k.up.omega : P.omega.data(), pp);
    const Vd<G> wx = add(mul(ai, wa.x), mul(aj, wb.x));
    const Vd<G> wy = add(mul(ai, wa.y), mul(aj, wb.y));
    const Vd<G> wz = add(mul(ai, wa.z), mul(aj, wb.z));
    vx = sub(vx, sub(mul(wy, nz), mul(wz, ny)));
    vy = sub(vy, sub(mul(wz, nx), mul(wx, nz)));
    vz = sub(vz, sub(mul(wx, ny), mul(wy, nx)));
  }
  const Vd<G> vn = dot3(vx, vy, vz, nx, ny, nz);

  // HertzNormal::force: s = E_eff sqrt(R_eff) sqrt(xi); f = s (xi + A xi_dot); F_n = max(f, 0).
  Vd<G> sr;
  for (int g = 0; g < G; ++g) sr.v[g] = _mm512_loadu_pd(nl.sqrt_reff.data() + p0 + 8 * g);
  const Vd<G> kE = mul(set1<G>(k.E), sr), rx = sqrt(xi);
  const Vd<G> s = mul(kE, rx);
  const Vd<G> xi_dot = bxor(vn, set1<G>(-0.0));
  // Implicit damping: the dashpot's coefficient over the step's cell (HertzNormal::cell_damping,
  // the same operations), and F_n = max(0, s xi + c xi_dot).
  Vd<G> cd = zero;
  if constexpr (kJac && kDamped) {
    const Mk<G> fresh = state_is<G>(touching, kApart);
    const Vd<G> gg = mul(set1<G>((2.0 / 3.0) * k.A), kE);
    const Vd<G> hdt = set1<G>(0.5 * k.dt);
    const Vd<G> lo = sub(xi, mul(hdt, xi_dot));
    const Mk<G> lo_in = mandn(cmp<_CMP_GT_OQ>(lo, zero), fresh);
    const Vd<G> b = maskz(lo_in, sqrt(lo));
    const Vd<G> root_floor = max(rx, b);
    const Vd<G> fel = mul(s, xi);
    const Vd<G> inv_meff =
        add(load_i<G>(P.inv_mass.data(), pp, is), load<false, G>(P.inv_mass.data(), pp));
    const Vd<G> hi0 = add(xi, mul(hdt, xi_dot));
    const Vd<G> c1 = cell_secant(gg, root_floor, lo, hi0, b, lo_in);
    const Vd<G> f1 = add(fel, mul(c1, xi_dot));
    const Vd<G> du =
        div(mul(mul(set1<G>(k.dt), f1), inv_meff), add(set1<G>(1.0), mul(mul(hdt, c1), inv_meff)));
    const Vd<G> u1 = blend(cmp<_CMP_GT_OQ>(f1, zero), xi_dot, sub(xi_dot, du));
    const Vd<G> hi1 = add(xi, mul(hdt, u1));
    cd = cell_secant(gg, root_floor, lo, hi1, b, lo_in);
  }
  const Vd<G> f = kDamped ? (kJac ? add(mul(s, xi), mul(cd, xi_dot))
                                  : mul(s, add(xi, mul(set1<G>(k.A), xi_dot))))
                          : mul(s, xi);
  const Vd<G> fn = max(f, zero);

  Vd<G> Fx = mul(fn, nx), Fy = mul(fn, ny), Fz = mul(fn, nz);
  __m256d Tir[kN], Tjr[kN];
  // Implicit damping: each contact's block w c n n^T (c the cell's, above), for both grains
  // (pair_one's kJacobian, the same products), as 8-double rows (xx, yy, zz, xy, xz, yz, 0, 0) per
  // lane.
  __m512d Dir[kJac ? kN : 1], Djr[kJac ? kN : 1];
  if constexpr (kJac && kDamped) {
    Mk<G> pos = cmp<_CMP_GT_OQ>(fn, zero);
    for (int g = 0; g < G; ++g) pos.m[g] &= on.m[g];
    const Vd<G> one = set1<G>(1.0);
    const Vd<G> mi = load_i<G>(P.mass.data(), pp, is), mj = load<false, G>(P.mass.data(), pp);
    const Vd<G> imi = load_i<G>(P.inv_mass.data(), pp, is),
                imj = load<false, G>(P.inv_mass.data(), pp);
    const Vd<G> cw[2] = {mul(cd, add(one, mul(mi, imj))), mul(cd, add(one, mul(mj, imi)))};
    for (int side = 0; side < 2; ++side) {
      const Vd<G> cx = mul(cw[side], nx), cy = mul(cw[side], ny), cz = mul(cw[side], nz);
      const Vd<G> comp[6] = {mul(cx, nx), mul(cy, ny), mul(cz, nz),
                             mul(cx, ny), mul(cx, nz), mul(cy, nz)};
      for (int g = 0; g < G; ++g) {
        __m512d a[8];
        for (int c = 0; c < 6; ++c) a[c] = _mm512_maskz_mov_pd(pos.m[g], comp[c].v[g]);
        a[6] = a[7] = _mm512_setzero_pd();
        transpose8x8(a, (side == 0 ? Dir : Djr) + 8 * g);
      }
    }
  }
  if constexpr (kFriction) {
    Vd<G> ftx, fty, ftz;
    cundall_strack<G>(k, nx, ny, nz, vx, vy, vz, vn, fn, on, zeta, touching, ftx, fty, ftz);
    Fx = add(Fx, ftx);
    Fy = add(Fy, fty);
    Fz = add(Fz, ftz);
    // n x F_t, times the lever arms; exactly zero for pairs apart.
    const Vd<G> cx = sub(mul(ny, ftz), mul(nz, fty)), cy = sub(mul(nz, ftx), mul(nx, ftz)),
                cz = sub(mul(nx, fty), mul(ny, ftx));
    rows(maskz(on, mul(ai, cx)), maskz(on, mul(ai, cy)), maskz(on, mul(ai, cz)), Tir);
    rows(maskz(on, mul(aj, cx)), maskz(on, mul(aj, cy)), maskz(on, mul(aj, cz)), Tjr);
  } else {
    frictionless_states<G>(on, touching, zeta);
  }
  __m256d Fr[kN];
  rows(maskz(on, Fx), maskz(on, Fy), maskz(on, Fz), Fr);

  // The sums in pair order, as pair_one() adds them (the same additions in the same order, so
  // pair_one()'s bits).
  Vec3a* acc_f = nl.acc.force.data();
  Vec3a* acc_t = nl.acc.torque.data();
  Sym3* acc_d = nl.acc.damping.data();
  const std::size_t n = P.size();
  // Branch-free: each lane's force and torques into both grains' padded Vec3a sums in memory,
  // one 256-bit read-modify-write each. Every lane, in contact or not: the others hold +0, and
  // adding or subtracting +0 changes no sum (a sum that starts at +0 is never -0). No branch on
  // the lane or on the lower grain.
  for (int l = 0; l < kN; ++l) {
    const std::uint32_t i = pp[l].i, j = pp[l].j;
    const std::size_t js = j + (j >= split ? n : 0);
    double* fj = &acc_f[js].x;
    double* fi = &acc_f[i].x;
    _mm256_store_pd(fj, _mm256_add_pd(_mm256_load_pd(fj), Fr[l]));
    _mm256_store_pd(fi, _mm256_sub_pd(_mm256_load_pd(fi), Fr[l]));
    if constexpr (kFriction) {
      double* ti = &acc_t[i].x;
      double* tj = &acc_t[js].x;
      _mm256_store_pd(ti, _mm256_sub_pd(_mm256_load_pd(ti), Tir[l]));
      _mm256_store_pd(tj, _mm256_sub_pd(_mm256_load_pd(tj), Tjr[l]));
    }
    if constexpr (kJac && kDamped) {
      double* di = &acc_d[i].xx;
      double* dj = &acc_d[js].xx;
      _mm512_store_pd(di, _mm512_add_pd(_mm512_load_pd(di), Dir[l]));
      _mm512_store_pd(dj, _mm512_add_pd(_mm512_load_pd(dj), Djr[l]));
    }
  }
}

// Pairs p0 .. p1 of a block in chunks of 16, then one of 8; returns where the remainder starts.
template <bool kDamped, bool kFriction, bool kJac, bool kUpper>
HF_TARGET_AVX512 HF_INLINE std::uint32_t chunks(ParticleArrays& P, NeighborList& nl,
                                                const PairConsts& k, std::uint32_t p0,
                                                std::uint32_t p1, std::uint32_t split) {
  for (; p0 + 16 <= p1; p0 += 16) chunk<kDamped, kFriction, kJac, 2, kUpper>(P, nl, k, p0, split);
  if (p0 + 8 <= p1) {
    chunk<kDamped, kFriction, kJac, 1, kUpper>(P, nl, k, p0, split);
    p0 += 8;
  }
  return p0;
}

// Block b: chunks of 16 pairs, then one of 8, in vector registers, the remainder pair by pair.
// The write-back adds every lane into both grains' sums in memory, without a branch. Keeping the
// lower grain's sums in registers over its run of pairs (a branch at each change of grain,
// mispredicted about once in four pairs) was 8-9 % slower on one thread; on two it was 1-3 %
// faster until the near list, and 2 % slower since (docs/performance.md, "Where the time goes").
template <class Law, bool kJac = false>
HF_TARGET_AVX512 void pair_block(ParticleArrays& P, NeighborList& nl, const UniformMaterial& mat,
                                 double dt, int b, const UpperState* up = nullptr) {
  constexpr bool kDamped = Law::NormalLaw::kHasDamping;
  constexpr bool kFriction = Law::TangentialLaw::kHasFriction;
  // const: the stores of the write-back cannot change it, so its members stay in registers.
  const PairConsts k{mat.p.E_eff, mat.p.A, mat.p.k_t,        mat.p.gamma_t,          mat.p.mu_s,
                     mat.p.mu_d,  dt,      -1.0 / mat.p.k_t, up ? *up : UpperState{}};
  const std::uint32_t split = nl.layer_begin[b + 1];
  const std::uint32_t p1 = nl.block_begin[b + 1];
  std::uint32_t p0 = nl.block_begin[b];
  // The boundary blocks (one per range boundary) take the variant that reads k.up; the others
  // keep P's arrays, and three fewer live pointers.
  p0 = up ? chunks<kDamped, kFriction, kJac, true>(P, nl, k, p0, p1, split)
          : chunks<kDamped, kFriction, kJac, false>(P, nl, k, p0, p1, split);
  for (; p0 < p1; ++p0) pair_one<Law, UniformMaterial, kJac>(P, nl, mat, dt, p0, split);
}

}  // namespace hf::avx512

#pragma GCC diagnostic pop
#endif
