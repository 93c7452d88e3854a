#!/usr/bin/python3
"""Which snapshots did the paper average? The paper's fields and profiles are "averaged over
snapshots from the whole simulation" (5-10 s), which may include the fill's settling with the
orifice closed and the start of the discharge. This script analyses each run over another window
(default: from t = 0, the whole simulation) with the regions of its steady-window analysis, and
tabulates n_c, n_w, I_MF and I_LMF at both ends of the fit range against the steady window.
The other window ends where the steady one does, or at --t-end-max (e.g. 10, the paper's
longest run, for a run made longer than the paper's to cover a turnover).

  python3 workflow/scripts/window_experiment.py [--t-start 0] [--t-end-max T] [--engine build/hopperflow]
      [--results results] [--work results/window_experiment]
      [--out docs/paper/window_whole.md] [case__preset ...]
"""
import argparse
import csv
import json
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import stationarity as S  # noqa: E402  (the same analysis of a window over the same regions)


def lmf_ends(analysis_dir):
    """I_LMF (value, error) at the first and at the last profile bin of the fit range."""
    with open(os.path.join(analysis_dir, "profiles.csv")) as f:
        rows = [r for r in csv.DictReader(f) if r["in_fit_range"] == "1" and r["lmf"] not in ("", "nan")]
    if not rows:
        return None
    pick = lambda r: (float(r["rho"]), float(r["lmf"]), float(r["lmf_err"]))  # noqa: E731
    return pick(rows[0]), pick(rows[-1])


def fmt_lmf(ends):
    if not ends:
        return "-"
    (r0, v0, e0), (r1, v1, e1) = ends
    return f"{S.fmt(v0, e0)} (rho {r0:.2f} m) .. {S.fmt(v1, e1)} ({r1:.2f} m)"


def figure(dirs, t0, out_md):
    """I_LMF(rho) over the steady window (left) and from t0 (right), one curve per run."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharey=True)
    for run, (steady_dir, other_dir, ts, te) in sorted(dirs.items()):
        for ax, d in zip(axes, (steady_dir, other_dir)):
            with open(os.path.join(d, "profiles.csv")) as f:
                rows = [r for r in csv.DictReader(f) if r["in_fit_range"] == "1"
                        and r["lmf"] not in ("", "nan")]
            x = [float(r["rho"]) for r in rows]
            ax.errorbar(x, [float(r["lmf"]) for r in rows], [float(r["lmf_err"]) for r in rows],
                        marker=".", ms=3, lw=1, capsize=0, label=run.split("__")[0])
    axes[0].set_title(f"steady window (from {min(v[2] for v in dirs.values()):g} s)")
    axes[1].set_title(f"from t = {t0:g} s (the fill's settling included)")
    for ax in axes:
        ax.axhline(1.0, color="0.6", lw=0.8)
        ax.set_xlabel("rho (m)")
        ax.set_ylim(0, 1.6)
    axes[0].set_ylabel("I_LMF = v_w / v_c  (|<v>|)")
    axes[1].legend(fontsize=7, ncol=2)
    presets = "/".join(sorted({r.split("__")[1] for r in dirs}))
    fig.suptitle(f"Local Mass Flow Index over the fit range: which snapshots are averaged "
                 f"(preset {presets})")
    fig.tight_layout()
    path = os.path.splitext(out_md)[0] + ".png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def landscape(dirs, out_md):
    """paper_figures.py's landscape (alpha = 60, D = 8R, 16R, 24R) from the other window's fields."""
    import shutil
    import tempfile
    import paper_figures as PF
    runs = {}
    for run, (_, other_dir, _, _) in dirs.items():
        PF.load_run(run, other_dir, runs)
    with tempfile.TemporaryDirectory() as tmp:
        made = PF.landscape(runs, tmp)
        if not made:
            return None
        path = os.path.splitext(out_md)[0] + "_landscape.png"
        shutil.move(made, path)
    return path


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--t-start", type=float, default=0.0)
    ap.add_argument("--t-end-max", type=float, default=None,
                    help="end the other window here if the steady one ends later (s)")
    S.common_args(ap, "window_experiment", "window_whole.md")
    a = ap.parse_args()
    lines = [
        f"# The paper's averaging window: from t = {a.t_start:g} s against the steady window",
        "",
        "Written by `workflow/scripts/window_experiment.py`: each run analysed again from "
        f"t = {a.t_start:g} s to its end with the regions (fit, Mass Flow Index, bulk) of its "
        "steady-window analysis. The paper averages \"over snapshots from the whole simulation\"; "
        "from t = 0 that includes the fill's settling with the orifice closed (0-0.5 s) and the "
        "start of the discharge. I_LMF is given at the first and the last profile bin of the fit "
        "range (near the outlet .. near the top).",
        "",
        "| run | window (s) | n_c | n_w | I_MF | I_LMF near the outlet .. the top |",
        "|---|---|---|---|---|---|",
    ]
    dirs = {}
    for run, rd in S.run_dirs(a.results, a.runs, "window_experiment"):
        steady_dir = os.path.join(rd, "analysis")
        steady = S.read_json(os.path.join(steady_dir, "summary.json"))
        st = steady["steady_state"]
        t_end = st["t_end_s"] if a.t_end_max is None else min(st["t_end_s"], a.t_end_max)
        out = os.path.join(a.work, run, f"from_{a.t_start:g}" +
                           ("" if t_end == st["t_end_s"] else f"_to_{t_end:g}"))
        os.makedirs(os.path.dirname(out), exist_ok=True)
        other = S.analyse_half(a.engine, rd, out, a.t_start, t_end,
                               S.same_regions(steady.get("options") or {}))
        dirs[run] = (steady_dir, out, st["t_start_s"], st["t_end_s"])
        for label, s, d in ((f"{st['t_start_s']:.2f}-{st['t_end_s']:.2f} (steady)", steady,
                             steady_dir),
                            (f"{a.t_start:.2f}-{t_end:.2f}", other, out)):
            cells = [S.fmt(S.get(s, vp), S.get(s, ep)) for _, vp, ep in S.OBSERVABLES[:3]]
            lines.append(f"| {run if 'steady' in label else ''} | {label} | {' | '.join(cells)} | "
                         f"{fmt_lmf(lmf_ends(d))} |")
        print(f"window_experiment: {run} done", file=sys.stderr)
    if dirs and not a.merge:  # a merged page keeps its figures (drawn from all its runs)
        lines += ["", f"Figures: `{os.path.basename(figure(dirs, a.t_start, a.out))}` (I_LMF)"]
        land = landscape(dirs, a.out)
        if land:
            lines[-1] += f", `{os.path.basename(land)}` (the fields of alpha = 60, from t = {a.t_start:g} s)"
        lines[-1] += "."
    S.write_table(a.out, lines, a.merge)


if __name__ == "__main__":
    main()
