// Analysis stage: Ketterhagen et al.'s (2009) Mass Flow Index (docs/analysis.md, stage 7):
// I_MF = mean wall speed / mean centreline speed over large regions (the ranges stage's
// mfi_* ranges, binned in pass 2), with the blocked error of the ratio; funnel flow below 0.3.
#pragma once

#include <string>

#include "analysis/stats.hpp"

namespace hf::analysis {

struct MassFlowIndex {
  double value, error;                                // NaN when a region has no samples
  double v_center, v_center_err, v_wall, v_wall_err;  // the two means (m/s)
  double samples_center, samples_wall;
  std::string regime;  // "mass flow", "funnel flow" or "undetermined"
  static constexpr double kFunnelBelow = 0.3;
};

MassFlowIndex mass_flow_index(const RatioAccumulator& center, const RatioAccumulator& wall,
                              const RatioOfMeans& ratio);

}  // namespace hf::analysis
