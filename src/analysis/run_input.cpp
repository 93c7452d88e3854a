#include "analysis/run_input.hpp"

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

namespace hf::analysis {

namespace {

double number(const nlohmann::json& j, const char* key, const std::string& where) {
  if (!j.contains(key)) throw AnalysisError(where + ": missing \"" + key + "\"");
  if (!j.at(key).is_number()) throw AnalysisError(where + ": \"" + key + "\" is not a number");
  return j.at(key).get<double>();
}

double number_or(const nlohmann::json& j, const char* key, double fallback,
                 const std::string& where) {
  if (!j.contains(key) || j.at(key).is_null()) return fallback;
  return number(j, key, where);
}

}  // namespace

static RunInfo interpret_run_info(const nlohmann::json& j, const std::string& dir,
                                  const std::string& where);

RunInfo read_run_info(const std::string& dir) {
  namespace fs = std::filesystem;
  if (!fs::is_directory(dir)) throw AnalysisError("run directory " + dir + " does not exist");
  const fs::path path = fs::path(dir) / "run.json";
  if (!fs::exists(path))
    throw AnalysisError(path.string() +
                        " not found: not a hopperflow run directory (the run stage writes "
                        "run.json at the start of a run)");
  std::ifstream in(path);
  nlohmann::json j;
  try {
    in >> j;
  } catch (const nlohmann::json::exception& e) {
    throw AnalysisError(path.string() + ": not valid JSON (" + e.what() + ")");
  }
  const std::string where = path.string();
  // A value of the wrong JSON type (e.g. "format": 1, "gravity": ["a", 0, 0]) is nlohmann's
  // type_error: reported like every other malformed run.json (found by fuzz/fuzz_run_json).
  try {
    return interpret_run_info(j, dir, where);
  } catch (const nlohmann::json::exception& e) {
    throw AnalysisError(where + ": a value of the wrong type (" + e.what() + ")");
  }
}

static RunInfo interpret_run_info(const nlohmann::json& j, const std::string& dir,
                                  const std::string& where) {
  if (!j.is_object()) throw AnalysisError(where + ": top level is not an object");
  RunInfo r;
  r.dir = dir;
  r.format = j.value("format", std::string());
  if (r.format != "hopperflow-run-1")
    throw AnalysisError(where + ": format is \"" + r.format + "\", expected \"hopperflow-run-1\"");
  r.dt = number_or(j, "dt", 0, where);
  if (j.contains("gravity")) {
    const auto& g = j.at("gravity");
    if (!g.is_array() || g.size() != 3) throw AnalysisError(where + ": gravity is not [gx,gy,gz]");
    r.gravity = std::sqrt(g[0].get<double>() * g[0].get<double>() +
                          g[1].get<double>() * g[1].get<double>() +
                          g[2].get<double>() * g[2].get<double>());
  }
  r.snapshot_interval_s = number_or(j, "snapshot_interval_s", 0, where);
  if (j.contains("hopper") && j.at("hopper").is_object()) {
    const auto& h = j.at("hopper");
    const std::string hw = where + " (hopper)";
    HopperGeometry g;
    g.alpha_deg = number(h, "alpha_deg", hw);
    g.orifice_m = number(h, "orifice_m", hw);
    g.z_orifice_m = number_or(h, "z_orifice_m", -1, hw);
    if (g.z_orifice_m < 0) g.z_orifice_m = 0.5 * g.orifice_m * std::tan(g.alpha());
    g.height_m = number_or(h, "height_m", 0, hw);
    g.grain_radius_m = number(h, "grain_radius_m", hw);
    g.radius_spread = number_or(h, "radius_spread", 0, hw);
    g.density_kg_m3 = number(h, "density_kg_m3", hw);
    g.opening_time_s = number_or(h, "opening_time_s", 0, hw);
    g.reinsertion_interval_s = number_or(h, "reinsertion_interval_s", 0.1, hw);
    g.grains = static_cast<long>(number_or(h, "grains", 0, hw));
    if (!(g.alpha_deg > 0 && g.alpha_deg < 90))
      throw AnalysisError(hw + ": alpha_deg must lie in (0, 90)");
    if (!(g.orifice_m > 0 && g.grain_radius_m > 0 && g.density_kg_m3 > 0))
      throw AnalysisError(hw + ": orifice_m, grain_radius_m and density_kg_m3 must be positive");
    r.hopper = g;
  }
  return r;
}

std::vector<DischargeEvent> read_discharge_csv(const std::string& path) {
  std::vector<DischargeEvent> out;
  std::ifstream in(path);
  if (!in) return out;
  std::string line;
  if (!std::getline(in, line)) return out;
  if (!line.empty() && line.back() == '\r') line.pop_back();
  if (line != "time,reinserted,in_hopper")
    throw AnalysisError(path + ": header is \"" + line + "\", expected time,reinserted,in_hopper");
  int lineno = 1;
  while (std::getline(in, line)) {
    ++lineno;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    std::istringstream ss(line);
    DischargeEvent e;
    char c1 = 0, c2 = 0;
    double reins = 0, inh = 0;
    if (!(ss >> e.time >> c1 >> reins >> c2 >> inh) || c1 != ',' || c2 != ',')
      throw AnalysisError(path + ":" + std::to_string(lineno) + ": cannot parse \"" + line + "\"");
    e.reinserted = static_cast<long>(std::llround(reins));
    e.in_hopper = static_cast<long>(std::llround(inh));
    if (!out.empty() && e.time <= out.back().time)
      throw AnalysisError(path + ":" + std::to_string(lineno) + ": times are not increasing");
    out.push_back(e);
  }
  return out;
}

}  // namespace hf::analysis
