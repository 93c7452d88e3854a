#include "analysis/orifice_flux.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace hf::analysis {

OrificeFlux orifice_flux(const std::vector<double>& t, const std::vector<double>& count,
                         const std::vector<double>& dt, std::size_t k0, std::size_t k1,
                         double clog_min_duration) {
  OrificeFlux f;
  f.rate = f.rate_err = std::numeric_limits<double>::quiet_NaN();
  // The rate: crossings over time, intervals wholly inside the window; its error from the
  // scatter of the intervals' counts about it.
  double cs = 0, ts = 0, ss = 0;
  std::vector<double> cc, tt;
  for (std::size_t k = k0 + 1; k < k1; ++k) {
    const double fl = crossing_rate(count, dt, k);
    if (!std::isfinite(fl)) continue;
    cc.push_back(count[k]);
    tt.push_back(dt[k]);
    cs += count[k];
    ts += dt[k];
    f.series_t.push_back(t[k]);
    f.series.push_back(fl);
  }
  if (ts > 0 && cc.size() >= 2) {
    f.rate = cs / ts;
    for (std::size_t j = 0; j < cc.size(); ++j) ss += std::pow(cc[j] - f.rate * tt[j], 2);
    const double m = double(cc.size());
    f.rate_err = std::sqrt(m / (m - 1) * ss) / ts;
  }
  // Flow interruptions.
  f.clog_threshold = clog_min_duration;
  if (std::isfinite(f.rate) && f.rate > 0)
    f.clog_threshold = std::max(clog_min_duration, 10.0 / f.rate);
  double run_len = 0;
  auto flush = [&] {
    if (run_len >= f.clog_threshold - 1e-12) {
      ++f.clogs;
      f.clog_longest = std::max(f.clog_longest, run_len);
      f.clog_total += run_len;
    }
    run_len = 0;
  };
  for (std::size_t k = k0 + 1; k < k1; ++k) {
    if (count[k] == 0)
      run_len += dt[k];
    else
      flush();
  }
  flush();
  return f;
}

}  // namespace hf::analysis
