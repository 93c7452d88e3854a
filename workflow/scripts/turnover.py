#!/usr/bin/python3
"""Per-case t_end so that the grains in the hopper turn over at least once in the steady window
(issue 9): t_end = t_start + turnovers * N_in_hopper / W, from each case's measured discharge rate W
(grains/s) and mean number of grains in the hopper, never below the study's t_end, rounded up to
0.5 s. Reads the analysed runs (results/runs/*/analysis/summary.json, else the archive
docs/paper/data/*/summary.json) and writes a YAML file of overrides that the workflow reads
(config key t_end_file, default config/turnover.yaml):

  python3 workflow/scripts/turnover.py [--config config/config.yaml] [--turnovers 1]
                                       [--out config/turnover.yaml]

A case without an analysed run keeps the study's t_end; rerun this script after it has one. The
next `snakemake` call extends the runs (a longer t_end resumes a finished run) and re-analyses.
A case also keeps its t_end when its config entry says `turnover: false` (an experiment compared
over the study's window), when its orifice clogged in the window (its rate is not a flowing
one), or when a turnover would need more than --max-t-end (default 70 s). `turnover: N` (a
number) asks that case for N turnovers instead of --turnovers, whatever --max-t-end says: the
config asked for that length explicitly (a45_D8R, whose wall exponent still falls after one).
"""
import argparse
import json
import math
import os
import sys

import yaml


def summaries(results, archive):
    out = {}
    for base, sub in ((archive, ""), (os.path.join(results, "runs"), "analysis")):
        if not os.path.isdir(base):
            continue
        for d in sorted(os.listdir(base)):
            p = os.path.join(base, d, sub, "summary.json")
            if "__" in d and os.path.isfile(p):
                with open(p) as f:
                    out[d] = json.load(f)  # results/ wins over the archive (read last)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", default="config/config.yaml")
    ap.add_argument("--results", default="results")
    ap.add_argument("--archive", default=None)
    ap.add_argument("--turnovers", type=float, default=1.0)
    ap.add_argument("--max-t-end", type=float, default=70.0,
                    help="a case needing a longer run keeps its t_end (s)")
    ap.add_argument("--out", default="config/turnover.yaml")
    a = ap.parse_args()
    with open(a.config) as f:
        cfg = yaml.safe_load(f)
    archive = a.archive or cfg.get("archive", "docs/paper/data")
    runs = summaries(a.results, archive)
    t_end0, t_start0 = float(cfg.get("t_end", 5.5)), float(cfg.get("t_start", 1.0))
    preset0 = cfg.get("preset", "paper")
    overrides, notes = {}, []
    for c in cfg["cases"]:
        name = c["name"]
        run = f"{name}__{c.get('preset', preset0)}"
        t_start = float(c.get("t_start", t_start0))
        t_end = float(c.get("t_end", t_end0))
        s = runs.get(run)
        d = (s or {}).get("discharge") or {}
        W, n = d.get("rate_grains_per_s"), d.get("mean_in_hopper")
        clog = (d.get("interruptions") or {}).get("total_s") or 0.0
        want = c.get("turnover", True)
        if want is False:
            notes.append(f"{name}: turnover: false in the config; keeps t_end {t_end}")
            continue
        explicit = not isinstance(want, bool)
        if explicit and not (isinstance(want, (int, float)) and want > 0):
            sys.exit(f"turnover.py: case {name}: turnover: {want!r} must be false or a number of "
                     "turnovers > 0")
        turns = float(want) if explicit else a.turnovers
        if not W or not n:
            notes.append(f"{name}: no analysed run with a discharge rate yet; keeps t_end {t_end}")
            continue
        if clog > 0:
            notes.append(f"{name}: the orifice clogged for {clog:.2f} s of the window, so "
                         f"W = {W:.1f} grains/s is not a flowing rate; keeps t_end {t_end}")
            continue
        need = t_start + turns * n / W
        t = max(t_end, math.ceil(need * 2) / 2)
        # A run whose window already holds 99.9 % of the turnovers asked for is not extended
        # (for a75_D8R that last 0.1 % would rerun it from the fill on a fresh machine).
        t_run = ((s or {}).get("steady_state") or {}).get("t_end_s") or 0.0
        if t_start + 0.999 * (need - t_start) <= t_run < t:
            t = max(t_end, t_run)
        if t > a.max_t_end and not explicit:
            notes.append(f"{name}: W = {W:.1f} grains/s: {turns:g} turnover needs t_end >= "
                         f"{need:.2f} s, beyond --max-t-end {a.max_t_end:g} s; keeps t_end {t_end}")
            continue
        overrides[name] = t
        notes.append(f"{name}: W = {W:.1f} grains/s, {n:.0f} grains in the hopper: "
                     f"{turns:g} turnover{'s' if turns != 1 else ''} needs t_end >= {need:.2f} s -> "
                     f"{t:g} s" + (" (turnover: N in the config)" if explicit else ""))
    text = ("# Written by workflow/scripts/turnover.py: per-case t_end (s) so that the steady window\n"
            "# holds at least one turnover of the hopper's grains. Rerun the script as cases are\n"
            "# analysed; the workflow reads this file (config key t_end_file).\n"
            + "".join(f"# {x}\n" for x in notes)
            + yaml.safe_dump({"t_end": overrides}, sort_keys=True))
    tmp = a.out + ".tmp"
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, a.out)
    print(text, end="")


if __name__ == "__main__":
    sys.exit(main())
