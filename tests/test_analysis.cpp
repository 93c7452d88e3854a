// Tests of the analysis stage on synthetic inputs with known answers.
//
// The synthetic run is an exact radial sink flow in the paper's cone (alpha = 60 deg):
//   v = -v0 (rho0/rho)^2 g(phi) s(t) rho_hat,   g(phi) = 1 - (1 - f_w) (phi/phi_w)^2,
// i.e. the wall speed is f_w times the axis speed at the same rho, and s(t) is 0 before the
// opening, then rises as 1 - exp(-(t - t_open)/tau) with a planted 10 Hz modulation
// (1 + eps sin(2 pi 10 (t - t_open))). The flow is divergence-free, so grains placed uniformly
// in the cone stay uniform: each grain moves along its ray with rho^3 decreasing linearly in
// time, and when it falls one diameter below the orifice it is put back at the top of its ray
// (rho^3 wraps). discharge.csv counts those wraps per reinsertion interval. Known answers:
// n = 2 for both profiles; I_LMF(rho) and I_MF from integrating g over the regions; the rate
// from the volume flux times the number density.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numbers>
#include <random>
#include <regex>
#include <sstream>

#include "analysis/analyze.hpp"
#include "analysis/binning.hpp"
#include "analysis/cli.hpp"
#include "analysis/discharge.hpp"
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
#include "analysis/time_series.hpp"
#include "io/snapshot_io.hpp"
#include "run/version.hpp"

namespace fs = std::filesystem;
using namespace hf::analysis;
using nlohmann::json;

namespace {

constexpr double kPi = std::numbers::pi;

struct SynthParams {
  double alpha_deg = 60, D = 0.04, R = 0.005, spread = 0.05, density = 8000;
  double z_top = 0.2;
  int grains = 4000;
  double v0 = 1.0, rho0 = 0.04, f_w = 0.6;
  double t_open = 0.3, t_total = 2.0, snap_dt = 0.01, reins = 0.1;
  double tau = 0.05, eps = 0.05, f_mod = 10;
  unsigned seed = 12345;
  bool hopper = true;
  double noise = 0;  // m/s: Gaussian velocity fluctuation per Cartesian component (mean zero)

  double phi_w() const { return kPi / 2 - alpha_deg * kPi / 180; }
  double z_o() const { return 0.5 * D * std::tan(alpha_deg * kPi / 180); }
  double z_exit() const { return z_o() - 2 * R; }
  // Wall factor: 1 in the core (phi <= phi_1), f_w next to the wall (phi >= phi_2), a smooth
  // step between. phi_1, phi_2 are chosen so that the centre region (one diameter from the
  // axis) lies in the core and the wall region (one diameter from the wall) in the outer zone
  // for every rho of the fit range (rho >= 0.07 m: at most 8.2 deg from the axis or wall).
  double phi_1 = 9 * kPi / 180, phi_2 = 20 * kPi / 180;
  double g(double phi) const {
    const double x = std::clamp((phi - phi_1) / (phi_2 - phi_1), 0.0, 1.0);
    return 1 - (1 - f_w) * x * x * (3 - 2 * x);
  }
  double s(double t) const {
    if (t <= t_open) return 0;
    const double x = t - t_open;
    return (1 - std::exp(-x / tau)) * (1 + eps * std::sin(2 * kPi * f_mod * x));
  }
  // Number density of grains and the volume flux through any shell, per unit s(t).
  double volume() const {
    const double tp = std::tan(phi_w());
    return kPi / 3 * tp * tp * (std::pow(z_top, 3) - std::pow(z_exit(), 3));
  }
  double flux_per_s() const {
    const int n = 20000;
    double I = 0;
    for (int i = 0; i < n; ++i) {
      const double phi = (i + 0.5) / n * phi_w();
      I += g(phi) * std::sin(phi) * phi_w() / n;
    }
    return 2 * kPi * v0 * rho0 * rho0 * I;
  }
  double rate_per_s() const { return grains / volume() * flux_per_s(); }
};

struct SynthRun {
  std::string dir;
  std::vector<double> snap_t, snap_s;  // times and s(t) of the snapshots
};

std::string temp_dir(const std::string& name) {
  const fs::path p =
      fs::temp_directory_path() / ("hf_analysis_test_" + std::to_string(::getpid()) + "_" + name);
  fs::remove_all(p);
  fs::create_directories(p);
  return p.string();
}

void write_run_json(const std::string& dir, const SynthParams& p) {
  json j = {{"format", "hopperflow-run-1"},
            {"dt", 1e-6},
            {"gravity", {0, 0, -10}},
            {"snapshot_interval_s", p.snap_dt}};
  if (p.hopper)
    j["hopper"] = {{"alpha_deg", p.alpha_deg},
                   {"orifice_m", p.D},
                   {"z_orifice_m", p.z_o()},
                   {"height_m", p.z_top},
                   {"grain_radius_m", p.R},
                   {"radius_spread", p.spread},
                   {"density_kg_m3", p.density},
                   {"opening_time_s", p.t_open},
                   {"reinsertion_interval_s", p.reins},
                   {"grains", p.grains}};
  std::ofstream(fs::path(dir) / "run.json") << j.dump(2);
}

SynthRun make_run(const SynthParams& p, const std::string& dir) {
  SynthRun out;
  out.dir = dir;
  fs::create_directories(fs::path(dir) / "snapshots");
  write_run_json(dir, p);
  std::mt19937_64 rng(p.seed);
  std::uniform_real_distribution<double> U(0, 1);
  std::normal_distribution<double> gauss(0, 1);
  const double pw = p.phi_w(), cw = std::cos(pw);
  const int N = p.grains;
  std::vector<double> phi(N), theta(N), u0(N), L(N), lo(N), rad(N);
  for (int i = 0; i < N; ++i) {
    double ph;
    for (;;) {  // uniform in volume: solid angle weighted by the ray length (1/cos^3)
      const double c = 1 - U(rng) * (1 - cw);
      ph = std::acos(c);
      if (U(rng) < std::pow(cw / c, 3)) break;
    }
    phi[i] = ph;
    theta[i] = 2 * kPi * U(rng);
    lo[i] = std::pow(p.z_exit() / std::cos(ph), 3);
    L[i] = std::pow(p.z_top / std::cos(ph), 3) - lo[i];
    u0[i] = lo[i] + U(rng) * L[i];
    rad[i] = p.R * (1 + p.spread * (2 * U(rng) - 1));
  }
  // T(t) = integral of s, tabulated finely (trapezoid).
  const double h = 1e-5;
  const int nT = static_cast<int>(p.t_total / h) + 2;
  std::vector<double> T(nT, 0.0);
  for (int k = 1; k < nT; ++k) T[k] = T[k - 1] + 0.5 * h * (p.s((k - 1) * h) + p.s(k * h));
  auto Tof = [&](double t) {
    const double x = t / h;
    const int k = std::min(nT - 2, static_cast<int>(x));
    return T[k] + (x - k) * (T[k + 1] - T[k]);
  };
  const double c3 = 3 * p.v0 * p.rho0 * p.rho0;
  auto state = [&](int i, double t, double& rho, long& wraps) {
    const double u = u0[i] - c3 * p.g(phi[i]) * Tof(t);
    const double m = std::floor((u - lo[i]) / L[i]);
    rho = std::cbrt(u - m * L[i]);
    wraps = static_cast<long>(-m);
  };
  const int nsnap = static_cast<int>(std::lround(p.t_total / p.snap_dt)) + 1;
  for (int k = 0; k < nsnap; ++k) {
    const double t = k * p.snap_dt;
    hf::Snapshot s;
    s.time = t;
    s.step = static_cast<std::int64_t>(std::llround(t / 1e-6));
    const double st = p.s(t);
    for (int i = 0; i < N; ++i) {
      double rho;
      long w;
      state(i, t, rho, w);
      const double sp = std::sin(phi[i]), cp = std::cos(phi[i]);
      const hf::Vec3 e{sp * std::cos(theta[i]), sp * std::sin(theta[i]), cp};
      const double v = -p.v0 * std::pow(p.rho0 / rho, 2) * p.g(phi[i]) * st;
      s.id.push_back(i);
      s.radius.push_back(rad[i]);
      s.position.push_back(rho * e);
      hf::Vec3 vel = v * e;
      if (p.noise > 0)
        vel += hf::Vec3{p.noise * gauss(rng), p.noise * gauss(rng), p.noise * gauss(rng)};
      s.velocity.push_back(vel);
      s.angular_velocity.push_back({});
    }
    hf::write_snapshot((fs::path(dir) / "snapshots" / hf::snapshot_name(k)).string(), s);
    out.snap_t.push_back(t);
    out.snap_s.push_back(st);
  }
  std::ofstream dc(fs::path(dir) / "discharge.csv");
  dc << "time,reinserted,in_hopper\n";
  std::vector<long> prev(N, 0);
  for (int j = 1;; ++j) {
    const double t = p.t_open + j * p.reins;
    if (t > p.t_total + 1e-9) break;
    long count = 0, inside = 0;
    for (int i = 0; i < N; ++i) {
      double rho;
      long w;
      state(i, t, rho, w);
      count += w - prev[i];
      prev[i] = w;
      if (rho * std::cos(phi[i]) >= p.z_o()) ++inside;
    }
    dc << t << "," << count << "," << inside << "\n";
  }
  return out;
}

// Mean of g over the part of the shell rho in [a, b] inside `region`, weighted by volume,
// and the volume-weighted mean of rho^-2 g (the expected mean speed / (v0 rho0^2 s)).
struct RegionMeans {
  double g = 0, v = 0;
};
template <class Region>
RegionMeans region_means(const SynthParams& p, double a, double b, Region in) {
  const int nr = 200, np = 400;
  double w = 0, wg = 0, wv = 0;
  for (int i = 0; i < nr; ++i) {
    const double rho = a + (i + 0.5) / nr * (b - a);
    for (int j = 0; j < np; ++j) {
      const double phi = (j + 0.5) / np * p.phi_w();
      if (rho * std::cos(phi) < p.z_o() || rho * std::cos(phi) > p.z_top) continue;
      if (!in(rho, phi)) continue;
      const double dv = rho * rho * std::sin(phi);
      w += dv;
      wg += dv * p.g(phi);
      wv += dv * p.g(phi) / (rho * rho);
    }
  }
  return {wg / w, wv / w};
}

json read_json(const std::string& path) {
  std::ifstream in(path);
  json j;
  in >> j;
  return j;
}

struct CsvTable {
  std::vector<std::string> header;
  std::vector<std::vector<double>> rows;
  int col(const std::string& name) const {
    for (std::size_t i = 0; i < header.size(); ++i)
      if (header[i] == name) return static_cast<int>(i);
    ADD_FAILURE() << "no column " << name;
    return 0;
  }
};

CsvTable read_csv(const std::string& path) {
  CsvTable t;
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  std::stringstream hs(line);
  for (std::string c; std::getline(hs, c, ',');) t.header.push_back(c);
  while (std::getline(in, line)) {
    std::stringstream ss(line);
    std::vector<double> r;
    for (std::string c; std::getline(ss, c, ',');)
      r.push_back(c == "nan" ? std::nan("") : std::stod(c));
    t.rows.push_back(r);
  }
  return t;
}

// ---- the shared synthetic run ----------------------------------------------------------
class AnalysisSynthetic : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    params_ = new SynthParams();
    run_ = new SynthRun(make_run(*params_, temp_dir("sink")));
    AnalyzeOptions o;
    o.dir = run_->dir;
    o.plots = false;
    std::ostringstream sink;
    o.log = &sink;
    result_ = new AnalysisResult(analyze(o));
  }
  static void TearDownTestSuite() {
    if (!std::getenv("HF_ANALYSIS_KEEP"))
      fs::remove_all(run_->dir);
    else
      std::cerr << "kept synthetic run " << run_->dir << "\n";
    delete result_;
    delete run_;
    delete params_;
  }
  // Options for another analysis of the suite's run, into its subdirectory `sub`, no figures.
  static AnalyzeOptions options_into(const std::string& sub) {
    AnalyzeOptions o;
    o.dir = run_->dir;
    o.out_dir = run_->dir + "/" + sub;
    o.plots = false;
    return o;
  }
  static SynthParams* params_;
  static SynthRun* run_;
  static AnalysisResult* result_;
};
SynthParams* AnalysisSynthetic::params_ = nullptr;
SynthRun* AnalysisSynthetic::run_ = nullptr;
AnalysisResult* AnalysisSynthetic::result_ = nullptr;

}  // namespace

// ============================================================================================
TEST(AnalysisStats, FormatUncertainty) {
  EXPECT_EQ(format_uncertainty(1.868, 0.003), "1.868(3)");
  EXPECT_EQ(format_uncertainty(2.1763, 0.0049), "2.176(5)");
  EXPECT_EQ(format_uncertainty(1.95, 0.013), "1.950(13)");
  EXPECT_EQ(format_uncertainty(612.4, 8.2), "612(8)");
  EXPECT_EQ(format_uncertainty(1234, 56), "1230(60)");
}

TEST(AnalysisStats, RatioAccumulatorMatchesSnapshotScatter) {
  // Equal counts: the error is the standard error of the per-unit means.
  RatioAccumulator a;
  const std::vector<double> means = {1.0, 2.0, 3.0, 4.0};
  for (double m : means) {
    for (int i = 0; i < 5; ++i) a.add(m);
    a.close_unit();
  }
  EXPECT_DOUBLE_EQ(a.mean(), 2.5);
  const double sd = std::sqrt((1.5 * 1.5 * 2 + 0.5 * 0.5 * 2) / 3.0);
  EXPECT_NEAR(a.error(), sd / 2.0, 1e-12);
  EXPECT_EQ(a.count(), 20);
}

TEST(AnalysisStats, BlockingCoversCorrelatedUnits) {
  // Unit means following an AR(1) process with coefficient 0.9: the naive error is too small
  // by sqrt((1+0.9)/(1-0.9)) = 4.4; the blocked error recovers the true one.
  std::mt19937 rng(5);
  std::normal_distribution<double> N(0, 1);
  RatioAccumulator a;
  const double phi = 0.9;
  const int units = 8192;
  double x = 0;
  for (int u = 0; u < units; ++u) {
    x = phi * x + std::sqrt(1 - phi * phi) * N(rng);
    a.add(10 * (1 + x), 10);  // 10 samples per unit, unit mean 1 + x
    a.close_unit();
  }
  const double truth = std::sqrt((1 + phi) / (1 - phi) / units);
  EXPECT_LT(a.naive_error(), 0.4 * truth);
  EXPECT_GT(a.error(), 0.75 * truth);
  EXPECT_LT(a.error(), 1.5 * truth);
}

TEST(AnalysisStats, RatioErrorCancelsCommonModeFluctuations) {
  // Both regions follow a common 20% fluctuation per unit, plus 1% independent noise each:
  // the ratio scatters by ~1.4%/sqrt(units), far less than independent propagation claims.
  std::mt19937 rng(9);
  std::normal_distribution<double> N(0, 1);
  RatioAccumulator a, b;
  RatioOfMeans r;
  const int units = 400;
  for (int u = 0; u < units; ++u) {
    const double common = 1 + 0.2 * N(rng);
    a.add(20 * 0.6 * common * (1 + 0.01 * N(rng)), 20);
    b.add(30 * 1.0 * common * (1 + 0.01 * N(rng)), 30);
    r.close_unit(a.unit_sum(), a.unit_count(), b.unit_sum(), b.unit_count());
    a.close_unit();
    b.close_unit();
  }
  EXPECT_NEAR(r.ratio(), 0.6, 0.003);
  const double expected = 0.6 * std::sqrt(2.0) * 0.01 / std::sqrt(double(units));
  EXPECT_GT(r.error(), 0.6 * expected);
  EXPECT_LT(r.error(), 1.8 * expected);
  EXPECT_GT(ratio_error(a.mean(), a.error(), b.mean(), b.error()), 8 * r.error());
}

TEST(AnalysisStats, MserFindsTheEndOfATransient) {
  std::mt19937 rng(3);
  std::normal_distribution<double> N(0, 0.05);
  std::vector<double> x;
  for (int i = 0; i < 400; ++i) x.push_back(1 - std::exp(-i / 20.0) + N(rng));
  const Truncation t = mser_truncation(x, 5);
  EXPECT_TRUE(t.reached);
  EXPECT_GE(t.index, 40u);   // 2 time constants: still 13% below
  EXPECT_LE(t.index, 200u);  // and well before the end
}

// ---- the stages alone (docs/analysis.md) --------------------------------------------------
// Stage 3, the steady window, on series made here: after the opening at 0.5 s the mean speed
// relaxes from 6x its steady value with a time constant of 0.3 s (below the noise of 1 % by
// 0.5 + 0.3 ln(500) = 2.4 s), the flux likewise; 1000 snapshots to 10 s.
namespace {
struct SteadyCase {
  std::vector<double> t, speed, count, dt;
};
SteadyCase steady_case(std::size_t n, double t_end) {
  std::mt19937 rng(11);
  std::normal_distribution<double> N(0, 0.01);
  SteadyCase c;
  for (std::size_t k = 0; k < n; ++k) {
    const double t = t_end * double(k + 1) / double(n);
    const double relax = t > 0.5 ? 5 * std::exp(-(t - 0.5) / 0.3) : 0;
    c.t.push_back(t);
    c.speed.push_back(t > 0.5 ? (1 + relax) * (1 + N(rng)) : 0.0);
    c.dt.push_back(k ? t - c.t[k - 1] : 0);
    c.count.push_back(t > 0.5 ? 40 * (1 + relax) * (1 + N(rng)) * c.dt.back() : 0);
  }
  return c;
}
}  // namespace

TEST(AnalysisStage, SteadyWindowFindsTheEndOfTheTransient) {
  const SteadyCase c = steady_case(1000, 10);
  const SteadyWindow w = find_steady_window({c.t, c.speed, c.count, c.dt}, {}, 0.5, {}, {});
  ASSERT_EQ(w.indicators.size(), 2u);  // no discharge record: speed and flux
  for (const Indicator& i : w.indicators) {
    EXPECT_TRUE(i.used) << i.series;
    EXPECT_TRUE(i.reached) << i.series;
  }
  EXPECT_TRUE(w.reached);
  EXPECT_EQ(w.source, "auto");
  EXPECT_TRUE(w.warnings.empty());
  // 3 time constants (5 % above steady, 5 sigma of the noise) at least; well before the end.
  EXPECT_GE(w.t_start, 0.5 + 3 * 0.3);
  EXPECT_LE(w.t_start, 4.0);
  EXPECT_DOUBLE_EQ(w.t_end, 10.0);
  // [k0, k1) is exactly the snapshots inside the window.
  ASSERT_LT(w.k0, w.k1);
  EXPECT_GE(c.t[w.k0], w.t_start - 1e-12);
  EXPECT_LT(c.t[w.k0 - 1], w.t_start - 1e-12);
  EXPECT_EQ(w.k1, c.t.size());
}

TEST(AnalysisStage, SteadyWindowTakesTheUsersEndsAndRefusesEmptyOnes) {
  const SteadyCase c = steady_case(1000, 10);
  const SteadyWindow w = find_steady_window({c.t, c.speed, c.count, c.dt}, {}, 0.5, 3.0, 4.0);
  EXPECT_EQ(w.source, "user");
  EXPECT_EQ(w.k0, 299u);  // t = 3.00 is snapshot 299 (t_k = (k + 1) / 100)
  EXPECT_EQ(w.k1, 400u);  // t = 4.00 is snapshot 399, the last inside
  const SteadyWindow early = find_steady_window({c.t, c.speed, c.count, c.dt}, {}, 0.5, 0.2, {});
  ASSERT_EQ(early.warnings.size(), 1u);
  EXPECT_NE(early.warnings[0].find("before the orifice opens"), std::string::npos);
  EXPECT_THROW(find_steady_window({c.t, c.speed, c.count, c.dt}, {}, 0.5, 4.0, 3.0), AnalysisError);
  EXPECT_THROW(find_steady_window({c.t, c.speed, c.count, c.dt}, {}, 0.5, 4.001, 4.009),
               AnalysisError);  // no snapshot inside
}

TEST(AnalysisStage, SteadyWindowWithTooFewSamplesKeepsTheSecondHalf) {
  const SteadyCase c = steady_case(20, 2.5);  // 16 samples after the opening: MSER not used
  const SteadyWindow w = find_steady_window({c.t, c.speed, c.count, c.dt}, {}, 0.5, {}, {});
  for (const Indicator& i : w.indicators) EXPECT_FALSE(i.used) << i.series;
  EXPECT_FALSE(w.reached);
  EXPECT_DOUBLE_EQ(w.t_start, 0.5 * (0.5 + 2.5));
  ASSERT_EQ(w.warnings.size(), 1u);
  EXPECT_NE(w.warnings[0].find("not clearly reached"), std::string::npos);
}

// Stage 4, the ranges, on a pile made here: 60-degree cone, z_o = 0.04 m, d = 0.01 m; the free
// surface at rho 0.30 m (centre) and 0.28 m (wall), the top grain at 0.32 m; coarse profiles
// that fall as rho^-2 and, for the centre, turn up again above 0.25 m.
TEST(AnalysisStage, RangesFollowThePileAndTheUpturn) {
  HopperGeometry H;
  H.alpha_deg = 60;
  H.z_orifice_m = 0.04;
  H.grain_radius_m = 0.005;
  Regions R;
  R.z_o = H.z_orifice_m;
  R.phi_w = H.phi_wall();
  R.d = 0.01;
  R.center_w = R.wall_w = R.d;
  const std::size_t S = 10;
  std::vector<double> sc(S, 0.30), sw(S, 0.28), top(S, 0.32);
  sc[3] = std::numeric_limits<double>::quiet_NaN();  // a snapshot without a centre surface
  std::vector<std::vector<std::array<double, 4>>> coarse(S);
  for (auto& bins : coarse)
    for (int b = 0; b < 28; ++b) {
      const double rho = R.z_o + (b + 0.5) * R.d;
      const double v = 1e-3 / (rho * rho);
      const double vc = rho > 0.25 ? v * (1 + 40 * (rho - 0.25)) : v;  // +12 % by 0.253 m
      bins.push_back({100 * vc, 100, 100 * v, 100});
    }
  AnalyzeOptions o;
  const Ranges g = find_ranges(o, H, R, {sc, sw, top, coarse, 2, S});
  EXPECT_DOUBLE_EQ(g.surf_c, 0.30);
  EXPECT_DOUBLE_EQ(g.surf_w, 0.28);
  EXPECT_DOUBLE_EQ(g.rho_top, 0.32);
  EXPECT_DOUBLE_EQ(g.surface, 0.28);
  // Grid: from the orifice centre to half a diameter above the top grain, cells of one diameter.
  EXPECT_DOUBLE_EQ(g.grid.rho_lo, 0.04);
  EXPECT_DOUBLE_EQ(g.grid.drho, 0.01);
  EXPECT_EQ(g.grid.nr, 29);  // ceil((0.325 - 0.04) / 0.01)
  EXPECT_EQ(g.prof_bins, 29);
  EXPECT_NEAR(g.grid.np * g.grid.dphi, R.phi_w, 1e-15);
  // Fit range: from the rim + 3 d to the surface - 3 d, cut one bin below the centre's minimum.
  EXPECT_NEAR(g.fit_lo, 0.04 / std::sin(H.alpha()) + 0.03, 1e-12);
  EXPECT_TRUE(std::isfinite(g.upturn[0]));
  EXPECT_FALSE(std::isfinite(g.upturn[1]));      // the wall profile only falls
  EXPECT_NEAR(g.upturn[0], 0.245 - 0.01, 1e-9);  // the minimum's bin centre, less one d
  EXPECT_DOUBLE_EQ(g.fit_hi, g.upturn[0]);
  EXPECT_DOUBLE_EQ(g.mfi_lo, g.fit_lo);
  EXPECT_DOUBLE_EQ(g.mfi_hi, g.fit_hi);
  EXPECT_NEAR(g.bulk_lo, g.fit_lo + (g.fit_hi - g.fit_lo) / 3, 1e-15);
  EXPECT_TRUE(g.warnings.empty());
  // A user's fit end wins over the guard; no grain in the window is an error.
  o.fit_rho_max = parse_length("0.2");
  EXPECT_DOUBLE_EQ(find_ranges(o, H, R, {sc, sw, top, coarse, 2, S}).fit_hi, 0.2);
  std::vector<double> none(S, std::numeric_limits<double>::quiet_NaN());
  EXPECT_THROW(find_ranges(o, H, R, {sc, sw, none, coarse, 2, S}), AnalysisError);
}

// Stage 8, the periodicity check, on series made here (200 Hz sampling, 8 s, unit white noise):
// one with the reinsertion's 10 Hz and its 20 Hz harmonic, one with a 3.7 Hz oscillation, one
// sampled irregularly with a gap, and one too short to judge.
TEST(AnalysisStage, PeriodicityTellsTheForcingFromOtherPeaks) {
  std::mt19937 rng(5);
  std::normal_distribution<double> N(0, 1);
  auto series = [&](const std::string& name, double f1, double a1, double f2, double a2, int n) {
    SeriesSpec s{name, name + " (test)", "m/s", {}, {}};
    for (int i = 0; i < n; ++i) {
      const double t = 0.005 * i;
      s.t.push_back(t);
      s.x.push_back(a1 * std::sin(2 * kPi * f1 * t) + a2 * std::sin(2 * kPi * f2 * t + 1) + N(rng));
    }
    return s;
  };
  std::vector<SeriesSpec> in = {
      series("forced", 10, 0.5, 20, 0.4, 1600), series("other", 3.7, 0.5, 3.7, 0, 1600),
      series("gappy", 10, 0.5, 10, 0, 1600), series("short", 10, 0.5, 10, 0, 6)};
  in[2].t.erase(in[2].t.begin() + 700, in[2].t.begin() + 705);  // 5 samples missing
  in[2].x.erase(in[2].x.begin() + 700, in[2].x.begin() + 705);
  const fs::path out = fs::temp_directory_path() / "hf_periodicity_stage";
  fs::remove_all(out);
  fs::create_directories(out);
  const Periodicity p = periodicity(in, 10.0, SpectrumOptions{}, out.string());
  EXPECT_TRUE(p.forcing_resolvable);
  EXPECT_TRUE(p.forcing_detected);
  ASSERT_EQ(p.forcing_series.size(), 4u);
  EXPECT_TRUE(p.forcing_series[0]["detected"].get<bool>());
  EXPECT_EQ(p.forcing_series[0]["harmonics_detected"], json::array({1, 2}));
  EXPECT_FALSE(p.forcing_series[1]["detected"].get<bool>());
  EXPECT_TRUE(p.forcing_series[2]["detected"].get<bool>());
  EXPECT_FALSE(p.forcing_series[3]["resolvable"].get<bool>());
  ASSERT_TRUE(p.spectra["short"].contains("message"));
  // The 3.7 Hz oscillation is the one other periodicity (noise at a 1e-3 false-alarm level
  // could add one more now and then; this seed gives none).
  ASSERT_EQ(p.other.size(), 1u);
  EXPECT_EQ(p.other[0]["series"], "other");
  EXPECT_NEAR(p.other[0]["frequency_hz"].get<double>(), 3.7, 0.15);
  ASSERT_EQ(p.warnings.size(), 1u);  // the gap was interpolated
  EXPECT_NE(p.warnings[0].find("gappy"), std::string::npos);
  for (const char* f : {"forced", "other", "gappy"})
    EXPECT_TRUE(fs::exists(out / (std::string("spectrum_") + f + ".csv"))) << f;
  EXPECT_FALSE(fs::exists(out / "spectrum_short.csv"));
  EXPECT_EQ(p.peak_lines.size(), 4u);
  fs::remove_all(out);
}

// Stage 7, the orifice flux, on counts made here: snapshots every 0.005 s, 9 and 11 grains in
// turn (2000 grains/s; every interval off the rate by exactly one grain, so the error is
// sqrt(m / (m - 1) m) / T for m intervals over T), then the same with 40 empty intervals (a
// 0.2 s clog) and a 3-interval lull that is too short to count.
TEST(AnalysisStage, OrificeFluxRateErrorAndClogs) {
  const std::size_t S = 401;
  std::vector<double> t, count, dt;
  for (std::size_t k = 0; k < S; ++k) {
    t.push_back(0.005 * k);
    dt.push_back(k ? 0.005 : 0.0);
    count.push_back(k ? (k % 2 ? 9.0 : 11.0) : 0.0);
  }
  // the window: snapshots 100..400, intervals 101..400 (m = 300, T = 1.5 s)
  const OrificeFlux f = orifice_flux(t, count, dt, 100, S, 0.05);
  EXPECT_NEAR(f.rate, 2000.0, 1e-9);
  EXPECT_NEAR(f.rate_err, std::sqrt(300.0 / 299.0 * 300.0) / 1.5, 1e-9);
  EXPECT_EQ(f.series.size(), 300u);
  EXPECT_DOUBLE_EQ(f.series_t.front(), t[101]);
  EXPECT_EQ(f.clogs, 0);
  EXPECT_DOUBLE_EQ(f.clog_threshold, 0.05);  // max(0.05 s, 10 / 2000 = 0.005 s)
  for (std::size_t k = 200; k < 240; ++k) count[k] = 0;
  for (std::size_t k = 300; k < 303; ++k) count[k] = 0;
  const OrificeFlux c = orifice_flux(t, count, dt, 100, S, 0.05);
  EXPECT_EQ(c.clogs, 1);
  EXPECT_NEAR(c.clog_longest, 0.2, 1e-12);
  EXPECT_NEAR(c.clog_total, 0.2, 1e-12);
  EXPECT_LT(c.rate, f.rate);
  // Fewer than two intervals: no rate.
  EXPECT_TRUE(std::isnan(orifice_flux(t, count, dt, 100, 102, 0.05).rate));
}

// Stage 6, the profiles, on accumulators filled here: 20 bins of 1 cm from rho = 0.05 m, 200
// units of 5 samples per bin, centre speeds 1e-3 rho^-2 and wall speeds 0.6 x 1e-3 rho^-1.8
// (I_LMF = 0.6 rho^0.2), 5 % noise; the last bin gets too few samples for the centre.
TEST(AnalysisStage, ProfilesFitTheExponentsAndTheLocalMassFlowIndex) {
  std::mt19937 rng(21);
  std::normal_distribution<double> N(0, 0.05);
  const int bins = 20;
  ProfileAccumulator c(0.05, 0.01, bins), w(0.05, 0.01, bins);
  std::vector<RatioOfMeans> lmf_ratio(bins);
  for (int u = 0; u < 200; ++u) {
    for (int i = 0; i < bins; ++i) {
      const double rho = c.rho_mid(i);
      for (int q = 0; q < 5; ++q) {
        if (i < bins - 1 || u < 2) c.add(rho, 1e-3 * std::pow(rho, -2) * (1 + N(rng)));
        w.add(rho, 0.6e-3 * std::pow(rho, -1.8) * (1 + N(rng)));
      }
    }
    for (int i = 0; i < bins; ++i)
      lmf_ratio[i].close_unit(w.bin(i).unit_sum(), w.bin(i).unit_count(), c.bin(i).unit_sum(),
                              c.bin(i).unit_count());
    c.close_unit();
    w.close_unit();
  }
  const Profiles p = build_profiles(c, w, lmf_ratio, 20, 0.07, 0.2);
  ASSERT_TRUE(p.fit_c.ok);
  ASSERT_TRUE(p.fit_w.ok);
  // Exponents within 4 of their errors, and the errors of the size the noise gives.
  EXPECT_NEAR(p.fit_c.n, 2.0, 4 * p.fit_c.n_err);
  EXPECT_NEAR(p.fit_w.n, 1.8, 4 * p.fit_w.n_err);
  EXPECT_LT(p.fit_c.n_err, 0.02);
  EXPECT_TRUE(std::isnan(p.v_c.back()));  // 10 samples < 20
  EXPECT_TRUE(std::isnan(p.lmf.back()));
  for (int i = 0; i + 1 < bins; ++i) {
    const double expect = 0.6 * std::pow(p.rho[i], 0.2);
    EXPECT_NEAR(p.lmf[i], expect, 4 * p.lmf_err[i]) << "bin " << i;
    EXPECT_GT(p.lmf_err[i], 0.0);
    EXPECT_NEAR(p.n_local_c[i], 2.0, 0.3) << "bin " << i;
  }
  // Extremes and sum over the fit range [0.07, 0.2] m (bins 2..14: centres 0.075..0.195 m).
  EXPECT_EQ(p.lmf_bins, 13);
  EXPECT_NEAR(p.lmf_rho_min, 0.075, 0.021);  // I_LMF rises slowly with rho: lowest near the start
  EXPECT_NEAR(p.lmf_rho_max, 0.195, 0.021);
  EXPECT_LE(p.lmf_min, p.lmf_max);
  EXPECT_NEAR(p.lmf_sum / p.lmf_bins, 0.6 * std::pow(0.135, 0.2), 0.01);
}

// The regions of the in-memory stage tests: a 60-degree cone (phi_w = 30 deg from the axis),
// z_o = 0.04 m, d = 1 cm, centre and wall regions 1 d wide, orifice region 2 cm high.
namespace {
// The block jackknife of the exponent (docs/analysis.md, "Power-law fits"), by Monte Carlo over
// 100 windows of 320 units: 20 bins of 1 cm from rho = 0.05 m, 5 samples per bin and unit with
// 5 % independent noise, and an exponent 2 + delta that wanders as a whole: delta ~ N(0, s) is
// redrawn every 20 units (16 independent values per window, the pivot at rho = 0.12 m so the
// mean speed stays put). The truth is the scatter of the fitted n over the windows; with
// s = 0.05 it is about 0.05 / 4. The jackknife over the 16 batches must match it (RMS within
// 25 %: the truth from 100 windows is known to 7 %, the mean jackknife variance to 3 %), while
// the fit's own error, blind to a coherent tilt, falls short of half of it. With s = 0 (noise
// alone) jackknife and fit agree with the truth alike.
TEST(AnalysisStage, JackknifeSeesAnExponentThatWandersAsAWhole) {
  std::mt19937 rng(5);
  std::normal_distribution<double> N(0, 1);
  const int bins = 20, units = 320, per_batch = 20, windows = 100;
  for (const double s : {0.05, 0.0}) {
    SCOPED_TRACE(s);
    double sum_n = 0, sum_n2 = 0, sum_jk2 = 0, sum_fit2 = 0;
    for (int r = 0; r < windows; ++r) {
      ProfileAccumulator c(0.05, 0.01, bins);
      c.set_batches(units / per_batch);
      double delta = 0;
      for (int u = 0; u < units; ++u) {
        if (u % per_batch == 0) {
          delta = s * N(rng);
          c.set_batch(u / per_batch);
        }
        for (int i = 0; i < bins; ++i) {
          const double rho = c.rho_mid(i);
          for (int q = 0; q < 5; ++q)
            c.add(rho, 0.1 * std::pow(rho / 0.12, -(2 + delta)) * (1 + 0.05 * N(rng)));
        }
        c.close_unit();
      }
      const ProfileAccumulator w = c;
      const Profiles p = build_profiles(c, w, std::vector<RatioOfMeans>(bins), 20, 0.07, 0.2);
      ASSERT_TRUE(p.fit_c.ok);
      ASSERT_EQ(p.fit_c.jackknife_blocks, 16);
      ASSERT_TRUE(std::isfinite(p.fit_c.n_err_jackknife));
      EXPECT_EQ(p.fit_c.n_err, std::max(p.fit_c.n_err_fit, p.fit_c.n_err_jackknife));
      sum_n += p.fit_c.n;
      sum_n2 += p.fit_c.n * p.fit_c.n;
      sum_jk2 += p.fit_c.n_err_jackknife * p.fit_c.n_err_jackknife;
      sum_fit2 += p.fit_c.n_err_fit * p.fit_c.n_err_fit;
    }
    const double mean = sum_n / windows;
    const double truth = std::sqrt((sum_n2 - windows * mean * mean) / (windows - 1));
    const double jk = std::sqrt(sum_jk2 / windows), fit = std::sqrt(sum_fit2 / windows);
    EXPECT_NEAR(mean, 2.0, 4 * truth / std::sqrt(double(windows)));
    EXPECT_NEAR(jk / truth, 1.0, 0.25) << "jackknife " << jk << ", truth " << truth;
    if (s > 0) {
      EXPECT_NEAR(truth, s / 4, 0.3 * s / 4);
      EXPECT_LT(fit, 0.5 * truth) << "fit " << fit << ", truth " << truth;
    } else {
      EXPECT_NEAR(fit / truth, 1.0, 0.25) << "fit " << fit << ", truth " << truth;
    }
  }
}

// The leave-one-out means: each batch's samples come out of the bin's pooled mean exactly.
TEST(AnalysisStage, LeaveOutMeansDropOneBatch) {
  ProfileAccumulator c(0.0, 1.0, 2);
  c.set_batches(3);
  const double q[3][2] = {{1, 10}, {2, 20}, {6, 60}};  // batch b adds q[b][i] to bin i twice
  for (int b = 0; b < 3; ++b) {
    c.set_batch(b);
    for (int i = 0; i < 2; ++i)
      for (int k = 0; k < 2; ++k) c.add(i + 0.5, q[b][i]);
    c.close_unit();
  }
  for (int b = 0; b < 3; ++b) {
    const std::vector<double> m = c.leave_out_means(b, 1);
    for (int i = 0; i < 2; ++i) {
      double sum = 0;
      for (int o = 0; o < 3; ++o) sum += o == b ? 0 : q[o][i];
      EXPECT_DOUBLE_EQ(m[i], sum / 2) << "batch " << b << " bin " << i;
    }
  }
  // Bins below min_samples (6 here) and batches out of range are NaN.
  EXPECT_TRUE(std::isnan(c.leave_out_means(0, 7)[0]));
  EXPECT_TRUE(std::isnan(c.leave_out_means(3, 1)[0]));
}

Regions stage_regions() {
  Regions R;
  R.z_o = 0.04;
  R.phi_w = kPi / 6;
  R.d = 0.01;
  R.center_w = R.wall_w = 0.01;
  R.orifice_h = 0.02;
  R.phi_slack = 0.05;
  return R;
}
}  // namespace

// Stage 5, the binning, on snapshots made in memory: a 60-degree cone (phi_w = 30 deg) with
// z_o = 0.04 m, 20 profile bins of 1 cm. In each bin two grains on the axis move towards the
// vertex at v = 1e-3 / rho^2 with +-v sideways (speed sqrt(2) v, mean velocity v), one grain
// 5 mm from the wall moves at v / 2 towards the vertex, and a fast grain below the orifice plane
// must not count. 10 snapshots, window [2, 10), error units of 2 snapshots.
TEST(AnalysisStage, BinningCountsEachGrainWhereItBelongs) {
  const Regions R = stage_regions();
  Ranges g;
  g.grid.rho_lo = 0.04;
  g.grid.drho = 0.01;
  g.grid.nr = 20;
  g.grid.np = 12;
  g.grid.dphi = R.phi_w / 12;
  g.prof_bin = 0.01;
  g.prof_bins = 20;
  g.mfi_lo = 0.08;
  g.mfi_hi = 0.2;
  g.mfi_cw = g.mfi_ww = 0.01;
  g.bulk_lo = 0.1;
  g.bulk_hi = 0.15;
  auto v_of = [](double rho) { return 1e-3 / (rho * rho); };
  hf::Snapshot snap;
  for (int i = 0; i < 20; ++i) {
    const double rho = 0.045 + 0.01 * i, v = v_of(rho);
    for (double side : {1.0, -1.0}) {
      snap.id.push_back(snap.id.size());
      snap.position.push_back({0, 0, rho});
      snap.velocity.push_back({side * v, 0, -v});
    }
    const double phi = R.phi_w - 0.005 / rho;  // 5 mm from the wall
    const hf::Vec3 er{std::sin(phi), 0, std::cos(phi)};
    snap.id.push_back(snap.id.size());
    snap.position.push_back(rho * er);
    snap.velocity.push_back(-0.5 * v * er);
  }
  snap.id.push_back(snap.id.size());
  snap.position.push_back({0, 0, 0.02});  // below the orifice plane
  snap.velocity.push_back({0, 0, -5});
  snap.radius.assign(snap.id.size(), 0.005);
  snap.angular_velocity.assign(snap.id.size(), hf::Vec3{});
  int visits = 0;
  const SnapshotSource source = [&](std::size_t a, std::size_t b, const auto& visit) {
    for (std::size_t k = a; k < b; ++k, ++visits) visit(k, snap);
  };
  for (const char* quantity : {"speed", "velocity"}) {
    SCOPED_TRACE(quantity);
    visits = 0;
    const Binned bn = bin_steady(source, 2, 10, 10, R, g, quantity, 2, 4);
    const bool velocity = std::string(quantity) == "velocity";
    EXPECT_EQ(visits, velocity ? 16 : 8);  // the velocity takes a pass for the directions
    EXPECT_EQ(bn.units, 4);
    EXPECT_TRUE(bn.warnings.empty());
    // 8 snapshots in 4 jackknife batches of 2: every batch holds a quarter of each bin, and
    // (the snapshots being identical) leaving one out keeps the mean.
    EXPECT_EQ(bn.jackknife_blocks, 4);
    for (int b = 0; b < 4; ++b) {
      const std::vector<double> m = bn.prof_c.leave_out_means(b, 1);
      for (int i = 0; i < 20; ++i)
        EXPECT_NEAR(m[i], bn.prof_c.bin(i).mean(), 1e-12 * bn.prof_c.bin(i).mean()) << i;
    }
    // More batches than snapshots: no jackknife, and a warning that says so.
    const Binned few = bin_steady(source, 2, 10, 10, R, g, quantity, 2, 16);
    EXPECT_EQ(few.jackknife_blocks, 0);
    ASSERT_EQ(few.warnings.size(), 1u);
    EXPECT_NE(few.warnings[0].find("jackknife"), std::string::npos);
    for (int i = 0; i < 20; ++i) {
      const double v = v_of(0.045 + 0.01 * i);
      EXPECT_EQ(bn.prof_c.bin(i).count(), 16.0) << "bin " << i;
      EXPECT_EQ(bn.prof_w.bin(i).count(), 8.0) << "bin " << i;
      EXPECT_NEAR(bn.prof_c.bin(i).mean(), (velocity ? 1.0 : std::sqrt(2.0)) * v, 1e-12 * v);
      EXPECT_NEAR(bn.prof_w.bin(i).mean(), 0.5 * v, 1e-12 * v);
      EXPECT_NEAR(bn.lmf_ratio[i].ratio(), velocity ? 0.5 : 0.5 / std::sqrt(2.0), 1e-12);
    }
    // Mass Flow Index regions: bins with rho in [0.08, 0.2] m, i.e. 4..15.
    EXPECT_EQ(bn.mfi_c.count(), 12 * 2 * 8.0);
    EXPECT_EQ(bn.mfi_w.count(), 12 * 8.0);
    double field_samples = 0;
    for (int c = 0; c < g.grid.cells(); ++c) field_samples += bn.field.own(c).count();
    EXPECT_EQ(field_samples, 60 * 8.0);
    // Bulk speed: |v| of the grains with rho in [0.1, 0.15] m (bins 6..10), per snapshot.
    double sum = 0;
    for (int i = 6; i <= 10; ++i) sum += (2 * std::sqrt(2.0) + 0.5) * v_of(0.045 + 0.01 * i);
    for (std::size_t k = 0; k < 10; ++k) {
      if (k < 2) {
        EXPECT_TRUE(std::isnan(bn.bulk_speed[k]));
      } else {
        EXPECT_NEAR(bn.bulk_speed[k], sum / 15, 1e-12);
      }
    }
  }
}

// Stage 6b, the Mass Flow Index, on accumulators filled by hand: 20 units of 10 samples, the
// wall's speed a fixed fraction f of the centre's (which fluctuates from unit to unit). I_MF is
// the ratio of the pooled means, exactly f; its error is the ratio's blocked error, which is
// ~0 here since the fluctuation is common to both regions; below 0.3 it is funnel flow, and
// without wall samples it is undetermined.
TEST(AnalysisStage, MassFlowIndexIsTheWallOverCentreRatioAndNamesTheRegime) {
  for (double f : {0.5, 0.2}) {
    SCOPED_TRACE(f);
    RatioAccumulator c, w;
    RatioOfMeans ratio;
    for (int u = 0; u < 20; ++u) {
      const double v = 1.0 + 0.1 * std::sin(u);
      for (int k = 0; k < 10; ++k) {
        c.add(v);
        w.add(f * v);
      }
      ratio.close_unit(w.unit_sum(), w.unit_count(), c.unit_sum(), c.unit_count());
      c.close_unit();
      w.close_unit();
    }
    const MassFlowIndex m = mass_flow_index(c, w, ratio);
    EXPECT_NEAR(m.value, f, 1e-14);
    EXPECT_EQ(m.v_center, c.mean());
    EXPECT_EQ(m.v_wall, w.mean());
    EXPECT_EQ(m.samples_center, 200.0);
    EXPECT_EQ(m.error, ratio.error());
    EXPECT_LT(m.error, 1e-6);
    EXPECT_GT(m.v_center_err, 1e-3);  // each mean alone fluctuates
    EXPECT_EQ(m.regime, f < 0.3 ? "funnel flow" : "mass flow");
  }
  RatioAccumulator c, w;
  c.add(1.0);
  c.close_unit();
  w.close_unit();
  const MassFlowIndex m = mass_flow_index(c, w, RatioOfMeans{});
  EXPECT_TRUE(std::isnan(m.value));
  EXPECT_EQ(m.regime, "undetermined");
}

// Stage 9, the CSV outputs: field.csv has a row per cell and marks the cells with fewer than
// min_samples samples (NaN values); its v range is over the valid cells' smoothed means. A
// file that cannot be written is an AnalysisError naming it, and leaves nothing behind.
TEST(AnalysisStage, FieldCsvMarksSparseCellsAndAFailedWriteNamesTheFile) {
  PolarGrid g;
  g.rho_lo = 0.04;
  g.drho = 0.01;
  g.nr = 3;
  g.np = 2;
  g.dphi = 0.1;
  FieldAccumulator field(g);
  for (int unit = 0; unit < 4; ++unit) {
    for (int c = 0; c < g.cells(); ++c)
      for (int k = 0; k < (c == 5 ? 1 : 6); ++k) field.add(c, 0.1 * (c + 1), -1, 0, 0);
    field.close_unit();
  }
  const fs::path dir = fs::temp_directory_path() / ("hf_field_csv_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const FieldStats st = write_field_csv((dir / "field.csv").string(), g, field, 20);
  EXPECT_EQ(st.marked, 1);  // cell 5 has 4 samples
  std::ifstream in(dir / "field.csv");
  std::string line;
  std::vector<std::string> rows;
  while (std::getline(in, line)) rows.push_back(line);
  ASSERT_EQ(rows.size(), 7u);
  EXPECT_EQ(rows[0].rfind("i_rho,i_phi,rho_lo,", 0), 0u);
  EXPECT_NE(rows[6].find(",nan,"), std::string::npos) << rows[6];  // the marked cell
  EXPECT_EQ(rows[6].substr(rows[6].size() - 2), ",0");
  double lo = 1e9, hi = -1e9;
  for (int c = 0; c < 5; ++c) {
    lo = std::min(lo, field.smoothed(c).mean());
    hi = std::max(hi, field.smoothed(c).mean());
  }
  EXPECT_EQ(st.v_min, lo);
  EXPECT_EQ(st.v_max, hi);
  const std::string missing = (dir / "no_such_dir" / "field.csv").string();
  try {
    write_field_csv(missing, g, field, 20);
    ADD_FAILURE() << "a write into a missing directory succeeded";
  } catch (const AnalysisError& e) {
    EXPECT_NE(std::string(e.what()).find(missing), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(missing));
  fs::remove_all(dir);
}

// Stage 2, pass 1, on three snapshots made in memory (z_o = 0.04 m, d = 1 cm): grain 0 leaves
// through the orifice between snapshots 0 and 1, grain 2 is reinserted on top between 1 and 2
// (a jump of more than 5 d), grain 3 stays below the orifice plane, grain 4 lies by the wall;
// snapshot 1's rows are in reverse id order.
TEST(AnalysisStage, TimeSeriesCountsCrossingsAndReinsertions) {
  const Regions R = stage_regions();
  const double pw = R.phi_w - 0.02;  // 4 mm from the wall at rho = 0.2 m
  const std::vector<std::vector<hf::Vec3>> pos = {{{0, 0, 0.045},
                                                   {0, 0, 0.105},
                                                   {0.02, 0, 0.06},
                                                   {0, 0, 0.02},
                                                   {0.2 * std::sin(pw), 0, 0.2 * std::cos(pw)}},
                                                  {{0, 0, 0.03},
                                                   {0, 0, 0.105},
                                                   {0.02, 0, 0.06},
                                                   {0, 0, 0.02},
                                                   {0.2 * std::sin(pw), 0, 0.2 * std::cos(pw)}},
                                                  {{0, 0, 0.01},
                                                   {0, 0, 0.105},
                                                   {0.02, 0, 0.30},
                                                   {0, 0, 0.02},
                                                   {0.2 * std::sin(pw), 0, 0.2 * std::cos(pw)}}};
  const double speed[5] = {1.0, 0.2, 0.4, 3.0, 0.05};
  std::vector<hf::Snapshot> snaps(3);
  for (int k = 0; k < 3; ++k) {
    hf::Snapshot& s = snaps[k];
    s.time = 0.1 * k;
    for (int g = 0; g < 5; ++g) {
      const int i = k == 1 ? 4 - g : g;  // snapshot 1 in reverse id order
      s.id.push_back(i);
      s.radius.push_back(0.005);
      s.position.push_back(pos[k][i]);
      s.velocity.push_back({0, 0, -speed[i]});
      s.angular_velocity.push_back({});
    }
  }
  const SnapshotSource source = [&](std::size_t a, std::size_t b, const auto& visit) {
    for (std::size_t k = a; k < b; ++k) visit(k, snaps[k]);
  };
  const Pass1 p = first_pass(source, 3, R);
  ASSERT_EQ(p.t.size(), 3u);
  EXPECT_EQ(p.grains_first, 5u);
  EXPECT_NEAR(p.grain_mass, 4.0 / 3.0 * kPi * 1.25e-7, 1e-20);  // the mean volume
  EXPECT_NEAR(p.mean_diameter, 0.01, 1e-15);
  EXPECT_EQ(p.n_hopper, (std::vector<double>{4, 3, 3}));
  EXPECT_TRUE(std::isnan(p.flux_count[0]));
  EXPECT_EQ(p.flux_count[1], 1.0);  // grain 0 through the orifice
  EXPECT_EQ(p.flux_count[2], 1.0);  // grain 2 reinserted
  EXPECT_NEAR(p.flux_dt[1], 0.1, 1e-15);
  EXPECT_NEAR(p.speed[0], (1.0 + 0.2 + 0.4 + 0.05) / 4, 1e-15);
  EXPECT_NEAR(p.orifice_speed[0], (1.0 + 0.4) / 2, 1e-15);  // z_o <= z <= z_o + 2 cm
  EXPECT_TRUE(std::isnan(p.orifice_speed[2]));
  EXPECT_GE(p.surf_c[0], 0.045);
  EXPECT_LE(p.surf_c[0], 0.105);
  EXPECT_NEAR(p.surf_w[0], 0.2, 1e-12);
  EXPECT_GT(p.rho_top[2], 0.25);
  // Coarse profiles: grain 1 in bin (0.105 - z_o) / d = 6 of the centre, grain 4 in bin 16 of
  // the wall.
  ASSERT_GT(p.coarse[0].size(), 16u);
  EXPECT_EQ(p.coarse[0][6][1], 1.0);
  EXPECT_NEAR(p.coarse[0][6][0], 0.2, 1e-15);
  EXPECT_EQ(p.coarse[0][16][3], 1.0);
  EXPECT_NEAR(p.coarse[0][16][2], 0.05, 1e-15);
}

TEST(AnalysisFit, RecoversExponentAndError) {
  std::mt19937 rng(7);
  std::normal_distribution<double> N(0, 1);
  std::vector<double> rho, v, e;
  for (int i = 0; i < 30; ++i) {
    const double r = 0.05 + 0.01 * i;
    const double sig = 0.01 * 3.0 * std::pow(r, -1.7);
    rho.push_back(r);
    v.push_back(3.0 * std::pow(r, -1.7) + sig * N(rng));
    e.push_back(sig);
  }
  const PowerLawFit f = fit_power_law(rho, v, e, 0.0, 1.0);
  ASSERT_TRUE(f.ok);
  EXPECT_EQ(f.points, 30);
  EXPECT_NEAR(f.n, 1.7, 4 * f.n_err);
  EXPECT_GT(f.n_err, 0.002);
  EXPECT_LT(f.n_err, 0.03);
  EXPECT_NEAR(f.chi2_red, 1.0, 0.6);
  EXPECT_NEAR(f.a, 3.0, 0.3);
  const PowerLawFit few = fit_power_law(rho, v, e, 0.05, 0.061);
  EXPECT_FALSE(few.ok);
}

TEST(AnalysisSpectrum, FindsPlanted10HzPeak) {
  // 10 Hz sine of amplitude 0.3 in unit white noise plus a linear trend, 200 Hz sampling, 8 s.
  std::mt19937 rng(11);
  std::normal_distribution<double> N(0, 1);
  const double dt = 0.005;
  std::vector<double> x;
  for (int i = 0; i < 1600; ++i)
    x.push_back(0.3 * i * dt + 0.3 * std::sin(2 * kPi * 10 * i * dt + 0.4) + N(rng));
  const Spectrum s = power_spectrum(x, dt);
  ASSERT_TRUE(s.message.empty());
  ASSERT_FALSE(s.peaks.empty());
  EXPECT_NEAR(s.peaks[0].frequency_hz, 10.0, s.df);
  EXPECT_NEAR(s.peaks[0].amplitude, 0.3, 0.08);
  EXPECT_LT(s.peaks[0].false_alarm_probability, 1e-3);
  EXPECT_EQ(s.peaks.size(), 1u) << "spurious peak at " << s.peaks.back().frequency_hz << " Hz";
  // Variance normalisation: sum P df ~ variance of the windowed, detrended series (~1.02).
  double tot = 0;
  for (double p : s.psd) tot += p * s.df;
  EXPECT_NEAR(tot, 1.02, 0.1);
}

TEST(AnalysisSpectrum, NoiseAloneRarelyGivesPeaks) {
  // Global false-alarm probability 1%: 40 white and 40 red (AR(1), 0.9) noise series should
  // give about 0.8 detections in all (measured over 1000 series each: 0.7-1.2%).
  int white = 0, red = 0;
  for (unsigned seed = 0; seed < 40; ++seed) {
    std::mt19937 rng(100 + seed);
    std::normal_distribution<double> N(0, 1);
    std::vector<double> x(1024), y(1024);
    double ar = 0;
    for (std::size_t i = 0; i < x.size(); ++i) {
      x[i] = N(rng);
      ar = 0.9 * ar + N(rng);
      y[i] = ar;
    }
    white += power_spectrum(x, 0.005).peaks.empty() ? 0 : 1;
    red += power_spectrum(y, 0.005).peaks.empty() ? 0 : 1;
  }
  EXPECT_LE(white + red, 4) << white << " white, " << red << " red";
}

TEST(AnalysisSpectrum, TooShortSeriesIsReported) {
  const Spectrum s = power_spectrum(std::vector<double>(8, 1.0), 0.01);
  EXPECT_FALSE(s.message.empty());
  EXPECT_TRUE(s.peaks.empty());
}

TEST(AnalysisDischarge, RateAndErrorFromEvents) {
  std::vector<DischargeEvent> ev;
  for (int j = 1; j <= 20; ++j) ev.push_back({0.5 + 0.1 * j, (j % 2) ? 90 : 110, 5000});
  const DischargeRate r = discharge_rate(ev, 0.5, 0.7, 10.0);  // intervals starting >= 0.7
  ASSERT_TRUE(r.ok);
  EXPECT_EQ(r.intervals, 18);
  EXPECT_NEAR(r.rate, 1000.0, 1e-9);
  // Per-interval deviations +-10 grains: SE = sqrt(18/17 * 18 * 100) / 1.8.
  EXPECT_NEAR(r.rate_err, std::sqrt(18.0 / 17 * 18 * 100) / 1.8, 1e-9);
}

TEST(AnalysisDischarge, BeverlooNumbers) {
  HopperGeometry h;
  h.alpha_deg = 60;
  h.orifice_m = 0.04;
  h.density_kg_m3 = 8000;
  BeverlooOptions o;
  o.hopper_correction = false;
  const double m = 4.0 / 3 * kPi * 0.005 * 0.005 * 0.005 * 8000;
  const BeverlooPrediction b = beverloo(h, 10, m, 0.01, o);
  const double W = 0.58 * 0.6 * 8000 * std::sqrt(10.0) * std::pow(0.04 - 0.015, 2.5);
  EXPECT_NEAR(b.flat_kg_s, W, 1e-12 * W);
  EXPECT_NEAR(b.kg_s, W, 1e-12 * W);
  EXPECT_NEAR(b.grains_s, W / m, 1e-9 * W / m);
  EXPECT_LT(b.kg_s_lo, b.kg_s);
  EXPECT_GT(b.kg_s_hi, b.kg_s);
  o.hopper_correction = true;  // theta = 30 deg < 45 deg: F = (tan 30 tan 45)^-0.35
  const BeverlooPrediction c = beverloo(h, 10, m, 0.01, o);
  EXPECT_NEAR(c.factor, std::pow(std::tan(kPi / 6), -0.35), 1e-12);
  h.alpha_deg = 30;  // theta = 60 deg > 45 deg: flat-bottom behaviour
  EXPECT_DOUBLE_EQ(beverloo(h, 10, m, 0.01, o).factor, 1.0);
}

// ---- full runs on the synthetic sink flow ------------------------------------------------
TEST_F(AnalysisSynthetic, SteadyWindowStartsAfterTheTransient) {
  const json& s = result_->summary["steady_state"];
  const double t0 = s["t_start_s"].get<double>();
  EXPECT_EQ(s["source"], "auto");
  EXPECT_TRUE(s["reached"].get<bool>());
  // Ramp time constant 0.05 s after opening at 0.3 s: the transient is over (< 2%) by 0.5 s.
  EXPECT_GE(t0, params_->t_open + 0.05);
  EXPECT_LE(t0, params_->t_open + 0.6);
  EXPECT_NEAR(s["t_end_s"].get<double>(), params_->t_total, 1e-9);
}

TEST_F(AnalysisSynthetic, PowerLawExponentsAreTwo) {
  // Tolerance 0.05 on n: bins of one diameter bias the exponent by O((drho/rho)^2/6) < 0.01.
  const json& f = result_->summary["fits"];
  ASSERT_TRUE(f["center"]["ok"].get<bool>());
  ASSERT_TRUE(f["wall"]["ok"].get<bool>());
  for (const char* which : {"center", "wall"}) {
    const double n = f[which]["n"].get<double>(), e = f[which]["n_err"].get<double>();
    EXPECT_NEAR(n, 2.0, 0.05) << which;
    EXPECT_GT(e, 0.0) << which;
    EXPECT_LT(e, 0.05) << which;
    EXPECT_GE(f[which]["points"].get<int>(), 8) << which;
    // The jackknife over 16 batches is reported, and n_err is the larger of it and the fit's
    // error. (Here the grains drift slowly through the bins, so which grains sample a bin is
    // correlated over many snapshots and the jackknife comes out 1.5-2.6 times the fit's.)
    EXPECT_EQ(f[which]["jackknife_blocks"].get<int>(), 16) << which;
    const double jk = f[which]["n_err_jackknife"].get<double>();
    const double fit = f[which]["n_err_fit"].get<double>();
    EXPECT_GT(jk, 0.0) << which;
    EXPECT_DOUBLE_EQ(e, std::max(jk, fit)) << which;
  }
}

TEST_F(AnalysisSynthetic, JackknifeBlocksOutOfRangeIsRefusedBeforeAnyOutput) {
  AnalyzeOptions o = options_into("analysis_bad_jackknife");
  o.jackknife_blocks = 2;
  try {
    analyze(o);
    FAIL() << "no error";
  } catch (const AnalysisError& e) {
    EXPECT_NE(std::string(e.what()).find("--jackknife-blocks 2"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(o.out_dir));
}

TEST_F(AnalysisSynthetic, LocalMassFlowIndexMatchesWallFactor) {
  // Expected I_LMF(rho) per bin = <v>_wall / <v>_centre over the exact regions (= f_w here);
  // tolerance 0.02.
  const json& op = result_->summary["options"];
  const double cw = op["center_width_m"].get<double>(), ww = op["wall_width_m"].get<double>();
  const double pw = params_->phi_w();
  const CsvTable t = read_csv(result_->out_dir + "/profiles.csv");
  int checked = 0;
  for (const auto& r : t.rows) {
    if (r[t.col("in_fit_range")] != 1) continue;
    const double a = r[t.col("rho_lo")], b = r[t.col("rho_hi")];
    const RegionMeans c = region_means(
        *params_, a, b, [&](double rho, double phi) { return rho * std::sin(phi) <= cw; });
    const RegionMeans w = region_means(
        *params_, a, b, [&](double rho, double phi) { return rho * std::sin(pw - phi) <= ww; });
    const double expected = w.v / c.v;
    EXPECT_NEAR(r[t.col("lmf")], expected, 0.02) << "rho " << r[t.col("rho")];
    EXPECT_GT(r[t.col("lmf_err")], 0.0);
    EXPECT_LT(r[t.col("lmf_err")], 0.03);
    ++checked;
  }
  EXPECT_GE(checked, 8);
  // With the regions inside the core and the outer zone, the expectation is f_w itself.
  const json& l = result_->summary["local_mass_flow_index"];
  EXPECT_NEAR(l["min"].get<double>(), params_->f_w, 0.03);
  EXPECT_NEAR(l["max"].get<double>(), params_->f_w, 0.03);
}

TEST_F(AnalysisSynthetic, MassFlowIndexAndRegime) {
  const json& m = result_->summary["mass_flow_index"];
  const double lo = m["rho_min_m"].get<double>(), hi = m["rho_max_m"].get<double>();
  const double cw = m["center_width_m"].get<double>(), ww = m["wall_width_m"].get<double>();
  const double pw = params_->phi_w();
  const RegionMeans c = region_means(
      *params_, lo, hi, [&](double rho, double phi) { return rho * std::sin(phi) <= cw; });
  const RegionMeans w = region_means(
      *params_, lo, hi, [&](double rho, double phi) { return rho * std::sin(pw - phi) <= ww; });
  // Pooled over a long rho range, the wall band (volume ~ rho drho) weights the slow top more
  // than the centre cylinder (volume ~ drho) does, so I_MF < f_w even though I_LMF = f_w at
  // every rho: the paper's point about region-dependent indices.
  const double expected = w.v / c.v;
  EXPECT_LT(expected, params_->f_w - 0.03);
  const double value = m["value"].get<double>(), err = m["error"].get<double>();
  EXPECT_NEAR(value, expected, 0.03);
  EXPECT_GT(err, 0.0);
  EXPECT_LT(std::fabs(value - expected), 3 * err + 0.002) << "error " << err;
  EXPECT_EQ(m["regime"], "mass flow");
}

TEST_F(AnalysisSynthetic, DischargeRateMatchesVolumeFlux) {
  // Expected: number density x volume flux x mean s(t) over the window. Tolerance 6%
  // (the count over ~1.5 s of ~2000 grains/s scatters by ~2%).
  const json& d = result_->summary["discharge"];
  ASSERT_TRUE(d["ok"].get<bool>());
  const double t0 = d["t_from_s"].get<double>(), t1 = d["t_to_s"].get<double>();
  double ms = 0;
  const int n = 20000;
  for (int i = 0; i < n; ++i) ms += params_->s(t0 + (i + 0.5) / n * (t1 - t0)) / n;
  const double expected = params_->rate_per_s() * ms;
  const double rate = d["rate_grains_per_s"].get<double>(),
               err = d["rate_grains_per_s_err"].get<double>();
  EXPECT_NEAR(rate, expected, 0.06 * expected);
  EXPECT_GT(err, 0.002 * expected);
  EXPECT_LT(err, 0.08 * expected);
  const double mass = result_->summary["hopper"]["grain_mass_kg"].get<double>();
  EXPECT_NEAR(d["rate_kg_per_s"].get<double>(), rate * mass, 1e-9 * rate * mass);
  // The crossings of the orifice plane seen in the snapshots agree with the record.
  EXPECT_NEAR(d["orifice_flux_grains_per_s"].get<double>(), expected, 0.08 * expected);
  EXPECT_EQ(d["interruptions"]["count"].get<int>(), 0);
  EXPECT_GT(result_->summary["beverloo"]["grains_per_s"].get<double>(), 0.0);
}

TEST_F(AnalysisSynthetic, PlantedReinsertionFrequencyIsDetected) {
  const json& sp = result_->summary["spectra"];
  EXPECT_TRUE(sp["reinsertion_forcing"]["detected"].get<bool>());
  const json& bulk = sp["series"]["bulk_speed"]["peaks"];
  ASSERT_FALSE(bulk.empty());
  EXPECT_NEAR(bulk[0]["frequency_hz"].get<double>(), 10.0, 0.7);
  // Relative amplitude of the planted modulation is 5% of the mean speed.
  // The reinsertion record (10 Hz sampling) cannot resolve 10 Hz and says so.
  bool found = false;
  for (const auto& s : sp["reinsertion_forcing"]["series"])
    if (s["series"] == "reinsertion") {
      found = true;
      EXPECT_FALSE(s["resolvable"].get<bool>());
    }
  EXPECT_TRUE(found);
  EXPECT_TRUE(sp["other_periodicities"].empty()) << sp["other_periodicities"].dump();
}

TEST_F(AnalysisSynthetic, VelocityFieldValuesAndMarkedCells) {
  const CsvTable t = read_csv(result_->out_dir + "/field.csv");
  const json& f = result_->summary["field"];
  ASSERT_EQ(t.rows.size(), f["cells"].get<std::size_t>());
  const int np = f["phi_bins"].get<int>();
  const double drho = f["rho_cell_m"].get<double>(),
               dphi = f["phi_cell_deg"].get<double>() * kPi / 180;
  // Mean s(t) over the steady snapshots.
  const double t0 = result_->summary["steady_state"]["t_start_s"].get<double>();
  double ms = 0;
  int ns = 0;
  for (std::size_t k = 0; k < run_->snap_t.size(); ++k)
    if (run_->snap_t[k] >= t0 - 1e-12) {
      ms += run_->snap_s[k];
      ++ns;
    }
  ms /= ns;
  int checked = 0, marked = 0, empty_next_to_full = 0;
  for (const auto& r : t.rows) {
    const double rho = r[t.col("rho")], v = r[t.col("v")];
    const bool valid = r[t.col("valid")] == 1;
    if (!valid) {
      ++marked;
      EXPECT_TRUE(std::isnan(v));
      if (r[t.col("samples")] == 0 && r[t.col("samples_smoothed")] > 0) ++empty_next_to_full;
      continue;
    }
    EXPECT_GE(r[t.col("samples")], 20);
    // Interior cells well inside the pile: compare with the exact 3x3-block average.
    const int i = static_cast<int>(r[t.col("i_rho")]), j = static_cast<int>(r[t.col("i_phi")]);
    if (rho > 0.08 && rho < 0.16 && j >= 1 && j <= np - 2) {
      const double a = r[t.col("rho_lo")] - drho, b = r[t.col("rho_hi")] + drho;
      const double p0 = (j - 1) * dphi, p1 = (j + 2) * dphi;
      const RegionMeans m =
          region_means(*params_, a, b, [&](double, double phi) { return phi >= p0 && phi < p1; });
      const double expected = params_->v0 * params_->rho0 * params_->rho0 * m.v * ms;
      EXPECT_NEAR(v, expected, 0.04 * expected) << "cell " << i << "," << j;
      ++checked;
    }
  }
  EXPECT_GT(checked, 20);
  EXPECT_EQ(marked, f["cells_marked"].get<int>());
  EXPECT_GT(marked, 0);  // above the flat top at the axis there are no grains
  // Cells without grains but with filled neighbours are marked, not filled from neighbours.
  EXPECT_GT(empty_next_to_full, 0);
}

TEST_F(AnalysisSynthetic, GridBeyondThePileIsMarked) {
  AnalyzeOptions o = options_into("analysis_wide");
  o.rho_max = Length::m(0.35);  // the pile ends at rho = z_top / cos(phi) <= 0.231 m
  o.min_samples = 5;
  std::ostringstream sink;
  o.log = &sink;
  const AnalysisResult r = analyze(o);
  const CsvTable t = read_csv(r.out_dir + "/field.csv");
  int beyond = 0;
  for (const auto& row : t.rows)
    if (row[t.col("rho_lo")] > 0.24) {
      ++beyond;
      EXPECT_EQ(row[t.col("valid")], 0);
      EXPECT_EQ(row[t.col("samples")], 0);
      EXPECT_TRUE(std::isnan(row[t.col("v")]));
    }
  EXPECT_GT(beyond, 50);
}

TEST_F(AnalysisSynthetic, OutputsAndSummarySchema) {
  for (const char* f : {"summary.json", "summary.txt", "field.csv", "profiles.csv",
                        "timeseries.csv", "discharge_series.csv", "spectrum_orifice_speed.csv",
                        "spectrum_bulk_speed.csv", "spectrum_orifice_flux.csv"})
    EXPECT_TRUE(fs::exists(fs::path(result_->out_dir) / f)) << f;
  const json j = read_json(result_->out_dir + "/summary.json");
  EXPECT_EQ(j["format"], "hopperflow-analysis-1");
  // The build that made the summary: `git describe --always --dirty` (a hex commit, perhaps
  // after a tag and perhaps "-dirty"), or "unknown" outside a git checkout.
  EXPECT_EQ(j["hopperflow_build"], hf::build_id());
  EXPECT_TRUE(std::regex_match(std::string(hf::build_id()),
                               std::regex("unknown|([A-Za-z0-9._-]+-g)?[0-9a-f]{7,40}(-dirty)?")))
      << hf::build_id();
  for (const char* k : {"hopper", "options", "snapshots", "steady_state", "free_surface", "field",
                        "profiles", "fits", "local_mass_flow_index", "mass_flow_index", "discharge",
                        "beverloo", "spectra", "warnings", "figures", "plots"})
    EXPECT_TRUE(j.contains(k)) << k;
  EXPECT_EQ(j["plots"]["status"], "skipped");
  EXPECT_NE(result_->text.find("n_c = "), std::string::npos);
  EXPECT_NE(result_->text.find("I_MF"), std::string::npos);
  EXPECT_NE(result_->text.find("Beverloo"), std::string::npos);
}

TEST_F(AnalysisSynthetic, UserWindowOverridesDetection) {
  AnalyzeOptions o = options_into("analysis_window");
  o.t_start = 1.0;
  o.t_end = 1.5;
  std::ostringstream sink;
  o.log = &sink;
  const AnalysisResult r = analyze(o);
  EXPECT_EQ(r.summary["steady_state"]["source"], "user");
  EXPECT_NEAR(r.summary["steady_state"]["t_start_s"].get<double>(), 1.0, 1e-9);
  EXPECT_NEAR(r.summary["steady_state"]["t_end_s"].get<double>(), 1.5, 1e-9);
  EXPECT_EQ(r.summary["snapshots"]["used"].get<int>(), 51);
}

TEST_F(AnalysisSynthetic, CliRunsAnalyzeAndCompare) {
  CLI::App app;
  register_analysis_commands(app);
  const std::string out = run_->dir + "/analysis_cli";
  std::vector<std::string> args = {
      "hopperflow",    "analyze", run_->dir,        "--out", out,          "--no-plots",
      "--fit-rho-min", "7d",      "--center-width", "0.012", "--phi-bins", "15"};
  std::vector<const char*> argv;
  for (auto& a : args) argv.push_back(a.c_str());
  testing::internal::CaptureStdout();
  app.parse(static_cast<int>(argv.size()), argv.data());
  const std::string printed = testing::internal::GetCapturedStdout();
  EXPECT_NE(printed.find("n_w = "), std::string::npos);
  const json j = read_json(out + "/summary.json");
  EXPECT_NEAR(j["options"]["fit_rho_min_m"].get<double>(),
              7 * j["hopper"]["grain_diameter_m"].get<double>(), 1e-12);
  EXPECT_DOUBLE_EQ(j["options"]["center_width_m"].get<double>(), 0.012);
  EXPECT_EQ(j["field"]["phi_bins"].get<int>(), 15);

  CLI::App app2;
  register_analysis_commands(app2);
  const std::string cmp = run_->dir + "/compare";
  std::vector<std::string> a2 = {"hopperflow", "compare", run_->dir, run_->dir, "--out",     cmp,
                                 "--label",    "first",   "--label", "second",  "--no-plots"};
  std::vector<const char*> argv2;
  for (auto& a : a2) argv2.push_back(a.c_str());
  testing::internal::CaptureStdout();
  app2.parse(static_cast<int>(argv2.size()), argv2.data());
  const std::string printed2 = testing::internal::GetCapturedStdout();
  EXPECT_NE(printed2.find("second"), std::string::npos);
  std::ifstream in(cmp + "/compare.csv");
  std::string line;
  int lines = 0;
  while (std::getline(in, line)) ++lines;
  EXPECT_EQ(lines, 3);
}

TEST(AnalysisQuantity, VelocityModulusIgnoresFluctuationsWhereMeanSpeedCountsThem) {
  // The sink flow with Gaussian velocity noise of 0.1 m/s per component (the flow is
  // 0.07-0.33 m/s over the fit range): |<v>| (--quantity velocity) must give the noise-free
  // profiles, the mean speed <|v|> must not. Noise-free reference: the same flow without noise,
  // analysed as speed (every grain of a bin moves along nearly the same direction, so there
  // <|v|> = |<v>| to the spread of directions within the centre region, < 0.5 %).
  SynthParams p;
  p.t_total = 1.2;
  auto analyse = [&](double noise, const std::string& quantity, const std::string& name) {
    SynthParams q = p;
    q.noise = noise;
    const SynthRun run = make_run(q, temp_dir(name));
    AnalyzeOptions o;
    o.dir = run.dir;
    o.plots = false;
    o.quantity = quantity;
    o.t_start = 0.6;
    std::ostringstream sink;
    o.log = &sink;
    const AnalysisResult r = analyze(o);
    const CsvTable t = read_csv(r.out_dir + "/profiles.csv");
    fs::remove_all(run.dir);
    return t;
  };
  const CsvTable clean = analyse(0, "speed", "q_clean");
  const CsvTable vel = analyse(0.1, "velocity", "q_vel");
  const CsvTable spd = analyse(0.1, "speed", "q_spd");
  int checked = 0;
  for (std::size_t k = 0; k < clean.rows.size(); ++k) {
    const auto& c = clean.rows[k];
    if (c[clean.col("in_fit_range")] != 1) continue;
    for (const char* col : {"v_c", "v_w"}) {
      const double ref = c[clean.col(col)], v = vel.rows[k][vel.col(col)],
                   ve = vel.rows[k][vel.col(std::string(col) + "_err")],
                   sp = spd.rows[k][spd.col(col)];
      // |<v>| within 4 standard errors (noise of 0.1 m/s over a few thousand samples) + 1 %.
      EXPECT_NEAR(v, ref, 4 * ve + 0.01 * ref) << col << " at rho " << c[clean.col("rho")];
      // The mean speed counts the noise: at least 10 % high where the flow is slowest.
      if (ref < 0.15) {
        EXPECT_GT(sp, 1.1 * ref) << col << " at rho " << c[clean.col("rho")];
      }
      ++checked;
    }
  }
  EXPECT_GE(checked, 16);
}

TEST(AnalysisFunnel, LowWallFactorGivesFunnelRegime) {
  // Wall speed a fifth of the centre speed: I_LMF = 0.2 in the fit range, I_MF below 0.3.
  SynthParams p;
  p.f_w = 0.2;
  p.grains = 2500;
  p.t_total = 1.3;
  p.eps = 0;
  const SynthRun run = make_run(p, temp_dir("funnel"));
  AnalyzeOptions o;
  o.dir = run.dir;
  o.plots = false;
  std::ostringstream sink;
  o.log = &sink;
  const AnalysisResult r = analyze(o);
  EXPECT_NEAR(r.summary["local_mass_flow_index"]["min"].get<double>(), 0.2, 0.02);
  EXPECT_NEAR(r.summary["local_mass_flow_index"]["max"].get<double>(), 0.2, 0.02);
  EXPECT_LT(r.summary["mass_flow_index"]["value"].get<double>(), 0.3);
  EXPECT_EQ(r.summary["mass_flow_index"]["regime"], "funnel flow");
  EXPECT_NE(r.text.find("funnel flow"), std::string::npos);
  // Without the planted modulation nothing periodic is claimed.
  EXPECT_FALSE(r.summary["spectra"]["reinsertion_forcing"]["detected"].get<bool>());
  EXPECT_TRUE(r.summary["spectra"]["other_periodicities"].empty())
      << r.summary["spectra"]["other_periodicities"].dump();
  fs::remove_all(run.dir);
}

TEST_F(AnalysisSynthetic, FiguresWhenMatplotlibIsAvailable) {
  if (std::system("/usr/bin/python3 -c 'import matplotlib, numpy' >/dev/null 2>&1") != 0 &&
      std::system("python3 -c 'import matplotlib, numpy' >/dev/null 2>&1") != 0)
    GTEST_SKIP() << "no python3 with matplotlib";
  AnalyzeOptions o;
  o.dir = run_->dir;
  o.out_dir = run_->dir + "/analysis_fig";
  std::ostringstream sink;
  o.log = &sink;
  const AnalysisResult r = analyze(o);
  EXPECT_EQ(r.summary["plots"]["status"], "ok") << r.summary["plots"].dump();
  for (const char* f : {"velocity_field.png", "profiles.png", "lmf.png", "spectra.png"}) {
    const fs::path path = fs::path(o.out_dir) / f;
    EXPECT_TRUE(fs::exists(path)) << f;
    if (fs::exists(path)) {
      EXPECT_GT(fs::file_size(path), 10000u) << f;
    }
  }
  EXPECT_EQ(r.figures.size(), 4u);
  EXPECT_NE(r.text.find("velocity_field.png"), std::string::npos);
}

// ---- bad inputs --------------------------------------------------------------------------
TEST(AnalysisInput, MissingRunJsonIsAClearError) {
  const std::string dir = temp_dir("norun");
  AnalyzeOptions o;
  o.dir = dir;
  o.plots = false;
  try {
    analyze(o);
    FAIL() << "no error";
  } catch (const AnalysisError& e) {
    EXPECT_NE(std::string(e.what()).find("run.json"), std::string::npos) << e.what();
  }
  testing::internal::CaptureStderr();
  EXPECT_EQ(run_analyze(o), 2);
  EXPECT_NE(testing::internal::GetCapturedStderr().find("run.json not found"), std::string::npos);
  fs::remove_all(dir);
}

TEST(AnalysisInput, NonHopperRunIsRefused) {
  const std::string dir = temp_dir("nohopper");
  SynthParams p;
  p.hopper = false;
  write_run_json(dir, p);
  AnalyzeOptions o;
  o.dir = dir;
  o.plots = false;
  try {
    analyze(o);
    FAIL() << "no error";
  } catch (const AnalysisError& e) {
    EXPECT_NE(std::string(e.what()).find("needs a hopper run"), std::string::npos) << e.what();
  }
  // Through the command line: exit code 2, raised as CLI::RuntimeError.
  CLI::App app;
  register_analysis_commands(app);
  std::vector<std::string> args = {"hopperflow", "analyze", dir, "--no-plots"};
  std::vector<const char*> argv;
  for (auto& a : args) argv.push_back(a.c_str());
  testing::internal::CaptureStderr();
  try {
    app.parse(static_cast<int>(argv.size()), argv.data());
    FAIL() << "no error";
  } catch (const CLI::RuntimeError& e) {
    EXPECT_EQ(e.get_exit_code(), 2);
  }
  EXPECT_NE(testing::internal::GetCapturedStderr().find("needs a hopper run"), std::string::npos);
  fs::remove_all(dir);
}

TEST(AnalysisInput, RunWithoutSnapshotsAndBadDischargeFile) {
  const std::string dir = temp_dir("nosnap");
  SynthParams p;
  write_run_json(dir, p);
  AnalyzeOptions o;
  o.dir = dir;
  o.plots = false;
  try {
    analyze(o);
    FAIL() << "no error";
  } catch (const AnalysisError& e) {
    EXPECT_NE(std::string(e.what()).find("snapshots"), std::string::npos) << e.what();
  }
  std::ofstream(fs::path(dir) / "discharge.csv") << "t,count\n1,2\n";
  EXPECT_THROW(read_discharge_csv((fs::path(dir) / "discharge.csv").string()), AnalysisError);
  EXPECT_TRUE(read_discharge_csv((fs::path(dir) / "missing.csv").string()).empty());
  fs::remove_all(dir);
}

TEST(AnalysisInput, LengthOptions) {
  EXPECT_DOUBLE_EQ(parse_length("0.02").metres(0.01), 0.02);
  EXPECT_DOUBLE_EQ(parse_length("1.5d").metres(0.01), 0.015);
  EXPECT_THROW(parse_length("abc"), AnalysisError);
  EXPECT_THROW(parse_length("1.5x"), AnalysisError);
}
