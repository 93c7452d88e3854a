// The paper's initial fill (Model section): grains released from a regular simple cubic lattice
// inside the conical hopper, centres typically 3R or 4R apart, with small random velocities,
// while the orifice is kept closed.
#pragma once

#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <vector>

#include "engine.hpp"
#include "vec3.hpp"
#include "walls.hpp"

namespace hf {

// A hopper or lattice that cannot hold what was asked. The message names the quantity, its value
// and why it is rejected.
struct GeometryError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Sites of a simple cubic lattice of the given spacing (m), axis-aligned, with one column of
// sites on the cone axis (x = i S, y = j S), clipped to the inside of `cone`: every site is
// inside the cone, at least `clearance` (m) from the wall surface (cone_gap distance, which also
// counts the orifice rim and the top edge), at least `clearance` above the orifice plane
// z_o = (D/2) tan(alpha) and at least `clearance` below the cone top, so a grain of radius <=
// clearance starts wholly inside the hopper, touching nothing. Layers are z_k = z_o + clearance
// + k S. Sites are taken layer by layer from the bottom up, within a layer by increasing distance
// from the axis (ties: by y, then x), until `count` sites.
//
// Throws GeometryError if spacing < 2 clearance (neighbouring grains would overlap), clearance
// <= 0, alpha not in (0, 90) degrees, orifice <= 0, height <= 0, or fewer than `count` sites fit.
// The caller chooses clearance >= the largest grain radius.
std::vector<Vec3> cone_lattice(const ConeWall& cone, double spacing, double clearance,
                               std::size_t count);

// Adds one grain per site to e.particles: radius uniform in [R (1 - rel_spread), R (1 +
// rel_spread)], each velocity component uniform in [-vel_amplitude, vel_amplitude] (m/s), no
// spin, the given density (kg/m^3) and material. Ids continue from the current grain count, so
// an empty engine gets ids 0..N-1 in site order. Deterministic from `seed` (std::mt19937_64; the
// uniform variates are formed from the raw 64-bit output, so the result does not depend on the
// standard library). Invalidates the neighbour list. Throws std::invalid_argument on
// non-positive radius or density, rel_spread outside [0, 1) or negative amplitude.
void add_hopper_grains(Engine& e, const std::vector<Vec3>& sites, double mean_radius,
                       double rel_spread, double density, double vel_amplitude, std::uint64_t seed,
                       std::uint8_t material);

}  // namespace hf
