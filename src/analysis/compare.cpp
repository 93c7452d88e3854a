// `hopperflow compare DIR... --out OUTDIR`: a table of several analysed runs and overlay plots.
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include "analysis/analyze.hpp"
#include "analysis/csv.hpp"
#include "analysis/stats.hpp"

namespace hf::analysis {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

json load_json(const fs::path& p) {
  std::ifstream in(p);
  if (!in) throw AnalysisError("cannot read " + p.string());
  json j;
  try {
    in >> j;
  } catch (const json::exception& e) {
    throw AnalysisError(p.string() + ": not valid JSON (" + e.what() + ")");
  }
  if (j.value("format", std::string()) != "hopperflow-analysis-1")
    throw AnalysisError(p.string() + ": not a hopperflow analysis summary");
  return j;
}

// Value at a JSON pointer, or NaN.
double at(const json& j, const std::string& ptr) {
  const json::json_pointer p(ptr);
  if (!j.contains(p)) return kNaN;
  const json& v = j.at(p);
  if (v.is_number()) return v.get<double>();
  if (v.is_boolean()) return v.get<bool>() ? 1.0 : 0.0;
  return kNaN;
}

std::string str_at(const json& j, const std::string& ptr) {
  const json::json_pointer p(ptr);
  if (!j.contains(p) || !j.at(p).is_string()) return "";
  return j.at(p).get<std::string>();
}

std::string csv_field(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string q = "\"";
  for (char c : s) q += (c == '"') ? std::string("\"\"") : std::string(1, c);
  return q + "\"";
}

std::string num_field(double v) {
  if (!std::isfinite(v)) return "nan";
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.10g", v);
  return buf;
}

}  // namespace

namespace {

// The runs' summaries (each analysed first with the default options when it has none, or with
// --reanalyze), their analysis directories and labels.
struct Compared {
  std::vector<json> sums;
  std::vector<std::string> adirs, labels;
};

Compared load_runs(const CompareOptions& o, std::ostream& log) {
  Compared c;
  for (std::size_t i = 0; i < o.dirs.size(); ++i) {
    const fs::path adir = fs::path(o.dirs[i]) / "analysis";
    const fs::path sp = adir / "summary.json";
    if (o.reanalyze || !fs::exists(sp)) {
      log << "compare: analysing " << o.dirs[i] << " (default options, no plots)\n";
      AnalyzeOptions ao;
      ao.dir = o.dirs[i];
      ao.plots = false;
      std::ostringstream sink;
      ao.log = &sink;
      analyze(ao);
    }
    c.sums.push_back(load_json(sp));
    c.adirs.push_back(adir.string());
    std::string label;
    if (!o.labels.empty()) {
      label = o.labels[i];
    } else {
      const json& s = c.sums.back();
      label = "D=" + fmt(at(s, "/hopper/orifice_over_grain_radius"), 3) +
              "R, alpha=" + fmt(at(s, "/hopper/alpha_deg"), 3);
    }
    c.labels.push_back(label);
  }
  // Disambiguate equal default labels with the directory name.
  std::vector<std::string>& labels = c.labels;
  for (std::size_t i = 0; i < labels.size(); ++i)
    for (std::size_t j = 0; j < labels.size(); ++j)
      if (i != j && labels[i] == labels[j] && o.labels.empty()) {
        for (std::size_t k = 0; k < labels.size(); ++k)
          if (labels[k] == labels[i])
            labels[k] += " (" + fs::path(o.dirs[k]).lexically_normal().filename().string() + ")";
        break;
      }
  return c;
}

struct Col {
  const char* name;
  const char* ptr;
};
const std::vector<Col>& table_columns() {
  static const std::vector<Col> cols = {
      {"alpha_deg", "/hopper/alpha_deg"},
      {"D_over_R", "/hopper/orifice_over_grain_radius"},
      {"t_start_s", "/steady_state/t_start_s"},
      {"t_end_s", "/steady_state/t_end_s"},
      {"n_c", "/fits/center/n"},
      {"n_c_err", "/fits/center/n_err"},
      {"n_w", "/fits/wall/n"},
      {"n_w_err", "/fits/wall/n_err"},
      {"lmf_min", "/local_mass_flow_index/min"},
      {"lmf_max", "/local_mass_flow_index/max"},
      {"lmf_mean", "/local_mass_flow_index/mean"},
      {"imf", "/mass_flow_index/value"},
      {"imf_err", "/mass_flow_index/error"},
      {"rate_grains_per_s", "/discharge/rate_grains_per_s"},
      {"rate_grains_per_s_err", "/discharge/rate_grains_per_s_err"},
      {"rate_kg_per_s", "/discharge/rate_kg_per_s"},
      {"beverloo_kg_per_s", "/beverloo/kg_per_s"},
      {"measured_over_beverloo", "/beverloo/measured_over_predicted"},
      {"reinsertion_forcing_detected", "/spectra/reinsertion_forcing/detected"},
  };
  return cols;
}

// compare.csv, one row per run; returns the same rows for compare.json.
json write_table(const Compared& c, const std::string& out_dir) {
  json table = json::array();
  std::ostringstream f;
  f << "label,analysis_dir,regime";
  for (const Col& col : table_columns()) f << "," << col.name;
  f << "\n";
  for (std::size_t i = 0; i < c.sums.size(); ++i) {
    const std::string regime = str_at(c.sums[i], "/mass_flow_index/regime");
    f << csv_field(c.labels[i]) << "," << csv_field(c.adirs[i]) << "," << csv_field(regime);
    json row;
    row["label"] = c.labels[i];
    row["analysis_dir"] = c.adirs[i];
    row["regime"] = regime;
    for (const Col& col : table_columns()) {
      const double v = at(c.sums[i], col.ptr);
      f << "," << num_field(v);
      row[col.name] = std::isfinite(v) ? json(v) : json(nullptr);
    }
    f << "\n";
    table.push_back(row);
  }
  write_output((fs::path(out_dir) / "compare.csv").string(), f.str());
  return table;
}

// The table on the log: one line per run.
void log_table(const Compared& c, const std::string& out_dir, std::ostream& log) {
  log << "hopperflow compare: " << c.sums.size() << " runs -> " << fs::absolute(out_dir).string()
      << "/compare.csv\n";
  log << "  label                      n_c            n_w            I_LMF range    I_MF"
         "          rate (grains/s)   /Beverloo\n";
  for (std::size_t i = 0; i < c.sums.size(); ++i) {
    const json& s = c.sums[i];
    char buf[400];
    const std::string lr = fmt(at(s, "/local_mass_flow_index/min"), 3) + ".." +
                           fmt(at(s, "/local_mass_flow_index/max"), 3);
    std::snprintf(
        buf, sizeof buf, "  %-26s %-14s %-14s %-14s %-13s %-17s %s\n", c.labels[i].c_str(),
        format_uncertainty(at(s, "/fits/center/n"), at(s, "/fits/center/n_err")).c_str(),
        format_uncertainty(at(s, "/fits/wall/n"), at(s, "/fits/wall/n_err")).c_str(), lr.c_str(),
        format_uncertainty(at(s, "/mass_flow_index/value"), at(s, "/mass_flow_index/error"))
            .c_str(),
        format_uncertainty(at(s, "/discharge/rate_grains_per_s"),
                           at(s, "/discharge/rate_grains_per_s_err"))
            .c_str(),
        fmt(at(s, "/beverloo/measured_over_predicted"), 3).c_str());
    log << buf;
  }
}

}  // namespace

json compare(const CompareOptions& o, std::vector<std::string>* figures) {
  if (o.dirs.empty()) throw AnalysisError("compare needs at least one run directory");
  if (o.out_dir.empty()) throw AnalysisError("compare needs --out OUTDIR");
  if (!o.labels.empty() && o.labels.size() != o.dirs.size())
    throw AnalysisError("--label given " + std::to_string(o.labels.size()) + " times for " +
                        std::to_string(o.dirs.size()) + " runs");
  std::ostream& log = o.log ? *o.log : std::cout;
  const Compared c = load_runs(o, log);
  std::error_code ec;
  fs::create_directories(o.out_dir, ec);
  if (!fs::is_directory(o.out_dir)) throw AnalysisError("cannot create " + o.out_dir);
  json J = {{"format", "hopperflow-compare-1"}, {"runs", write_table(c, o.out_dir)}};
  std::vector<std::string> figs;
  std::string plot_message = "--no-plots";
  if (o.plots) {
    std::vector<std::string> args = {"compare", "--out", o.out_dir};
    for (const auto& l : c.labels) {
      args.push_back("--label");
      args.push_back(l);
    }
    for (const auto& a : c.adirs) args.push_back(a);
    figs = run_plot_script(args, plot_message);
  }
  J["figures"] = figs;
  J["plots"] = {{"status", o.plots ? (figs.empty() ? "unavailable" : "ok") : "skipped"},
                {"message", figs.empty() ? plot_message : ""}};
  write_output((fs::path(o.out_dir) / "compare.json").string(), J.dump(2) + "\n");
  if (figures) *figures = figs;
  log_table(c, o.out_dir, log);
  if (o.plots && figs.empty()) log << "  figures: none (" << plot_message << ")\n";
  if (!figs.empty()) {
    log << "  figures:\n";
    for (const auto& f : figs) log << "    " << f << "\n";
  }
  return J;
}

int run_compare(const CompareOptions& o) {
  try {
    compare(o);
    return 0;
  } catch (const AnalysisError& e) {
    std::cerr << "hopperflow compare: error: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "hopperflow compare: failed: " << e.what() << "\n";
    return 1;
  }
}

}  // namespace hf::analysis
