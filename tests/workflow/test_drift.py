#!/usr/bin/python3
"""drift.py's fits on synthetic exponents with known truth (ctest workflow_drift_fits):
- a relaxation n(t) = 2.2 + 0.3 exp(-t / 8 s) sampled at 8 pieces over 30 s with Gaussian noise
  of 0.005: n_inf and tau recovered within 3 of their errors, tau measured, the constant
  rejected (chi2/dof > 10) and the line's slope negative beyond 3 errors;
- a line falling through the whole window (no plateau): the page says n_inf is not
  determined instead of quoting the degenerate relaxation's, and the relaxation's n_inf is
  quoted where there is one;
- a constant 2.5 with the same noise: the line's slope within 3 errors of 0, chi2/dof of the
  constant below 3, and the relaxation not claiming a measured tau with an n_inf away from 2.5;
- the distance to the paper's range: 0 inside, (v - 2.176) / e above, (v - 1.868) / e below;
- the page from the archive alone (no run with snapshots, as on another machine): every run's
  drift.json gives its rows and fits, the figure is written, and a run whose archived case is
  now analysed over another window is marked stale."""
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..",
                                "workflow", "scripts"))
import drift as D  # noqa: E402


def page_from_archive(rng):
    failures = []
    tmp = tempfile.mkdtemp(prefix="drift_test_")
    try:
        os.makedirs(os.path.join(tmp, "results", "runs"))
        for run, n_inf in (("a1_D8R__fast", 2.2), ("a2_D8R__fast", 2.6)):
            pieces = []
            for k in range(8):
                mid = (k + 0.5) * 4.0
                pieces.append({"t_start_s": 1 + 4.0 * k, "t_end_s": 5 + 4.0 * k,
                               "n_w": float(D.relax(mid, n_inf, 0.3, 6.0) + rng.normal(0, 0.005)),
                               "n_w_err": 0.005, "n_c": 2.0, "n_c_err": 0.01, "I_MF": 0.4,
                               "I_MF_err": 0.01, "W": 600.0, "W_err": 3.0})
            os.makedirs(os.path.join(tmp, "data", run))
            with open(os.path.join(tmp, "data", run, "drift.json"), "w") as f:
                json.dump({"run": run, "window_s": [1, 33], "turnover_s": 32.0, "pieces": pieces}, f)
        # a1's archived case is still analysed over the window it was cut from; a2's is not.
        for run, window in (("a1_D8R__fast", (1, 33)), ("a2_D8R__fast", (1, 40))):
            with open(os.path.join(tmp, "data", run, "summary.json"), "w") as f:
                json.dump({"steady_state": {"t_start_s": window[0], "t_end_s": window[1]}}, f)
        out = os.path.join(tmp, "page", "drift.md")
        script = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "workflow",
                              "scripts", "drift.py")
        r = subprocess.run([sys.executable, script, "--results", os.path.join(tmp, "results"),
                            "--archive", os.path.join(tmp, "data"), "--out", out],
                           capture_output=True, text=True)
        if r.returncode != 0:
            return [f"drift.py from the archive failed: {r.stderr}"]
        page = open(out).read()
        for run in ("a1_D8R__fast", "a2_D8R__fast"):
            if page.count(f"| {run} |") + page.count(f"| {run} (stale) |") != 3:
                failures.append(f"page rows of {run}: want its first piece row and 2 fit rows")
        if "| a2_D8R__fast (stale) |" not in page or "a1_D8R__fast (stale)" in page:
            failures.append("a2 (window now 1-40 s) should be marked stale, a1 not:\n" + page)
        if not os.path.isfile(os.path.join(tmp, "page", "drift.png")):
            failures.append("drift.png not written")
        for run, truth in (("a1_D8R__fast", 2.2), ("a2_D8R__fast", 2.6)):
            m = re.search(rf"\| {run} \| n_w \|.*n_inf ([0-9.]+)\(([0-9]+)\)", page)
            if not m:
                failures.append(f"no n_w relaxation row for {run}:\n" + page)
                continue
            digits = len(m.group(1).split(".")[1])
            value, err = float(m.group(1)), int(m.group(2)) * 10.0 ** -digits
            if abs(value - truth) > 3 * err:
                failures.append(f"{run}: page's n_inf {value}({err}), truth {truth}")
        if page.count("tau not measured") != 2:  # the two flat n_c series
            failures.append(f"'tau not measured' {page.count('tau not measured')} times, want 2")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return failures


def main():
    failures = []
    rng = np.random.default_rng(12345)
    t = (np.arange(8) + 0.5) * 30 / 8
    e = np.full(8, 0.005)
    for trial in range(20):
        y = D.relax(t, 2.2, 0.3, 8.0) + rng.normal(0, 0.005, 8)
        f = D.fit_series(t, y, e)
        rel = f["relaxation"]
        if abs(rel["n_inf"] - 2.2) > 3 * rel["n_inf_err"] + 1e-12:
            failures.append(f"trial {trial}: n_inf {rel['n_inf']} +- {rel['n_inf_err']}, truth 2.2")
        if abs(rel["tau_s"] - 8.0) > 3 * rel["tau_err"]:
            failures.append(f"trial {trial}: tau {rel['tau_s']} +- {rel['tau_err']}, truth 8")
        if not rel["tau_measured"]:
            failures.append(f"trial {trial}: tau not measured on a clear relaxation")
        if f["constant"]["chi2_dof"] < 10:
            failures.append(f"trial {trial}: constant chi2/dof {f['constant']['chi2_dof']}")
        if f["line"]["slope_per_s"] > -3 * f["line"]["slope_err"]:
            failures.append(f"trial {trial}: slope {f['line']['slope_per_s']} not negative")
    flat_slopes = 0
    for trial in range(20):
        y = 2.5 + rng.normal(0, 0.005, 8)
        f = D.fit_series(t, y, e)
        line = f["line"]
        if abs(line["slope_per_s"]) > 3 * line["slope_err"]:
            flat_slopes += 1
        if f["constant"]["chi2_dof"] > 3.5:
            failures.append(f"flat trial {trial}: constant chi2/dof {f['constant']['chi2_dof']}")
        rel = f.get("relaxation")
        if rel and rel["tau_measured"] and abs(rel["n_inf"] - 2.5) > 3 * rel["n_inf_err"]:
            failures.append(f"flat trial {trial}: relaxation claims n_inf {rel['n_inf']}")
    if flat_slopes > 1:  # 3 errors: 0.3 % of trials by chance, so at most 1 of 20
        failures.append(f"{flat_slopes} of 20 flat series gave a slope beyond 3 errors")
    # A series that falls as a line through the whole window (a45_D8R's n_w over its first
    # turnover): no plateau, so the page must not quote an n_inf; a clear relaxation has one.
    for trial in range(20):
        t64 = (np.arange(8) + 0.5) * 8.0  # 8 pieces of a 64-s turnover
        y = 2.82 - 0.204 / 64 * t64 + rng.normal(0, 0.02, 8)
        f = D.fit_series(t64, y, np.full(8, 0.02))
        row = D.fit_rows("lin", {"n_w": f, "n_c": f}, 64.0)[0]
        if (D.plateau_reached(f) or not D.significant_line(f)
                or "the pieces fall as the line, n_inf not determined" not in row):
            failures.append(f"linear trial {trial}: plateau {D.plateau_reached(f)}, line "
                            f"{D.significant_line(f)}, row {row}")
        y = D.relax(t, 2.2, 0.3, 8.0) + rng.normal(0, 0.005, 8)
        f = D.fit_series(t, y, e)
        if not D.plateau_reached(f) or "n_inf 2." not in D.fit_rows("rel", {"n_w": f, "n_c": f}, 32.0)[0]:
            failures.append(f"relaxation trial {trial}: its n_inf is not on the page")
    for v, err, want in ((2.0, 0.01, 0.0), (2.276, 0.01, 10.0), (1.768, 0.02, -5.0)):
        got = D.paper_distance(v, err)
        if abs(got - want) > 1e-9:
            failures.append(f"paper_distance({v}, {err}) = {got}, want {want}")
    failures += page_from_archive(rng)
    if failures:
        print("\n".join(failures))
        sys.exit(1)
    print("drift fits: all checks passed")


if __name__ == "__main__":
    main()
