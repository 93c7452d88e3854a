// Analysis stage: the outflow through the orifice plane from pass 1's crossing counts
// (docs/analysis.md, stage 7): its rate with an error over the steady window, the series the
// periodicity check takes, and the flow interruptions (clogs).
#pragma once

#include <cstddef>
#include <limits>
#include <vector>

namespace hf::analysis {

// Grains/s through the orifice plane in the interval before snapshot k (NaN for the first
// snapshot and for an interval of no length); count and dt as for orifice_flux().
inline double crossing_rate(const std::vector<double>& count, const std::vector<double>& dt,
                            std::size_t k) {
  return k > 0 && dt[k] > 0 ? count[k] / dt[k] : std::numeric_limits<double>::quiet_NaN();
}

struct OrificeFlux {
  double rate, rate_err;                 // grains/s (NaN: fewer than 2 intervals)
  std::vector<double> series_t, series;  // s, grains/s: intervals wholly inside the window
  int clogs = 0;                         // runs without a crossing of at least `clog_threshold`
  double clog_longest = 0, clog_total = 0, clog_threshold = 0;  // s
};

// t, count, dt: per snapshot, its time, the grains that crossed since the previous snapshot and
// that interval (dt <= 0: none). [k0, k1): the steady window's snapshots. A clog is a run of
// intervals without a crossing lasting at least max(clog_min_duration, 10 / rate).
OrificeFlux orifice_flux(const std::vector<double>& t, const std::vector<double>& count,
                         const std::vector<double>& dt, std::size_t k0, std::size_t k1,
                         double clog_min_duration);

}  // namespace hf::analysis
