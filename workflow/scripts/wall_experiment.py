#!/usr/bin/python3
"""Do the wall's parameters explain the difference from the paper? Analyses a base case and its
wall variants (the same scene with other grain-wall parameters) over one window and one set of
regions (the base's), and tabulates n_c, n_w, I_MF, the discharge rate and I_LMF at both ends of
the fit range, each variant against the base in units of the combined standard error; draws
v_c, v_w and I_LMF against rho for all of them.

  python3 workflow/scripts/wall_experiment.py [--base a60_D8R__fast]
      [--variants a60_D8R_wall_E__fast a60_D8R_wall_mu_half__fast] [--t-start 1.0] [--t-end 5.5]
      [--engine build/hopperflow] [--results results] [--work results/wall_experiment]
      [--out docs/paper/wall_experiment.md] [--title "Wall experiments: the grain-wall parameters"]

The same comparison serves any variant of the base scene (the fill experiment: --variants
a60_D8R_fill_4R__fast --title "Fill experiment: the fill's lattice spacing" --out docs/paper/fill_experiment.md).

An analysis already made (WORK/<run>/summary.json with the same window) is not made again.
"""
import argparse
import csv
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import stationarity as S  # noqa: E402  (the same analysis of a window over the same regions)
import window_experiment as WX  # noqa: E402  (I_LMF at the ends of the fit range)


def profile_rows(d):
    with open(os.path.join(d, "profiles.csv")) as f:
        return [r for r in csv.DictReader(f) if r["in_fit_range"] == "1"]


def figure(dirs, labels, presets, out_png, t0, t1, title):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    for run, d in dirs.items():
        rows = profile_rows(d)
        rho = [float(r["rho"]) for r in rows]
        for ax, key in ((axes[0], "v_c"), (axes[1], "v_w")):
            ax.errorbar(rho, [float(r[key]) for r in rows], [float(r[key + "_err"]) for r in rows],
                        marker=".", ms=3, lw=1, capsize=0, label=labels[run])
        ok = [r for r in rows if r["lmf"] not in ("", "nan")]
        axes[2].errorbar([float(r["rho"]) for r in ok], [float(r["lmf"]) for r in ok],
                         [float(r["lmf_err"]) for r in ok], marker=".", ms=3, lw=1, capsize=0,
                         label=labels[run])
    for ax, name in ((axes[0], "v_c, centre (m/s)"), (axes[1], "v_w, wall (m/s)")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylabel(name)
    axes[2].axhline(1.0, color="0.6", lw=0.8)
    axes[2].set_ylim(0, 1.2)
    axes[2].set_ylabel("I_LMF = v_w / v_c")
    for ax in axes:
        ax.set_xlabel("rho (m)")
        ax.legend(fontsize=8)
    fig.suptitle(f"{title}, |<v>|, {' and '.join(presets)} preset{'s' if len(presets) > 1 else ''}, "
                 f"{t0:g}-{t1:g} s, the base case's regions")
    fig.tight_layout()
    fig.savefig(out_png + ".tmp.png", dpi=110)
    os.replace(out_png + ".tmp.png", out_png)
    print("figure:", out_png)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    S.common_args(ap, "wall_experiment", "wall_experiment.md", per_run_rows=False)
    ap.add_argument("--base", default="a60_D8R__fast")
    ap.add_argument("--variants", nargs="+",
                    default=["a60_D8R_wall_E__fast", "a60_D8R_wall_mu_half__fast"])
    ap.add_argument("--t-start", type=float, default=1.0)
    ap.add_argument("--t-end", type=float, default=5.5)
    ap.add_argument("--title", default="Wall experiments: the grain-wall parameters",
                    help="what the variants change (the page's and the figure's title)")
    a = ap.parse_args()
    runs = [a.base] + a.variants
    found = dict(S.run_dirs(a.results, runs, "wall_experiment"))
    missing = [r for r in runs if r not in found]
    if missing:
        sys.exit(f"wall_experiment: {', '.join(missing)} not run or without snapshots")
    base_summary = S.read_json(os.path.join(found[a.base], "analysis", "summary.json"))
    options = S.same_regions(base_summary.get("options") or {})
    dirs, res = {}, {}
    os.makedirs(a.work, exist_ok=True)
    for run in runs:
        out = os.path.join(a.work, run)
        res[run] = S.analyse_half(a.engine, found[run], out, a.t_start, a.t_end, options)
        dirs[run] = out
        print(f"wall_experiment: {run} done", file=sys.stderr)

    # a run directory is <case>__<preset>: each label names the run's preset, as every study
    # figure does, and the title names the presets of them all
    case_preset = {run: run.split("__", 1) for run in runs}
    labels = {run: f"{cp[0]} ({cp[1]})" if len(cp) == 2 else run for run, cp in case_preset.items()}
    presets = sorted({cp[1] for cp in case_preset.values() if len(cp) == 2})
    lines = [
        f"# {a.title} against the base case",
        "",
        f"Written by `workflow/scripts/wall_experiment.py`: every run analysed over "
        f"{a.t_start:g}-{a.t_end:g} s with the regions of `{a.base}`'s analysis (|<v>|); "
        "z = (variant - base) / combined standard error, |z| > 3 in bold.",
        "",
        "| observable | " + " | ".join(labels[r] for r in runs) + " |",
        "|---|" + "---|" * len(runs),
    ]
    for label, vp, ep in S.OBSERVABLES:
        v0, e0 = S.get(res[a.base], vp), S.get(res[a.base], ep)
        cells = [S.fmt(v0, e0)]
        for run in a.variants:
            v, e = S.get(res[run], vp), S.get(res[run], ep)
            z = ""
            if None not in (v, e, v0, e0) and e > 0 and e0 > 0:
                zz = (v - v0) / math.hypot(e, e0)
                z = f", z = **{zz:+.1f}**" if abs(zz) > 3 else f", z = {zz:+.1f}"
            cells.append(S.fmt(v, e) + z)
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines.append("| I_LMF at the ends of the fit range | " +
                 " | ".join(WX.fmt_lmf(WX.lmf_ends(dirs[r])) for r in runs) + " |")
    lines.append("| FFTW (10 Hz forcing / other peaks) | " +
                 " | ".join(S.forcing(res[r]) for r in runs) + " |")
    out_png = os.path.splitext(a.out)[0] + ".png"
    figure(dirs, labels, presets, out_png, a.t_start, a.t_end, a.title)
    lines += ["", f"Figure: `{os.path.basename(out_png)}`."]
    S.write_table(a.out, lines)


if __name__ == "__main__":
    main()
