// Analysis stage: the periodicity check (docs/analysis.md, stage 8). Each steady time series is
// put on a uniform grid, its power spectrum taken with FFTW (spectrum.hpp), and its significant
// peaks sorted into harmonics of the reinsertion frequency and other periodicities. Writes
// spectrum_<series>.csv into the output directory.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "analysis/discharge.hpp"
#include "analysis/orifice_flux.hpp"
#include "analysis/spectrum.hpp"
#include "analysis/time_series.hpp"

namespace hf::analysis {

// One time series of the steady window.
struct SeriesSpec {
  std::string name, description, units;
  std::vector<double> t, x;  // s, and the series in `units`
};

struct Periodicity {
  nlohmann::json spectra = nlohmann::json::object();  // per series (summary.json "spectra.series")
  nlohmann::json forcing_series = nlohmann::json::array();  // the reinsertion forcing, per series
  nlohmann::json other = nlohmann::json::array();           // peaks that are not its harmonics
  bool forcing_detected = false, forcing_resolvable = false;
  std::vector<std::string> peak_lines;  // for summary.txt
  std::vector<std::string> warnings;
};

// The steady window's series whose spectra are taken: the mean speeds of the orifice region
// (z_o <= z <= z_o + orifice_h) and of the bulk region (bulk_lo <= rho <= bulk_hi, m) per
// snapshot of [k0, k1), the orifice flux per interval and the reinsertion record's rate.
std::vector<SeriesSpec> periodicity_series(const Pass1& p1, std::size_t k0, std::size_t k1,
                                           const std::vector<double>& bulk_speed,
                                           const OrificeFlux& fx, const DischargeRate& dr,
                                           double orifice_h, double bulk_lo, double bulk_hi);

// f_reins: the reinsertion frequency (Hz; NaN: none). Throws AnalysisError when a CSV cannot be
// written.
Periodicity periodicity(const std::vector<SeriesSpec>& series, double f_reins,
                        const SpectrumOptions& so, const std::string& out_dir);

}  // namespace hf::analysis
