#!/usr/bin/env python3
"""Collect the study's cases into one table (Markdown and JSON).

    study_table.py --md results/study_table.md --json results/study_table.json RUN_DIR...

Each RUN_DIR is results/runs/<case>__<preset>; the script reads RUN_DIR/analysis/summary.json
(hopperflow analyze), RUN_DIR/summary.json (the run: simulated time, wall time, speed) and the
workflow's marker RUN_DIR.done (case, preset, t_end). Standard library only.
"""
import argparse
import json
import math
import os
import sys
from pathlib import Path


def load(path):
    try:
        with open(path) as f:
            return json.load(f)
    except FileNotFoundError:
        return None


def get(d, *keys):
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d


def paren(value, err):
    """1.868(3)-style: the value to the error's first significant digit (two if it is 1)."""
    if value is None:
        return "-"
    if err is None or not math.isfinite(err) or err <= 0:
        return f"{value:.4g}"
    digits = -int(math.floor(math.log10(err)))
    lead = err * 10 ** digits
    if lead < 2:  # keep two digits of an error starting with 1
        digits += 1
    digits = max(digits, 0)
    e = round(err * 10 ** digits)
    return f"{value:.{digits}f}({e})"


def hours(s):
    if s is None:
        return "-"
    return f"{s / 3600:.2f} h" if s >= 3600 else f"{s / 60:.1f} min" if s >= 60 else f"{s:.0f} s"


def row(run_dir):
    run_dir = Path(run_dir)
    a = load(run_dir / "analysis" / "summary.json")
    if a is None:
        raise SystemExit(f"error: {run_dir}/analysis/summary.json is missing (run analyze first)")
    r = load(run_dir / "summary.json") or {}
    m = load(run_dir.with_name(run_dir.name + ".done")) or {}
    case, _, preset = run_dir.name.partition("__")
    fc, fw = get(a, "fits", "center") or {}, get(a, "fits", "wall") or {}
    mfi, dis, st = a.get("mass_flow_index") or {}, a.get("discharge") or {}, a.get("steady_state") or {}
    return {
        "case": m.get("case", case),
        "preset": m.get("preset", preset),
        "run_dir": str(run_dir),
        "alpha_deg": get(a, "hopper", "alpha_deg"),
        "D_over_R": get(a, "hopper", "orifice_over_grain_radius"),
        "grains": get(a, "hopper", "grains"),
        "n_c": fc.get("n") if fc.get("ok") else None,
        "n_c_err": fc.get("n_err") if fc.get("ok") else None,
        "n_c_chi2_red": fc.get("chi2_red"),
        "n_w": fw.get("n") if fw.get("ok") else None,
        "n_w_err": fw.get("n_err") if fw.get("ok") else None,
        "n_w_chi2_red": fw.get("chi2_red"),
        "fit_rho_min_m": get(a, "fits", "rho_min_m"),
        "fit_rho_max_m": get(a, "fits", "rho_max_m"),
        "I_LMF_min": get(a, "local_mass_flow_index", "min"),
        "I_LMF_max": get(a, "local_mass_flow_index", "max"),
        "I_LMF_mean": get(a, "local_mass_flow_index", "mean"),
        "I_MF": mfi.get("value"),
        "I_MF_err": mfi.get("error"),
        "regime": mfi.get("regime"),
        "rate_grains_per_s": dis.get("rate_grains_per_s") if dis.get("ok") else None,
        "rate_grains_per_s_err": dis.get("rate_grains_per_s_err") if dis.get("ok") else None,
        "rate_kg_per_s": dis.get("rate_kg_per_s") if dis.get("ok") else None,
        "rate_kg_per_s_err": dis.get("rate_kg_per_s_err") if dis.get("ok") else None,
        "beverloo_grains_per_s": get(a, "beverloo", "grains_per_s"),
        "measured_over_beverloo": get(a, "beverloo", "measured_over_predicted"),
        "interruptions": get(dis, "interruptions", "count"),
        "window_t_start_s": st.get("t_start_s"),
        "window_t_end_s": st.get("t_end_s"),
        "window_source": st.get("source"),
        "steady_state_reached_auto": st.get("reached"),
        "snapshots_used": get(a, "snapshots", "used"),
        "forcing_detected": get(a, "spectra", "reinsertion_forcing", "detected"),
        "other_periodicities": len(get(a, "spectra", "other_periodicities") or []),
        "quantity": get(a, "options", "quantity"),
        "analysis_options": a.get("options"),
        "warnings": a.get("warnings") or [],
        "t_end_s": m.get("t_end_s"),
        "simulated_s": r.get("time_s"),
        "wall_seconds": r.get("wall_seconds_total"),
        "threads": r.get("threads"),
        "particle_steps_per_second_last_session": r.get("particle_steps_per_second"),
        # over all sessions: every step of every grain over the run's total wall time
        "particle_steps_per_second": (r["steps"] * r["grains"] / r["wall_seconds_total"]
                                      if r.get("steps") and r.get("grains")
                                      and r.get("wall_seconds_total") else None),
        "discharged_grains": get(r, "hopper", "discharged_grains"),
        "clog_events": get(r, "hopper", "clog_events"),
        "engine_sha256": m.get("engine_sha256") or [],
        "hopperflow_version": a.get("hopperflow_version"),
    }


def markdown(rows):
    out = ["# Study table", "",
           "Generated by `workflow/scripts/study_table.py` from each run's `analysis/summary.json` "
           "(hopperflow analyze) and `summary.json` (the run). Errors in brackets are standard "
           "errors in the last digits. quantity: what the fields and profiles average (velocity = |<v>|, "
           "the paper's; speed = <|v|>). Wall time is the run's total over all its sessions "
           "(fill, settling and discharge), particle-steps/s over that time, threads as in its last "
           "session.", "",
           "| case | preset | quantity | alpha | D/R | n_c | n_w | I_LMF min-max | I_MF | regime "
           "| rate (grains/s) | rate / Beverloo | steady window (s) | wall time | threads "
           "| particle-steps/s |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lmf = (f"{r['I_LMF_min']:.2f}-{r['I_LMF_max']:.2f}"
               if r["I_LMF_min"] is not None and r["I_LMF_max"] is not None else "-")
        window = (f"{r['window_t_start_s']:.3f}-{r['window_t_end_s']:.3f}"
                  + ("" if r["window_source"] == "user" else f" ({r['window_source']})")
                  if r["window_t_start_s"] is not None else "-")
        bev = f"{r['measured_over_beverloo']:.2f}" if r["measured_over_beverloo"] else "-"
        pss = f"{r['particle_steps_per_second']:.3g}" if r["particle_steps_per_second"] else "-"
        out.append(
            f"| {r['case']} | {r['preset']} | {r['quantity'] or '-'} | {r['alpha_deg']:g} | {r['D_over_R']:g} "
            f"| {paren(r['n_c'], r['n_c_err'])} | {paren(r['n_w'], r['n_w_err'])} | {lmf} "
            f"| {paren(r['I_MF'], r['I_MF_err'])} | {r['regime'] or '-'} "
            f"| {paren(r['rate_grains_per_s'], r['rate_grains_per_s_err'])} | {bev} "
            f"| {window} | {hours(r['wall_seconds'])} | {r['threads'] or '-'} | {pss} |")
    total = sum(r["wall_seconds"] or 0 for r in rows)
    out += ["", f"{len(rows)} cases; total wall time of the runs {hours(total)} "
            f"(runs side by side overlap, so the study took less)."]
    engines = {}
    for r in rows:
        for e in r["engine_sha256"]:
            engines.setdefault(e, []).append(r["case"])
    if engines:
        out += ["", "Engine binaries (SHA-256 of build/hopperflow, first 12 digits) that ran the cases: "
                + "; ".join(f"`{e[:12]}`: {', '.join(c)}" for e, c in engines.items()) + "."]
    warned = [r for r in rows if r["warnings"]]
    if warned:
        out += ["", "## Warnings of the analysis", ""]
        for r in warned:
            for w in r["warnings"]:
                out.append(f"- {r['case']} ({r['preset']}): {w}")
    return "\n".join(out) + "\n"


def write(path, text):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--md", required=True)
    ap.add_argument("--json", required=True)
    ap.add_argument("runs", nargs="+", help="run directories results/runs/<case>__<preset>")
    a = ap.parse_args()
    rows = sorted((row(d) for d in a.runs),
                  key=lambda r: (r["alpha_deg"] or 0, r["D_over_R"] or 0, r["case"], r["preset"]))
    write(a.json, json.dumps({"format": "hopperflow-study-table-1", "cases": rows}, indent=2) + "\n")
    write(a.md, markdown(rows))
    print(markdown(rows))


if __name__ == "__main__":
    sys.exit(main())
