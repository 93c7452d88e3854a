#include "analysis/periodicity.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <sstream>

#include "analysis/csv.hpp"
#include "analysis/stats.hpp"

namespace hf::analysis {

using nlohmann::json;

namespace {

// Resamples (t, x) onto a uniform grid of step dt when the sampling is irregular.
std::vector<double> uniform_series(const std::vector<double>& t, const std::vector<double>& x,
                                   double& dt, bool& resampled) {
  resampled = false;
  std::vector<double> out;
  if (t.size() < 2) return x;
  std::vector<double> steps;
  for (std::size_t i = 1; i < t.size(); ++i) steps.push_back(t[i] - t[i - 1]);
  dt = median(steps);
  bool regular = true;
  for (double s : steps)
    if (std::fabs(s - dt) > 1e-3 * dt) regular = false;
  // Fill missing values by linear interpolation between finite neighbours.
  std::vector<double> tf, xf;
  for (std::size_t i = 0; i < t.size(); ++i)
    if (std::isfinite(x[i])) {
      tf.push_back(t[i]);
      xf.push_back(x[i]);
    }
  if (tf.size() < 2) return {};
  auto interp = [&](double tq) {
    auto it = std::lower_bound(tf.begin(), tf.end(), tq);
    if (it == tf.begin()) return xf.front();
    if (it == tf.end()) return xf.back();
    const std::size_t j = it - tf.begin();
    const double f = (tq - tf[j - 1]) / (tf[j] - tf[j - 1]);
    return xf[j - 1] * (1 - f) + xf[j] * f;
  };
  if (regular) {
    for (std::size_t i = 0; i < t.size(); ++i)
      out.push_back(std::isfinite(x[i]) ? x[i] : interp(t[i]));
    resampled = tf.size() != t.size();
    return out;
  }
  resampled = true;
  const std::size_t n = static_cast<std::size_t>(std::floor((t.back() - t.front()) / dt)) + 1;
  for (std::size_t i = 0; i < n; ++i) out.push_back(interp(t.front() + double(i) * dt));
  return out;
}

// The harmonic of the reinsertion frequency that a peak at f (Hz) is (0: none).
int reinsertion_harmonic(double f, double f_reins, double df) {
  if (!std::isfinite(f_reins)) return 0;
  const int h = static_cast<int>(std::lround(f / f_reins));
  return h >= 1 && std::fabs(f - h * f_reins) <= std::max(2 * df, 0.03 * h * f_reins) ? h : 0;
}

// summary.txt's line for a series: its strongest peaks.
std::string peak_line(const SeriesSpec& sp, const Spectrum& spec, bool resolvable, double f_reins) {
  std::ostringstream line;
  line << "    " << sp.name << ": ";
  if (spec.peaks.empty())
    line << "no significant peak";
  else {
    for (std::size_t q = 0; q < spec.peaks.size() && q < 4; ++q)
      line << (q ? ", " : "") << fmt(spec.peaks[q].frequency_hz, 3) << " Hz (x"
           << fmt(spec.peaks[q].ratio, 3) << ", ampl " << fmt(spec.peaks[q].amplitude, 3) << " "
           << sp.units << ")";
    if (spec.peaks.size() > 4) line << ", ... (" << spec.peaks.size() << " peaks)";
  }
  if (!resolvable && std::isfinite(f_reins))
    line << "  [Nyquist " << fmt(spec.nyquist, 3) << " Hz: reinsertion frequency not resolvable]";
  return line.str();
}

// One series: its spectrum (spectrum_NAME.csv), its peaks, the reinsertion harmonics among them
// and the other periodicities, added to r.
void series_periodicity(const SeriesSpec& sp, double f_reins, const SpectrumOptions& so,
                        const std::string& out_dir, Periodicity& r) {
  double dt = 0;
  bool resampled = false;
  const std::vector<double> x = uniform_series(sp.t, sp.x, dt, resampled);
  const Spectrum spec = power_spectrum(x, dt, so);
  json sj;
  sj["description"] = sp.description;
  sj["units"] = sp.units;
  sj["samples"] = spec.n;
  if (!spec.message.empty()) {
    sj["message"] = spec.message;
    r.spectra[sp.name] = sj;
    r.forcing_series.push_back({{"series", sp.name},
                                {"resolvable", false},
                                {"detected", false},
                                {"harmonics_detected", json::array()},
                                {"message", spec.message}});
    r.peak_lines.push_back("    " + sp.name + ": " + spec.message);
    return;
  }
  if (resampled) r.warnings.push_back(sp.name + ": irregular or missing samples were interpolated");
  const std::string csv = "spectrum_" + sp.name + ".csv";
  CsvWriter w((std::filesystem::path(out_dir) / csv).string(),
              {"frequency_hz", "psd", "background", "threshold"});
  for (std::size_t k = 0; k < spec.frequency.size(); ++k)
    w.row({spec.frequency[k], spec.psd[k], spec.background[k], spec.threshold[k]});
  w.commit();
  sj["csv"] = csv;
  sj["dt_s"] = spec.dt;
  sj["resolution_hz"] = spec.df;
  sj["nyquist_hz"] = spec.nyquist;
  sj["tested_bins"] = spec.tested_bins;
  sj["threshold_ratio"] = spec.threshold_ratio;
  json peaks = json::array();
  const bool resolvable = std::isfinite(f_reins) && f_reins < spec.nyquist - spec.df;
  r.forcing_resolvable = r.forcing_resolvable || resolvable;
  std::vector<int> harmonics;
  for (const SpectralPeak& pk : spec.peaks) {
    json pj;
    pj["frequency_hz"] = pk.frequency_hz;
    pj["psd"] = pk.psd;
    pj["background"] = pk.background;
    pj["ratio"] = pk.ratio;
    pj["amplitude"] = pk.amplitude;
    pj["false_alarm_probability"] = pk.false_alarm_probability;
    const int harmonic = reinsertion_harmonic(pk.frequency_hz, f_reins, spec.df);
    pj["reinsertion_harmonic"] = harmonic;
    if (harmonic > 0) {
      harmonics.push_back(harmonic);
    } else {
      json oj = pj;
      oj["series"] = sp.name;
      r.other.push_back(oj);
    }
    peaks.push_back(pj);
  }
  sj["peaks"] = peaks;
  r.spectra[sp.name] = sj;
  std::sort(harmonics.begin(), harmonics.end());
  harmonics.erase(std::unique(harmonics.begin(), harmonics.end()), harmonics.end());
  const bool det =
      resolvable && std::find(harmonics.begin(), harmonics.end(), 1) != harmonics.end();
  r.forcing_detected = r.forcing_detected || det;
  json fj;
  fj["series"] = sp.name;
  fj["resolvable"] = resolvable;
  fj["detected"] = det;
  fj["harmonics_detected"] = harmonics;
  r.forcing_series.push_back(fj);
  r.peak_lines.push_back(peak_line(sp, spec, resolvable, f_reins));
}

}  // namespace

Periodicity periodicity(const std::vector<SeriesSpec>& series, double f_reins,
                        const SpectrumOptions& so, const std::string& out_dir) {
  Periodicity r;
  for (const SeriesSpec& sp : series) series_periodicity(sp, f_reins, so, out_dir, r);
  return r;
}

std::vector<SeriesSpec> periodicity_series(const Pass1& p1, std::size_t k0, std::size_t k1,
                                           const std::vector<double>& bulk_speed,
                                           const OrificeFlux& fx, const DischargeRate& dr,
                                           double orifice_h, double bulk_lo, double bulk_hi) {
  SeriesSpec a{"orifice_speed",
               "mean speed of grains with z_o <= z <= z_o + " + fmt(orifice_h) + " m",
               "m/s",
               {},
               {}};
  SeriesSpec b{"bulk_speed",
               "mean speed of grains with " + fmt(bulk_lo) + " <= rho <= " + fmt(bulk_hi) + " m",
               "m/s",
               {},
               {}};
  for (std::size_t k = k0; k < k1; ++k) {
    a.t.push_back(p1.t[k]);
    a.x.push_back(p1.orifice_speed[k]);
    b.t.push_back(p1.t[k]);
    b.x.push_back(bulk_speed[k]);
  }
  SeriesSpec f{"orifice_flux", "grains crossing the orifice plane per snapshot interval",
               "grains/s", fx.series_t, fx.series};
  SeriesSpec r{
      "reinsertion", "reinsertion record (grains/s per reinsertion interval)", "grains/s", {}, {}};
  for (std::size_t j = 0; j < dr.t_hi.size(); ++j)
    if (dr.used[j]) {
      r.t.push_back(dr.t_hi[j]);
      r.x.push_back(dr.rate_series[j]);
    }
  return {a, b, f, r};
}

}  // namespace hf::analysis
