#include "analysis/summary.hpp"

#include <cmath>
#include <filesystem>
#include <numbers>
#include <sstream>

#include "analysis/fit.hpp"
#include "analysis/stats.hpp"
#include "run/version.hpp"

namespace hf::analysis {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr double kDeg = 180 / std::numbers::pi;

json num(double v) {
  return std::isfinite(v) ? json(v) : json(nullptr);
}

json fit_json(const PowerLawFit& f) {
  json j;
  j["ok"] = f.ok;
  if (!f.ok) {
    j["message"] = f.message;
    j["points"] = f.points;
    return j;
  }
  j["n"] = f.n;
  j["n_err"] = f.n_err;
  j["n_err_fit"] = f.n_err_fit;
  j["n_err_unscaled"] = f.n_err_unscaled;
  j["n_err_jackknife"] = num(f.n_err_jackknife);
  j["jackknife_blocks"] = f.jackknife_blocks;
  j["a"] = f.a;
  j["a_err"] = f.a_err;
  j["chi2"] = f.chi2;
  j["chi2_red"] = f.chi2_red;
  j["points"] = f.points;
  j["rho_min_m"] = f.rho_min;
  j["rho_max_m"] = f.rho_max;
  j["sigma_from_incompressible"] = f.sigma_from_2;
  j["formatted"] = format_uncertainty(f.n, f.n_err);
  return j;
}

json hopper_json(const StageResults& s) {
  const HopperGeometry& H = s.hopper();
  json h;
  h["alpha_deg"] = H.alpha_deg;
  h["phi_wall_deg"] = s.regions.phi_w * kDeg;
  h["orifice_m"] = H.orifice_m;
  h["orifice_over_grain_radius"] = H.orifice_m / H.grain_radius_m;
  h["z_orifice_m"] = H.z_orifice_m;
  h["rho_orifice_axis_m"] = H.rho_orifice_axis();
  h["rho_orifice_wall_m"] = H.rho_orifice_wall();
  h["grain_radius_m"] = H.grain_radius_m;
  h["grain_diameter_m"] = H.grain_diameter();
  h["mean_grain_diameter_m"] = s.d_mean;
  h["grain_mass_kg"] = s.grain_mass;
  h["density_kg_m3"] = H.density_kg_m3;
  h["grains"] = s.pass1.grains_first;
  h["opening_time_s"] = H.opening_time_s;
  h["reinsertion_interval_s"] = H.reinsertion_interval_s;
  h["gravity_m_s2"] = s.run.gravity;
  return h;
}

json options_json(const StageResults& s) {
  const AnalyzeOptions& o = s.options;
  const Ranges& rg = s.ranges;
  json op;
  op["quantity"] = o.quantity;
  op["min_samples"] = o.min_samples;
  op["error_block_snapshots"] = o.error_block;
  op["jackknife_blocks"] = o.jackknife_blocks;
  op["center_width_m"] = s.regions.center_w;
  op["wall_width_m"] = s.regions.wall_w;
  op["profile_bin_m"] = rg.prof_bin;
  op["fit_rho_min_m"] = rg.fit_lo;
  op["fit_rho_max_m"] = rg.fit_hi;
  op["mfi_rho_min_m"] = rg.mfi_lo;
  op["mfi_rho_max_m"] = rg.mfi_hi;
  op["mfi_center_width_m"] = rg.mfi_cw;
  op["mfi_wall_width_m"] = rg.mfi_ww;
  op["orifice_region_height_m"] = s.regions.orifice_h;
  op["bulk_rho_min_m"] = rg.bulk_lo;
  op["bulk_rho_max_m"] = rg.bulk_hi;
  op["false_alarm_probability"] = o.false_alarm;
  op["clog_min_duration_s"] = o.clog_min_duration;
  return op;
}

json snapshots_json(const StageResults& s) {
  const std::vector<double>& t = s.pass1.t;
  json j;
  j["total"] = t.size();
  j["used"] = s.window.k1 - s.window.k0;
  j["first_time_s"] = t.front();
  j["last_time_s"] = t.back();
  std::vector<double> steps;
  for (std::size_t k = 1; k < t.size(); ++k) steps.push_back(t[k] - t[k - 1]);
  j["interval_s"] = median(steps);
  j["error_units"] = s.binned.units;
  return j;
}

json steady_json(const StageResults& s) {
  const SteadyWindow& w = s.window;
  json j;
  j["t_start_s"] = s.pass1.t[w.k0];
  j["t_end_s"] = s.pass1.t[w.k1 - 1];
  j["requested_t_start_s"] = w.t_start;
  j["requested_t_end_s"] = w.t_end;
  j["source"] = w.source;
  j["reached"] = w.reached;
  j["method"] = "MSER truncation (batch means) of each indicator after opening; latest wins";
  json ind = json::array();
  for (const Indicator& i : w.indicators)
    ind.push_back({{"series", i.series},
                   {"t_start_s", num(i.t_start)},
                   {"reached", i.reached},
                   {"samples", i.samples}});
  j["indicators"] = ind;
  return j;
}

json field_json(const StageResults& s) {
  const PolarGrid& grid = s.ranges.grid;
  return {{"csv", "field.csv"},
          {"rho_min_m", grid.rho_lo},
          {"rho_max_m", grid.rho_lo + grid.nr * grid.drho},
          {"rho_bins", grid.nr},
          {"rho_cell_m", grid.drho},
          {"phi_bins", grid.np},
          {"phi_cell_deg", grid.dphi * kDeg},
          {"phi_max_deg", s.regions.phi_w * kDeg},
          {"cells", grid.cells()},
          {"cells_marked", s.field.marked},
          {"min_samples", s.options.min_samples},
          {"v_min", num(s.field.v_min)},
          {"v_max", num(s.field.v_max)},
          {"smoothing", "3x3 block: cell and its neighbouring cells"}};
}

json mass_flow_index_json(const StageResults& s) {
  const MassFlowIndex& m = s.mfi;
  const Ranges& rg = s.ranges;
  return {{"definition",
           "Ketterhagen et al. (2009): mean wall speed / mean centreline speed over large regions"},
          {"value", num(m.value)},
          {"error", num(m.error)},
          {"v_wall", num(m.v_wall)},
          {"v_wall_err", num(m.v_wall_err)},
          {"v_center", num(m.v_center)},
          {"v_center_err", num(m.v_center_err)},
          {"samples_wall", m.samples_wall},
          {"samples_center", m.samples_center},
          {"regime", m.regime},
          {"funnel_flow_below", MassFlowIndex::kFunnelBelow},
          {"rho_min_m", rg.mfi_lo},
          {"rho_max_m", rg.mfi_hi},
          {"center_width_m", rg.mfi_cw},
          {"wall_width_m", rg.mfi_ww}};
}

json discharge_json(const StageResults& s) {
  const DischargeRate& dr = s.discharge;
  const OrificeFlux& fx = s.flux;
  const double m = s.grain_mass;
  json dj;
  dj["source"] = "discharge.csv";
  dj["ok"] = dr.ok;
  dj["intervals"] = dr.intervals;
  dj["grains"] = dr.grains;
  dj["t_from_s"] = dr.t_from;
  dj["t_to_s"] = dr.t_to;
  dj["rate_grains_per_s"] = dr.ok ? num(dr.rate) : json(nullptr);
  dj["rate_grains_per_s_err"] = dr.ok ? num(dr.rate_err) : json(nullptr);
  dj["rate_kg_per_s"] = dr.ok ? num(dr.rate * m) : json(nullptr);
  dj["rate_kg_per_s_err"] = dr.ok ? num(dr.rate_err * m) : json(nullptr);
  dj["mean_in_hopper"] = dr.ok ? num(dr.mean_in_hopper) : json(nullptr);
  dj["orifice_flux_grains_per_s"] = num(fx.rate);
  dj["orifice_flux_grains_per_s_err"] = num(fx.rate_err);
  dj["csv"] = s.has_discharge ? json("discharge_series.csv") : json(nullptr);
  dj["interruptions"] = {{"count", fx.clogs},
                         {"longest_s", fx.clog_longest},
                         {"total_s", fx.clog_total},
                         {"min_duration_s", fx.clog_threshold},
                         {"definition",
                          "stretches without any grain crossing the orifice "
                          "plane lasting >= max(clog_min_duration, 10 / rate)"}};
  return dj;
}

json beverloo_json(const StageResults& s) {
  const BeverlooOptions& o = s.options.beverloo;
  const BeverlooPrediction& bev = s.beverloo;
  const DischargeRate& dr = s.discharge;
  json b;
  b["formula"] = "W = C rho_b sqrt(g) (D - k d)^(5/2) * F";
  b["C"] = o.C;
  b["k"] = o.k;
  b["k_range"] = {o.k_lo, o.k_hi};
  b["packing_fraction"] = o.packing;
  b["bulk_density_kg_m3"] = bev.bulk_density;
  b["D_m"] = bev.D;
  b["d_m"] = bev.d;
  b["flat_bottom_kg_per_s"] = bev.flat_kg_s;
  b["hopper_correction"] = o.hopper_correction ? "rose-tanaka" : "none";
  b["stagnant_angle_deg"] = o.stagnant_angle_deg;
  b["factor"] = bev.factor;
  b["kg_per_s"] = bev.kg_s;
  b["kg_per_s_range"] = {bev.kg_s_lo, bev.kg_s_hi};
  b["grains_per_s"] = bev.grains_s;
  b["grains_per_s_range"] = {bev.grains_s_lo, bev.grains_s_hi};
  b["measured_over_predicted"] =
      (dr.ok && bev.grains_s > 0) ? num(dr.rate / bev.grains_s) : json(nullptr);
  return b;
}

}  // namespace

json summary_json(const StageResults& s) {
  const Ranges& rg = s.ranges;
  const Profiles& pf = s.profiles;
  const Periodicity& per = s.periodicity;
  json J;
  J["format"] = "hopperflow-analysis-1";
  J["hopperflow_version"] = hf::version();
  J["hopperflow_build"] = hf::build_id();
  J["run_dir"] = fs::absolute(s.options.dir).string();
  J["output_dir"] = fs::absolute(s.out_dir).string();
  J["hopper"] = hopper_json(s);
  J["options"] = options_json(s);
  J["snapshots"] = snapshots_json(s);
  J["steady_state"] = steady_json(s);
  J["free_surface"] = {{"rho_upturn_center_m", num(rg.upturn[0])},
                       {"rho_upturn_wall_m", num(rg.upturn[1])},
                       {"rho_center_m", num(rg.surf_c)},
                       {"rho_wall_m", num(rg.surf_w)},
                       {"rho_top_m", num(rg.rho_top)},
                       {"method",
                        "median over steady snapshots of the 95th percentile of rho in "
                        "the centre / wall region; rho_top: max of the 99.5th "
                        "percentile over all grains; rho_upturn: one bin below the "
                        "minimum of the centre / wall profile where it rises again by > 10% "
                        "further up (null: no upturn)"}};
  J["field"] = field_json(s);
  J["profiles"] = {{"csv", "profiles.csv"},
                   {"bin_m", rg.prof_bin},
                   {"bins", rg.prof_bins},
                   {"center_width_m", s.regions.center_w},
                   {"wall_width_m", s.regions.wall_w}};
  J["fits"] = {{"model", "v = a rho^-n, weighted least squares of ln v on ln rho"},
               {"rho_min_m", rg.fit_lo},
               {"rho_max_m", rg.fit_hi},
               {"incompressible_n", 2.0},
               {"center", fit_json(pf.fit_c)},
               {"wall", fit_json(pf.fit_w)}};
  J["local_mass_flow_index"] = {
      {"over", "profile bins in the fit range"},
      {"min", num(pf.lmf_min)},
      {"rho_at_min_m", num(pf.lmf_rho_min)},
      {"max", num(pf.lmf_max)},
      {"rho_at_max_m", num(pf.lmf_rho_max)},
      {"mean", pf.lmf_bins ? num(pf.lmf_sum / pf.lmf_bins) : json(nullptr)},
      {"bins", pf.lmf_bins}};
  J["mass_flow_index"] = mass_flow_index_json(s);
  J["discharge"] = discharge_json(s);
  J["beverloo"] = beverloo_json(s);
  J["spectra"] = {{"method",
                   "linear detrend, Hann window, one-sided PSD; peaks: local maxima with P/S above "
                   "-ln(1-(1-F)^(1/M)), S = running median / ln 2"},
                  {"false_alarm_probability", s.options.false_alarm},
                  {"series", per.spectra},
                  {"reinsertion_forcing",
                   {{"frequency_hz", num(s.f_reinsertion)},
                    {"resolvable", per.forcing_resolvable},
                    {"detected", per.forcing_detected},
                    {"series", per.forcing_series}}},
                  {"other_periodicities", per.other}};
  J["warnings"] = s.warnings;
  return J;
}

namespace {

void fit_line(std::ostream& T, const char* name, const PowerLawFit& f) {
  T << "    " << name << " = ";
  if (!f.ok) {
    T << "no fit (" << f.message << ")\n";
    return;
  }
  T << format_uncertainty(f.n, f.n_err) << "  (" << f.points << " points, chi2/dof "
    << fmt(f.chi2_red, 3) << ", " << fmt(f.sigma_from_2, 3) << " sigma from 2; error: fit "
    << fmt(f.n_err_fit, 2);
  if (f.jackknife_blocks > 0)
    T << ", jackknife over " << f.jackknife_blocks << " blocks " << fmt(f.n_err_jackknife, 2);
  T << ")\n";
}

// The hopper, the steady window, the field and the fits.
void flow_text(std::ostream& T, const StageResults& s) {
  const HopperGeometry& H = s.hopper();
  const SteadyWindow& w = s.window;
  const std::vector<double>& t = s.pass1.t;
  const PolarGrid& grid = s.ranges.grid;
  const Profiles& pf = s.profiles;
  T << "hopperflow analyze " << s.options.dir << "\n";
  T << "  hopper: alpha = " << fmt(H.alpha_deg)
    << " deg (wall at phi = " << fmt(s.regions.phi_w * kDeg) << " deg), D = " << fmt(H.orifice_m)
    << " m = " << fmt(H.orifice_m / H.grain_radius_m) << " R, d = " << fmt(H.grain_diameter())
    << " m (mean " << fmt(s.d_mean) << " m), " << s.pass1.grains_first << " grains\n";
  T << "  steady state: t = " << fmt(t[w.k0]) << " .. " << fmt(t[w.k1 - 1]) << " s (" << w.source;
  if (w.source == "auto") {
    for (const Indicator& i : w.indicators)
      T << ", " << i.series << " "
        << (i.used ? fmt(i.t_start) + " s" : "n/a (" + std::to_string(i.samples) + " samples)");
  }
  T << "), " << w.k1 - w.k0 << " of " << t.size() << " snapshots\n";
  T << "  velocity field: " << grid.nr << " x " << grid.np << " cells (rho x phi), "
    << s.field.marked << " marked (< " << s.options.min_samples << " samples)\n";
  T << "  power-law fits v = a rho^-n over rho = " << fmt(s.ranges.fit_lo) << " .. "
    << fmt(s.ranges.fit_hi) << " m (incompressible: n = 2):\n";
  fit_line(T, "n_c", pf.fit_c);
  fit_line(T, "n_w", pf.fit_w);
  if (pf.lmf_bins > 0)
    T << "  I_LMF(rho) over the fit range: " << fmt(pf.lmf_min, 3) << " (rho "
      << fmt(pf.lmf_rho_min, 3) << " m) .. " << fmt(pf.lmf_max, 3) << " (rho "
      << fmt(pf.lmf_rho_max, 3) << " m), mean " << fmt(pf.lmf_sum / pf.lmf_bins, 3) << "\n";
  else
    T << "  I_LMF: no valid bins in the fit range\n";
}

// The Mass Flow Index, the discharge and Beverloo.
void discharge_text(std::ostream& T, const StageResults& s) {
  const DischargeRate& dr = s.discharge;
  const BeverlooOptions& bo = s.options.beverloo;
  const BeverlooPrediction& bev = s.beverloo;
  const double m = s.grain_mass;
  T << "  I_MF (Ketterhagen, rho " << fmt(s.ranges.mfi_lo, 3) << " .. " << fmt(s.ranges.mfi_hi, 3)
    << " m) = " << format_uncertainty(s.mfi.value, s.mfi.error) << " -> " << s.mfi.regime
    << " (funnel flow below 0.3)\n";
  if (dr.ok)
    T << "  discharge: " << format_uncertainty(dr.rate, dr.rate_err)
      << " grains/s = " << format_uncertainty(dr.rate * m, dr.rate_err * m) << " kg/s ("
      << dr.intervals << " reinsertion intervals)\n";
  else
    T << "  discharge: no rate (no usable reinsertion record)\n";
  if (std::isfinite(s.flux.rate))
    T << "    orifice-plane crossings: " << format_uncertainty(s.flux.rate, s.flux.rate_err)
      << " grains/s\n";
  T << "  Beverloo (C = " << fmt(bo.C) << ", k = " << fmt(bo.k) << ", packing " << fmt(bo.packing)
    << ", F = " << fmt(bev.factor, 3) << " "
    << (bo.hopper_correction ? "Rose-Tanaka" : "no hopper correction") << "): " << fmt(bev.grains_s)
    << " grains/s = " << fmt(bev.kg_s) << " kg/s (k " << fmt(bo.k_lo) << ".." << fmt(bo.k_hi)
    << ": " << fmt(bev.grains_s_lo) << " .. " << fmt(bev.grains_s_hi) << " grains/s)";
  if (dr.ok && bev.grains_s > 0) T << "; measured / predicted = " << fmt(dr.rate / bev.grains_s, 3);
  T << "\n";
}

// The spectra, the flow interruptions and the warnings.
void periodicity_text(std::ostream& T, const StageResults& s) {
  const Periodicity& per = s.periodicity;
  const OrificeFlux& fx = s.flux;
  T << "  spectra (false-alarm probability " << fmt(s.options.false_alarm) << "):\n";
  for (const auto& l : per.peak_lines) T << l << "\n";
  T << "    reinsertion forcing " << fmt(s.f_reinsertion) << " Hz: "
    << (per.forcing_detected ? "detected"
                             : (per.forcing_resolvable ? "not detected" : "not resolvable"))
    << "; other periodicities: ";
  if (per.other.empty())
    T << "none";
  else
    for (std::size_t q = 0; q < per.other.size(); ++q)
      T << (q ? ", " : "") << per.other[q]["series"].get<std::string>() << " "
        << fmt(per.other[q]["frequency_hz"].get<double>(), 3) << " Hz";
  T << "\n";
  T << "  flow interruptions (>= " << fmt(fx.clog_threshold, 3)
    << " s without outflow): " << fx.clogs;
  if (fx.clogs) T << " (longest " << fmt(fx.clog_longest, 3) << " s)";
  T << "\n";
  for (const auto& w : s.warnings) T << "  warning: " << w << "\n";
}

}  // namespace

std::string summary_text(const StageResults& s) {
  std::ostringstream T;
  flow_text(T, s);
  discharge_text(T, s);
  periodicity_text(T, s);
  return T.str();
}

std::string outputs_text(const StageResults& s, const std::vector<std::string>& figures,
                         const std::string& plot_status, const std::string& plot_message) {
  std::ostringstream T;
  T << "  outputs: " << fs::absolute(s.out_dir).string()
    << "/ (summary.json, field.csv, profiles.csv, "
    << "timeseries.csv, spectrum_*.csv" << (s.has_discharge ? ", discharge_series.csv" : "")
    << ")\n";
  if (plot_status == "ok") {
    T << "  figures:\n";
    for (const auto& fpath : figures) T << "    " << fpath << "\n";
  } else if (plot_status == "unavailable") {
    T << "  figures: none (" << plot_message << ")\n";
  } else {
    T << "  figures: none (--no-plots)\n";
  }
  return T.str();
}

}  // namespace hf::analysis
