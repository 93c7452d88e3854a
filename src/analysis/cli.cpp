#include "analysis/cli.hpp"

#include <memory>

#include "analysis/analyze.hpp"

namespace hf::analysis {

namespace {

const CLI::Validator& length_validator() {
  static const CLI::Validator v(
      [](std::string& s) -> std::string {
        try {
          parse_length(s);
          return {};
        } catch (const AnalysisError& e) {
          return e.what();
        }
      },
      "LENGTH", "length");
  return v;
}

struct AnalyzeArgs {
  AnalyzeOptions o;
  double t_start = 0, t_end = 0;
  std::string rho_min, rho_max, rho_cell, profile_bin, center_width, wall_width, fit_min, fit_max,
      mfi_min, mfi_max, mfi_cw, mfi_ww, orifice_h, bulk_min, bulk_max;
  std::string correction = "rose-tanaka";
  bool no_plots = false;
};

void length_option(CLI::App* sub, const std::string& name, std::string& target,
                   const std::string& help) {
  sub->add_option(name, target, help + " [m, or grain diameters: 1.5d]")->check(length_validator());
}

}  // namespace

// long: one CLI11 declaration per option of analyze and compare (each with its help text, as
// docs/analysis.md lists them); a list, read top to bottom.
void register_analysis_commands(CLI::App& app) {
  // ---- analyze ----
  auto A = std::make_shared<AnalyzeArgs>();
  CLI::App* an = app.add_subcommand(
      "analyze",
      "analyse a hopper run: velocity field over (rho, phi), centre/wall profiles with power-law "
      "fits, Local Mass Flow Index, Mass Flow Index, discharge rate vs Beverloo, spectra; "
      "writes DIR/analysis/ (see docs/analysis.md)");
  an->add_option("dir", A->o.dir, "run directory (run.json, snapshots/, discharge.csv)")
      ->required()
      ->check(CLI::ExistingDirectory);
  an->add_option("--out", A->o.out_dir, "output directory (default DIR/analysis)");
  auto* ts = an->add_option("--t-start", A->t_start,
                            "start of the steady-state window, s (default: detected)");
  auto* te = an->add_option("--t-end", A->t_end, "end of the window, s (default: last snapshot)");
  length_option(an, "--rho-min", A->rho_min, "grid start in rho (default: orifice centre, z_o)");
  length_option(an, "--rho-max", A->rho_max, "grid end in rho (default: top of the pile)");
  length_option(an, "--rho-cell", A->rho_cell, "grid cell size in rho (default 1d)");
  auto* rb =
      an->add_option("--rho-bins", A->o.rho_bins, "number of rho cells (instead of --rho-cell)")
          ->check(CLI::PositiveNumber);
  an->get_option("--rho-cell")->excludes(rb);
  an->add_option("--phi-bins", A->o.phi_bins,
                 "number of phi cells from the axis to the wall (default: square cells at the "
                 "grid's middle rho, at least 12)")
      ->check(CLI::PositiveNumber);
  length_option(an, "--profile-bin", A->profile_bin, "profile bin width (default: rho cell)");
  length_option(an, "--center-width", A->center_width,
                "centre region: grain centres within this distance of the axis (default 1d)");
  length_option(an, "--wall-width", A->wall_width,
                "wall region: grain centres within this distance of the wall (default 1d)");
  length_option(an, "--fit-rho-min", A->fit_min,
                "power-law fit range start (default: orifice rim rho + 3d)");
  length_option(an, "--fit-rho-max", A->fit_max,
                "power-law fit range end (default: free surface - 3d)");
  length_option(an, "--mfi-rho-min", A->mfi_min,
                "Mass Flow Index regions: rho start (default: fit range)");
  length_option(an, "--mfi-rho-max", A->mfi_max,
                "Mass Flow Index regions: rho end (default: fit range)");
  length_option(an, "--mfi-center-width", A->mfi_cw,
                "Mass Flow Index centre region width (default: --center-width)");
  length_option(an, "--mfi-wall-width", A->mfi_ww,
                "Mass Flow Index wall region width (default: --wall-width)");
  an->add_option("--min-samples", A->o.min_samples,
                 "cells and profile bins with fewer grain samples are marked (default 20)")
      ->check(CLI::PositiveNumber);
  an->add_option("--error-block", A->o.error_block,
                 "consecutive snapshots per unit of the standard errors (default 1)")
      ->check(CLI::PositiveNumber);
  an->add_option("--jackknife-blocks", A->o.jackknife_blocks,
                 "consecutive batches of the steady window for the block jackknife of the "
                 "exponents' errors; 0 = none, the fit's error alone (default 16)");
  an->add_option("--quantity", A->o.quantity,
                 "analysed quantity: speed = <|v|>, the mean speed (default); velocity = |<v>|, "
                 "the modulus of the mean velocity (the paper's); radial = <-v_rho>")
      ->check(CLI::IsMember({"speed", "velocity", "radial"}));
  length_option(an, "--orifice-region-height", A->orifice_h,
                "spectra: orifice region z_o .. z_o + this (default 2d)");
  length_option(an, "--bulk-rho-min", A->bulk_min,
                "spectra: bulk region start (default: middle third of the fit range)");
  length_option(an, "--bulk-rho-max", A->bulk_max, "spectra: bulk region end");
  an->add_option("--false-alarm", A->o.false_alarm,
                 "global false-alarm probability of the spectral peak test (default 0.01)")
      ->check(CLI::Range(1e-9, 0.5));
  an->add_option("--beverloo-C", A->o.beverloo.C, "Beverloo C (default 0.58)");
  an->add_option("--beverloo-k", A->o.beverloo.k, "Beverloo k (default 1.5; range 1.4-2.9 shown)");
  an->add_option("--packing-fraction", A->o.beverloo.packing,
                 "bulk packing fraction for rho_b (default 0.6)")
      ->check(CLI::Range(0.01, 1.0));
  an->add_option("--hopper-correction", A->correction,
                 "conical-hopper factor: rose-tanaka (default) or none")
      ->check(CLI::IsMember({"rose-tanaka", "none"}));
  an->add_option("--stagnant-angle", A->o.beverloo.stagnant_angle_deg,
                 "Rose-Tanaka stagnant-zone angle from the horizontal, deg (default 45)")
      ->check(CLI::Range(1.0, 89.0));
  an->add_option("--clog-min-duration", A->o.clog_min_duration,
                 "shortest outflow stop counted as an interruption, s (default 0.05)")
      ->check(CLI::NonNegativeNumber);
  an->add_flag("--no-plots", A->no_plots, "write CSV and JSON only");
  an->callback([A, ts, te]() {
    AnalyzeOptions o = A->o;
    if (*ts) o.t_start = A->t_start;
    if (*te) o.t_end = A->t_end;
    auto L = [](const std::string& s, Length& dst) {
      if (!s.empty()) dst = parse_length(s);
    };
    L(A->rho_min, o.rho_min);
    L(A->rho_max, o.rho_max);
    L(A->rho_cell, o.rho_cell);
    L(A->profile_bin, o.profile_bin);
    L(A->center_width, o.center_width);
    L(A->wall_width, o.wall_width);
    L(A->fit_min, o.fit_rho_min);
    L(A->fit_max, o.fit_rho_max);
    L(A->mfi_min, o.mfi_rho_min);
    L(A->mfi_max, o.mfi_rho_max);
    L(A->mfi_cw, o.mfi_center_width);
    L(A->mfi_ww, o.mfi_wall_width);
    L(A->orifice_h, o.orifice_region_height);
    L(A->bulk_min, o.bulk_rho_min);
    L(A->bulk_max, o.bulk_rho_max);
    o.beverloo.hopper_correction = A->correction != "none";
    o.plots = !A->no_plots;
    const int rc = run_analyze(o);
    if (rc != 0) throw CLI::RuntimeError(rc);
  });

  // ---- compare ----
  auto C = std::make_shared<CompareOptions>();
  auto no_plots_c = std::make_shared<bool>(false);
  CLI::App* cm = app.add_subcommand(
      "compare",
      "overlay several analysed runs (profiles, I_LMF, fields, spectra) and tabulate their "
      "numbers; runs without DIR/analysis/summary.json are analysed with default options");
  cm->add_option("dirs", C->dirs, "run directories")->required()->check(CLI::ExistingDirectory);
  cm->add_option("--out", C->out_dir, "output directory for compare.csv/json and figures")
      ->required();
  cm->add_option("--label", C->labels,
                 "legend label of a run; repeat once per run, in order (default from run.json)")
      ->allow_extra_args(false);
  cm->add_flag("--reanalyze", C->reanalyze,
               "re-run analyze (default options) even where a summary exists");
  cm->add_flag("--no-plots", *no_plots_c, "write the table only");
  cm->callback([C, no_plots_c]() {
    CompareOptions o = *C;
    o.plots = !*no_plots_c;
    const int rc = run_compare(o);
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace hf::analysis
