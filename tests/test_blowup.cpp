// A time step far too large for the paper's stiffness and damping must stop the run with a message
// that names the likely cause and a safe time step, instead of writing garbage.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <regex>
#include <string>

#include "engine.hpp"
#include "impact.hpp"
#include "io/checkpoint.hpp"
#include "run/observers.hpp"
#include "scene/config.hpp"

namespace {

std::string run_capture(const std::string& cmd, int& code) {
  std::string out;
  FILE* p = popen((cmd + " 2>&1").c_str(), "r");
  char buf[4096];
  while (std::fgets(buf, sizeof buf, p)) out += buf;
  const int st = pclose(p);
  code = WEXITSTATUS(st);
  return out;
}

hf::Engine two_grain_engine(double dt, double speed) {
  hf::Engine e;
  e.params = hf::ParamTable(1);
  e.params.set(0, 0, {5e7, 0.01, 100, 0.1, 0.8, 0.6});
  e.settings.dt = dt;
  e.settings.gravity = {0, 0, 0};
  e.particles.add(0, {0, 0, 0}, {speed / 2, 0, 0}, {}, 0.005, 8000, 0);
  e.particles.add(1, {0.0102, 0, 0}, {-speed / 2, 0, 0}, {}, 0.005, 8000, 0);
  e.init();
  return e;
}

}  // namespace

// At the paper's dt the same collision is healthy all the way through.
TEST(Blowup, PaperTimeStepIsHealthy) {
  hf::Engine e = two_grain_engine(1e-6, 2.0);
  for (int k = 0; k < 20; ++k) {
    e.run(100);
    EXPECT_NO_THROW(e.check_health());
  }
}

// dt = 2e-4 s is ten times the normal damping time m_eff / (E_eff sqrt(R xi) A) of this collision:
// the explicit step amplifies the damping force and the state leaves physics within a few steps.
TEST(Blowup, HugeTimeStepThrowsWithSafeStep) {
  hf::Engine e = two_grain_engine(2e-4, 2.0);
  bool thrown = false;
  std::string msg;
  for (int k = 0; k < 200 && !thrown; ++k) {
    e.step();
    try {
      e.check_health();
    } catch (const hf::NumericalBlowup& b) {
      thrown = true;
      msg = b.what();
    }
  }
  ASSERT_TRUE(thrown);
  EXPECT_NE(msg.find("time step"), std::string::npos) << msg;
  // The suggested step is about 1/50 of the Hertz collision time: 1e-6..1e-4 s for these grains.
  std::smatch m;
  ASSERT_TRUE(std::regex_search(msg, m, std::regex("safe time step is about ([0-9.e+-]+) s")))
      << msg;
  const double safe = std::stod(m[1]);
  EXPECT_GT(safe, 1e-6);
  EXPECT_LT(safe, 2e-4);
}

// For every integrator: a step far beyond its limit blows up with advice that names the
// integrator and a safe step; rerun at that step, the same collision is healthy throughout and
// the grains separate.
TEST(Blowup, AdviceFollowsTheIntegratorAndItsSafeStepRunsStably) {
  for (hf::Integrator integ :
       {hf::Integrator::kGear, hf::Integrator::kVerlet, hf::Integrator::kImplicitDamping}) {
    SCOPED_TRACE(hf::integrator_name(integ));
    // Two paper grains (E = 1e8 Pa, A = 0.01 s) meeting head-on at 3 m/s.
    const auto make = [&](double dt) {
      return hf_impact::stability_engine(integ, 1e8, 0.01, 0.005, 3.0, dt);
    };
    hf::Engine e = make(5e-4);
    std::string msg;
    for (int k = 0; k < 400 && msg.empty(); ++k) {
      e.step();
      try {
        e.check_health();
      } catch (const hf::NumericalBlowup& b) {
        msg = b.what();
      }
    }
    ASSERT_FALSE(msg.empty()) << "no blow-up at 5e-4 s";
    EXPECT_NE(msg.find(std::string("the ") + hf::integrator_name(integ) + " integrator"),
              std::string::npos)
        << msg;
    std::smatch m;
    ASSERT_TRUE(std::regex_search(msg, m, std::regex("safe time step is about ([0-9.e+-]+) s")))
        << msg;
    const double safe = std::stod(m[1]);
    const double want =
        e.step_limits(std::min(std::max(e.diagnostics().max_speed, 1.0), 10.0)).safe;
    EXPECT_NEAR(safe / want, 1.0, 1e-5);  // printed to 6 digits
    std::printf("%s: advised %.3g s\n", hf::integrator_name(integ), safe);
    hf::Engine f = make(safe);
    const long steps = std::lround(0.03 / safe);  // approach, ~10 ms of contact, separation
    for (long k = 0; k < steps; k += 50) {
      f.run(50);
      ASSERT_NO_THROW(f.check_health()) << "at the advised step, t = " << f.time();
    }
    EXPECT_LT(f.particles.vel[0].x, 0) << "the grains did not separate";
  }
}

// The stability map's small grid (the full map: build/hf_stability_map, docs/trade.md): for
// each integrator, E and A, the impact at 3 m/s stays physical at the predicted safe step, and at
// 20 times the predicted limit it blows up (the prediction is not far too loose) with advice
// whose safe step then runs the impact stably.
TEST(Stability, SmallGridSafeStepsHoldAndFarBeyondTheLimitBlowsUp) {
  for (hf::Integrator integ :
       {hf::Integrator::kGear, hf::Integrator::kVerlet, hf::Integrator::kImplicitDamping})
    for (double E : {1e8, 1e10})  // softer grains overlap > 0.2 R at 3 m/s: not Hertz
      for (double A : {0.0, 0.01}) {
        SCOPED_TRACE(std::string(hf::integrator_name(integ)) + " E = " + std::to_string(E) +
                     " A = " + std::to_string(A));
        const double R = 0.005, v = 3.0;
        const hf::Engine::StepLimits L =
            hf_impact::stability_engine(integ, E, A, R, v, 1e-6).step_limits(v);
        EXPECT_TRUE(hf_impact::impact_stays_physical(integ, E, A, R, v, L.safe))
            << "unstable at the predicted safe step " << L.safe;
        EXPECT_FALSE(hf_impact::impact_stays_physical(integ, E, A, R, v, 20 * L.limit))
            << "still stable at 20x the predicted limit " << L.limit;
      }
}

// Through the CLI: exit code 3, the message on stderr, no blown-up checkpoint written over the
// last good one.
TEST(Blowup, CliStopsWithExitCode3) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / "hf_blowup_test";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const fs::path scene = dir / "scene.toml";
  std::ofstream(scene) << R"([scene]
name = "blowup"
dt = 2e-4
allow_unstable_dt = true
duration = 0.5
gravity = [0, 0, -10]
[output]
diagnostics_interval = 2e-4
checkpoint_interval = 0
[lattice]
count = 64
box_min = [0, 0, 0]
box_max = [0.04, 0.04, 0.1]
spacing = "2.2R"
radius = 0.005
velocity = 1.0
[[plane]]
point = [0, 0, 0]
normal = [0, 0, 1]
)";
  int code = 0;
  const std::string out = run_capture(std::string(HOPPERFLOW_BINARY) + " run " + scene.string() +
                                          " --out " + (dir / "run").string() + " -q",
                                      code);
  EXPECT_EQ(code, 3) << out;
  EXPECT_NE(out.find("numerical blow-up"), std::string::npos) << out;
  EXPECT_NE(out.find("safe time step"), std::string::npos) << out;
  fs::remove_all(dir);
}

// The step limits come from the pairs that can touch: grains of material 0 on a plane of a stiff
// material 1 (E = 1e12 Pa, so the grain-wall E_eff is about E). The wall-wall pair (E_eff =
// 5e11 Pa, a Hertz time 14 times shorter) never occurs and must not set the step: the limits
// equal those of the same scene whose wall-wall pair is soft, and are set by the grain-wall pair
// (shorter than with a wall of the grains' own material).
TEST(Stability, StepLimitsIgnorePairsThatCannotTouch) {
  auto engine = [](double wall_wall_E) {
    hf::Engine e;
    e.params = hf::ParamTable(2);
    const hf::PairParams grain{0.5e8, 0.01, 100, 0.1, 0.8, 0.6};
    hf::PairParams gw = grain, ww = grain;
    gw.E_eff = 1.0 / (1.0 / 1e8 + 1.0 / 1e12);
    ww.E_eff = wall_wall_E;
    e.params.set(0, 0, grain);
    e.params.set(0, 1, gw);
    e.params.set(1, 1, ww);
    e.settings.dt = 1e-6;
    e.settings.integrator = hf::Integrator::kImplicitDamping;
    e.walls.planes.push_back({{0, 0, 0}, {0, 0, 1}, 1, true});
    e.particles.add(0, {0, 0, 0.01}, {}, {}, 0.005, 8000, 0);
    e.init();
    return e.step_limits(3.0);
  };
  const hf::Engine::StepLimits stiff = engine(0.5e12), soft = engine(0.5e8);
  EXPECT_EQ(stiff.limit, soft.limit);
  EXPECT_EQ(stiff.safe, soft.safe);
  // Set by the grain-wall pair: E_eff twice the grains' gives a Hertz time 2^(-2/5) as long.
  hf::Engine same;
  same.params = hf::ParamTable(1);
  same.params.set(0, 0, {0.5e8, 0.01, 100, 0.1, 0.8, 0.6});
  same.settings.dt = 1e-6;
  same.settings.integrator = hf::Integrator::kImplicitDamping;
  same.particles.add(0, {0, 0, 0.01}, {}, {}, 0.005, 8000, 0);
  same.init();
  EXPECT_NEAR(stiff.limit / same.step_limits(3.0).limit, std::pow(2.0, -0.4), 1e-3);
}

// The run loop's observers alone (src/run/observers.hpp). A periodic observer acts at whole
// multiples of its interval, and one with interval 0 never.
TEST(RunObservers, PeriodicActsAtWholeMultiplesOnly) {
  hf::run::EnergyWatch every250(250);
  EXPECT_EQ(every250.next_step(0), 250);
  EXPECT_EQ(every250.next_step(249), 250);
  EXPECT_EQ(every250.next_step(250), 500);
  EXPECT_TRUE(every250.due(500));
  EXPECT_FALSE(every250.due(501));
  hf::run::VtkSeries off(0);
  EXPECT_EQ(off.next_step(7), hf::run::Observer::kNever);
  EXPECT_FALSE(off.due(0));
}

// The energy watch: a dissipative collision passes; velocities scaled by 10 between two checks
// (the signature of an integrator adding energy) stop the run with NumericalBlowup; the same
// jump after restart() (the hopper moved grains by hand) becomes the new baseline.
TEST(RunObservers, EnergyWatchCatchesARiseUnlessGrainsWereMovedByHand) {
  for (bool moved_by_hand : {false, true}) {
    SCOPED_TRACE(moved_by_hand);
    hf::Engine e = two_grain_engine(1e-6, 0.1);
    const hf::SceneSpec spec;
    hf::RunCounters counters;
    const std::filesystem::path dir = std::filesystem::temp_directory_path();
    hf::run::RunLog log;
    hf::run::RunState st(spec, e, nullptr, counters, dir, log);
    hf::run::EnergyWatch watch(10);
    watch.at_start(st);
    e.run(10);
    EXPECT_NO_THROW(watch.after_chunk(st));
    for (hf::Vec3& v : e.particles.vel) v = 10.0 * v;
    e.run(5);
    EXPECT_NO_THROW(watch.after_chunk(st));  // step 15: not due
    e.run(5);
    if (moved_by_hand) {
      watch.restart();
      EXPECT_NO_THROW(watch.after_chunk(st));
      e.run(10);
      EXPECT_NO_THROW(watch.after_chunk(st));  // no rise from the new baseline
    } else {
      EXPECT_THROW(watch.after_chunk(st), hf::NumericalBlowup);
    }
  }
}
