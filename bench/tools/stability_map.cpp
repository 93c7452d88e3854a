// The stability map of docs/trade.md: for each integrator, the largest stable time step of a
// head-on impact of two grains (radius R, density 8000 kg/m^3, k_t = 100 N/m, gamma_t = 0.1
// kg/s, mu = 0.5, no gravity: a closed scene) at speed v, over E and A (and R), measured against
// the engine's predicted limit (Engine::step_limits). A step counts as stable when the impact
// runs to separation (or to 3 contact times) with finite state, check_health() passing and the
// total energy never rising above its start by more than 1e-3 relative. The measured limit is the
// largest step of a geometric ladder (ratio 1.25, from 1e-8 s) below which every rung is stable.
// One JSON line per (integrator, E, A, R, v).
//
// Then, for the tangential spring and friction, oblique impacts (1 m/s tangential) over k_t
// (0 to 1e6 N/m) and mu (0 to 1) at the paper's E and A.
//
//   build/hf_stability_map [--quick | --tangential] > docs/stability_map.jsonl
#include <cmath>
#include <cstdio>
#include <cstring>
#include <vector>

#include "impact.hpp"

using hf_impact::impact_stays_physical;
using hf_impact::stability_engine;

namespace {

// One point of the map: the ladder from 1e-8 s up to twice the predicted limit, the predicted
// safe step, one JSON line. k_t, mu and v_t are printed only for the oblique sweep.
void measure(hf::Integrator integ, double E, double A, double R, double v, double k_t, double mu,
             double v_t, bool oblique) {
  const hf::Engine::StepLimits L =
      stability_engine(integ, E, A, R, v, 1e-6, k_t, mu, v_t).step_limits(v);
  double last_ok = 0;
  for (double dt = 1e-8; dt <= 2 * L.limit; dt *= 1.25) {
    if (!impact_stays_physical(integ, E, A, R, v, dt, k_t, mu, v_t)) break;
    last_ok = dt;
  }
  const bool safe_ok = impact_stays_physical(integ, E, A, R, v, L.safe, k_t, mu, v_t);
  std::printf("{\"integrator\": \"%s\", \"E\": %g, \"A\": %g, \"R\": %g, \"v\": %g, ",
              hf::integrator_name(integ), E, A, R, v);
  if (oblique) std::printf("\"k_t\": %g, \"mu\": %g, \"v_t\": %g, ", k_t, mu, v_t);
  std::printf(
      "\"measured_limit\": %.4g, \"predicted_limit\": %.4g, \"predicted_safe\": %.4g, "
      "\"safe_step_stable\": %s}\n",
      last_ok, L.limit, L.safe, safe_ok ? "true" : "false");
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  const bool quick = argc > 1 && std::strcmp(argv[1], "--quick") == 0;
  // --tangential: only the k_t / mu sweep of oblique impacts.
  const bool tangential_only = argc > 1 && std::strcmp(argv[1], "--tangential") == 0;
  const std::vector<double> Es =
      quick ? std::vector<double>{1e8} : std::vector<double>{1e6, 1e7, 1e8, 1e9, 1e10, 1e11};
  const std::vector<double> As =
      quick ? std::vector<double>{0.01} : std::vector<double>{0, 1e-5, 1e-3, 0.01, 0.1};
  struct RV {
    double R, v;
  };
  std::vector<RV> rvs = {{0.005, 3.0}};
  if (!quick) rvs.insert(rvs.end(), {{1e-4, 3.0}, {0.1, 3.0}, {0.005, 10.0}, {0.005, 0.1}});
  for (hf::Integrator integ :
       {hf::Integrator::kGear, hf::Integrator::kVerlet, hf::Integrator::kImplicitDamping})
    for (const RV rv : rvs)
      for (double E : Es)
        for (double A : As) {
          if (tangential_only) continue;
          if ((rv.R != 0.005 || rv.v != 3.0) && !(E == 1e8 && (A == 0.01 || A == 1e-5))) continue;
          measure(integ, E, A, rv.R, rv.v, 100, 0.5, 0, false);
        }
  // The tangential spring and friction: oblique impacts (1 m/s tangential) at the paper's E and A.
  for (hf::Integrator integ :
       {hf::Integrator::kGear, hf::Integrator::kVerlet, hf::Integrator::kImplicitDamping})
    for (double k_t : {0.0, 1e2, 1e4, 1e6})
      for (double mu : {0.0, 0.5, 1.0}) {
        if (quick && (k_t != 1e6 || mu != 1.0)) continue;
        measure(integ, 1e8, 0.01, 0.005, 3.0, k_t, mu, 1.0, true);
      }
  return 0;
}
