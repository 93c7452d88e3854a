#include "analysis/mass_flow_index.hpp"

#include <cmath>

namespace hf::analysis {

MassFlowIndex mass_flow_index(const RatioAccumulator& center, const RatioAccumulator& wall,
                              const RatioOfMeans& ratio) {
  MassFlowIndex m;
  m.v_center = center.mean();
  m.v_wall = wall.mean();
  m.v_center_err = center.error();
  m.v_wall_err = wall.error();
  m.samples_center = center.count();
  m.samples_wall = wall.count();
  m.value = (center.count() > 0 && wall.count() > 0) ? m.v_wall / m.v_center : kNaN;
  m.error = ratio.error();
  m.regime = std::isfinite(m.value)
                 ? (m.value < MassFlowIndex::kFunnelBelow ? "funnel flow" : "mass flow")
                 : "undetermined";
  return m;
}

}  // namespace hf::analysis
