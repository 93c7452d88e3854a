// Static walls: half-space planes and the truncated conical hopper wall. Geometry only; the force
// comes from the same contact law as grain-grain contacts with R_eff = the grain's radius.
#pragma once

#include <bit>
#include <cmath>
#include <cstdint>
#include <vector>

#include "vec3.hpp"

namespace hf {

// Half-space wall: grains live on the side `normal` points to. Used for the orifice plug and for
// the boxes and inclines of test scenes.
struct PlaneWall {
  Vec3 point;   // m, any point on the plane
  Vec3 normal;  // unit, into the grain side
  int material = 0;
  bool enabled = true;
};

// Truncated cone, vertex at the origin and axis +z; the wall rises at `alpha` from the
// horizontal, so its radius at height z is z / tan(alpha). It spans the orifice height
// z_o = (D/2) tan(alpha) to z_o + height. In the meridian half-plane (r, z) the wall is a segment;
// the grain's nearest point on it is either on the face or at an end, and the lower end is the
// orifice rim, handled as a circular edge. The wall is a thin shell: grains touch it from either
// side, so a grain falling past the rim from below meets the edge too.
struct ConeWall {
  double alpha = 0;    // rad, from the horizontal
  double orifice = 0;  // m, orifice diameter D
  double height = 0;   // m, vertical extent of the wall above the orifice
  int material = 0;
  bool enabled = true;

  double z_orifice() const { return 0.5 * orifice * std::tan(alpha); }
  double z_top() const { return z_orifice() + height; }
  double radius_at(double z) const { return z / std::tan(alpha); }
};

// Nearest point on a wall: the grain's contact normal n (unit, from grain centre towards the wall)
// and the distance d (m) from centre to wall.
struct WallGap {
  Vec3 n;
  double d;
};

HF_INLINE WallGap plane_gap(const PlaneWall& w, Vec3 x) {
  const double d = dot(x - w.point, w.normal);
  return {-w.normal, d};
}

// The per-wall constants of cone_gap: a pure function of (alpha, orifice, height).
struct ConeGapConsts {
  double alpha, orifice, height;  // the key
  double r0, z0, ur, uz, len;
};

// cone_gap runs for every grain at every step, and std::tan, a division and a square root of
// its constants were a third of the wall-force time. They are kept per thread for the last
// (alpha, orifice, height) seen and recomputed, by the very same expressions, whenever any of the
// three differs, so results are bit-for-bit those of computing them at every call.
HF_INLINE const ConeGapConsts& cone_gap_consts(const ConeWall& c) {
  thread_local ConeGapConsts k{std::nan(""), std::nan(""), std::nan(""), 0, 0, 0, 0, 0};
  auto same = [](double a, double b) {  // bitwise, so -0.0 and 0.0 are different keys
    return std::bit_cast<std::uint64_t>(a) == std::bit_cast<std::uint64_t>(b);
  };
  if (!(same(k.alpha, c.alpha) && same(k.orifice, c.orifice) && same(k.height, c.height))) {
    const double ta = std::tan(c.alpha);
    const double r0 = 0.5 * c.orifice, z0 = 0.5 * c.orifice * ta;
    const double z1 = z0 + c.height, r1 = z1 / ta;
    const double ur = r1 - r0, uz = z1 - z0;
    k = {c.alpha, c.orifice, c.height, r0, z0, ur, uz, std::sqrt(ur * ur + uz * uz)};
  }
  return k;
}

HF_INLINE WallGap cone_gap(const ConeWall& c, Vec3 x) {
  const ConeGapConsts& k = cone_gap_consts(c);
  const double r0 = k.r0, z0 = k.z0, ur = k.ur, uz = k.uz, len = k.len;
  const double rr = std::sqrt(x.x * x.x + x.y * x.y);
  // Radial unit vector; on the axis any direction is as good (the distance is the same).
  const double ex = rr > 1e-300 ? x.x / rr : 1.0, ey = rr > 1e-300 ? x.y / rr : 0.0;
  double t = ((rr - r0) * ur + (x.z - z0) * uz) / len;
  t = t < 0.0 ? 0.0 : (t > len ? len : t);  // t == 0: the orifice rim edge
  const double cr = r0 + t * ur / len, cz = z0 + t * uz / len;
  const double dr = cr - rr, dz = cz - x.z;
  const double d = std::sqrt(dr * dr + dz * dz);
  const double inv = d > 0.0 ? 1.0 / d : 0.0;
  return {{dr * inv * ex, dr * inv * ey, dz * inv}, d};
}

struct WallSet {
  std::vector<PlaneWall> planes;
  std::vector<ConeWall> cones;
  // Wall w < planes.size() is a plane, otherwise a cone; w is also its history key.
  int count() const { return static_cast<int>(planes.size() + cones.size()); }
  WallGap gap(int w, Vec3 x) const {
    const int np = static_cast<int>(planes.size());
    return w < np ? plane_gap(planes[w], x) : cone_gap(cones[w - np], x);
  }
  int material(int w) const {
    const int np = static_cast<int>(planes.size());
    return w < np ? planes[w].material : cones[w - np].material;
  }
  bool enabled(int w) const {
    const int np = static_cast<int>(planes.size());
    return w < np ? planes[w].enabled : cones[w - np].enabled;
  }
};

}  // namespace hf
