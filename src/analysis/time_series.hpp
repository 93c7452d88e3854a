// Analysis stage: pass 1, the time series over every snapshot of the run (docs/analysis.md,
// stage 2): grains in the hopper, their mean speed and that near the orifice, the grains that
// crossed the orifice plane since the previous snapshot, the free surface at the centre and the
// wall, the top of the pile, and coarse centre and wall profiles; the grains' mean volume and
// diameter from the first snapshot.
#pragma once

#include <array>
#include <cstddef>
#include <vector>

#include "analysis/ranges.hpp"
#include "analysis/snapshot_source.hpp"

namespace hf::analysis {

// Per snapshot, in the run's order.
struct Pass1 {
  std::vector<double> t, n_hopper, speed, orifice_speed, flux_count, flux_dt;
  std::vector<double> surf_c, surf_w, rho_top;
  // Coarse centre/wall profiles per snapshot (bins of one nominal diameter from z_o):
  // {sum_c, n_c, sum_w, n_w} per bin, used to find where the profiles turn up again near the
  // top (grains falling from the reinsertion), before the steady window's fit range is fixed.
  std::vector<std::vector<std::array<double, 4>>> coarse;
  double grain_mass = 0, mean_diameter = 0;
  std::size_t grains_first = 0;
};

// Crossings: a grain at or above z_o that is below it at the next snapshot, or more than 5 d
// higher (it crossed and was reinserted in between). flux_count[0] and flux_dt[0] are NaN.
// grain_mass is the mean grain volume (m^3; the caller multiplies by the density).
Pass1 first_pass(const SnapshotSource& source, std::size_t S, const Regions& R);

}  // namespace hf::analysis
