// Analysis stage: the summaries (docs/analysis.md, "Outputs"): summary.json, the machine-readable
// record of every stage's result, and summary.txt, the human one. Both take the results of all
// the earlier stages as one StageResults.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "analysis/analyze.hpp"
#include "analysis/binning.hpp"
#include "analysis/discharge.hpp"
#include "analysis/mass_flow_index.hpp"
#include "analysis/orifice_flux.hpp"
#include "analysis/outputs.hpp"
#include "analysis/periodicity.hpp"
#include "analysis/profiles.hpp"
#include "analysis/ranges.hpp"
#include "analysis/run_input.hpp"
#include "analysis/steady_window.hpp"
#include "analysis/time_series.hpp"

namespace hf::analysis {

// What each stage found (analyze.cpp, in the order they run).
struct StageResults {
  const AnalyzeOptions& options;
  const RunInfo& run;
  const Regions& regions;
  const Pass1& pass1;
  double grain_mass;   // kg
  double d_mean;       // m, the grains' mean diameter (Beverloo's d)
  bool has_discharge;  // discharge.csv has events
  const SteadyWindow& window;
  const Ranges& ranges;
  const Binned& binned;
  const FieldStats& field;
  const Profiles& profiles;
  const MassFlowIndex& mfi;
  const OrificeFlux& flux;
  const DischargeRate& discharge;
  const BeverlooPrediction& beverloo;
  double f_reinsertion;  // Hz (NaN: none)
  const Periodicity& periodicity;
  const std::vector<std::string>& warnings;
  std::string out_dir;

  const HopperGeometry& hopper() const { return *run.hopper; }
};

// summary.json without "figures" and "plots" (the plot step adds them).
nlohmann::json summary_json(const StageResults& s);

// summary.txt up to its "outputs" lines.
std::string summary_text(const StageResults& s);

// The "outputs" and "figures" lines of summary.txt. plot_status: "ok", "unavailable" or
// "skipped".
std::string outputs_text(const StageResults& s, const std::vector<std::string>& figures,
                         const std::string& plot_status, const std::string& plot_message);

}  // namespace hf::analysis
