#!/usr/bin/python3
"""The speed/accuracy trade, tabulated and drawn (docs/trade.md).

  python3 scripts/trade_report.py [--impacts docs/trade_impacts.jsonl] [--runs runs/trade]
          [--timing docs/trade_timing.json] [--t-start 0.85] [--out docs]

Impacts: build/hf_impact_table's lines (restitution, peak overlap and contact time against the
odeint reference, per integrator and dt).
Hopper: every branch RUNS/<integrator>_<dt> of scripts/trade_runs.sh that finished is analysed
with the same options (the steady window from --t-start to the end, the fit and Mass Flow Index
ranges of the reference run gear_1e-6, error blocks of 4 snapshots) into RUN/analysis_trade/,
and compared with the reference: z = (X - X_ref) / sqrt(err^2 + err_ref^2).
Stability: build/hf_stability_map's lines (--stability docs/stability_map.jsonl), drawn as
OUT/figures/stability_map.png and tabulated.
Cost: scripts/trade_timing.sh's medians (wall seconds per simulated second on 2 cores).
Writes OUT/trade_tables.md (included by docs/trade.md), OUT/trade_hopper.json and the figures
OUT/figures/trade_restitution.png, OUT/figures/trade_pareto.png.
"""
import argparse
import json
import math
import os
import subprocess
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
HF = os.environ.get("HOPPERFLOW", os.path.join(HERE, "..", "build", "hopperflow"))
REF = "gear_1e-6"
RHOS = (0.05, 0.10, 0.15)  # m, where v_c and v_w are compared


def load_jsonl(path):
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]


def chi2_sf(x, k):
    """P(chi^2_k > x), closed forms for integer k (no scipy needed)."""
    if k % 2 == 0:
        t, term, tot = x / 2, 1.0, 0.0
        for i in range(k // 2):
            if i:
                term *= t / i
            tot += term
        return math.exp(-t) * tot
    tot = math.erfc(math.sqrt(x / 2))
    term = math.sqrt(2 * x / math.pi) * math.exp(-x / 2)
    for i in range(1, (k + 1) // 2):
        tot += term
        term *= x / (2 * i + 1)
    return tot


def fill(doc, name, text):
    """Replaces what stands between <!-- BEGIN name --> and <!-- END name --> in doc (a file)."""
    if not os.path.exists(doc):
        return
    s = open(doc).read()
    b, e = f"<!-- BEGIN {name} -->", f"<!-- END {name} -->"
    if b in s and e in s:
        s = s[:s.index(b) + len(b)] + "\n" + text.strip() + "\n" + s[s.index(e):]
        with open(doc, "w") as f:
            f.write(s)


def impact_summary(rows):
    """e / e_ref for A = 0.01 s at the four speeds, every integrator and stable dt."""
    out = ["| integrator | dt (s) | grain-grain | grain-plane |", "|---|---|---|---|"]
    keys = sorted({(r["integrator"], r["dt"]) for r in rows if r["A"] == 0.01},
                  key=lambda k: (["gear", "verlet", "implicit_damping"].index(k[0]), k[1]))
    for integ, dt in keys:
        cells = []
        for target in ("grain", "plane"):
            c = []
            for v in (0.01, 0.1, 1.0, 3.0):
                r = next(x for x in rows if x["A"] == 0.01 and x["integrator"] == integ and
                         x["dt"] == dt and x["target"] == target and x["v"] == v)
                c.append(f"{r['e'] / r['e_ref']:.3f}" if r["stable"] else "blows up")
            cells.append(", ".join(c))
        out.append(f"| {integ} | {dt:g} | {cells[0]} | {cells[1]} |")
    return "\n".join(out)


def impact_tables(rows):
    out = []
    for A in (0.01, 1e-5):
        out.append(f"\n**A = {A:g} s**: e / e_ref at 0.01, 0.1, 1, 3 m/s (grain-grain | grain-plane); "
                   "peak overlap and contact time at 1 m/s grain-grain as ratios to the reference; "
                   "`blows up` where the impact does not end in a separation with 0 < e < 1.\n")
        out.append("| integrator | dt (s) | e/e_ref grain-grain | e/e_ref grain-plane | "
                   "xi_max/ref | t_c/ref |")
        out.append("|---|---|---|---|---|---|")
        keys = sorted({(r["integrator"], r["dt"]) for r in rows if r["A"] == A},
                      key=lambda k: (["gear", "verlet", "implicit_damping"].index(k[0]), k[1]))
        for integ, dt in keys:
            sel = [r for r in rows if r["A"] == A and r["integrator"] == integ and r["dt"] == dt]
            def cells(target):
                c = []
                for v in (0.01, 0.1, 1.0, 3.0):
                    r = next(x for x in sel if x["target"] == target and x["v"] == v)
                    c.append(f"{r['e'] / r['e_ref']:.3f}" if r["stable"] else "blows up")
                return ", ".join(c)
            r1 = next(x for x in sel if x["target"] == "grain" and x["v"] == 1.0)
            xi = f"{r1['xi_max'] / r1['xi_max_ref']:.4f}" if r1["stable"] else "-"
            tc = f"{r1['t_c'] / r1['t_c_ref']:.4f}" if r1["stable"] else "-"
            out.append(f"| {integ} | {dt:g} | {cells('grain')} | {cells('plane')} | {xi} | {tc} |")
    return "\n".join(out) + "\n"


def plot_restitution(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    styles = {"gear": ("C0", "o"), "verlet": ("C1", "s"), "implicit_damping": ("C2", "^")}
    for ax, target in zip(axes, ("grain", "plane")):
        for integ, (col, mk) in styles.items():
            for v, ls in zip((0.01, 0.1, 1.0, 3.0), (":", "-.", "--", "-")):
                sel = sorted((r for r in rows if r["A"] == 0.01 and r["target"] == target and
                              r["integrator"] == integ and r["v"] == v and r["stable"]),
                             key=lambda r: r["dt"])
                if not sel:
                    continue
                ax.plot([r["dt"] for r in sel], [abs(r["e"] / r["e_ref"] - 1) for r in sel],
                        color=col, marker=mk, ls=ls, ms=4,
                        label=f"{integ}, {v:g} m/s" if target == "grain" else None)
        ax.axhline(0.02, color="k", lw=0.8)
        ax.text(1.05e-6, 0.023, "2 %", fontsize=8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("dt (s)")
        ax.set_title(f"A = 0.01 s, grain-{target}")
    axes[0].set_ylabel("|e / e_ref - 1|")
    axes[0].legend(fontsize=6, ncol=3, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    print("figure:", path)


def stability_section(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    integs = ["gear", "verlet", "implicit_damping"]
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2), sharey=True)
    As = sorted({r["A"] for r in rows})
    for ax, integ in zip(axes, integs):
        for k, A in enumerate(As):
            sel = sorted((r for r in rows if r["integrator"] == integ and r["A"] == A and
                          r["R"] == 0.005 and r["v"] == 3 and "k_t" not in r),
                         key=lambda r: r["E"])
            if not sel:
                continue
            E = [r["E"] for r in sel]
            ax.plot(E, [r["predicted_limit"] for r in sel], color=f"C{k}", ls="--")
            ok = [r for r in sel if r["measured_limit"] > 0]
            ax.plot([r["E"] for r in ok], [r["measured_limit"] for r in ok], color=f"C{k}",
                    marker="o", ls="-", label=f"A = {A:g} s")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("E (Pa)")
        ax.set_title(f"{integ}: measured (solid) vs predicted (dashed)")
    axes[0].set_ylabel("largest stable dt (s), head-on impact at 3 m/s, R = 5 mm")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    print("figure:", path)
    out = ["\n## Stability map (closed two-grain impact)\n",
           "Largest stable dt (s) measured on a ladder of ratio 1.25 (up to twice the predicted "
           "limit: a measured value at the top of the ladder means 'at least'), against the "
           "predicted limit; `safe ok` says whether the impact at the predicted safe step stays "
           "physical. 0: not physical at any step (overlap beyond 0.2 R: outside Hertz, e.g. "
           "soft grains at 3 m/s without damping).\n",
           "| integrator | E (Pa) | A (s) | R (m) | v (m/s) | k_t (N/m), mu, v_t (m/s) | measured | "
           "predicted limit | predicted safe | safe ok |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        tang = f"{r['k_t']:g}, {r['mu']:g}, {r['v_t']:g}" if "k_t" in r else "100, 0.5, 0 (head-on)"
        out.append(f"| {r['integrator']} | {r['E']:g} | {r['A']:g} | {r['R']:g} | {r['v']:g} | {tang} | "
                   f"{r['measured_limit']:.3g} | {r['predicted_limit']:.3g} | "
                   f"{r['predicted_safe']:.3g} | {'yes' if r['safe_step_stable'] else 'no'} |")
    return "\n".join(out) + "\n"


def analyse(run, t_start, extra):
    out = os.path.join(run, "analysis_trade")
    cmd = [HF, "analyze", run, "--out", out, "--t-start", str(t_start), "--error-block", "4"] + extra
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        sys.stderr.write(f"analyze {run} failed:\n{r.stderr}\n")
        return None
    with open(os.path.join(out, "summary.json")) as f:
        s = json.load(f)
    prof = np.genfromtxt(os.path.join(out, "profiles.csv"), delimiter=",", names=True)
    s["_profiles"] = prof
    return s


def at_rho(prof, col, rho):
    k = int(np.argmin(np.abs(prof["rho"] - rho)))
    return float(prof[col][k]), float(prof[col + "_err"][k]), float(prof["rho"][k])


def observables(s):
    o = {}
    d = s.get("discharge") or {}
    o["W (grains/s)"] = (d.get("rate_grains_per_s"), d.get("rate_grains_per_s_err"))
    for rho in RHOS:
        v, e, _ = at_rho(s["_profiles"], "v_c", rho)
        o[f"v_c({rho:g} m)"] = (v, e)
        v, e, _ = at_rho(s["_profiles"], "v_w", rho)
        o[f"v_w({rho:g} m)"] = (v, e)
    for side in ("center", "wall"):
        f = s["fits"][side]
        o[f"n_{side[0]}"] = (f.get("n"), f.get("n_err")) if f.get("ok") else (None, None)
    m = s["mass_flow_index"]
    o["I_MF"] = (m.get("value"), m.get("error"))
    return o


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--impacts", default=os.path.join(HERE, "..", "docs", "trade_impacts.jsonl"))
    ap.add_argument("--runs", default=os.path.join(HERE, "..", "runs", "trade"))
    ap.add_argument("--timing", default=os.path.join(HERE, "..", "docs", "trade_timing.json"))
    ap.add_argument("--stability", default=os.path.join(HERE, "..", "docs", "stability_map.jsonl"))
    ap.add_argument("--t-start", type=float, default=0.85)
    ap.add_argument("--out", default=os.path.join(HERE, "..", "docs"))
    a = ap.parse_args()
    os.makedirs(os.path.join(a.out, "figures"), exist_ok=True)
    md = ["<!-- written by scripts/trade_report.py -->", "## Impacts", impact_tables(load_jsonl(a.impacts))]
    plot_restitution(load_jsonl(a.impacts), os.path.join(a.out, "figures", "trade_restitution.png"))
    doc = os.path.join(a.out, "trade.md")
    fill(doc, "impacts", impact_summary(load_jsonl(a.impacts)))

    if os.path.exists(a.stability):
        md.append(stability_section(load_jsonl(a.stability),
                                    os.path.join(a.out, "figures", "stability_map.png")))

    timing = {}
    if os.path.exists(a.timing):
        with open(a.timing) as f:
            timing = json.load(f)

    runs = sorted(d for d in os.listdir(a.runs) if d != "source" and
                  os.path.exists(os.path.join(a.runs, d, "exit_code")))
    ref_dir = os.path.join(a.runs, REF)
    ref = analyse(ref_dir, a.t_start, [])
    if ref is None:
        sys.exit("the reference run gear_1e-6 is missing or failed")
    f = ref["fits"]["center"]
    m = ref["mass_flow_index"]
    same = ["--fit-rho-min", str(f["rho_min_m"]), "--fit-rho-max", str(f["rho_max_m"]),
            "--mfi-rho-min", str(m["rho_min_m"]), "--mfi-rho-max", str(m["rho_max_m"])]
    ref = analyse(ref_dir, a.t_start, same)
    ref_obs = observables(ref)
    names = list(ref_obs)
    results = []
    for d in runs:
        run = os.path.join(a.runs, d)
        integ, dt = d.rsplit("_", 1)
        code = int(open(os.path.join(run, "exit_code")).read().strip() or 1)
        entry = {"run": d, "integrator": integ, "dt": float(dt), "exit_code": code}
        if code == 0:
            s = analyse(run, a.t_start, same)
            if s is not None:
                obs = observables(s)
                entry["observables"] = {k: list(v) for k, v in obs.items()}
                z = {}
                for k in names:
                    (x, e), (x0, e0) = obs[k], ref_obs[k]
                    if None in (x, e, x0, e0) or not (e > 0 or e0 > 0):
                        z[k] = None
                    else:
                        z[k] = (x - x0) / math.hypot(e, e0)
                entry["z"] = z
                entry["rel_diff"] = {k: (obs[k][0] / ref_obs[k][0] - 1) if obs[k][0] and ref_obs[k][0] else None
                                     for k in names}
        t = timing.get(d)
        if t:
            entry["wall_s_per_sim_s"] = t["median"]
            entry["wall_s_per_sim_s_range"] = [t["min"], t["max"]]
        results.append(entry)
    ref_cost = timing.get(REF, {}).get("median")
    for e in results:
        if ref_cost and e.get("wall_s_per_sim_s"):
            e["speedup"] = ref_cost / e["wall_s_per_sim_s"]

    hopper_start = len(md) + 1
    md.append("## The hopper (a60_D8R, from one steady state at 0.8 s, window "
              f"{a.t_start:g} s to the end)\n")
    md.append("Each observable as value ± standard error, with z against gear at 1e-6 s in brackets. "
              "Cost: wall seconds per simulated second on 2 threads (median of the timing runs).\n")
    md.append("| run | exit | cost (s/s) | speed-up | " + " | ".join(names) +
              " | max abs z | chi2 / dof (p) |")
    md.append("|---|---|---|---|" + "---|" * len(names) + "---|---|")
    order = lambda e: (["gear", "verlet", "implicit_damping"].index(e["integrator"]), e["dt"])
    for e in sorted(results, key=order):
        cost = f"{e['wall_s_per_sim_s']:.0f}" if e.get("wall_s_per_sim_s") else "-"
        sp = f"{e['speedup']:.1f}x" if e.get("speedup") else "-"
        if "observables" not in e:
            md.append(f"| {e['run']} | {e['exit_code']} | {cost} | {sp} | " +
                      " | ".join("blew up" if e["exit_code"] == 3 else "-" for _ in names) + " | - | - |")
            continue
        vals = []
        for k in names:
            x, err = e["observables"][k]
            zz = e["z"][k]
            vals.append("-" if x is None else f"{x:.4g} ± {err:.2g}" + ("" if zz is None else f" (z {zz:+.1f})"))
        zs = [abs(v) for v in e["z"].values() if v is not None]
        mz = max(zs) if zs else float("nan")
        e["max_abs_z"] = mz
        c2 = sum(z * z for z in zs)
        e["chi2"], e["dof"] = c2, len(zs)
        e["p"] = chi2_sf(c2, len(zs)) if zs else float("nan")
        md.append(f"| {e['run']} | 0 | {cost} | {sp} | " + " | ".join(vals) +
                  f" | {mz:.1f} | {c2 / max(1, len(zs)):.2f} ({e['p']:.2g}) |")
    with open(os.path.join(a.out, "trade_hopper.json"), "w") as f:
        json.dump(results, f, indent=1)
    hopper_lines = md[hopper_start:]
    fill(doc, "hopper", "\n".join(hopper_lines))
    if timing:
        ct = ["| setting | wall s per simulated s (median) | range | speed-up vs gear 1e-6 s |",
              "|---|---|---|---|"]
        for name in sorted(timing, key=lambda n: (["gear", "verlet", "implicit"].index(n.split("_")[0]),
                                                  float(n.rsplit("_", 1)[1]))):
            t = timing[name]
            sp = f"{ref_cost / t['median']:.1f}x" if ref_cost else "-"
            ct.append(f"| {name} | {t['median']:.0f} | {t['min']:.0f}-{t['max']:.0f} | {sp} |")
        fill(doc, "cost", "\n".join(ct))
        md.append("\n## Cost\n")
        md.extend(ct)
    with open(os.path.join(a.out, "trade_tables.md"), "w") as f:
        f.write("\n".join(md) + "\n")
    print("wrote", os.path.join(a.out, "trade_tables.md"))

    # Pareto: max |z| and max relative difference against speed-up.
    pts = [e for e in results if e.get("speedup") and "z" in e]
    if pts:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
        cols = {"gear": "C0", "verlet": "C1", "implicit_damping": "C2"}
        for e in pts:
            zs = [abs(v) for v in e["z"].values() if v is not None]
            rd = [abs(v) for v in e["rel_diff"].values() if v is not None]
            for ax, y in zip(axes, (max(zs), max(rd))):
                ax.scatter(e["speedup"], y, color=cols[e["integrator"]])
                ax.annotate(f"{e['integrator']} {e['dt']:g}", (e["speedup"], y), fontsize=7,
                            xytext=(3, 3), textcoords="offset points")
        axes[0].axhline(2, color="k", lw=0.8)
        axes[0].set_yscale("symlog", linthresh=1)
        axes[0].set_ylabel("max |z| over the observables vs gear 1e-6 s")
        axes[1].set_ylabel("max relative difference vs gear 1e-6 s")
        for ax in axes:
            ax.set_xscale("log")
            ax.set_xlabel("speed-up per simulated second (2 threads)")
        fig.tight_layout()
        p = os.path.join(a.out, "figures", "trade_pareto.png")
        fig.savefig(p, dpi=130)
        print("figure:", p)


if __name__ == "__main__":
    main()
