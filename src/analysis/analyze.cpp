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
#include "analysis/mass_flow_index.hpp"
#include "analysis/orifice_flux.hpp"
#include "analysis/outputs.hpp"
#include "analysis/periodicity.hpp"
#include "analysis/profiles.hpp"
#include "analysis/ranges.hpp"
#include "analysis/spectrum.hpp"
#include "analysis/stats.hpp"
#include "analysis/steady_window.hpp"
#include "analysis/summary.hpp"
#include "analysis/time_series.hpp"
#include "io/snapshot_io.hpp"
#include "run/check.hpp"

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

void check_options(const AnalyzeOptions& o) {
  if (o.quantity != "speed" && o.quantity != "radial" && o.quantity != "velocity")
    throw AnalysisError("quantity must be \"speed\", \"radial\" or \"velocity\", not \"" +
                        o.quantity + "\"");
  if (o.min_samples < 1) throw AnalysisError("--min-samples must be at least 1");
  if (o.error_block < 1) throw AnalysisError("--error-block must be at least 1");
  if (o.jackknife_blocks != 0 && (o.jackknife_blocks < 4 || o.jackknife_blocks > 1024))
    throw AnalysisError("--jackknife-blocks " + std::to_string(o.jackknife_blocks) +
                        ": must be 0 (no jackknife) or 4 to 1024 batches; fewer than 4 leave "
                        "the error itself uncertain by more than 40 %");
}

RunInfo read_hopper_run(const std::string& dir) {
  RunInfo run = read_run_info(dir);
  if (!run.hopper)
    throw AnalysisError(
        "the analysis needs a hopper run: " + (fs::path(dir) / "run.json").string() +
        " has no \"hopper\" object (this run is not a conical-hopper discharge)");
  return run;
}

std::vector<std::string> snapshot_files(const std::string& dir) {
  std::vector<std::string> files = list_snapshots(dir);
  if (files.size() < 3)
    throw AnalysisError("run " + dir + " has " + std::to_string(files.size()) +
                        " snapshots in snapshots/; the analysis needs at least 3");
  return files;
}

// The centre, wall and orifice regions; lengths in grain diameters use the nominal 2 R.
Regions regions_of(const AnalyzeOptions& o, const HopperGeometry& H) {
  Regions R;
  R.z_o = H.z_orifice_m;
  R.phi_w = H.phi_wall();
  R.d = H.grain_diameter();
  R.center_w = o.center_width.metres(R.d);
  R.wall_w = o.wall_width.metres(R.d);
  R.orifice_h = o.orifice_region_height.metres(R.d);
  R.phi_slack = 0.05;  // rad; centres beyond the wall only by overlap
  if (!(R.center_w > 0 && R.wall_w > 0 && R.orifice_h > 0))
    throw AnalysisError("region widths must be positive");
  return R;
}

// The snapshot files as a SnapshotSource (a damaged file is an AnalysisError naming it).
SnapshotSource files_source(const std::vector<std::string>& files) {
  return [&files](std::size_t a, std::size_t b,
                  const std::function<void(std::size_t, const Snapshot&)>& visit) {
    try {
      for (std::size_t k = a; k < b; ++k) visit(k, read_snapshot(files[k]));
    } catch (const IoError& e) {
      throw AnalysisError(e.what());
    }
  };
}

std::vector<DischargeEvent> read_discharge_record(const std::string& dir,
                                                  std::vector<std::string>& warnings) {
  verify_record(dir, "discharge.csv");  // the rows the checkpoint covers are the run's
  std::vector<DischargeEvent> events =
      read_discharge_csv((fs::path(dir) / "discharge.csv").string());
  if (events.empty()) warnings.push_back("no discharge.csv (or no events): no discharge rate");
  return events;
}

// A stage's result, its warnings added to the run's.
template <class T>
T noting(T result, std::vector<std::string>& warnings) {
  warnings.insert(warnings.end(), result.warnings.begin(), result.warnings.end());
  return result;
}

// The last stage: summary.json, the figures (the plot script reads summary.json, so it is
// written before and again after them) and summary.txt.
AnalysisResult write_summaries(const StageResults& s, bool plots) {
  const auto path = [&](const char* name) { return (fs::path(s.out_dir) / name).string(); };
  AnalysisResult res;
  json J = summary_json(s);
  J["figures"] = json::array();
  J["plots"] = {{"status", "pending"}};
  write_output(path("summary.json"), J.dump(2) + "\n");
  std::string plot_status = "skipped", plot_message = "--no-plots";
  if (plots) {
    std::string msg;
    res.figures = run_plot_script({"analyze", s.out_dir}, msg);
    plot_status = res.figures.empty() ? "unavailable" : "ok";
    plot_message = res.figures.empty() ? msg : "";
  }
  J["figures"] = res.figures;
  J["plots"] = {{"status", plot_status}, {"message", plot_message}};
  write_output(path("summary.json"), J.dump(2) + "\n");
  res.text = summary_text(s) + outputs_text(s, res.figures, plot_status, plot_message);
  write_output(path("summary.txt"), res.text);
  res.summary = std::move(J);
  res.out_dir = s.out_dir;
  return res;
}

}  // namespace

// ============================================================================================
// The pipeline (docs/analysis.md, "The stages"): each call is one stage of its own file.
AnalysisResult analyze(const AnalyzeOptions& o) {
  const RunInfo run = read_hopper_run(o.dir);
  const HopperGeometry& H = *run.hopper;
  const std::vector<std::string> files = snapshot_files(o.dir);
  check_options(o);
  const Regions R = regions_of(o, H);
  const SnapshotSource source = files_source(files);
  std::vector<std::string> warnings;

  const Pass1 p1 = first_pass(source, files.size(), R);
  const double grain_mass = p1.grain_mass * H.density_kg_m3;
  // Beverloo's d is the mean diameter of the grains.
  const double d_mean = p1.mean_diameter > 0 ? p1.mean_diameter : H.grain_diameter();
  const std::vector<DischargeEvent> events = read_discharge_record(o.dir, warnings);
  const SteadyWindow win = noting(find_steady_window({p1.t, p1.speed, p1.flux_count, p1.flux_dt},
                                                     events, H.opening_time_s, o.t_start, o.t_end),
                                  warnings);
  const Ranges rg =
      noting(find_ranges(o, H, R, {p1.surf_c, p1.surf_w, p1.rho_top, p1.coarse, win.k0, win.k1}),
             warnings);
  const Binned bn = noting(bin_steady(source, win.k0, win.k1, p1.t.size(), R, rg, o.quantity,
                                      o.error_block, o.jackknife_blocks),
                           warnings);

  const std::string out = make_output_dir(o.dir, o.out_dir);
  const auto path = [&](const char* name) { return (fs::path(out) / name).string(); };
  const FieldStats field = write_field_csv(path("field.csv"), rg.grid, bn.field, o.min_samples);
  const Profiles pf =
      build_profiles(bn.prof_c, bn.prof_w, bn.lmf_ratio, o.min_samples, rg.fit_lo, rg.fit_hi);
  write_profiles_csv(path("profiles.csv"), bn.prof_c, bn.prof_w, pf, rg.prof_bins, rg.fit_lo,
                     rg.fit_hi);
  const MassFlowIndex mfi = mass_flow_index(bn.mfi_c, bn.mfi_w, bn.mfi_ratio);
  const OrificeFlux fx =
      orifice_flux(p1.t, p1.flux_count, p1.flux_dt, win.k0, win.k1, o.clog_min_duration);
  write_timeseries_csv(path("timeseries.csv"), p1, win.k0, win.k1, bn.bulk_speed);
  const DischargeRate dr = discharge_rate(events, H.opening_time_s, win.t_start, win.t_end);
  if (!events.empty()) {
    write_discharge_series_csv(path("discharge_series.csv"), dr);
    if (!dr.ok)
      warnings.push_back("fewer than 2 reinsertion intervals inside the steady window: no rate");
  }
  const BeverlooPrediction bev = beverloo(H, run.gravity, grain_mass, d_mean, o.beverloo);
  SpectrumOptions so;
  so.false_alarm = o.false_alarm;
  const double f_reins = H.reinsertion_interval_s > 0 ? 1.0 / H.reinsertion_interval_s : kNaN;
  const Periodicity per =
      noting(periodicity(periodicity_series(p1, win.k0, win.k1, bn.bulk_speed, fx, dr, R.orifice_h,
                                            rg.bulk_lo, rg.bulk_hi),
                         f_reins, so, out),
             warnings);

  return write_summaries(
      {o,     run, R,   p1, grain_mass, d_mean, !events.empty(), win, rg,       bn,
       field, pf,  mfi, fx, dr,         bev,    f_reins,         per, warnings, out},
      o.plots);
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
