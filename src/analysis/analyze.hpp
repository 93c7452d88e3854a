// The analysis stage: `hopperflow analyze DIR` and `hopperflow compare DIR... --out OUTDIR`.
// Method, options, summary.json schema and CSV columns: docs/analysis.md.
#pragma once

#include <iosfwd>
#include <limits>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "analysis/discharge.hpp"

namespace hf::analysis {

// A length option: metres, or grain diameters when written with a trailing "d" ("1.5d").
struct Length {
  double value = std::numeric_limits<double>::quiet_NaN();
  bool diameters = false;
  bool set() const { return value == value; }
  double metres(double d) const { return diameters ? value * d : value; }
  static Length m(double v) { return {v, false}; }
  static Length d(double v) { return {v, true}; }
};
// Parses "0.01" (m) or "1.5d" (grain diameters). Throws AnalysisError.
Length parse_length(const std::string& s);
std::string to_string(const Length& l);

struct AnalyzeOptions {
  std::string dir;
  std::string out_dir;  // default DIR/analysis

  // Steady-state window (s); unset = detected automatically.
  std::optional<double> t_start, t_end;

  // Velocity-field grid. rho from rho_min (default: the orifice centre, rho = z_o) to rho_max
  // (default: top of the pile); cell size rho_cell (default 1 d) or rho_bins cells; phi from 0
  // to the wall in phi_bins bins (0 = cells square at the grid's middle rho, at least 12).
  Length rho_min, rho_max, rho_cell;
  int rho_bins = 0;
  int phi_bins = 0;

  // Profiles: bin width (default = rho cell) and region widths: centre = grains whose centre
  // is within center_width of the axis, wall = grains whose centre is within wall_width of the
  // wall surface (perpendicular distance). Defaults one grain diameter.
  Length profile_bin;
  Length center_width = Length::d(1), wall_width = Length::d(1);

  // Power-law fit range (default: 3 d above the orifice rim .. 3 d below the free surface).
  Length fit_rho_min, fit_rho_max;

  // Ketterhagen's Mass Flow Index regions (default: the fit range and the profile widths).
  Length mfi_rho_min, mfi_rho_max, mfi_center_width, mfi_wall_width;

  int min_samples = 20;  // cells/bins with fewer grain samples are marked, not used
  int error_block = 1;   // snapshots per unit of the between-unit standard error
  // Consecutive batches of the steady window for the block jackknife of the power-law
  // exponents (0: none, the fit's scaled error alone).
  int jackknife_blocks = 16;
  // "speed" = <|v|>; "velocity" = |<v>| (the paper's: the modulus of the mean velocity of a
  // cell's or bin's grains); "radial" = <-v_rho> (towards the vertex)
  std::string quantity = "speed";

  // Spectra: orifice region = grains with z_o <= z <= z_o + orifice_region_height; bulk region
  // = grains with rho in [bulk_rho_min, bulk_rho_max] (default: middle third of the fit range).
  Length orifice_region_height = Length::d(2);
  Length bulk_rho_min, bulk_rho_max;
  double false_alarm = 0.01;

  BeverlooOptions beverloo;
  double clog_min_duration = 0.05;  // s; see docs (also >= 10 expected grains)

  bool plots = true;
  std::ostream* log = nullptr;  // human summary; default std::cout
};

struct AnalysisResult {
  nlohmann::json summary;
  std::string out_dir;
  std::vector<std::string> figures;
  std::string text;  // the human summary
};

// Runs the analysis and writes out_dir; throws AnalysisError on bad input.
AnalysisResult analyze(const AnalyzeOptions& o);
// CLI entry: analyze(), printing the summary (or the error) ; returns the exit code
// (0 ok, 2 bad input, 1 other failure).
int run_analyze(const AnalyzeOptions& o);

struct CompareOptions {
  std::vector<std::string> dirs;
  std::string out_dir;
  std::vector<std::string> labels;  // default "D=8R, alpha=60" from run.json
  bool reanalyze = false;           // re-run analyze (default options) even if summary exists
  bool plots = true;
  std::ostream* log = nullptr;
};
int run_compare(const CompareOptions& o);
// Throws AnalysisError; returns the comparison table as JSON.
nlohmann::json compare(const CompareOptions& o, std::vector<std::string>* figures = nullptr);

// Plotting through scripts/plot_analysis.py (python3 + matplotlib). Returns the figures
// written; on failure returns none and sets `message`.
std::vector<std::string> run_plot_script(const std::vector<std::string>& args,
                                         std::string& message);

}  // namespace hf::analysis
