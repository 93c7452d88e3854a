// The impact side of the speed/accuracy trade (docs/trade.md): for each integrator and time step,
// head-on impacts of the paper's grains (grain-grain and grain-plane) at 0.01, 0.1, 1 and 3 m/s
// for A = 0.01 s (the paper's) and A = 1e-5 s, against the odeint reference (tests/impact.hpp):
// restitution, peak overlap and contact time. Prints one JSON object per line (or "blew_up").
//
//   build/hf_impact_table > docs/trade_impacts.jsonl
#include <cmath>
#include <cstdio>

#include "impact.hpp"

int main() {
  using namespace hf_impact;
  const hf::Integrator integrators[] = {hf::Integrator::kGear, hf::Integrator::kVerlet,
                                        hf::Integrator::kImplicitDamping};
  const double steps[] = {1e-6, 2e-6, 3e-6, 5e-6, 1e-5, 2e-5, 3e-5, 5e-5};
  for (double A : {kA, 1e-5})
    for (Target tgt : {Target::kGrain, Target::kPlane})
      for (double v : {0.01, 0.1, 1.0, 3.0}) {
        const double m_eff = (tgt == Target::kGrain ? 0.5 : 1.0) * grain_mass();
        const double r_eff = (tgt == Target::kGrain ? 0.5 : 1.0) * kR;
        const double xi_scale = hertz_xi_max(m_eff, r_eff, v);
        const ReferenceImpact ref = reference_impact(A * v / xi_scale);
        const double t_ref = ref.tau_c * xi_scale / v, xi_ref = ref.x_max * xi_scale;
        for (hf::Integrator integ : integrators)
          for (double dt : steps) {
            EngineImpact r;
            bool ok = true;
            try {
              r = engine_impact(tgt, v, paper_pair(A), integ, dt, true, true);
            } catch (const std::exception&) {
              ok = false;
            }
            ok = ok && r.separated && std::isfinite(r.e) && r.e > 0 && r.e < 1;
            std::printf(
                "{\"A\": %g, \"target\": \"%s\", \"v\": %g, \"integrator\": \"%s\", \"dt\": %g, "
                "\"stable\": %s, \"e\": %.8g, \"e_ref\": %.8g, \"t_c\": %.8g, \"t_c_ref\": %.8g, "
                "\"xi_max\": %.8g, \"xi_max_ref\": %.8g}\n",
                A, tgt == Target::kGrain ? "grain" : "plane", v, hf::integrator_name(integ), dt,
                ok ? "true" : "false", ok ? r.e : -1.0, ref.e, ok ? r.t_contact : -1.0, t_ref,
                ok ? r.xi_max : -1.0, xi_ref);
            std::fflush(stdout);
          }
      }
  return 0;
}
