// Small inline 3-vector used inside kernels. Eigen stays at the edges (setup, fits, analysis);
// in the hot loop a plain aggregate keeps the code obvious and the compiler free to vectorise.
#pragma once

#include <cmath>

// Forced inlining for the small functions of the hot loop: the compiler's size heuristics
// otherwise leave a call per contact (measured: a fifth of the step in the friction law).
#define HF_INLINE inline __attribute__((always_inline))

namespace hf {

struct Vec3 {
  double x = 0.0, y = 0.0, z = 0.0;
};

HF_INLINE Vec3 operator+(Vec3 a, Vec3 b) {
  return {a.x + b.x, a.y + b.y, a.z + b.z};
}
HF_INLINE Vec3 operator-(Vec3 a, Vec3 b) {
  return {a.x - b.x, a.y - b.y, a.z - b.z};
}
HF_INLINE Vec3 operator-(Vec3 a) {
  return {-a.x, -a.y, -a.z};
}
HF_INLINE Vec3 operator*(double s, Vec3 a) {
  return {s * a.x, s * a.y, s * a.z};
}
HF_INLINE Vec3 operator*(Vec3 a, double s) {
  return {s * a.x, s * a.y, s * a.z};
}
HF_INLINE Vec3& operator+=(Vec3& a, Vec3 b) {
  a.x += b.x;
  a.y += b.y;
  a.z += b.z;
  return a;
}
HF_INLINE Vec3& operator-=(Vec3& a, Vec3 b) {
  a.x -= b.x;
  a.y -= b.y;
  a.z -= b.z;
  return a;
}
// A Vec3 padded to 32 bytes (w is always 0): one aligned 256-bit load or store moves it, so the
// SIMD kernels add a pair's force into a grain's sum as one vector (the per-grain force sums of
// the pair kernel, ForceAccumulators). Its arithmetic is Vec3's.
struct alignas(32) Vec3a : Vec3 {
  double w = 0.0;
  Vec3a() = default;
  HF_INLINE Vec3a(Vec3 v) : Vec3(v) {}  // NOLINT: implicit by design
};
static_assert(sizeof(Vec3a) == 32, "x, y, z, w in one 256-bit word");

// A Vec3 (or Vec3a) array as its doubles: x, y, z (and w) of element after element.
static_assert(sizeof(Vec3) == 3 * sizeof(double), "Vec3 arrays are read as flat doubles");
HF_INLINE double* flat(Vec3* v) {
  return reinterpret_cast<double*>(v);
}
HF_INLINE const double* flat(const Vec3* v) {
  return reinterpret_cast<const double*>(v);
}

// A symmetric 3x3 matrix, padded to one 64-byte line: a grain's normal-damping block (kg/s) for
// the implicit-damping integrator (integrators.hpp).
struct alignas(64) Sym3 {
  double xx = 0.0, yy = 0.0, zz = 0.0, xy = 0.0, xz = 0.0, yz = 0.0, pad0 = 0.0, pad1 = 0.0;
};
// m += c n n^T.
HF_INLINE void add_outer(Sym3& m, double c, Vec3 n) {
  const Vec3 cn = c * n;
  m.xx += cn.x * n.x;
  m.yy += cn.y * n.y;
  m.zz += cn.z * n.z;
  m.xy += cn.x * n.y;
  m.xz += cn.x * n.z;
  m.yz += cn.y * n.z;
}
HF_INLINE Sym3 operator+(const Sym3& a, const Sym3& b) {
  Sym3 r;
  r.xx = a.xx + b.xx;
  r.yy = a.yy + b.yy;
  r.zz = a.zz + b.zz;
  r.xy = a.xy + b.xy;
  r.xz = a.xz + b.xz;
  r.yz = a.yz + b.yz;
  return r;
}
// x with (I + s M) x = b, M symmetric positive semi-definite, s >= 0 (so the matrix is SPD and
// its determinant >= 1): Cramer's rule with the adjugate, a fixed sequence of operations.
HF_INLINE Vec3 solve_shifted(const Sym3& m, double s, Vec3 b) {
  const double a = 1.0 + s * m.xx, d = 1.0 + s * m.yy, f = 1.0 + s * m.zz;
  const double bb = s * m.xy, c = s * m.xz, e = s * m.yz;
  // [[a, bb, c], [bb, d, e], [c, e, f]]
  const double A0 = d * f - e * e, A1 = c * e - bb * f, A2 = bb * e - c * d;
  const double B1 = a * f - c * c, B2 = bb * c - a * e, C2 = a * d - bb * bb;
  const double inv_det = 1.0 / (a * A0 + bb * A1 + c * A2);
  return {inv_det * (A0 * b.x + A1 * b.y + A2 * b.z), inv_det * (A1 * b.x + B1 * b.y + B2 * b.z),
          inv_det * (A2 * b.x + B2 * b.y + C2 * b.z)};
}

HF_INLINE bool operator==(Vec3 a, Vec3 b) {
  return a.x == b.x && a.y == b.y && a.z == b.z;
}
HF_INLINE double dot(Vec3 a, Vec3 b) {
  return a.x * b.x + a.y * b.y + a.z * b.z;
}
HF_INLINE Vec3 cross(Vec3 a, Vec3 b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
HF_INLINE double norm2(Vec3 a) {
  return dot(a, a);
}
HF_INLINE double norm(Vec3 a) {
  return std::sqrt(dot(a, a));
}

}  // namespace hf
