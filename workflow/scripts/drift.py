#!/usr/bin/python3
"""Does the steady window settle? Cuts each run's steady window into equal pieces, analyses each
piece on its own over the regions of the whole window (as stationarity.py does with halves), and
fits the wall and centre exponents against time with a constant, a straight line and a
relaxation n(t) = n_inf + A exp(-(t - t0) / tau). Times are also given in turnovers (the
grains in the hopper over the discharge rate of the whole window).

  python3 workflow/scripts/drift.py [--pieces 8] [--engine build/hopperflow] [--results results]
      [--work results/drift] [--out docs/paper/drift.md] [case__preset ...]

Only runs with their snapshots can be cut. A piece already analysed (WORK/<run>/pNN/ with the
same window) is not analysed again, so adding a run reanalyses only that run.
"""
import argparse
import math
import os
import sys

import numpy as np
from scipy.optimize import curve_fit

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import stationarity as S  # noqa: E402  (the same analysis of a window over the same regions)

PAPER_N = (1.868, 2.176)  # the paper's range of exponents (Results)
SERIES = (("n_w", ("fits", "wall", "n"), ("fits", "wall", "n_err")),
          ("n_c", ("fits", "center", "n"), ("fits", "center", "n_err")))


def relax(t, n_inf, amp, tau):
    return n_inf + amp * np.exp(-t / tau)


def fit_series(t, y, e):
    """Weighted fits of y(t) (t from the window's start, s): a constant, a line and a
    relaxation. Each: its parameters with standard errors (scaled by sqrt(chi2/dof) when that
    is above 1, as the scatter then says more than the pieces' own errors) and chi2/dof."""
    t, y, e = (np.asarray(v, float) for v in (t, y, e))
    w = 1 / e**2
    out = {}
    mean = np.sum(w * y) / np.sum(w)
    dof = len(y) - 1
    chi = float(np.sum(w * (y - mean) ** 2) / dof) if dof > 0 else math.nan
    out["constant"] = {"n": float(mean), "n_err": float(math.sqrt(1 / np.sum(w) * max(1, chi))),
                       "chi2_dof": chi}
    if len(y) >= 3:
        A = np.vstack([np.ones_like(t), t]).T
        cov = np.linalg.inv(A.T @ (A * w[:, None]))
        p = cov @ (A.T @ (w * y))
        chi = float(np.sum(w * (y - A @ p) ** 2) / (len(y) - 2))
        err = np.sqrt(np.diag(cov) * max(1, chi))
        out["line"] = {"n0": float(p[0]), "n0_err": float(err[0]), "slope_per_s": float(p[1]),
                       "slope_err": float(err[1]), "chi2_dof": chi}
    if len(y) >= 4:
        span = float(t[-1] - t[0]) or 1.0
        guesses = [(y[-1], y[0] - y[-1], tau) for tau in (0.1 * span, 0.3 * span, span, 3 * span)]
        best = None
        for p0 in guesses:
            try:
                p, cov = curve_fit(relax, t, y, p0=p0, sigma=e, absolute_sigma=True,
                                   bounds=([-np.inf, -np.inf, 1e-3 * span], [np.inf, np.inf, 1e3 * span]),
                                   maxfev=20000)
            except (RuntimeError, ValueError):
                continue
            chi = float(np.sum(((y - relax(t, *p)) / e) ** 2) / (len(y) - 3))
            if best is None or chi < best[2]:
                best = (p, cov, chi)
        if best is not None:
            p, cov, chi = best
            err = np.sqrt(np.abs(np.diag(cov)) * max(1, chi))
            # A tau at its bound or with an error above itself is not measured: the data then
            # hold no curvature, and n_inf is an extrapolation, not a plateau.
            measured = bool(err[2] < p[2] and 1.01e-3 * span < p[2] < 0.99e3 * span)
            out["relaxation"] = {"n_inf": float(p[0]), "n_inf_err": float(err[0]),
                                 "amp": float(p[1]), "amp_err": float(err[1]),
                                 "tau_s": float(p[2]), "tau_err": float(err[2]),
                                 "chi2_dof": chi, "tau_measured": measured}
    return out


def paper_distance(v, e):
    """(v - nearest end of the paper's range) / e; 0 inside it."""
    lo, hi = PAPER_N
    if lo <= v <= hi:
        return 0.0
    return (v - (hi if v > hi else lo)) / e


def piece_rows(run, pieces, fits, turnover_s):
    rows = []
    for k, (lo, hi, s) in enumerate(pieces):
        cells = [S.fmt(S.get(s, vp), S.get(s, ep)) for _, vp, ep in SERIES]
        mid = 0.5 * (lo + hi) - pieces[0][0]
        rows.append(f"| {run if k == 0 else ''} | {lo:.2f}-{hi:.2f} | {mid / turnover_s:.2f} | "
                    + " | ".join(cells) + f" | {S.fmt(S.get(s, ('mass_flow_index', 'value')), S.get(s, ('mass_flow_index', 'error')))}"
                    f" | {S.fmt(S.get(s, ('discharge', 'rate_grains_per_s')), S.get(s, ('discharge', 'rate_grains_per_s_err')))} |")
    return rows


def fit_rows(run, fits, turnover_s):
    rows = []
    for name, _, _ in SERIES:
        f = fits[name]
        c = f["constant"]
        line = f.get("line")
        rel = f.get("relaxation")
        cells = [f"{S.fmt(c['n'], c['n_err'])} ({c['chi2_dof']:.1f})"]
        if line:
            per_turn = line["slope_per_s"] * turnover_s
            z = line["slope_per_s"] / line["slope_err"]
            cells.append(f"{S.fmt(per_turn, line['slope_err'] * turnover_s)} per turnover, "
                         f"z {z:+.1f} ({line['chi2_dof']:.1f})")
        else:
            cells.append("-")
        if rel:
            tau = f"tau {rel['tau_s']:.3g}({rel['tau_err']:.2g}) s"
            state = "" if rel["tau_measured"] else ", tau not measured"
            cells.append(f"n_inf {S.fmt(rel['n_inf'], rel['n_inf_err'])}, {tau}{state} "
                         f"({rel['chi2_dof']:.1f}); from the paper's range "
                         f"{paper_distance(rel['n_inf'], rel['n_inf_err']):+.1f} errors")
        else:
            cells.append("-")
        rows.append(f"| {run} | {name} | " + " | ".join(cells) + " |")
    return rows


def figure(results, out_md):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharex=True)
    for ax, (name, vp, ep) in zip(axes, SERIES):
        ax.axhspan(*PAPER_N, color="0.85", label="the paper's range")
        for run, (pieces, fits, turnover_s) in sorted(results.items()):
            t0 = pieces[0][0]
            t = np.array([0.5 * (lo + hi) - t0 for lo, hi, _ in pieces])
            y = [S.get(s, vp) for _, _, s in pieces]
            e = [S.get(s, ep) for _, _, s in pieces]
            line = ax.errorbar(t / turnover_s, y, e, marker="o", ms=3, lw=0, elinewidth=1,
                               label=run.split("__")[0])
            rel = fits[name].get("relaxation")
            if rel:
                tt = np.linspace(0, t[-1], 100)
                ax.plot(tt / turnover_s, relax(tt, rel["n_inf"], rel["amp"], rel["tau_s"]),
                        color=line[0].get_color(), lw=1)
        ax.set_xlabel("time since the window's start (turnovers)")
        ax.set_ylabel(name)
        ax.set_title(f"{name} piece by piece, relaxation fits ('fast' preset)")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    path = os.path.splitext(out_md)[0] + ".png"
    fig.savefig(path + ".tmp.png", dpi=110)
    os.replace(path + ".tmp.png", path)
    print("figure:", path)
    return os.path.basename(path)


def analyse_piece(engine, run_dir, out, lo, hi, options, step):
    """The piece's analysis, reused when one is there whose window starts and ends within a
    snapshot interval of lo and hi (the analysis starts at the first snapshot at or after lo,
    so its recorded window need not be lo-hi to the digit)."""
    summary = os.path.join(out, "summary.json")
    if os.path.isfile(summary):
        s = S.read_json(summary)
        st = s.get("steady_state", {})
        if (abs(st.get("t_start_s", -1) - lo) <= step * 1.001
                and abs(st.get("t_end_s", -1) - hi) <= step * 1.001):
            return s
    return S.analyse_half(engine, run_dir, out, lo, hi, options)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    S.common_args(ap, "drift", "drift.md", per_run_rows=False)
    ap.add_argument("--pieces", type=int, default=8, help="pieces per steady window (>= 4)")
    a = ap.parse_args()
    if a.pieces < 4:
        sys.exit(f"drift: --pieces {a.pieces}: a relaxation fit needs at least 4 pieces")
    results = {}
    for run, rd in S.run_dirs(a.results, a.runs, "drift"):
        whole = S.read_json(os.path.join(rd, "analysis", "summary.json"))
        t0, t1 = whole["steady_state"]["t_start_s"], whole["steady_state"]["t_end_s"]
        dis = whole["discharge"]
        turnover_s = dis["mean_in_hopper"] / dis["rate_grains_per_s"]
        options = S.same_regions(whole.get("options") or {})
        edges = [round(t0 + (t1 - t0) * k / a.pieces, 6) for k in range(a.pieces + 1)]
        os.makedirs(os.path.join(a.work, run), exist_ok=True)
        step = whole["snapshots"]["interval_s"]
        pieces = [(lo, hi, analyse_piece(a.engine, rd, os.path.join(a.work, run, f"p{k:02d}"),
                                         lo, hi, options, step))
                  for k, (lo, hi) in enumerate(zip(edges[:-1], edges[1:]))]
        t = [0.5 * (lo + hi) - t0 for lo, hi, _ in pieces]
        fits = {name: fit_series(t, [S.get(s, vp) for _, _, s in pieces],
                                 [S.get(s, ep) for _, _, s in pieces])
                for name, vp, ep in SERIES}
        results[run] = (pieces, fits, turnover_s)
        print(f"drift: {run} done ({(t1 - t0) / turnover_s:.2f} turnovers)", file=sys.stderr)
    if not results:
        sys.exit("drift: no run with snapshots to cut")
    png = figure(results, a.out)
    lines = [
        "# Drift: each case's steady window piece by piece",
        "",
        "Written by `workflow/scripts/drift.py` (each piece analysed on its own over the regions "
        "of the whole window, the study's options; 'fast' preset). Time in turnovers = time "
        "since the window's start x rate / grains in the hopper.",
        "",
        "| run | piece (s) | turnovers (mid) | n_w | n_c | I_MF | W (grains/s) |",
        "|---|---|---|---|---|---|---|",
    ]
    for run, (pieces, fits, turnover_s) in sorted(results.items()):
        lines += piece_rows(run, pieces, fits, turnover_s)
    lines += [
        "",
        "Fits over the pieces, weighted by their errors (chi2/dof in brackets; errors scaled by "
        "sqrt(chi2/dof) where it exceeds 1). Relaxation: n(t) = n_inf + A exp(-t / tau); "
        f"the paper's range is {PAPER_N[0]}-{PAPER_N[1]}.",
        "",
        "| run | exponent | constant | line (slope) | relaxation |",
        "|---|---|---|---|---|",
    ]
    for run, (pieces, fits, turnover_s) in sorted(results.items()):
        lines += fit_rows(run, fits, turnover_s)
    lines += ["", f"Figure: `{png}`."]
    S.write_table(a.out, lines)


if __name__ == "__main__":
    main()
