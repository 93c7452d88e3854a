#!/usr/bin/env python3
"""The study at a glance, from results/study_table.json: discharge rate (with Beverloo's
prediction at the analysis' constants), the exponents n_c and n_w, and I_MF against D/R, one
line per cone angle and preset.

    study_figures.py results/study_table.json results/figures/study.png
"""
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main():
    src, out = sys.argv[1], Path(sys.argv[2])
    rows = json.load(open(src))["cases"]
    series = {}
    for r in rows:
        series.setdefault((r["alpha_deg"], r["preset"]), []).append(r)
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.6))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, ((alpha, preset), rs) in enumerate(sorted(series.items())):
        rs.sort(key=lambda r: r["D_over_R"])
        c = colors[i % len(colors)]
        ls = "-" if preset == "paper" else "--"
        lab = f"alpha = {alpha:g} deg ({preset})"
        D = [r["D_over_R"] for r in rs]

        def errbar(a, y, e, **kw):
            pts = [(d, r[y], r[e]) for d, r in zip(D, rs) if r[y] is not None]
            if pts:
                a.errorbar([p[0] for p in pts], [p[1] for p in pts],
                           yerr=[p[2] or 0 for p in pts], color=c, capsize=3, **kw)

        errbar(ax[0], "rate_grains_per_s", "rate_grains_per_s_err", ls=ls, marker="o", label=lab)
        bev = [(d, r["beverloo_grains_per_s"]) for d, r in zip(D, rs) if r["beverloo_grains_per_s"]]
        if bev:
            ax[0].plot(*zip(*bev), color=c, ls=":", lw=1, marker="x")
        errbar(ax[1], "n_c", "n_c_err", ls=ls, marker="o", label=f"n_c, {lab}")
        errbar(ax[1], "n_w", "n_w_err", ls=ls, marker="s", mfc="none", label=f"n_w, {lab}")
        errbar(ax[2], "I_MF", "I_MF_err", ls=ls, marker="o", label=lab)
    ax[0].set(xlabel="D / R", ylabel="discharge rate (grains/s)",
              title="discharge rate (x dotted: Beverloo, analysis constants)")
    ax[0].set_yscale("log")
    ax[1].axhline(2, color="grey", lw=0.8, ls=":")
    ax[1].set(xlabel="D / R", ylabel="n", title="power-law exponents (o centre, □ wall)")
    ax[2].axhline(0.3, color="grey", lw=0.8, ls=":")
    ax[2].set(xlabel="D / R", ylabel="I_MF", title="Mass Flow Index (dotted: funnel-flow limit)")
    for a in ax:
        a.legend(fontsize=7)
        a.grid(alpha=0.3)
    presets = sorted({r["preset"] for r in rows})
    fig.suptitle(f"study of {len(rows)} cases, preset(s): {', '.join(presets)} "
                 f"(solid: paper, dashed: fast)")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    print(out)


if __name__ == "__main__":
    main()
