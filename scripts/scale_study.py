#!/usr/bin/python3
"""Scale study: particle-steps/s and memory per grain from 2e3 to 1e6 grains, 1 and 2 threads.

  python3 scripts/scale_study.py [--bench build/hf_bench] [--sizes 2000,20000,200000,1000000]
                                 [--reps 3] [--min-time 1] [--out docs]

Runs hf_bench's BM_Scale (bench/bench_step.cpp: a dense bed of N grains of the paper's material
in a taller and wider 60-degree cone with D = 8R, 20 steps per timed iteration) in one process
per size, so the resident memory it reports is that size's alone. Writes OUT/scale.md (table),
OUT/scale.json (every repetition) and OUT/figures/scale.png (log-log: particle-steps/s and
memory per grain against N). The machine must be otherwise idle: this is a timing.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)


def run_size(bench, n, reps, min_time):
    env = dict(os.environ, HF_BENCH_SCALE="1")
    env.setdefault("OMP_WAIT_POLICY", "passive")
    cmd = [bench, f"--benchmark_filter=^BM_Scale/{n}/", "--benchmark_format=json",
           f"--benchmark_min_time={min_time}", f"--benchmark_repetitions={reps}"]
    print("$ HF_BENCH_SCALE=1 " + " ".join(cmd), flush=True)
    r = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, text=True)
    if r.returncode != 0:
        sys.exit(f"hf_bench failed for N = {n} (exit {r.returncode})")
    rows = {}
    for b in json.loads(r.stdout)["benchmarks"]:
        if b.get("run_type") != "iteration":
            continue
        t = int(b["name"].split("/")[2])
        rows.setdefault(t, {"rates": [], "grains": b["grains"], "pairs": b["pairs"],
                            "contacts": b["contacts"], "bytes_per_grain": b["rss_bytes_per_grain"],
                            "height": b["cone_height_m"]})
        rows[t]["rates"].append(b["particle_steps_per_s"])
    return rows


def main():
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--bench", default=os.path.join(REPO, "build", "hf_bench"))
    p.add_argument("--sizes", default="2000,20000,200000,1000000")
    p.add_argument("--reps", type=int, default=3)
    p.add_argument("--min-time", type=float, default=1.0)
    p.add_argument("--out", default=os.path.join(REPO, "docs"))
    a = p.parse_args()
    sizes = [int(x) for x in a.sizes.split(",")]
    res = {n: run_size(a.bench, n, a.reps, a.min_time) for n in sizes}

    lines = ["| grains | cone height (m) | pairs / grain | contacts / grain | 1 thread (M p-steps/s) "
             "| 2 threads (M p-steps/s) | scaling | ns / p-step, 1 thread | memory / grain (bytes) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for n in sizes:
        r1, r2 = res[n][1], res[n][2]
        m1, m2 = max(r1["rates"]), max(r2["rates"])
        lines.append(
            f"| {n} | {r1['height']:.2f} | {r1['pairs'] / n:.2f} | {r1['contacts'] / n:.2f} "
            f"| {m1 / 1e6:.2f} ({min(r1['rates']) / 1e6:.2f}-{m1 / 1e6:.2f}) "
            f"| {m2 / 1e6:.2f} ({min(r2['rates']) / 1e6:.2f}-{m2 / 1e6:.2f}) | {m2 / m1:.2f}x "
            f"| {1e9 / m1:.0f} | {r1['bytes_per_grain']:.0f} |")
    table = "\n".join(lines)
    print(table)
    os.makedirs(os.path.join(a.out, "figures"), exist_ok=True)
    with open(os.path.join(a.out, "scale.json"), "w") as f:
        json.dump({str(n): {str(t): v for t, v in res[n].items()} for n in sizes}, f, indent=1)
    with open(os.path.join(a.out, "scale.md"), "w") as f:
        f.write("# Scale study\n\nMade by `python3 scripts/scale_study.py` "
                f"({a.reps} repetitions of >= {a.min_time} s each; best, with the range in "
                "brackets).\n\n" + table + "\n\n![scale](figures/scale.png)\n")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
    for t, mk in ((1, "o-"), (2, "s-")):
        ax[0].loglog(sizes, [max(res[n][t]["rates"]) for n in sizes], mk, label=f"{t} thread(s)")
    ax[0].set_xlabel("grains N")
    ax[0].set_ylabel("particle-steps / s")
    ax[0].legend()
    ax[0].grid(True, which="both", alpha=0.3)
    ax[1].loglog(sizes, [res[n][1]["bytes_per_grain"] for n in sizes], "o-")
    ax[1].set_xlabel("grains N")
    ax[1].set_ylabel("resident bytes / grain")
    ax[1].grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(os.path.join(a.out, "figures", "scale.png"), dpi=120)


if __name__ == "__main__":
    main()
