// The start-of-run overlap check of explicit grains ([[particle]] tables and [packing] files):
// pairs that overlap by more than a fraction of the smaller radius. A cell grid of cells one
// largest diameter wide, so the check is O(N) (plus a sort) for any N; 1e6 grains take a fraction
// of a second.
#pragma once

#include <cstddef>
#include <optional>
#include <vector>

#include "vec3.hpp"

namespace hf {

struct OverlapFinding {
  std::size_t i = 0, j = 0;  // indices into the arrays given, i < j: the deepest pair (relative)
  double overlap = 0;        // m, r_i + r_j - |x_i - x_j|
  double relative = 0;       // overlap / min(r_i, r_j)
  std::size_t pairs = 0;     // pairs beyond the limit in all
};

// Pairs whose overlap exceeds max_relative * min(r_i, r_j) + 1e-12 m (the absolute term lets
// grains that exactly touch pass at max_relative = 0). Returns the deepest such pair by relative
// overlap (ties: the smallest (i, j)) and their number, or nothing. Positions must be finite and
// radii > 0.
std::optional<OverlapFinding> find_excess_overlap(const std::vector<Vec3>& x,
                                                  const std::vector<double>& r,
                                                  double max_relative);

}  // namespace hf
