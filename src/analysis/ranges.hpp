// Analysis stage: the free surface, the (rho, phi) grid, the profile bins and the rho ranges of
// the power-law fits, the Mass Flow Index and the bulk (docs/analysis.md, stage 4), from the
// steady window's snapshots of pass 1 and the user's options.
#pragma once

#include <array>
#include <cstddef>
#include <string>
#include <vector>

#include "analysis/analyze.hpp"
#include "analysis/field.hpp"
#include "analysis/run_input.hpp"

namespace hf::analysis {

// The regions a grain counts in, as lengths (m).
struct Regions {
  double z_o = 0, phi_w = 0, d = 0;  // orifice height, wall angle (rad from the axis), diameter
  double center_w = 0, wall_w = 0, orifice_h = 0;
  double phi_slack = 0;  // rad; grains overlapping the wall go to the last phi bin
};

// Pass 1's per-snapshot pile series over the steady window [k0, k1).
struct PileSeries {
  const std::vector<double>& surf_c;   // m, rho of the free surface at the centre (NaN: none)
  const std::vector<double>& surf_w;   // m, at the wall
  const std::vector<double>& rho_top;  // m, the highest grain
  // Coarse centre and wall profiles per snapshot, bins of one diameter from z_o:
  // {sum_c, n_c, sum_w, n_w} per bin.
  const std::vector<std::vector<std::array<double, 4>>>& coarse;
  std::size_t k0, k1;
};

struct Ranges {
  double surf_c = 0, surf_w = 0, rho_top = 0, surface = 0;  // m
  PolarGrid grid;
  double prof_bin = 0;  // m
  int prof_bins = 0;
  double fit_lo = 0, fit_hi = 0;    // m, the power-law fits' rho range
  std::array<double, 2> upturn{};   // m, where the centre and wall profiles turn up (NaN: no)
  double mfi_lo = 0, mfi_hi = 0;    // m, Mass Flow Index rho range
  double mfi_cw = 0, mfi_ww = 0;    // m, its centre and wall region widths
  double bulk_lo = 0, bulk_hi = 0;  // m, the bulk region's rho range
  std::vector<std::string> warnings;
};

// Throws AnalysisError for an empty pile or inconsistent options.
Ranges find_ranges(const AnalyzeOptions& o, const HopperGeometry& H, const Regions& R,
                   const PileSeries& p);

}  // namespace hf::analysis
