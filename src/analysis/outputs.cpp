#include "analysis/outputs.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <numbers>

#include "analysis/csv.hpp"
#include "analysis/orifice_flux.hpp"

namespace hf::analysis {

namespace fs = std::filesystem;

std::string make_output_dir(const std::string& run_dir, const std::string& out_dir) {
  const std::string out = out_dir.empty() ? (fs::path(run_dir) / "analysis").string() : out_dir;
  std::error_code ec;
  fs::create_directories(out, ec);
  if (!fs::is_directory(out)) throw AnalysisError("cannot create output directory " + out);
  return out;
}

FieldStats write_field_csv(const std::string& path, const PolarGrid& grid,
                           const FieldAccumulator& field, int min_samples) {
  FieldStats st;
  CsvWriter w(path, {"i_rho", "i_phi", "rho_lo", "rho_hi", "rho", "phi_lo_deg", "phi_hi_deg",
                     "phi_deg", "samples", "samples_smoothed", "v", "v_err", "v_cell", "v_rho",
                     "v_phi", "v_theta", "mean_velocity_modulus", "valid"});
  const double deg = 180 / std::numbers::pi;
  for (int c = 0; c < grid.cells(); ++c) {
    const int i = grid.ir(c), j = grid.ip(c);
    const auto& own = field.own(c);
    const auto& sm = field.smoothed(c);
    const bool valid = own.count() >= min_samples;
    if (!valid) ++st.marked;
    const double v = valid ? sm.mean() : kNaN;
    if (valid) {
      st.v_min = std::isfinite(st.v_min) ? std::min(st.v_min, v) : v;
      st.v_max = std::isfinite(st.v_max) ? std::max(st.v_max, v) : v;
    }
    const double vr = valid ? field.mean_component(c, 0) : kNaN,
                 vp = valid ? field.mean_component(c, 1) : kNaN,
                 vt = valid ? field.mean_component(c, 2) : kNaN;
    w.row({double(i), double(j), grid.rho_lo + i * grid.drho, grid.rho_lo + (i + 1) * grid.drho,
           grid.rho_lo + (i + 0.5) * grid.drho, j * grid.dphi * deg, (j + 1) * grid.dphi * deg,
           (j + 0.5) * grid.dphi * deg, own.count(), sm.count(), v, valid ? sm.error() : kNaN,
           valid ? own.mean() : kNaN, vr, vp, vt,
           valid ? std::sqrt(vr * vr + vp * vp + vt * vt) : kNaN, valid ? 1.0 : 0.0});
  }
  w.commit();
  return st;
}

void write_profiles_csv(const std::string& path, const ProfileAccumulator& center,
                        const ProfileAccumulator& wall, const Profiles& pf, int bins, double fit_lo,
                        double fit_hi) {
  CsvWriter w(path, {"rho_lo", "rho_hi", "rho", "samples_c", "v_c", "v_c_err", "samples_w", "v_w",
                     "v_w_err", "lmf", "lmf_err", "n_local_c", "n_local_w", "in_fit_range", "fit_c",
                     "fit_w"});
  const PowerLawFit &fc = pf.fit_c, &fw = pf.fit_w;
  for (int i = 0; i < bins; ++i) {
    const double rho = pf.rho[i];
    const bool in_fit = rho >= fit_lo && rho <= fit_hi;
    w.row({center.rho_lo(i), center.rho_hi(i), rho, center.bin(i).count(), pf.v_c[i], pf.v_c_err[i],
           wall.bin(i).count(), pf.v_w[i], pf.v_w_err[i], pf.lmf[i], pf.lmf_err[i], pf.n_local_c[i],
           pf.n_local_w[i], in_fit ? 1.0 : 0.0, fc.ok ? fc.a * std::pow(rho, -fc.n) : kNaN,
           fw.ok ? fw.a * std::pow(rho, -fw.n) : kNaN});
  }
  w.commit();
}

void write_timeseries_csv(const std::string& path, const Pass1& p1, std::size_t k0, std::size_t k1,
                          const std::vector<double>& bulk_speed) {
  CsvWriter w(path, {"time", "steady", "in_hopper", "mean_speed", "orifice_speed", "orifice_flux",
                     "bulk_speed"});
  for (std::size_t k = 0; k < p1.t.size(); ++k) {
    const bool steady = k >= k0 && k < k1;
    const double fl = crossing_rate(p1.flux_count, p1.flux_dt, k);
    w.row({p1.t[k], steady ? 1.0 : 0.0, p1.n_hopper[k], p1.speed[k], p1.orifice_speed[k], fl,
           bulk_speed[k]});
  }
  w.commit();
}

void write_discharge_series_csv(const std::string& path, const DischargeRate& dr) {
  CsvWriter w(path, {"t_lo", "t_hi", "reinserted", "rate_grains_per_s", "in_hopper", "steady"});
  for (std::size_t j = 0; j < dr.t_lo.size(); ++j)
    w.row({dr.t_lo[j], dr.t_hi[j], dr.count[j], dr.rate_series[j], dr.in_hopper[j],
           dr.used[j] ? 1.0 : 0.0});
  w.commit();
}

}  // namespace hf::analysis
