// Analysis stage: the steady window of a hopper discharge (docs/analysis.md, stage 3).
//
// Each indicator series (mean speed of the grains in the hopper, flux through the orifice, the
// reinsertion record's rate) is truncated after the opening by MSER (stats.hpp); the window
// starts at the latest truncation point and ends at the last snapshot, unless the user gives
// either end.
#pragma once

#include <cstddef>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "analysis/discharge.hpp"

namespace hf::analysis {

// One indicator's verdict.
struct Indicator {
  std::string series;
  double t_start = std::numeric_limits<double>::quiet_NaN();  // s; NaN when not used
  bool reached = false;
  bool used = false;  // series long enough (>= 30 samples after opening) to decide
  std::size_t samples = 0;
};

// MSER truncation of the samples of (t, x) after t_open (non-finite samples skipped).
Indicator mser_indicator(const std::string& name, const std::vector<double>& t,
                         const std::vector<double>& x, double t_open);

// The per-snapshot series the window is found from (pass 1 of the analysis).
struct SteadySeries {
  const std::vector<double>& t;           // s, snapshot times, increasing
  const std::vector<double>& speed;       // m/s, mean speed of the grains in the hopper
  const std::vector<double>& flux_count;  // grains crossing the orifice since the last snapshot
  const std::vector<double>& flux_dt;     // s, the interval they crossed in (0: none)
};

struct SteadyWindow {
  double t_start = 0, t_end = 0;  // s, the requested window
  std::size_t k0 = 0, k1 = 0;     // the snapshots [k0, k1) inside it (at least 2)
  bool reached = true;            // every used indicator found a steady state
  std::string source = "auto";    // "auto", or "user" when either end was given
  std::vector<Indicator> indicators;
  std::vector<std::string> warnings;
};

// Throws AnalysisError when the window holds fewer than 2 snapshots or is empty.
SteadyWindow find_steady_window(const SteadySeries& s, const std::vector<DischargeEvent>& events,
                                double t_open, std::optional<double> user_t_start,
                                std::optional<double> user_t_end);

}  // namespace hf::analysis
