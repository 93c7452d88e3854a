#include "analysis/steady_window.hpp"

#include <algorithm>
#include <cmath>

#include "analysis/orifice_flux.hpp"
#include "analysis/run_input.hpp"
#include "analysis/stats.hpp"

namespace hf::analysis {

Indicator mser_indicator(const std::string& name, const std::vector<double>& t,
                         const std::vector<double>& x, double t_open) {
  Indicator ind;
  ind.series = name;
  std::vector<double> tt, xx;
  for (std::size_t i = 0; i < t.size(); ++i)
    if (t[i] > t_open && std::isfinite(x[i])) {
      tt.push_back(t[i]);
      xx.push_back(x[i]);
    }
  ind.samples = xx.size();
  if (xx.size() < 30) return ind;  // MSER on fewer points truncates on noise
  ind.used = true;
  const std::size_t batch = std::clamp<std::size_t>(xx.size() / 40, 1, 5);
  const Truncation tr = mser_truncation(xx, batch);
  ind.reached = tr.reached;
  ind.t_start = tt[std::min(tr.index, tt.size() - 1)];
  return ind;
}

SteadyWindow find_steady_window(const SteadySeries& s, const std::vector<DischargeEvent>& events,
                                double t_open, std::optional<double> user_t_start,
                                std::optional<double> user_t_end) {
  const std::size_t S = s.t.size();
  SteadyWindow w;
  w.indicators.push_back(mser_indicator("mean_speed", s.t, s.speed, t_open));
  std::vector<double> flux(S);
  for (std::size_t k = 0; k < S; ++k) flux[k] = crossing_rate(s.flux_count, s.flux_dt, k);
  w.indicators.push_back(mser_indicator("orifice_flux", s.t, flux, t_open));
  if (!events.empty()) {
    const DischargeRate all = discharge_rate(events, t_open, -1e300, 1e300);
    w.indicators.push_back(mser_indicator("reinsertion", all.t_hi, all.rate_series, t_open));
  }
  w.t_start = t_open;
  w.t_end = s.t.back();
  bool any_indicator = false;
  for (const Indicator& ind : w.indicators) {
    if (!ind.used) continue;
    any_indicator = true;
    if (std::isfinite(ind.t_start)) w.t_start = std::max(w.t_start, ind.t_start);
    if (!ind.reached) w.reached = false;
  }
  if (!any_indicator) {
    w.reached = false;
    // Too few samples to judge: keep the second half after opening.
    w.t_start = std::max(t_open, 0.5 * (std::max(t_open, s.t.front()) + s.t.back()));
  }
  if (user_t_start) {
    w.t_start = *user_t_start;
    w.source = "user";
  }
  if (user_t_end) {
    w.t_end = *user_t_end;
    w.source = "user";
  }
  if (!w.reached && w.source == "auto")
    w.warnings.push_back(
        "steady state not clearly reached (MSER truncation in the second half of a series); "
        "the second half is used - consider a longer run or --t-start");
  if (!(w.t_end > w.t_start)) throw AnalysisError("empty steady window: t_end <= t_start");
  if (w.t_start < t_open)
    w.warnings.push_back("the window starts at " + fmt(w.t_start) +
                         " s, before the orifice opens (" + fmt(t_open) + " s)");
  std::size_t k0 = S, k1 = 0;
  for (std::size_t k = 0; k < S; ++k)
    if (s.t[k] >= w.t_start - 1e-12 && s.t[k] <= w.t_end + 1e-12) {
      k0 = std::min(k0, k);
      k1 = std::max(k1, k + 1);
    }
  if (k0 >= k1 || k1 - k0 < 2)
    throw AnalysisError("the steady window [" + fmt(w.t_start) + ", " + fmt(w.t_end) +
                        "] s holds " + std::to_string(k0 < k1 ? k1 - k0 : 0) +
                        " snapshots; at least 2 are needed");
  w.k0 = k0;
  w.k1 = k1;
  return w;
}

}  // namespace hf::analysis
