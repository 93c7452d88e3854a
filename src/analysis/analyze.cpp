#include "analysis/analyze.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <numbers>
#include <numeric>
#include <sstream>

#include "analysis/binning.hpp"
#include "analysis/csv.hpp"
#include "analysis/field.hpp"
#include "analysis/fit.hpp"
#include "analysis/orifice_flux.hpp"
#include "analysis/periodicity.hpp"
#include "analysis/profiles.hpp"
#include "analysis/ranges.hpp"
#include "analysis/spectrum.hpp"
#include "analysis/stats.hpp"
#include "analysis/steady_window.hpp"
#include "analysis/time_series.hpp"
#include "check.hpp"
#include "snapshot_io.hpp"

namespace hf {
const char* version();
}

namespace hf::analysis {

namespace fs = std::filesystem;
using nlohmann::json;

Length parse_length(const std::string& s0) {
  std::string s = s0;
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.pop_back();
  Length l;
  if (!s.empty() && (s.back() == 'd')) {
    l.diameters = true;
    s.pop_back();
  } else if (s.size() > 1 && s.back() == 'm') {
    s.pop_back();
  }
  try {
    std::size_t used = 0;
    l.value = std::stod(s, &used);
    if (used != s.size()) throw std::invalid_argument("trailing characters");
  } catch (const std::exception&) {
    throw AnalysisError("cannot read the length \"" + s0 +
                        "\" (metres, e.g. 0.01, or grain diameters, e.g. 1.5d)");
  }
  if (!std::isfinite(l.value)) throw AnalysisError("length \"" + s0 + "\" is not finite");
  return l;
}

std::string to_string(const Length& l) {
  if (!l.set()) return "auto";
  return fmt(l.value, 6) + (l.diameters ? "d" : " m");
}

namespace {

json num(double v) {
  return std::isfinite(v) ? json(v) : json(nullptr);
}

// --------------------------------------------------------------------------------------------
// Pass 1: time series over all snapshots.

template <class F>
void for_each_snapshot(const std::vector<std::string>& files, std::size_t k0, std::size_t k1,
                       F&& f) {
  for (std::size_t k = k0; k < k1; ++k) {
    Snapshot s = read_snapshot(files[k]);
    f(k, s);
  }
}

// --------------------------------------------------------------------------------------------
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
  j["n_err_unscaled"] = f.n_err_unscaled;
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

}  // namespace

// ============================================================================================
AnalysisResult analyze(const AnalyzeOptions& o) {
  AnalysisResult res;
  const RunInfo run = read_run_info(o.dir);
  if (!run.hopper)
    throw AnalysisError(
        "the analysis needs a hopper run: " + (fs::path(o.dir) / "run.json").string() +
        " has no \"hopper\" object (this run is not a conical-hopper discharge)");
  const HopperGeometry& H = *run.hopper;
  const std::vector<std::string> files = list_snapshots(o.dir);
  if (files.size() < 3)
    throw AnalysisError("run " + o.dir + " has " + std::to_string(files.size()) +
                        " snapshots in snapshots/; the analysis needs at least 3");
  if (o.quantity != "speed" && o.quantity != "radial" && o.quantity != "velocity")
    throw AnalysisError("quantity must be \"speed\", \"radial\" or \"velocity\", not \"" +
                        o.quantity + "\"");
  if (o.min_samples < 1) throw AnalysisError("--min-samples must be at least 1");
  if (o.error_block < 1) throw AnalysisError("--error-block must be at least 1");

  std::vector<std::string> warnings;
  const double d_nominal = H.grain_diameter();
  Regions R;
  R.z_o = H.z_orifice_m;
  R.phi_w = H.phi_wall();
  R.d = d_nominal;
  R.center_w = o.center_width.metres(d_nominal);
  R.wall_w = o.wall_width.metres(d_nominal);
  R.orifice_h = o.orifice_region_height.metres(d_nominal);
  R.phi_slack = 0.05;  // rad; centres beyond the wall only by overlap
  if (!(R.center_w > 0 && R.wall_w > 0 && R.orifice_h > 0))
    throw AnalysisError("region widths must be positive");

  // ---- pass 1 ---------------------------------------------------------------------------
  const SnapshotSource files_source = [&](std::size_t a, std::size_t b, const auto& visit) {
    try {
      for_each_snapshot(files, a, b, visit);
    } catch (const IoError& e) {
      throw AnalysisError(e.what());
    }
  };
  const Pass1 p1 = first_pass(files_source, files.size(), R);
  const double grain_mass = p1.grain_mass * H.density_kg_m3;
  // Lengths given in grain diameters, and the geometric defaults, use the nominal diameter
  // 2 R of run.json; Beverloo's d is the mean diameter of the grains.
  const double d = d_nominal;
  const double d_mean = p1.mean_diameter > 0 ? p1.mean_diameter : d_nominal;
  const std::size_t S = p1.t.size();

  // ---- discharge record -----------------------------------------------------------------
  const std::string discharge_path = (fs::path(o.dir) / "discharge.csv").string();
  verify_record(o.dir, "discharge.csv");  // the rows the checkpoint covers are the run's
  const std::vector<DischargeEvent> events = read_discharge_csv(discharge_path);
  if (events.empty()) warnings.push_back("no discharge.csv (or no events): no discharge rate");

  // ---- steady window --------------------------------------------------------------------
  const double t_open = H.opening_time_s;
  const SteadyWindow win = find_steady_window({p1.t, p1.speed, p1.flux_count, p1.flux_dt}, events,
                                              t_open, o.t_start, o.t_end);
  warnings.insert(warnings.end(), win.warnings.begin(), win.warnings.end());
  const std::size_t k0 = win.k0, k1 = win.k1;
  const double t_start = win.t_start, t_end = win.t_end;
  const std::vector<Indicator>& indicators = win.indicators;
  const bool steady_reached = win.reached;
  const std::string& steady_source = win.source;
  const std::size_t used = k1 - k0;

  // ---- free surface, grid, ranges --------------------------------------------------------
  Ranges rg = find_ranges(o, H, R, {p1.surf_c, p1.surf_w, p1.rho_top, p1.coarse, k0, k1});
  warnings.insert(warnings.end(), rg.warnings.begin(), rg.warnings.end());
  const PolarGrid& grid = rg.grid;
  const double surf_c = rg.surf_c, surf_w = rg.surf_w, rho_top = rg.rho_top;
  const double prof_bin = rg.prof_bin;
  const int prof_bins = rg.prof_bins;
  const double fit_lo = rg.fit_lo, fit_hi = rg.fit_hi;
  const std::array<double, 2>& upturn = rg.upturn;
  const double mfi_lo = rg.mfi_lo, mfi_hi = rg.mfi_hi, mfi_cw = rg.mfi_cw, mfi_ww = rg.mfi_ww;
  const double bulk_lo = rg.bulk_lo, bulk_hi = rg.bulk_hi;

  // ---- pass 2: steady snapshots ---------------------------------------------------------
  Binned bn = bin_steady(files_source, k0, k1, S, R, rg, o.quantity, o.error_block);
  warnings.insert(warnings.end(), bn.warnings.begin(), bn.warnings.end());
  const FieldAccumulator& field = bn.field;
  const ProfileAccumulator &prof_c = bn.prof_c, &prof_w = bn.prof_w;
  const RatioAccumulator &mfi_c = bn.mfi_c, &mfi_w = bn.mfi_w;
  const RatioOfMeans& mfi_ratio = bn.mfi_ratio;
  const std::vector<RatioOfMeans>& lmf_ratio = bn.lmf_ratio;
  const std::vector<double>& bulk_speed = bn.bulk_speed;
  const long units = bn.units;

  // ---- outputs ----------------------------------------------------------------------------
  const std::string out = o.out_dir.empty() ? (fs::path(o.dir) / "analysis").string() : o.out_dir;
  std::error_code ec;
  fs::create_directories(out, ec);
  if (!fs::is_directory(out)) throw AnalysisError("cannot create output directory " + out);
  auto P = [&](const std::string& name) { return (fs::path(out) / name).string(); };

  // Field CSV.
  int marked = 0;
  double vmin = kNaN, vmax = kNaN;
  {
    CsvWriter w(P("field.csv"),
                {"i_rho", "i_phi", "rho_lo", "rho_hi", "rho", "phi_lo_deg", "phi_hi_deg", "phi_deg",
                 "samples", "samples_smoothed", "v", "v_err", "v_cell", "v_rho", "v_phi", "v_theta",
                 "mean_velocity_modulus", "valid"});
    const double deg = 180 / std::numbers::pi;
    for (int c = 0; c < grid.cells(); ++c) {
      const int i = grid.ir(c), j = grid.ip(c);
      const auto& own = field.own(c);
      const auto& sm = field.smoothed(c);
      const bool valid = own.count() >= o.min_samples;
      if (!valid) ++marked;
      const double v = valid ? sm.mean() : kNaN;
      if (valid) {
        vmin = std::isfinite(vmin) ? std::min(vmin, v) : v;
        vmax = std::isfinite(vmax) ? std::max(vmax, v) : v;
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
  }

  // Profiles and I_LMF.
  const Profiles pf = build_profiles(prof_c, prof_w, lmf_ratio, o.min_samples, fit_lo, fit_hi);
  const std::vector<double>&pr = pf.rho, &vc = pf.v_c, &ec_ = pf.v_c_err, &vw = pf.v_w,
        &ew = pf.v_w_err, &lmf = pf.lmf, &elmf = pf.lmf_err;
  const std::vector<double>&nloc_c = pf.n_local_c, &nloc_w = pf.n_local_w;
  const PowerLawFit &fit_c = pf.fit_c, &fit_w = pf.fit_w;
  const double lmf_min = pf.lmf_min, lmf_max = pf.lmf_max, lmf_sum = pf.lmf_sum,
               lmf_rho_min = pf.lmf_rho_min, lmf_rho_max = pf.lmf_rho_max;
  const int lmf_n = pf.lmf_bins;
  {
    CsvWriter w(P("profiles.csv"), {"rho_lo", "rho_hi", "rho", "samples_c", "v_c", "v_c_err",
                                    "samples_w", "v_w", "v_w_err", "lmf", "lmf_err", "n_local_c",
                                    "n_local_w", "in_fit_range", "fit_c", "fit_w"});
    for (int i = 0; i < prof_bins; ++i) {
      const bool in_fit = pr[i] >= fit_lo && pr[i] <= fit_hi;
      w.row({prof_c.rho_lo(i), prof_c.rho_hi(i), pr[i], prof_c.bin(i).count(), vc[i], ec_[i],
             prof_w.bin(i).count(), vw[i], ew[i], lmf[i], elmf[i], nloc_c[i], nloc_w[i],
             in_fit ? 1.0 : 0.0, fit_c.ok ? fit_c.a * std::pow(pr[i], -fit_c.n) : kNaN,
             fit_w.ok ? fit_w.a * std::pow(pr[i], -fit_w.n) : kNaN});
    }
  }

  // Mass Flow Index.
  const double imf_vc = mfi_c.mean(), imf_vw = mfi_w.mean();
  const double imf = (mfi_c.count() > 0 && mfi_w.count() > 0) ? imf_vw / imf_vc : kNaN;
  const double imf_err = mfi_ratio.error();
  const std::string regime =
      std::isfinite(imf) ? (imf < 0.3 ? "funnel flow" : "mass flow") : "undetermined";

  // Time series CSV and orifice flux rate.
  const OrificeFlux fx = orifice_flux(p1.t, p1.flux_count, p1.flux_dt, k0, k1, o.clog_min_duration);
  const double flux_rate = fx.rate, flux_rate_err = fx.rate_err;
  const std::vector<double>&flux_series_t = fx.series_t, &flux_series = fx.series;
  {
    CsvWriter w(P("timeseries.csv"), {"time", "steady", "in_hopper", "mean_speed", "orifice_speed",
                                      "orifice_flux", "bulk_speed"});
    for (std::size_t k = 0; k < S; ++k) {
      const bool steady = k >= k0 && k < k1;
      const double fl = crossing_rate(p1.flux_count, p1.flux_dt, k);
      w.row({p1.t[k], steady ? 1.0 : 0.0, p1.n_hopper[k], p1.speed[k], p1.orifice_speed[k], fl,
             bulk_speed[k]});
    }
  }

  // Discharge rate and Beverloo.
  const DischargeRate dr = discharge_rate(events, t_open, t_start, t_end);
  if (!events.empty()) {
    CsvWriter w(P("discharge_series.csv"),
                {"t_lo", "t_hi", "reinserted", "rate_grains_per_s", "in_hopper", "steady"});
    for (std::size_t j = 0; j < dr.t_lo.size(); ++j)
      w.row({dr.t_lo[j], dr.t_hi[j], dr.count[j], dr.rate_series[j], dr.in_hopper[j],
             dr.used[j] ? 1.0 : 0.0});
    if (!dr.ok)
      warnings.push_back("fewer than 2 reinsertion intervals inside the steady window: no rate");
  }
  const BeverlooPrediction bev = beverloo(H, run.gravity, grain_mass, d_mean, o.beverloo);

  const int clogs = fx.clogs;
  const double clog_longest = fx.clog_longest, clog_total = fx.clog_total,
               clog_threshold = fx.clog_threshold;

  // ---- spectra ----------------------------------------------------------------------------
  std::vector<SeriesSpec> series;
  {
    SeriesSpec a{"orifice_speed",
                 "mean speed of grains with z_o <= z <= z_o + " + fmt(R.orifice_h) + " m",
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
    series.push_back(a);
    series.push_back(b);
    series.push_back({"orifice_flux", "grains crossing the orifice plane per snapshot interval",
                      "grains/s", flux_series_t, flux_series});
    SeriesSpec r{"reinsertion",
                 "reinsertion record (grains/s per reinsertion interval)",
                 "grains/s",
                 {},
                 {}};
    for (std::size_t j = 0; j < dr.t_hi.size(); ++j)
      if (dr.used[j]) {
        r.t.push_back(dr.t_hi[j]);
        r.x.push_back(dr.rate_series[j]);
      }
    series.push_back(r);
  }
  SpectrumOptions so;
  so.false_alarm = o.false_alarm;
  const double f_reins = H.reinsertion_interval_s > 0 ? 1.0 / H.reinsertion_interval_s : kNaN;
  const Periodicity per = periodicity(series, f_reins, so, out);
  warnings.insert(warnings.end(), per.warnings.begin(), per.warnings.end());
  const json& spectra_j = per.spectra;
  const json& forcing_series = per.forcing_series;
  const json& other = per.other;
  const bool forcing_detected = per.forcing_detected, forcing_resolvable = per.forcing_resolvable;
  const std::vector<std::string>& peak_lines = per.peak_lines;

  // ---- summary.json ----------------------------------------------------------------------
  const double deg = 180 / std::numbers::pi;
  json J;
  J["format"] = "hopperflow-analysis-1";
  J["hopperflow_version"] = hf::version();
  J["run_dir"] = fs::absolute(o.dir).string();
  J["output_dir"] = fs::absolute(out).string();
  {
    json h;
    h["alpha_deg"] = H.alpha_deg;
    h["phi_wall_deg"] = R.phi_w * deg;
    h["orifice_m"] = H.orifice_m;
    h["orifice_over_grain_radius"] = H.orifice_m / H.grain_radius_m;
    h["z_orifice_m"] = H.z_orifice_m;
    h["rho_orifice_axis_m"] = H.rho_orifice_axis();
    h["rho_orifice_wall_m"] = H.rho_orifice_wall();
    h["grain_radius_m"] = H.grain_radius_m;
    h["grain_diameter_m"] = d;
    h["mean_grain_diameter_m"] = d_mean;
    h["grain_mass_kg"] = grain_mass;
    h["density_kg_m3"] = H.density_kg_m3;
    h["grains"] = p1.grains_first;
    h["opening_time_s"] = t_open;
    h["reinsertion_interval_s"] = H.reinsertion_interval_s;
    h["gravity_m_s2"] = run.gravity;
    J["hopper"] = h;
  }
  {
    json op;
    op["quantity"] = o.quantity;
    op["min_samples"] = o.min_samples;
    op["error_block_snapshots"] = o.error_block;
    op["center_width_m"] = R.center_w;
    op["wall_width_m"] = R.wall_w;
    op["profile_bin_m"] = prof_bin;
    op["fit_rho_min_m"] = fit_lo;
    op["fit_rho_max_m"] = fit_hi;
    op["mfi_rho_min_m"] = mfi_lo;
    op["mfi_rho_max_m"] = mfi_hi;
    op["mfi_center_width_m"] = mfi_cw;
    op["mfi_wall_width_m"] = mfi_ww;
    op["orifice_region_height_m"] = R.orifice_h;
    op["bulk_rho_min_m"] = bulk_lo;
    op["bulk_rho_max_m"] = bulk_hi;
    op["false_alarm_probability"] = o.false_alarm;
    op["clog_min_duration_s"] = o.clog_min_duration;
    J["options"] = op;
  }
  {
    json s;
    s["total"] = S;
    s["used"] = used;
    s["first_time_s"] = p1.t.front();
    s["last_time_s"] = p1.t.back();
    std::vector<double> steps;
    for (std::size_t k = 1; k < S; ++k) steps.push_back(p1.t[k] - p1.t[k - 1]);
    s["interval_s"] = median(steps);
    s["error_units"] = units;
    J["snapshots"] = s;
  }
  {
    json s;
    s["t_start_s"] = p1.t[k0];
    s["t_end_s"] = p1.t[k1 - 1];
    s["requested_t_start_s"] = t_start;
    s["requested_t_end_s"] = t_end;
    s["source"] = steady_source;
    s["reached"] = steady_reached;
    s["method"] = "MSER truncation (batch means) of each indicator after opening; latest wins";
    json ind = json::array();
    for (const Indicator& i : indicators)
      ind.push_back({{"series", i.series},
                     {"t_start_s", num(i.t_start)},
                     {"reached", i.reached},
                     {"samples", i.samples}});
    s["indicators"] = ind;
    J["steady_state"] = s;
  }
  J["free_surface"] = {{"rho_upturn_center_m", num(upturn[0])},
                       {"rho_upturn_wall_m", num(upturn[1])},
                       {"rho_center_m", num(surf_c)},
                       {"rho_wall_m", num(surf_w)},
                       {"rho_top_m", num(rho_top)},
                       {"method",
                        "median over steady snapshots of the 95th percentile of rho in "
                        "the centre / wall region; rho_top: max of the 99.5th "
                        "percentile over all grains; rho_upturn: one bin below the "
                        "minimum of the centre / wall profile where it rises again by > 10% "
                        "further up (null: no upturn)"}};
  J["field"] = {{"csv", "field.csv"},
                {"rho_min_m", grid.rho_lo},
                {"rho_max_m", grid.rho_lo + grid.nr * grid.drho},
                {"rho_bins", grid.nr},
                {"rho_cell_m", grid.drho},
                {"phi_bins", grid.np},
                {"phi_cell_deg", grid.dphi * deg},
                {"phi_max_deg", R.phi_w * deg},
                {"cells", grid.cells()},
                {"cells_marked", marked},
                {"min_samples", o.min_samples},
                {"v_min", num(vmin)},
                {"v_max", num(vmax)},
                {"smoothing", "3x3 block: cell and its neighbouring cells"}};
  J["profiles"] = {{"csv", "profiles.csv"},
                   {"bin_m", prof_bin},
                   {"bins", prof_bins},
                   {"center_width_m", R.center_w},
                   {"wall_width_m", R.wall_w}};
  J["fits"] = {{"model", "v = a rho^-n, weighted least squares of ln v on ln rho"},
               {"rho_min_m", fit_lo},
               {"rho_max_m", fit_hi},
               {"incompressible_n", 2.0},
               {"center", fit_json(fit_c)},
               {"wall", fit_json(fit_w)}};
  J["local_mass_flow_index"] = {{"over", "profile bins in the fit range"},
                                {"min", num(lmf_min)},
                                {"rho_at_min_m", num(lmf_rho_min)},
                                {"max", num(lmf_max)},
                                {"rho_at_max_m", num(lmf_rho_max)},
                                {"mean", lmf_n ? num(lmf_sum / lmf_n) : json(nullptr)},
                                {"bins", lmf_n}};
  J["mass_flow_index"] = {{"definition",
                           "Ketterhagen et al. (2009): mean wall speed / mean "
                           "centreline speed over large regions"},
                          {"value", num(imf)},
                          {"error", num(imf_err)},
                          {"v_wall", num(imf_vw)},
                          {"v_wall_err", num(mfi_w.error())},
                          {"v_center", num(imf_vc)},
                          {"v_center_err", num(mfi_c.error())},
                          {"samples_wall", mfi_w.count()},
                          {"samples_center", mfi_c.count()},
                          {"regime", regime},
                          {"funnel_flow_below", 0.3},
                          {"rho_min_m", mfi_lo},
                          {"rho_max_m", mfi_hi},
                          {"center_width_m", mfi_cw},
                          {"wall_width_m", mfi_ww}};
  {
    json dj;
    dj["source"] = "discharge.csv";
    dj["ok"] = dr.ok;
    dj["intervals"] = dr.intervals;
    dj["grains"] = dr.grains;
    dj["t_from_s"] = dr.t_from;
    dj["t_to_s"] = dr.t_to;
    dj["rate_grains_per_s"] = dr.ok ? num(dr.rate) : json(nullptr);
    dj["rate_grains_per_s_err"] = dr.ok ? num(dr.rate_err) : json(nullptr);
    dj["rate_kg_per_s"] = dr.ok ? num(dr.rate * grain_mass) : json(nullptr);
    dj["rate_kg_per_s_err"] = dr.ok ? num(dr.rate_err * grain_mass) : json(nullptr);
    dj["mean_in_hopper"] = dr.ok ? num(dr.mean_in_hopper) : json(nullptr);
    dj["orifice_flux_grains_per_s"] = num(flux_rate);
    dj["orifice_flux_grains_per_s_err"] = num(flux_rate_err);
    dj["csv"] = events.empty() ? json(nullptr) : json("discharge_series.csv");
    dj["interruptions"] = {{"count", clogs},
                           {"longest_s", clog_longest},
                           {"total_s", clog_total},
                           {"min_duration_s", clog_threshold},
                           {"definition",
                            "stretches without any grain crossing the orifice "
                            "plane lasting >= max(clog_min_duration, 10 / rate)"}};
    J["discharge"] = dj;
  }
  {
    json b;
    b["formula"] = "W = C rho_b sqrt(g) (D - k d)^(5/2) * F";
    b["C"] = o.beverloo.C;
    b["k"] = o.beverloo.k;
    b["k_range"] = {o.beverloo.k_lo, o.beverloo.k_hi};
    b["packing_fraction"] = o.beverloo.packing;
    b["bulk_density_kg_m3"] = bev.bulk_density;
    b["D_m"] = bev.D;
    b["d_m"] = bev.d;
    b["flat_bottom_kg_per_s"] = bev.flat_kg_s;
    b["hopper_correction"] = o.beverloo.hopper_correction ? "rose-tanaka" : "none";
    b["stagnant_angle_deg"] = o.beverloo.stagnant_angle_deg;
    b["factor"] = bev.factor;
    b["kg_per_s"] = bev.kg_s;
    b["kg_per_s_range"] = {bev.kg_s_lo, bev.kg_s_hi};
    b["grains_per_s"] = bev.grains_s;
    b["grains_per_s_range"] = {bev.grains_s_lo, bev.grains_s_hi};
    b["measured_over_predicted"] =
        (dr.ok && bev.grains_s > 0) ? num(dr.rate / bev.grains_s) : json(nullptr);
    J["beverloo"] = b;
  }
  J["spectra"] = {{"method",
                   "linear detrend, Hann window, one-sided PSD; peaks: local maxima with P/S above "
                   "-ln(1-(1-F)^(1/M)), S = running median / ln 2"},
                  {"false_alarm_probability", o.false_alarm},
                  {"series", spectra_j},
                  {"reinsertion_forcing",
                   {{"frequency_hz", num(f_reins)},
                    {"resolvable", forcing_resolvable},
                    {"detected", forcing_detected},
                    {"series", forcing_series}}},
                  {"other_periodicities", other}};
  J["warnings"] = warnings;

  // ---- human summary ---------------------------------------------------------------------
  std::ostringstream T;
  T << "hopperflow analyze " << o.dir << "\n";
  T << "  hopper: alpha = " << fmt(H.alpha_deg) << " deg (wall at phi = " << fmt(R.phi_w * deg)
    << " deg), D = " << fmt(H.orifice_m) << " m = " << fmt(H.orifice_m / H.grain_radius_m)
    << " R, d = " << fmt(d) << " m (mean " << fmt(d_mean) << " m), " << p1.grains_first
    << " grains\n";
  T << "  steady state: t = " << fmt(p1.t[k0]) << " .. " << fmt(p1.t[k1 - 1]) << " s ("
    << steady_source;
  if (steady_source == "auto") {
    for (const Indicator& i : indicators)
      T << ", " << i.series << " "
        << (i.used ? fmt(i.t_start) + " s" : "n/a (" + std::to_string(i.samples) + " samples)");
  }
  T << "), " << used << " of " << S << " snapshots\n";
  T << "  velocity field: " << grid.nr << " x " << grid.np << " cells (rho x phi), " << marked
    << " marked (< " << o.min_samples << " samples)\n";
  T << "  power-law fits v = a rho^-n over rho = " << fmt(fit_lo) << " .. " << fmt(fit_hi)
    << " m (incompressible: n = 2):\n";
  auto fit_line = [&](const char* name, const PowerLawFit& f) {
    T << "    " << name << " = ";
    if (!f.ok) {
      T << "no fit (" << f.message << ")\n";
      return;
    }
    T << format_uncertainty(f.n, f.n_err) << "  (" << f.points << " points, chi2/dof "
      << fmt(f.chi2_red, 3) << ", " << fmt(f.sigma_from_2, 3) << " sigma from 2)\n";
  };
  fit_line("n_c", fit_c);
  fit_line("n_w", fit_w);
  if (lmf_n > 0)
    T << "  I_LMF(rho) over the fit range: " << fmt(lmf_min, 3) << " (rho " << fmt(lmf_rho_min, 3)
      << " m) .. " << fmt(lmf_max, 3) << " (rho " << fmt(lmf_rho_max, 3) << " m), mean "
      << fmt(lmf_sum / lmf_n, 3) << "\n";
  else
    T << "  I_LMF: no valid bins in the fit range\n";
  T << "  I_MF (Ketterhagen, rho " << fmt(mfi_lo, 3) << " .. " << fmt(mfi_hi, 3)
    << " m) = " << format_uncertainty(imf, imf_err) << " -> " << regime
    << " (funnel flow below 0.3)\n";
  if (dr.ok)
    T << "  discharge: " << format_uncertainty(dr.rate, dr.rate_err)
      << " grains/s = " << format_uncertainty(dr.rate * grain_mass, dr.rate_err * grain_mass)
      << " kg/s (" << dr.intervals << " reinsertion intervals)\n";
  else
    T << "  discharge: no rate (no usable reinsertion record)\n";
  if (std::isfinite(flux_rate))
    T << "    orifice-plane crossings: " << format_uncertainty(flux_rate, flux_rate_err)
      << " grains/s\n";
  T << "  Beverloo (C = " << fmt(o.beverloo.C) << ", k = " << fmt(o.beverloo.k) << ", packing "
    << fmt(o.beverloo.packing) << ", F = " << fmt(bev.factor, 3) << " "
    << (o.beverloo.hopper_correction ? "Rose-Tanaka" : "no hopper correction")
    << "): " << fmt(bev.grains_s) << " grains/s = " << fmt(bev.kg_s) << " kg/s (k "
    << fmt(o.beverloo.k_lo) << ".." << fmt(o.beverloo.k_hi) << ": " << fmt(bev.grains_s_lo)
    << " .. " << fmt(bev.grains_s_hi) << " grains/s)";
  if (dr.ok && bev.grains_s > 0) T << "; measured / predicted = " << fmt(dr.rate / bev.grains_s, 3);
  T << "\n";
  T << "  spectra (false-alarm probability " << fmt(o.false_alarm) << "):\n";
  for (const auto& l : peak_lines) T << l << "\n";
  T << "    reinsertion forcing " << fmt(f_reins) << " Hz: "
    << (forcing_detected ? "detected" : (forcing_resolvable ? "not detected" : "not resolvable"))
    << "; other periodicities: ";
  if (other.empty())
    T << "none";
  else
    for (std::size_t q = 0; q < other.size(); ++q)
      T << (q ? ", " : "") << other[q]["series"].get<std::string>() << " "
        << fmt(other[q]["frequency_hz"].get<double>(), 3) << " Hz";
  T << "\n";
  T << "  flow interruptions (>= " << fmt(clog_threshold, 3) << " s without outflow): " << clogs;
  if (clogs) T << " (longest " << fmt(clog_longest, 3) << " s)";
  T << "\n";
  for (const auto& w : warnings) T << "  warning: " << w << "\n";

  // ---- plots -----------------------------------------------------------------------------
  std::string plot_status = "skipped", plot_message = "--no-plots";
  // summary.json first: the plot script reads it.
  J["figures"] = json::array();
  J["plots"] = {{"status", "pending"}};
  {
    std::ofstream f(P("summary.json"));
    f << J.dump(2) << "\n";
  }
  if (o.plots) {
    std::string msg;
    res.figures = run_plot_script({"analyze", out}, msg);
    if (res.figures.empty()) {
      plot_status = "unavailable";
      plot_message = msg;
    } else {
      plot_status = "ok";
      plot_message = "";
    }
  }
  J["figures"] = res.figures;
  J["plots"] = {{"status", plot_status}, {"message", plot_message}};
  {
    std::ofstream f(P("summary.json"));
    f << J.dump(2) << "\n";
    if (!f) throw AnalysisError("cannot write " + P("summary.json"));
  }
  T << "  outputs: " << fs::absolute(out).string() << "/ (summary.json, field.csv, profiles.csv, "
    << "timeseries.csv, spectrum_*.csv" << (events.empty() ? "" : ", discharge_series.csv")
    << ")\n";
  if (plot_status == "ok") {
    T << "  figures:\n";
    for (const auto& fpath : res.figures) T << "    " << fpath << "\n";
  } else if (plot_status == "unavailable") {
    T << "  figures: none (" << plot_message << ")\n";
  } else {
    T << "  figures: none (--no-plots)\n";
  }
  {
    std::ofstream f(P("summary.txt"));
    f << T.str();
  }
  res.summary = std::move(J);
  res.out_dir = out;
  res.text = T.str();
  return res;
}

int run_analyze(const AnalyzeOptions& o) {
  std::ostream& log = o.log ? *o.log : std::cout;
  try {
    const AnalysisResult r = analyze(o);
    log << r.text << std::flush;
    return 0;
  } catch (const AnalysisError& e) {
    std::cerr << "hopperflow analyze: error: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "hopperflow analyze: failed: " << e.what() << "\n";
    return 1;
  }
}

}  // namespace hf::analysis
