#!/usr/bin/python3
"""Is a case's steady window steady? Analyses the first and the second half of each run's
window separately (hopperflow analyze --t-start/--t-end, the study's analyze options) and
tabulates n_c, n_w, I_MF, the discharge rate and the FFTW verdict of each half, with the
difference in units of its combined standard error, z = (b - a) / sqrt(e_a^2 + e_b^2).

  python3 workflow/scripts/stationarity.py [--engine build/hopperflow] [--results results]
      [--work results/stationarity] [--out docs/paper/stationarity.md] [case__preset ...]

Only runs with their snapshots (results/runs/<run>/snapshots/) can be split; the window is the
one of the run's analysis (results/runs/<run>/analysis/summary.json). A half already analysed
(WORK/<run>/<half>/summary.json with the same window, by the same engine binary with the same
options: WORK/<run>/<half>/request.json) is not analysed again.
"""
import argparse
import json
import math
import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from run_case import sha256, write_json_atomically  # noqa: E402

OBSERVABLES = [  # (label, path in summary.json of the value, of its error)
    ("n_c", ("fits", "center", "n"), ("fits", "center", "n_err")),
    ("n_w", ("fits", "wall", "n"), ("fits", "wall", "n_err")),
    ("I_MF", ("mass_flow_index", "value"), ("mass_flow_index", "error")),
    ("W (grains/s)", ("discharge", "rate_grains_per_s"), ("discharge", "rate_grains_per_s_err")),
]


def get(d, path):
    for k in path:
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d


def read_json(path):
    with open(path) as f:
        return json.load(f)


def analysis_request(engine, run_dir, options):
    """What an analysis depends on besides its window: the engine binary (by its SHA-256, so a
    rebuilt engine with other error estimates is not mistaken for the old one), the run and
    the options."""
    return {"engine_sha256": sha256(engine), "run_dir": os.path.abspath(run_dir),
            "options": list(options)}


def analyse_half(engine, run_dir, out, t0, t1, options, start_tol=1e-6, end_tol=0.01):
    """The analysis of run_dir over t0-t1 into out, reused when out holds one made by the same
    engine binary from the same run with the same options (out/request.json), whose window
    starts within start_tol and ends within end_tol of them (s; the analysis starts at the first
    snapshot at or after t0, so an edge off the snapshot grid wants a tolerance of an interval).
    An analysis without request.json (made before it was recorded) is made again."""
    summary = os.path.join(out, "summary.json")
    request_path = os.path.join(out, "request.json")
    request = analysis_request(engine, run_dir, options)
    if os.path.isfile(summary) and os.path.isfile(request_path):
        s = read_json(summary)
        st = s.get("steady_state", {})
        if (read_json(request_path) == request
                and abs(st.get("t_start_s", -1) - t0) <= start_tol
                and abs(st.get("t_end_s", -1) - t1) <= end_tol):
            return s
    # The old request goes first: were this analysis stopped after its summary but before its
    # request is written, the old request would vouch for the new summary.
    if os.path.isfile(request_path):
        os.remove(request_path)
    cmd = [engine, "analyze", run_dir, "--t-start", repr(t0), "--t-end", repr(t1), "--out", out]
    cmd += options
    with open(os.path.join(os.path.dirname(out), os.path.basename(out) + ".log"), "w") as log:
        code = subprocess.call(cmd, stdout=log, stderr=subprocess.STDOUT)
    if code != 0:
        sys.exit(f"stationarity: {' '.join(cmd)} failed with exit code {code} (log next to {out})")
    write_json_atomically(request_path, request)
    return read_json(summary)


def same_regions(o):
    """The whole window's quantity and its fit, Mass Flow Index and bulk ranges, so that both
    halves are measured over the same regions (the defaults would follow each half's pile)."""
    out = ["--quantity", o.get("quantity", "speed"), "--no-plots"]
    for flag, key in (("--fit-rho-min", "fit_rho_min_m"), ("--fit-rho-max", "fit_rho_max_m"),
                      ("--mfi-rho-min", "mfi_rho_min_m"), ("--mfi-rho-max", "mfi_rho_max_m"),
                      ("--bulk-rho-min", "bulk_rho_min_m"), ("--bulk-rho-max", "bulk_rho_max_m"),
                      ("--center-width", "center_width_m"), ("--wall-width", "wall_width_m"),
                      ("--profile-bin", "profile_bin_m")):
        if o.get(key) is not None:
            out += [flag, repr(o[key])]
    return out


def fmt(v, e):
    if v is None or e is None or not (math.isfinite(v) and math.isfinite(e)) or e <= 0:
        return "-" if v is None else f"{v:.4g}"
    digits = max(0, -int(math.floor(math.log10(e))) + 1)
    return f"{v:.{digits}f}({round(e * 10 ** digits):d})"


def forcing(s):
    sp = s.get("spectra") or {}
    f = (sp.get("reinsertion_forcing") or {}).get("detected")
    others = [f"{p['frequency_hz']:.2f} Hz ({p['series']})" for p in sp.get("other_periodicities", [])]
    return ("yes" if f else "no") + " / " + (", ".join(others) if others else "none")


def common_args(ap, work, out, per_run_rows=True):
    """The options this script, window_experiment.py and wall_experiment.py share; --merge only
    for a page with rows per run (per_run_rows)."""
    ap.add_argument("--engine", default="build/hopperflow")
    ap.add_argument("--results", default="results")
    ap.add_argument("--work", default=os.path.join("results", work))
    ap.add_argument("--out", default=os.path.join("docs", "paper", out))
    if per_run_rows:
        ap.add_argument("--merge", action="store_true",
                        help="replace or add only these runs' rows in the existing --out page and "
                             "keep the rest of it (its text, its other runs' rows, its figures)")
    ap.add_argument("runs", nargs="*", help="runs (<case>__<preset>); default: every analysed run")


def split_table(lines):
    """(text before the table, its two header lines, {run: its rows}, text after it). A run's
    rows start at the row whose first cell names it; rows with an empty first cell follow it."""
    start = next(i for i, line in enumerate(lines) if line.startswith("|"))
    end = start
    while end < len(lines) and lines[end].startswith("|"):
        end += 1
    groups = {}
    run = None
    for row in lines[start + 2:end]:
        run = row.split("|")[1].strip() or run
        groups.setdefault(run, []).append(row)
    return lines[:start], lines[start:start + 2], groups, lines[end:]


def merge_table(old_lines, new_lines):
    """The old page with the new page's runs' rows in place of their old ones (or added), rows
    sorted by run; the old page's text, header and other rows stay as they were."""
    head, header, groups, tail = split_table(old_lines)
    groups.update(split_table(new_lines)[2])
    return head + header + [row for run in sorted(groups) for row in groups[run]] + tail


def write_table(path, lines, merge=False):
    """The markdown table, committed by rename (a reader never sees half of it). merge: into
    the page already at path (merge_table)."""
    if merge:
        with open(path) as f:
            lines = merge_table(f.read().rstrip("\n").split("\n"), lines)
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    with open(path + ".tmp", "w") as f:
        f.write("\n".join(lines) + "\n")
    os.replace(path + ".tmp", path)
    print("table:", path)


def run_dirs(results, runs, who):
    """(name, directory) of the runs asked for, else of every analysed run, that have their
    snapshots (a window can only be analysed again from them)."""
    base = os.path.join(results, "runs")
    runs = runs or sorted(d for d in os.listdir(base)
                          if "__" in d and os.path.isfile(os.path.join(base, d, "analysis",
                                                                       "summary.json")))
    for run in runs:
        rd = os.path.join(base, run)
        if os.path.isdir(os.path.join(rd, "snapshots")):
            yield run, rd
        else:
            print(f"{who}: {run} has no snapshots; skipped", file=sys.stderr)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    common_args(ap, "stationarity", "stationarity.md")
    a = ap.parse_args()
    rows = []
    for run, rd in run_dirs(a.results, a.runs, "stationarity"):
        whole = read_json(os.path.join(rd, "analysis", "summary.json"))
        st = whole["steady_state"]
        t0, t1 = st["t_start_s"], st["t_end_s"]
        tm = round(0.5 * (t0 + t1), 6)
        options = same_regions(whole.get("options") or {})
        os.makedirs(os.path.join(a.work, run), exist_ok=True)
        halves = [analyse_half(a.engine, rd, os.path.join(a.work, run, h), lo, hi, options)
                  for h, lo, hi in (("first", t0, tm), ("second", tm, t1))]
        rows.append((run, (t0, tm, t1), whole, halves))
        print(f"stationarity: {run} done", file=sys.stderr)

    lines = [
        "# Stationarity: the first and the second half of each case's steady window",
        "",
        "Written by `workflow/scripts/stationarity.py` (each half analysed on its own with the "
        "study's options; z = (second - first) / combined standard error; |z| > 3 marks a drift "
        "beyond the statistics). FFTW: the 10 Hz reinsertion forcing detected / other peaks at "
        "false-alarm probability 0.01.",
        "",
        "| run | window halves (s) | observable | whole window | first half | second half | z |",
        "|---|---|---|---|---|---|---|",
    ]
    for run, (t0, tm, t1), whole, (h1, h2) in rows:
        first = True
        for label, vp, ep in OBSERVABLES:
            a1, e1, a2, e2 = get(h1, vp), get(h1, ep), get(h2, vp), get(h2, ep)
            z = "-"
            if None not in (a1, e1, a2, e2) and e1 > 0 and e2 > 0:
                zz = (a2 - a1) / math.hypot(e1, e2)
                z = f"**{zz:+.1f}**" if abs(zz) > 3 else f"{zz:+.1f}"
            head = (f"| {run} | {t0:.2f}-{tm:.2f}, {tm:.2f}-{t1:.2f} |" if first else "| | |")
            lines.append(f"{head} {label} | {fmt(get(whole, vp), get(whole, ep))} | "
                         f"{fmt(a1, e1)} | {fmt(a2, e2)} | {z} |")
            first = False
        lines.append(f"| | | FFTW | {forcing(whole)} | {forcing(h1)} | {forcing(h2)} | |")
    write_table(a.out, lines, a.merge)


if __name__ == "__main__":
    main()
