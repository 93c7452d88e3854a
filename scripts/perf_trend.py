#!/usr/bin/python3
"""Draw perf-ab's history (JSON lines) as a PNG trend.

  scripts/perf_trend.py [--history FILE] [--out PNG] [--host HOST] [--last N]

Top: HEAD/BASE per thread count with its confidence interval as error bars, the line 1 and the
failure line 1 - threshold; REGRESSION runs are marked with a red ring and HEAD's short sha.
Bottom: particle-steps/s per thread count (median of the repetitions; HEAD filled, BASE open)
over the date of the run, one marker shape per benchmark (the flowing step, or the packed-bed
full step for older commits). Needs python3-matplotlib (Agg backend, no display).
Exit 0 drawn; 2 no usable history or a bad file.
"""

import argparse
import datetime
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.dates as mdates  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402


def default_dir():
    if os.environ.get("HOPPERFLOW_PERFAB_DIR"):
        return os.environ["HOPPERFLOW_PERFAB_DIR"]
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "hopperflow-perfab")


def load(path, host):
    runs = []
    try:
        with open(path, encoding="utf-8") as f:
            for k, line in enumerate(f, 1):
                if not line.strip():
                    continue
                try:
                    r = json.loads(line)
                    r["_date"] = datetime.datetime.fromisoformat(r["date"])
                    r["results"]  # noqa: B018 (must exist)
                except (json.JSONDecodeError, KeyError, ValueError) as e:
                    print(f"perf_trend: {path}:{k}: not a perf-ab record ({e})", file=sys.stderr)
                    sys.exit(2)
                if host is None or r.get("host") == host:
                    runs.append(r)
    except OSError as e:
        print(f"perf_trend: cannot read {path}: {e}", file=sys.stderr)
        sys.exit(2)
    return sorted(runs, key=lambda r: r["_date"])


def short(side):
    return (side.get("sha") or os.path.basename(str(side.get("build") or "?")))[:7]


def main():
    d = default_dir()
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--history", default=os.path.join(d, "perf-history.jsonl"))
    p.add_argument("--out", default=os.path.join(d, "perf-trend.png"))
    p.add_argument("--host", help="only runs of this host (default: all)")
    p.add_argument("--last", type=int, default=0, help="only the last N runs (default all)")
    a = p.parse_args()
    runs = load(a.history, a.host)
    if a.last > 0:
        runs = runs[-a.last:]
    if not runs:
        print(f"perf_trend: no runs in {a.history}", file=sys.stderr)
        return 2

    threads = sorted({t for r in runs for t in r["results"]}, key=int)
    colors = {t: f"C{i}" for i, t in enumerate(threads)}
    marks = {}
    annotated = set()
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(10, 7.5), sharex=True,
                                   gridspec_kw={"height_ratios": [1, 1]})
    span = max((runs[-1]["_date"] - runs[0]["_date"]).total_seconds(), 86400.0)
    offset = datetime.timedelta(seconds=0.004 * span)  # thread counts side by side
    pad = datetime.timedelta(seconds=0.05 * span)
    for i, t in enumerate(threads):
        sel = [r for r in runs if t in r["results"]]
        x = [r["_date"] + (i - (len(threads) - 1) / 2) * offset for r in sel]
        res = [r["results"][t] for r in sel]
        y = [v["ratio"] for v in res]
        err = [[v["ratio"] - v["ci_lo"] for v in res], [v["ci_hi"] - v["ratio"] for v in res]]
        ax1.errorbar(x, y, yerr=err, fmt="o-", color=colors[t], ms=4, lw=0.8, capsize=3,
                     label=f"{t} thread{'s' if t != '1' else ''}")
        for xi, r, v in zip(x, sel, res):
            if v["verdict"] == "REGRESSION":
                ax1.plot([xi], [v["ratio"]], "o", ms=11, mfc="none", mec="red", mew=1.5)
            if v["verdict"] == "REGRESSION" and id(r) not in annotated:
                annotated.add(id(r))
                ax1.annotate(short(r["head"]), (xi, v["ci_lo"]), textcoords="offset points",
                             xytext=(0, -12), ha="center", fontsize=7, color="red")
        for bench in sorted({r.get("benchmark", "?") for r in sel}):
            m = marks.setdefault(bench, "osD^v"[len(marks) % 5])
            xb = [xi for xi, r in zip(x, sel) if r.get("benchmark", "?") == bench]
            rb = [v for v, r in zip(res, sel) if r.get("benchmark", "?") == bench]
            lbl = f"{t}T {bench}"
            ax2.plot(xb, [v["head_median"] / 1e6 for v in rb], m, color=colors[t], ms=5,
                     label=f"{lbl} HEAD")
            ax2.plot(xb, [v["base_median"] / 1e6 for v in rb], m, color=colors[t], ms=5,
                     mfc="none", label=f"{lbl} BASE")
    thresholds = sorted({r.get("threshold", 0.05) for r in runs})
    ax1.axhline(1.0, color="0.4", lw=0.8)
    for th in thresholds:
        ax1.axhline(1 - th, color="red", lw=0.8, ls="--")
    ax1.text(0.005, 1 - thresholds[0], f" fails when the interval lies below {1 - thresholds[0]:g}",
             transform=ax1.get_yaxis_transform(), va="bottom", fontsize=8, color="red")
    conf = sorted({round(100 * r.get("confidence", 0.95)) for r in runs})
    ax1.set_ylabel(f"HEAD / BASE ({'/'.join(map(str, conf))} % CI)")
    ax1.legend(loc="best", fontsize=8)
    ax1.grid(alpha=0.3)
    metric = runs[-1].get("metric", "particle_steps_per_s")
    unit = "M particle-steps/s" if metric == "particle_steps_per_s" else "M steps/s"
    ax2.set_ylabel(f"{unit} (median)")
    ax2.legend(loc="best", fontsize=7, ncol=2)
    ax2.grid(alpha=0.3)
    ax2.set_xlim(runs[0]["_date"] - pad, runs[-1]["_date"] + pad)
    ax2.xaxis.set_major_formatter(mdates.ConciseDateFormatter(ax2.xaxis.get_major_locator()))
    hosts = sorted({r.get("host", "?") for r in runs})
    fig.suptitle(f"hopperflow nightly performance: {len(runs)} perf-ab runs on {', '.join(hosts)}; "
                 f"last: HEAD {short(runs[-1]['head'])} vs BASE {short(runs[-1]['base'])}, "
                 f"{runs[-1]['verdict']}", fontsize=10)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    tmp = a.out + ".tmp.png"
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, a.out)
    print(f"perf_trend: {len(runs)} runs drawn in {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
