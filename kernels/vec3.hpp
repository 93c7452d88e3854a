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
