#!/usr/bin/python3
"""The paper's kinds of figure and its numbers from the study's analysed runs (issue 9).

  python3 workflow/scripts/paper_figures.py [RESULTS_DIR] [OUT_DIR] [ARCHIVE_DIR]

RESULTS_DIR (default results) holds runs/<case>__<preset>/analysis/ (hopperflow analyze),
ARCHIVE_DIR (default docs/paper/data) the same numbers archived by the workflow (archive.smk)
for the runs that RESULTS_DIR lacks; OUT_DIR
(default docs/paper) gets:
  landscape.png        velocity field over (rho, phi), alpha = 60 deg, D = 8R, 16R, 24R
  profiles_alpha60.png v_c, v_w (log-log) and I_LMF(rho), alpha = 60 deg, every D
  profiles_D8R.png     the same for D = 8R and every alpha
  profiles_D12R.png    the same for D = 12R and every alpha
  discharge.png        discharge rate against D per alpha, with Beverloo fitted to the cases
  cases.md, cases.json the table of every case (n_c, n_w, I_MF and regime, rate, window)
  beverloo.json        the fit: C and k with errors, per alpha and for all cases
Each figure names the preset of the runs it shows. Only the study's main cases are used (names
a<alpha>_D<n>R); other cases (a60_D8R_paper, variants) appear in the table only.
"""
import csv
import json
import math
import os
import re
import statistics
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import LogNorm  # noqa: E402

MAIN = re.compile(r"^a(\d+)_D(\d+)R$")


def read_csv(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    out = {}
    for k in rows[0].keys() if rows else []:
        out[k] = np.array([float(r[k]) if r[k] not in ("", "nan") else np.nan for r in rows])
    return out


def load_run(d, an, runs):
    """One analysed run: d is its name <case>__<preset>, an the folder of its summary.json,
    profiles.csv and field.csv (results/runs/<run>/analysis/ or the archive's <run>/)."""
    name, preset = d.split("__", 1)
    with open(os.path.join(an, "summary.json")) as f:
        s = json.load(f)
    r = {"name": name, "preset": preset, "summary": s, "dir": an,
         "profiles": read_csv(os.path.join(an, "profiles.csv")),
         "field": read_csv(os.path.join(an, "field.csv"))}
    for wf in (os.path.join(an, "workflow.json"), os.path.join(an, "..", "workflow.json")):
        if os.path.isfile(wf):
            with open(wf) as f:
                w = json.load(f)
            # a session killed with its engine has no wall_seconds, only the wrapper's last
            # heartbeat (wall_seconds_so_far) or, from before the heartbeat, nothing: the sum is
            # then a lower bound
            ss = w.get("sessions", [])
            r["wall_s"] = sum(x.get("wall_seconds") or x.get("wall_seconds_so_far") or 0
                              for x in ss)
            r["wall_s_lower_bound"] = any(x.get("wall_seconds") is None for x in ss)
            break
    m = MAIN.match(name)
    if m:
        r["alpha"], r["DR"] = int(m.group(1)), int(m.group(2))
    runs[d] = r


def load(results, archive=None):
    """The runs analysed under RESULTS/runs/, and those archived under ARCHIVE/ (the workflow's
    archive rule) that RESULTS lacks: a fresh checkout redraws the figures from the archive."""
    runs = {}
    base = os.path.join(results, "runs")
    for d in sorted(os.listdir(base)) if os.path.isdir(base) else []:
        an = os.path.join(base, d, "analysis")
        if "__" in d and os.path.isfile(os.path.join(an, "summary.json")):
            load_run(d, an, runs)
    if archive and os.path.isdir(archive):
        for d in sorted(os.listdir(archive)):
            an = os.path.join(archive, d)
            if "__" in d and d not in runs and os.path.isfile(os.path.join(an, "summary.json")):
                load_run(d, an, runs)
    return runs


def main_runs(runs):
    return [r for r in runs.values() if "alpha" in r]


def presets_of(rs):
    return "/".join(sorted({r["preset"] for r in rs}))


def fmt(v, e):
    if v is None or e is None or not (math.isfinite(v) and math.isfinite(e)) or e <= 0:
        return "-" if v is None or not math.isfinite(v) else f"{v:.4g}"
    digits = max(0, -int(math.floor(math.log10(e))) + 1)
    return f"{v:.{digits}f} ± {e:.{digits}f}"


def landscape(runs, out):
    sel = sorted([r for r in main_runs(runs) if r["alpha"] == 60 and r["DR"] in (8, 16, 24)],
                 key=lambda r: r["DR"])
    if not sel:
        return None
    fig, axes = plt.subplots(1, len(sel), figsize=(5 * len(sel), 4.2), squeeze=False)
    vals = np.concatenate([r["field"]["v"][np.isfinite(r["field"]["v"])] for r in sel])
    vals = vals[vals > 0]
    norm = LogNorm(vmin=max(np.percentile(vals, 1), 1e-4), vmax=np.percentile(vals, 99.5))
    for ax, r in zip(axes[0], sel):
        f = r["field"]
        nr, nphi = int(np.nanmax(f["i_rho"])) + 1, int(np.nanmax(f["i_phi"])) + 1
        v = np.full((nphi, nr), np.nan)
        v[f["i_phi"].astype(int), f["i_rho"].astype(int)] = f["v"]
        rho_edges = np.append(np.unique(f["rho_lo"]), np.max(f["rho_hi"]))
        phi_edges = np.append(np.unique(f["phi_lo_deg"]), np.max(f["phi_hi_deg"]))
        m = ax.pcolormesh(rho_edges, phi_edges, np.ma.masked_invalid(v), norm=norm,
                          cmap="viridis", shading="flat")
        ax.set_title(f"alpha = 60°, D = {r['DR']}R ({r['preset']})")
        ax.set_xlabel("rho (m)")
        ax.set_ylabel("phi (deg from the axis)")
    q = sel[0]["summary"]["options"].get("quantity", "speed")
    fig.colorbar(m, ax=axes[0].tolist(), label=f"{quantity_label(q)} (m/s)")
    path = os.path.join(out, "landscape.png")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def quantity_label(q):
    return {"velocity": "|<v>|", "speed": "<|v|>", "radial": "<-v_rho>"}.get(q, q)


def profiles(rs, key, title, path):
    rs = sorted(rs, key=lambda r: (r["alpha"], r["DR"]))
    if not rs:
        return None
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    for r in rs:
        p = r["profiles"]
        lab = f"alpha {r['alpha']}°, D {r['DR']}R"
        ok = np.isfinite(p["v_c"]) & (p["v_c"] > 0)
        axes[0].errorbar(p["rho"][ok], p["v_c"][ok], yerr=p["v_c_err"][ok], fmt=".-", ms=3,
                         label=lab)
        ok = np.isfinite(p["v_w"]) & (p["v_w"] > 0)
        axes[1].errorbar(p["rho"][ok], p["v_w"][ok], yerr=p["v_w_err"][ok], fmt=".-", ms=3,
                         label=lab)
        ok = np.isfinite(p["lmf"])
        axes[2].errorbar(p["rho"][ok], p["lmf"][ok], yerr=p["lmf_err"][ok], fmt=".-", ms=3,
                         label=lab)
    q = quantity_label(rs[0]["summary"]["options"].get("quantity", "speed"))
    for ax, t in zip(axes[:2], ("centre", "wall")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("rho (m)")
        ax.set_ylabel(f"{q} {t} (m/s)")
        ax.set_title(f"{t} profile")
    axes[2].set_xlabel("rho (m)")
    axes[2].set_ylabel("I_LMF = v_w / v_c")
    axes[2].set_ylim(0, 1.5)
    axes[2].axhline(1, color="0.6", lw=0.8)
    axes[2].legend(fontsize=7)
    fig.suptitle(f"{title} (preset {presets_of(rs)})")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def clogged_s(d):
    """Seconds of the window without any grain leaving (the analysis' interruptions), 0 if none."""
    i = d.get("interruptions") or {}
    return i.get("total_s", 0.0) if i.get("count", 0) > 0 else 0.0


def beverloo_fit(rs):
    """W = C rho_b sqrt(g) (D - k d)^(5/2) F(alpha): least squares in W with errors, for C, k.
    Beverloo describes a continuous flow, so a case whose orifice clogged in its window is left
    out (and named in the result)."""
    pts, excluded = [], []
    for r in rs:
        s = r["summary"]
        d = s["discharge"]
        b = s["beverloo"]
        if not d.get("ok"):
            continue
        if clogged_s(d) > 0:
            excluded.append(r["name"])
            continue
        pts.append((s["hopper"]["orifice_m"], b["d_m"], b["bulk_density_kg_m3"],
                    s["hopper"]["gravity_m_s2"], b["factor"], d["rate_kg_per_s"],
                    d["rate_kg_per_s_err"]))
    if len(pts) < 3:
        return None
    P = np.array(pts)
    D, dd, rb, g, F, W, E = P.T
    E = np.where(E > 0, E, 0.05 * W)

    def model(C, k):
        return C * rb * np.sqrt(g) * np.clip(D - k * dd, 1e-9, None) ** 2.5 * F

    # W^(2/5) is linear in D for fixed C: fit C^(2/5) (D - k d) to y = (W / (rho_b sqrt g F))^(2/5)
    # for a start, then Gauss-Newton on the weighted residuals.
    y = (W / (rb * np.sqrt(g) * F)) ** 0.4
    A = np.vstack([D, -dd]).T
    sol, *_ = np.linalg.lstsq(A, y, rcond=None)
    c25, kc = sol
    C, k = max(c25, 1e-6) ** 2.5, kc / max(c25, 1e-6)
    for _ in range(50):
        m = model(C, k)
        base = np.clip(D - k * dd, 1e-9, None)
        J = np.vstack([m / C, -2.5 * C * rb * np.sqrt(g) * F * base ** 1.5 * dd]).T / E[:, None]
        res = (W - m) / E
        step, *_ = np.linalg.lstsq(J, res, rcond=None)
        C, k = C + step[0], k + step[1]
        if np.all(np.abs(step) < 1e-12 * (1 + np.abs([C, k]))):
            break
    m = model(C, k)
    res = (W - m) / E
    base = np.clip(D - k * dd, 1e-9, None)
    J = np.vstack([m / C, -2.5 * C * rb * np.sqrt(g) * F * base ** 1.5 * dd]).T / E[:, None]
    dof = max(1, len(W) - 2)
    chi2 = float(res @ res)
    cov = np.linalg.inv(J.T @ J) * max(1.0, chi2 / dof)
    return {"C": float(C), "C_err": float(math.sqrt(cov[0, 0])), "k": float(k),
            "k_err": float(math.sqrt(cov[1, 1])), "chi2_per_dof": chi2 / dof, "cases": len(W),
            "errors_scaled_by_sqrt_chi2_per_dof": chi2 / dof > 1, "excluded_clogged": excluded}


def discharge(runs, out):
    rs = main_runs(runs)
    if not rs:
        return None, {}
    fits = {"all": beverloo_fit(rs)}
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for a in sorted({r["alpha"] for r in rs}):
        sel = sorted([r for r in rs if r["alpha"] == a], key=lambda r: r["DR"])
        fits[f"alpha_{a}"] = beverloo_fit(sel)
        DR = np.array([r["DR"] for r in sel])
        W = np.array([r["summary"]["discharge"]["rate_grains_per_s"] for r in sel])
        E = np.array([r["summary"]["discharge"]["rate_grains_per_s_err"] for r in sel])
        flowing = np.array([clogged_s(r["summary"]["discharge"]) == 0 for r in sel])
        h = ax.errorbar(DR[flowing], W[flowing], yerr=E[flowing], fmt="o", label=f"alpha = {a}°")
        if not flowing.all():  # clogged in its window: open marker, not in the fit
            ax.errorbar(DR[~flowing], W[~flowing], yerr=E[~flowing], fmt="o", mfc="none",
                        color=h[0].get_color(), label=f"alpha = {a}°, clogged (not fitted)")
        fa = fits["all"]
        if fa:
            s0 = sel[0]["summary"]
            b, hop = s0["beverloo"], s0["hopper"]
            x = np.linspace(min(DR) * 0.9, max(DR) * 1.05, 100)
            Dm = x * hop["grain_radius_m"]
            Wkg = fa["C"] * b["bulk_density_kg_m3"] * math.sqrt(hop["gravity_m_s2"]) * \
                np.clip(Dm - fa["k"] * b["d_m"], 0, None) ** 2.5 * b["factor"]
            ax.plot(x, Wkg / hop["grain_mass_kg"], "-", color=h[0].get_color(), lw=0.8)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("D / R")
    ax.set_ylabel("discharge rate (grains/s)")
    fa = fits["all"]
    if fa:
        ax.set_title(f"Beverloo fit to all cases: C = {fmt(fa['C'], fa['C_err'])}, "
                     f"k = {fmt(fa['k'], fa['k_err'])} (preset {presets_of(rs)})", fontsize=8)
    ax.legend()
    fig.tight_layout()
    path = os.path.join(out, "discharge.png")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path, fits


def turnovers(d, st):
    """How many times the hopper's grains passed the orifice in the steady window: W T / N."""
    W, n = d.get("rate_grains_per_s"), d.get("mean_in_hopper")
    if not W or not n:
        return float("nan")
    return W * (st["t_end_s"] - st["t_start_s"]) / n


def clog_note(x):
    if not x["clogged_s"]:
        return ""
    return f" (clogged {x['clogged_s']:.2f} s of {x['t_end_s'] - x['t_start_s']:.2f})"


def yes_no(v):
    return "-" if v is None else ("yes" if v else "no")


def table(runs, out):
    rows = []
    for key in sorted(runs, key=lambda k: (runs[k].get("alpha", 999), runs[k].get("DR", 999), k)):
        r = runs[key]
        s = r["summary"]
        f, m, d, st = s["fits"], s["mass_flow_index"], s["discharge"], s["steady_state"]
        lmf = s["local_mass_flow_index"]
        rows.append({
            "case": r["name"], "preset": r["preset"],
            "n_c": f["center"].get("n"), "n_c_err": f["center"].get("n_err"),
            "n_w": f["wall"].get("n"), "n_w_err": f["wall"].get("n_err"),
            # Which error: the block jackknife's where the analysis made one (it is then the
            # larger), else the fit's alone (runs analysed before the jackknife existed).
            "n_err_jackknifed": bool(f["center"].get("jackknife_blocks")),
            "n_err_ratio": [f[k]["n_err_jackknife"] / f[k]["n_err_fit"] for k in ("center", "wall")
                            if f[k].get("jackknife_blocks") and f[k].get("n_err_fit")],
            "I_MF": m.get("value"), "I_MF_err": m.get("error"), "regime": m.get("regime"),
            "I_LMF_min": lmf.get("min"), "I_LMF_max": lmf.get("max"),
            "rate_grains_per_s": d.get("rate_grains_per_s"),
            "rate_err": d.get("rate_grains_per_s_err"), "clogged_s": clogged_s(d),
            "beverloo_ratio": s["beverloo"].get("measured_over_predicted"),
            "t_start_s": st.get("t_start_s"), "t_end_s": st.get("t_end_s"),
            "turnovers": turnovers(d, st),
            "forcing_10hz": (s.get("spectra") or {}).get("reinsertion_forcing", {}).get("detected"),
            "other_periodicities": len((s.get("spectra") or {}).get("other_periodicities", [])),
            "quantity": s["options"].get("quantity"), "wall_s": r.get("wall_s"),
            "wall_s_lower_bound": r.get("wall_s_lower_bound", False)})
    with open(os.path.join(out, "cases.json"), "w") as f:
        json.dump(rows, f, indent=1)
    lines = ["| case | preset | n_c | n_w | I_MF (regime) | I_LMF range | rate (grains/s) | "
             "rate / Beverloo(C=0.58, k=1.5) | steady window (s) | turnovers | "
             "FFTW: 10 Hz forcing / other peaks | wall time (h) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for x in rows:
        mark = "" if x["n_err_jackknifed"] else " †"
        wall = f"{x['wall_s'] / 3600:.2f}" if x.get("wall_s") else "-"
        if x.get("wall_s") and x["wall_s_lower_bound"]:
            wall = "≥ " + wall  # a session was killed before it could record its wall time
        lines.append(
            f"| {x['case']} | {x['preset']} | {fmt(x['n_c'], x['n_c_err'])}{mark} | "
            f"{fmt(x['n_w'], x['n_w_err'])}{mark} | {fmt(x['I_MF'], x['I_MF_err'])} ({x['regime']}) | "
            f"{x['I_LMF_min']:.2f}-{x['I_LMF_max']:.2f} | {fmt(x['rate_grains_per_s'], x['rate_err'])}"
            f"{clog_note(x)} | {x['beverloo_ratio']:.2f} | {x['t_start_s']:.2f}-{x['t_end_s']:.2f} | "
            f"{x['turnovers']:.2f} | {yes_no(x['forcing_10hz'])} / {x['other_periodicities']} | "
            f"{wall} |")
    ratios = [q for x in rows for q in x["n_err_ratio"]]
    if any(not x["n_err_jackknifed"] for x in rows):
        note = ("\n† The error on n is the fit's alone: the case was analysed before the block "
                "jackknife existed and its snapshots are no longer kept. ")
        if ratios:
            k = len(ratios) // 2
            note += (f"On the {k} case{'s' if k != 1 else ''} analysed with both, the jackknife "
                     "error on n is "
                     f"{min(ratios):.1f}-{max(ratios):.1f} times the fit's (median "
                     f"{statistics.median(ratios):.1f}): these errors may be too small by up to "
                     "that factor.")
        lines.append(note)
    with open(os.path.join(out, "cases.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    return rows


def main():
    results = sys.argv[1] if len(sys.argv) > 1 else "results"
    out = sys.argv[2] if len(sys.argv) > 2 else os.path.join("docs", "paper")
    os.makedirs(out, exist_ok=True)
    archive = sys.argv[3] if len(sys.argv) > 3 else os.path.join("docs", "paper", "data")
    runs = load(results, archive)
    if not runs:
        sys.exit(f"paper_figures: no analysed runs under {results}/runs")
    made = [landscape(runs, out)]
    rs = main_runs(runs)
    made.append(profiles([r for r in rs if r["alpha"] == 60], "v", "alpha = 60°, every D",
                         os.path.join(out, "profiles_alpha60.png")))
    for DR in (8, 12, 16, 24):
        made.append(profiles([r for r in rs if r["DR"] == DR], "v", f"D = {DR}R, every alpha",
                             os.path.join(out, f"profiles_D{DR}R.png")))
    path, fits = discharge(runs, out)
    made.append(path)
    with open(os.path.join(out, "beverloo.json"), "w") as f:
        json.dump(fits, f, indent=1)
    table(runs, out)
    for p in made:
        if p:
            print("figure:", p)
    print("table:", os.path.join(out, "cases.md"))


if __name__ == "__main__":
    main()
