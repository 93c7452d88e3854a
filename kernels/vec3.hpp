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
