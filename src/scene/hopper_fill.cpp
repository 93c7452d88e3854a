#include "scene/hopper_fill.hpp"

#include <algorithm>
#include <cmath>
#include <random>
#include <sstream>
#include <string>

namespace hf {

namespace {

template <class... T>
std::string cat(const T&... parts) {
  std::ostringstream m;
  m.precision(9);
  (m << ... << parts);
  return m.str();
}

struct LayerSite {
  double r2;
  long j, i;
  Vec3 x;
};

// Uniform in [0, 1) from the top 53 bits: the same numbers with any standard library.
double unit_uniform(std::mt19937_64& rng) {
  return static_cast<double>(rng() >> 11) * 0x1.0p-53;
}

}  // namespace

std::vector<Vec3> cone_lattice(const ConeWall& cone, double spacing, double clearance,
                               std::size_t count) {
  constexpr double kDeg = 180.0 / M_PI;
  // The negated comparisons also reject NaN.
  if (!(cone.alpha > 0.0 && cone.alpha < 0.5 * M_PI))
    throw GeometryError(cat("hopper.angle alpha = ", cone.alpha * kDeg,
                            " deg is invalid: it must lie strictly between 0 and 90 degrees "
                            "(measured from the horizontal)"));
  if (!(cone.orifice > 0.0) || !std::isfinite(cone.orifice))
    throw GeometryError(cat("hopper.orifice D = ", cone.orifice,
                            " m is invalid: the orifice diameter must be a positive length"));
  if (!(cone.height > 0.0) || !std::isfinite(cone.height))
    throw GeometryError(cat("hopper.height = ", cone.height,
                            " m is invalid: the wall height above the orifice must be positive"));
  if (!(clearance > 0.0) || !std::isfinite(clearance))
    throw GeometryError(cat("lattice clearance = ", clearance,
                            " m is invalid: it must be positive (at least the largest grain "
                            "radius)"));
  if (!(spacing >= 2.0 * clearance) || !std::isfinite(spacing))
    throw GeometryError(cat("lattice spacing = ", spacing, " m is too small: it must be at least ",
                            "twice the clearance (2 x ", clearance, " m = ", 2.0 * clearance,
                            " m) or neighbouring grains would overlap"));

  const double z_lo = cone.z_orifice() + clearance, z_hi = cone.z_top() - clearance;
  std::vector<Vec3> out;
  out.reserve(count);
  std::vector<LayerSite> layer;
  std::size_t fit = 0;  // all sites that fit, for the error message
  for (long k = 0;; ++k) {
    const double z = z_lo + static_cast<double>(k) * spacing;
    if (z > z_hi) break;
    const double r_in = cone.radius_at(z);
    const long m = static_cast<long>(std::floor(r_in / spacing)) + 1;
    layer.clear();
    for (long j = -m; j <= m; ++j)
      for (long i = -m; i <= m; ++i) {
        const Vec3 x{static_cast<double>(i) * spacing, static_cast<double>(j) * spacing, z};
        const double r2 = x.x * x.x + x.y * x.y;
        if (!(std::sqrt(r2) < r_in)) continue;              // inside the cone surface
        if (!(cone_gap(cone, x).d >= clearance)) continue;  // clear of the wall, rim and top edge
        layer.push_back({r2, j, i, x});
      }
    std::sort(layer.begin(), layer.end(), [](const LayerSite& a, const LayerSite& b) {
      if (a.r2 != b.r2) return a.r2 < b.r2;
      return a.j != b.j ? a.j < b.j : a.i < b.i;
    });
    fit += layer.size();
    for (const LayerSite& s : layer) {
      if (out.size() == count) break;
      out.push_back(s.x);
    }
    if (out.size() == count) return out;
  }
  throw GeometryError(cat("the lattice does not fit: ", fit, " sites of spacing ", spacing,
                          " m fit in the hopper, ", count,
                          " grains requested; raise hopper.height (now ", cone.height,
                          " m) or lower lattice spacing"));
}

void add_hopper_grains(Engine& e, const std::vector<Vec3>& sites, double mean_radius,
                       double rel_spread, double density, double vel_amplitude, std::uint64_t seed,
                       std::uint8_t material) {
  if (!(mean_radius > 0.0) || !std::isfinite(mean_radius))
    throw std::invalid_argument(cat("grain radius = ", mean_radius, " m must be positive"));
  if (!(rel_spread >= 0.0 && rel_spread < 1.0))
    throw std::invalid_argument(
        cat("radius spread = ", rel_spread, " must lie in [0, 1) (a fraction of the radius)"));
  if (!(density > 0.0) || !std::isfinite(density))
    throw std::invalid_argument(cat("grain density = ", density, " kg/m^3 must be positive"));
  if (!(vel_amplitude >= 0.0) || !std::isfinite(vel_amplitude))
    throw std::invalid_argument(
        cat("initial velocity amplitude = ", vel_amplitude, " m/s must be >= 0"));
  std::mt19937_64 rng(seed);
  ParticleArrays& P = e.particles;
  const auto first = static_cast<std::uint32_t>(P.size());
  for (std::size_t k = 0; k < sites.size(); ++k) {
    // Draw order per grain: radius, then vx, vy, vz.
    const double r = mean_radius * (1.0 + rel_spread * (2.0 * unit_uniform(rng) - 1.0));
    Vec3 v;
    v.x = vel_amplitude * (2.0 * unit_uniform(rng) - 1.0);
    v.y = vel_amplitude * (2.0 * unit_uniform(rng) - 1.0);
    v.z = vel_amplitude * (2.0 * unit_uniform(rng) - 1.0);
    P.add(first + static_cast<std::uint32_t>(k), sites[k], v, Vec3{}, r, density, material);
  }
  e.invalidate_neighbors();
}

}  // namespace hf
