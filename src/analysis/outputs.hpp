// Analysis stage: the CSV outputs (docs/analysis.md, "Outputs"): the velocity field, the
// profiles with their fits and I_LMF, the snapshot time series and the discharge series. Each
// is written durably (csv.hpp) and returns what summary.json reports about it.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "analysis/discharge.hpp"
#include "analysis/field.hpp"
#include "analysis/profiles.hpp"
#include "analysis/time_series.hpp"

namespace hf::analysis {

// The output directory: out_dir, or run_dir/analysis when empty; created. Throws AnalysisError.
std::string make_output_dir(const std::string& run_dir, const std::string& out_dir);

struct FieldStats {
  int marked = 0;  // cells with fewer than min_samples samples (v = NaN)
  double v_min = kNaN, v_max = kNaN;
};
// field.csv: one row per (rho, phi) cell.
FieldStats write_field_csv(const std::string& path, const PolarGrid& grid,
                           const FieldAccumulator& field, int min_samples);

// profiles.csv: one row per profile bin.
void write_profiles_csv(const std::string& path, const ProfileAccumulator& center,
                        const ProfileAccumulator& wall, const Profiles& pf, int bins, double fit_lo,
                        double fit_hi);

// timeseries.csv: one row per snapshot; steady = inside [k0, k1).
void write_timeseries_csv(const std::string& path, const Pass1& p1, std::size_t k0, std::size_t k1,
                          const std::vector<double>& bulk_speed);

// discharge_series.csv: one row per reinsertion interval.
void write_discharge_series_csv(const std::string& path, const DischargeRate& dr);

}  // namespace hf::analysis
