#!/usr/bin/python3
"""paper_figures.py's Beverloo fit: C and k recovered from rates made by the law itself, and a
case whose orifice clogged in its window left out of the fit (ctest paper_figures_beverloo)."""
import math
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..",
                                "workflow", "scripts"))
import paper_figures as PF  # noqa: E402

C_TRUE, K_TRUE = 0.6, 1.2
RHO_B, G, DGRAIN, F = 4800.0, 10.0, 0.01, 1.2


def case(name, D, clog_s=0.0, rate=None):
    W = C_TRUE * RHO_B * math.sqrt(G) * (D - K_TRUE * DGRAIN) ** 2.5 * F if rate is None else rate
    return {"name": name, "summary": {
        "discharge": {"ok": True, "rate_kg_per_s": W, "rate_kg_per_s_err": 0.01 * W,
                      "interruptions": {"count": 1 if clog_s else 0, "total_s": clog_s}},
        "beverloo": {"d_m": DGRAIN, "bulk_density_kg_m3": RHO_B, "factor": F},
        "hopper": {"orifice_m": D, "gravity_m_s2": G}}}


def main():
    flowing = [case(f"D{i}", D) for i, D in enumerate((0.04, 0.06, 0.08, 0.12))]
    clogged = case("clogged", 0.03, clog_s=4.1, rate=0.002)
    failures = []
    fit = PF.beverloo_fit(flowing + [clogged])
    if fit is None:
        sys.exit("FAIL: no fit")
    # Exact rates: the fit must give the law's C and k to rounding, and name the clogged case.
    if abs(fit["C"] - C_TRUE) > 1e-6 * C_TRUE or abs(fit["k"] - K_TRUE) > 1e-6 * K_TRUE:
        failures.append(f"C, k = {fit['C']}, {fit['k']}, expected {C_TRUE}, {K_TRUE}")
    if fit.get("excluded_clogged") != ["clogged"] or fit.get("cases") != 4:
        failures.append(f"excluded {fit.get('excluded_clogged')}, cases {fit.get('cases')}")
    # The same point as a flowing case must pull the fit away (else the exclusion is untested).
    pulled = PF.beverloo_fit(flowing + [case("flowing", 0.03, rate=0.002)])
    if abs(pulled["C"] - C_TRUE) < 1e-3 and abs(pulled["k"] - K_TRUE) < 1e-3:
        failures.append("a far-off flowing point did not move the fit")
    print(f"fit C = {fit['C']:.9f}, k = {fit['k']:.9f}; with the point fitted C = "
          f"{pulled['C']:.4f}, k = {pulled['k']:.4f}")
    if failures:
        sys.exit("FAIL: " + "; ".join(failures))
    print("OK")


if __name__ == "__main__":
    main()
