#!/usr/bin/python3
"""Does the steady window settle? Cuts each run's steady window into equal pieces, analyses each
piece on its own over the regions of the whole window (as stationarity.py does with halves), and
fits the wall and centre exponents against time with a constant, a straight line and a
relaxation n(t) = n_inf + A exp(-(t - t0) / tau). Times are also given in turnovers (the
grains in the hopper over the discharge rate of the whole window).

  python3 workflow/scripts/drift.py [--pieces 8] [--engine build/hopperflow] [--results results]
      [--work results/drift] [--archive docs/paper/data] [--out docs/paper/drift.md]
      [case__preset ...]

Only runs with their snapshots can be cut. Each cut run's pieces go to ARCHIVE/<run>/drift.json
(their windows and values, not the analyses), and the page is drawn from every run there, so a
run whose snapshots are gone (another machine) keeps its rows. A piece already analysed
(WORK/<run>/pNN/ over the same window) is not analysed again.
"""
import argparse
import math
import os
import sys

import numpy as np
from scipy.optimize import curve_fit

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import stationarity as S  # noqa: E402  (the same analysis of a window over the same regions)
from run_case import write_json_atomically  # noqa: E402

PAPER_N = (1.868, 2.176)  # the paper's range of exponents (Results)
# stationarity.py's observables by short name (n_c, n_w, I_MF, W): (value path, error path)
PATHS = {label.split()[0]: (vp, ep) for label, vp, ep in S.OBSERVABLES}
SERIES = ("n_w", "n_c")  # what is fitted against time
COLUMNS = SERIES + ("I_MF", "W")  # a piece's cells on the page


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
            # tau is measured only where the data hold a relaxation: an amplitude beyond 3 of
            # its errors and tau within its bounds to better than a factor 2. Otherwise n_inf is
            # an extrapolation or a mean, not a plateau.
            measured = bool(np.all(np.isfinite(err)) and abs(p[1]) > 3 * err[1]
                            and err[2] < 0.5 * p[2] and 1.01e-3 * span < p[2] < 0.99e3 * span)
            out["relaxation"] = {"n_inf": float(p[0]), "n_inf_err": float(err[0]),
                                 "amp": float(p[1]), "amp_err": float(err[1]),
                                 "tau_s": float(p[2]), "tau_err": float(err[2]),
                                 "chi2_dof": chi, "tau_measured": measured,
                                 "span_s": span}
    return out


def paper_distance(v, e):
    """(v - nearest end of the paper's range) / e; 0 inside it."""
    lo, hi = PAPER_N
    if lo <= v <= hi:
        return 0.0
    return (v - (hi if v > hi else lo)) / e


def piece_record(lo, hi, summary):
    """What the page needs of one piece's analysis: its window and each value with its error."""
    rec = {"t_start_s": lo, "t_end_s": hi}
    for name, (vp, ep) in PATHS.items():
        rec[name], rec[name + "_err"] = S.get(summary, vp), S.get(summary, ep)
    return rec


def fits_of(record):
    pieces = record["pieces"]
    t = [0.5 * (p["t_start_s"] + p["t_end_s"]) - pieces[0]["t_start_s"] for p in pieces]
    return {name: fit_series(t, [p[name] for p in pieces], [p[name + "_err"] for p in pieces])
            for name in SERIES}


def piece_rows(run, record):
    rows = []
    pieces, turnover_s = record["pieces"], record["turnover_s"]
    for k, p in enumerate(pieces):
        mid = 0.5 * (p["t_start_s"] + p["t_end_s"]) - pieces[0]["t_start_s"]
        cells = [S.fmt(p[name], p[name + "_err"]) for name in COLUMNS]
        rows.append(f"| {run if k == 0 else ''} | {p['t_start_s']:.2f}-{p['t_end_s']:.2f} | "
                    f"{mid / turnover_s:.2f} | " + " | ".join(cells) + " |")
    return rows


def plateau_reached(fit):
    """Whether the series levels off inside the window, so that the relaxation's n_inf is a
    plateau the pieces reach and not an extrapolation: tau under half the pieces' span (the
    curve within e^-2 of n_inf by the end) and n_inf's error within 10 times the constant's.
    A series that falls as a line through the window gives a tau at its bound or of the order
    of the window, whatever the noise, and then n_inf means nothing."""
    rel = fit.get("relaxation")
    return bool(rel and math.isfinite(rel["n_inf_err"])
                and rel["n_inf_err"] < 10 * fit["constant"]["n_err"]
                and rel["tau_s"] < 0.5 * rel.get("span_s", math.inf))


def significant_line(fit):
    """The line's slope beyond 3 of its errors."""
    line = fit.get("line")
    return bool(line and abs(line["slope_per_s"]) > 3 * line["slope_err"])


def fit_rows(run, fits, turnover_s):
    rows = []
    for name in SERIES:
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
        if rel and not plateau_reached(f):
            if significant_line(f):
                way = "fall" if line["slope_per_s"] < 0 else "rise"
                cells.append(f"no plateau within the window: the pieces {way} as the line, "
                             "n_inf not determined")
            else:
                cells.append("no relaxation resolved: the pieces are the constant within "
                             "their errors")
        elif rel:
            tau = f"tau {rel['tau_s']:.3g} ± {rel['tau_err']:.2g} s"
            state = "" if rel["tau_measured"] else ", tau not measured"
            cells.append(f"n_inf {S.fmt(rel['n_inf'], rel['n_inf_err'])}, {tau}{state} "
                         f"({rel['chi2_dof']:.1f}); from the paper's range "
                         f"{paper_distance(rel['n_inf'], rel['n_inf_err']):+.1f} errors")
        else:
            cells.append("-")
        rows.append(f"| {run} | {name} | " + " | ".join(cells) + " |")
    return rows


def figure(records, all_fits, out_md):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharex=True)
    for ax, name in zip(axes, SERIES):
        ax.axhspan(*PAPER_N, color="0.85", label="the paper's range")
        for run, record in sorted(records.items()):
            pieces, turnover_s = record["pieces"], record["turnover_s"]
            t0 = pieces[0]["t_start_s"]
            t = np.array([0.5 * (p["t_start_s"] + p["t_end_s"]) - t0 for p in pieces])
            line = ax.errorbar(t / turnover_s, [p[name] for p in pieces],
                               [p[name + "_err"] for p in pieces], marker="o", ms=3, lw=0,
                               elinewidth=1, label=run.split("__")[0])
            # The relaxation where its tau is measured and it reaches its plateau (as the
            # table's rows say), else the line where its slope is significant, else the
            # constant, over the pieces' span only (an unmeasured tau can put a curve far off
            # the data before them).
            fit = all_fits[run][name]
            rel, ln = fit.get("relaxation"), fit.get("line")
            tt = np.linspace(t[0], t[-1], 100)
            if rel and rel["tau_measured"] and plateau_reached(fit):
                yy = relax(tt, rel["n_inf"], rel["amp"], rel["tau_s"])
            elif significant_line(fit):
                yy = ln["n0"] + ln["slope_per_s"] * tt
            else:
                yy = np.full_like(tt, all_fits[run][name]["constant"]["n"])
            ax.plot(tt / turnover_s, yy, color=line[0].get_color(), lw=1)
        ax.set_xlabel("time since the window's start (turnovers)")
        ax.set_ylabel(name)
        ax.set_title(f"{name} by piece", fontsize=10)
    fig.suptitle("Curve: the relaxation if tau is measured, else a line if its slope is "
                 "significant, else the mean ('fast' preset)", fontsize=10)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    path = os.path.splitext(out_md)[0] + ".png"
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    fig.savefig(path + ".tmp.png", dpi=110)
    os.replace(path + ".tmp.png", path)
    print("figure:", path)
    return os.path.basename(path)


def cut_run(engine, run, rd, work, n_pieces):
    """The run's record: its turnover time and its pieces (piece_record)."""
    whole = S.read_json(os.path.join(rd, "analysis", "summary.json"))
    t0, t1 = whole["steady_state"]["t_start_s"], whole["steady_state"]["t_end_s"]
    dis = whole["discharge"]
    options = S.same_regions(whole.get("options") or {})
    step = whole["snapshots"]["interval_s"]
    edges = [round(t0 + (t1 - t0) * k / n_pieces, 6) for k in range(n_pieces + 1)]
    os.makedirs(os.path.join(work, run), exist_ok=True)
    tol = 1.001 * step  # the edges are off the snapshot grid (analyse_half)
    pieces = [piece_record(lo, hi, S.analyse_half(engine, rd, os.path.join(work, run, f"p{k:02d}"),
                                                  lo, hi, options, start_tol=tol, end_tol=tol))
              for k, (lo, hi) in enumerate(zip(edges[:-1], edges[1:]))]
    return {"run": run, "window_s": [t0, t1],
            "turnover_s": dis["mean_in_hopper"] / dis["rate_grains_per_s"],
            "options": options, "pieces": pieces}


def stale_note(summary_path, record):
    """Why the record no longer describes the archived case (its window changed since it was
    cut), or None."""
    if not os.path.isfile(summary_path):
        return None
    st = S.read_json(summary_path).get("steady_state", {})
    now = [st.get("t_start_s"), st.get("t_end_s")]
    if None in now or all(abs(x - y) < 1e-6 for x, y in zip(now, record["window_s"])):
        return None
    return (f"cut from the window {record['window_s'][0]:g}-{record['window_s'][1]:g} s, but the "
            f"archived case is now analysed over {now[0]:g}-{now[1]:g} s: run drift.py on it again")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    S.common_args(ap, "drift", "drift.md", per_run_rows=False)
    ap.add_argument("--archive", default=os.path.join("docs", "paper", "data"),
                    help="where each run's drift.json is kept and read back from")
    ap.add_argument("--pieces", type=int, default=8, help="pieces per steady window (>= 4)")
    a = ap.parse_args()
    if a.pieces < 4:
        sys.exit(f"drift: --pieces {a.pieces}: a relaxation fit needs at least 4 pieces")
    for run, rd in S.run_dirs(a.results, a.runs, "drift"):
        record = cut_run(a.engine, run, rd, a.work, a.pieces)
        write_json_atomically(os.path.join(a.archive, run, "drift.json"), record)
        print(f"drift: {run} done ({(record['window_s'][1] - record['window_s'][0]) / record['turnover_s']:.2f} turnovers)",
              file=sys.stderr)
    records = {}
    if os.path.isdir(a.archive):
        for run in sorted(os.listdir(a.archive)):
            path = os.path.join(a.archive, run, "drift.json")
            if os.path.isfile(path):
                records[run] = S.read_json(path)
                stale = stale_note(os.path.join(a.archive, run, "summary.json"), records[run])
                if stale:
                    print(f"drift: {run}: {stale}", file=sys.stderr)
                    records[run]["stale"] = stale
    if not records:
        sys.exit(f"drift: no run cut and no drift.json under {a.archive}")
    all_fits = {run: fits_of(rec) for run, rec in records.items()}
    png = figure(records, all_fits, a.out)
    lines = [
        "# Drift: each case's steady window piece by piece",
        "",
        "Written by `workflow/scripts/drift.py` from `data/<run>/drift.json` (each piece analysed "
        "on its own over the regions of the whole window, the study's options; 'fast' preset). "
        "Time in turnovers = time since the window's start x rate / grains in the hopper.",
        "",
        "| run | piece (s) | turnovers (mid) | n_w | n_c | I_MF | W (grains/s) |",
        "|---|---|---|---|---|---|---|",
    ]
    for run, record in records.items():
        lines += piece_rows(run + (" (stale)" if record.get("stale") else ""), record)
    lines += [
        "",
        "Fits over the pieces, weighted by their errors (chi2/dof in brackets; errors scaled by "
        "sqrt(chi2/dof) where it exceeds 1). Relaxation: n(t) = n_inf + A exp(-t / tau); "
        f"the paper's range is {PAPER_N[0]}-{PAPER_N[1]}.",
        "",
        "| run | exponent | constant | line (slope) | relaxation |",
        "|---|---|---|---|---|",
    ]
    for run, record in records.items():
        lines += fit_rows(run, all_fits[run], record["turnover_s"])
    lines += [f"\n{run} is stale: {rec['stale']}." for run, rec in records.items()
              if rec.get("stale")]
    lines += ["", f"Figure: `{png}`."]
    S.write_table(a.out, lines)


if __name__ == "__main__":
    main()
