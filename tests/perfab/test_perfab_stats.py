#!/usr/bin/python3
"""Unit test of the statistics of scripts/perf-ab (scripts/perfab_stats.py) on synthetic data,
and of its command line's usage errors. ctest: perfab_stats. Seconds; needs numpy.

Synthetic timings: rate_i = true_rate * exp(common_i + own_i), where common_i is the load of
repetition i that BASE and HEAD share (their runs are back to back) and own_i each run's own
noise, both normal in the log. Every case is run over many seeds with a fixed generator, and the
rate of verdicts is checked, so the test is deterministic and checks the statistics rather than
one lucky draw.
"""

import math
import os
import subprocess
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(REPO, "scripts"))
import perfab_stats as ps  # noqa: E402

failures = []


def check(cond, what):
    print(("ok    " if cond else "FAIL  ") + what, flush=True)
    if not cond:
        failures.append(what)


def synth(rng, n, slowdown, common_sd, own_sd, rate=5e6):
    common = rng.normal(0, common_sd, n)
    base = rate * np.exp(common + rng.normal(0, own_sd, n))
    head = rate * (1 - slowdown) * np.exp(common + rng.normal(0, own_sd, n))
    return base, head


def verdict_rates(n, slowdown, common_sd, own_sd, trials=2000, seed=1, threshold=0.05):
    rng = np.random.default_rng(seed)
    counts = dict.fromkeys(ps.VERDICTS, 0)
    covered = 0
    for _ in range(trials):
        b, h = synth(rng, n, slowdown, common_sd, own_sd)
        r = ps.compare(b, h, threshold=threshold)
        counts[r["verdict"]] += 1
        covered += r["ci_lo"] <= 1 - slowdown <= r["ci_hi"]
    return {k: v / trials for k, v in counts.items()}, covered / trials


# The t quantile against tabulated values (and scipy's when it is there).
for p, df, ref in [(0.975, 1, 12.706204736), (0.975, 4, 2.776445105), (0.975, 9, 2.262157163),
                   (0.975, 29, 2.045229642), (0.95, 9, 1.833112933), (0.995, 5, 4.032142984)]:
    check(abs(ps.t_ppf(p, df) - ref) < 1e-7, f"t_ppf({p}, {df}) = {ps.t_ppf(p, df):.9f} ~ {ref}")
check(abs(ps.t_ppf(0.025, 9) + 2.262157163) < 1e-7, "t_ppf is odd about 0.5")

# Exact arithmetic on a hand case: log-ratios -0.1, -0.1, -0.1 have sd 0: the interval is a point.
r = ps.compare([1.0, 2.0, 4.0], [0.9 * 1.0, 0.9 * 2.0, 0.9 * 4.0])
check(abs(r["ratio"] - 0.9) < 1e-12 and abs(r["ci_lo"] - 0.9) < 1e-12 and r["verdict"] == "REGRESSION",
      f"constant 10 % slowdown: ratio {r['ratio']:.4f}, REGRESSION")
r = ps.compare([100, 100], [101, 99])
d = np.log([1.01, 0.99])
hw = 12.706204736 * d.std(ddof=1) / math.sqrt(2)
check(abs(math.log(r["ci_hi"]) - (d.mean() + hw)) < 1e-9, "interval = mean +- t sd/sqrt(n) in the log")
for bad in [([1], [1]), ([1, 2], [1]), ([1, -2], [1, 2]), ([1, float("nan")], [1, 2])]:
    try:
        ps.compare(*bad)
        check(False, f"compare{bad} raises")
    except ValueError:
        check(True, f"compare{bad} raises ValueError")

# Coverage: the 95 % interval holds the true ratio in ~95 % of runs (n = 5 and 10).
for n in (5, 10):
    _, cov = verdict_rates(n, 0.10, 0.10, 0.05, trials=4000, seed=n)
    check(0.935 <= cov <= 0.965, f"coverage of the 95 % interval at n = {n}: {100 * cov:.1f} %")

# (a) Identical distributions pass: realistic noise (10 % shared load, 5 % per run) and heavy
# noise (20 % shared, 10 % per run), at perf-ab's default n = 20 and at n = 10.
for common, own, n in [(0.10, 0.05, 20), (0.20, 0.10, 20), (0.20, 0.10, 10)]:
    v, _ = verdict_rates(n, 0.0, common, own, seed=11)
    check(v["REGRESSION"] <= 0.01,
          f"identical, noise {100 * common:.0f} % shared + {100 * own:.0f} % own, n = {n}: "
          f"REGRESSION in {100 * v['REGRESSION']:.2f} % of runs (<= 1 %)")

# (b) A 10 % slowdown with realistic noise is caught. Per-run noise of 5 % (on top of 10 %
# shared load) makes the log-ratio's sd ~7 %: the default n = 20 catches it. 7.5 % and 10 % per
# run (sd of the log-ratio 11 % and 14 %, what this shared VM shows on a bad night) need n = 40
# and n = 80; at n = 20 the run says "inconclusive" instead of passing as "same".
for own, n in [(0.05, 20), (0.075, 40), (0.10, 80)]:
    v, _ = verdict_rates(n, 0.10, 0.10, own, seed=12)
    check(v["REGRESSION"] >= 0.80,
          f"10 % slower, noise 10 % shared + {100 * own:g} % own, n = {n}: caught in "
          f"{100 * v['REGRESSION']:.1f} % of runs (>= 80 %)")
v, _ = verdict_rates(20, 0.10, 0.10, 0.10, seed=15)
check(v["REGRESSION"] + v["inconclusive"] >= 0.90,
      f"10 % slower, 10 % own noise, n = 20: REGRESSION {100 * v['REGRESSION']:.0f} % + "
      f"inconclusive {100 * v['inconclusive']:.0f} % of runs (together >= 90 %)")

# (c) A 2 % slowdown is within the noise: not flagged under heavy noise (nor at light noise:
# 2 % is below the 5 % threshold, so it must not fail however precise the measurement). The
# guarantee for any slowdown up to the threshold is (1 - 0.95) / 2 = 2.5 %.
for common, own, n in [(0.20, 0.10, 10), (0.20, 0.10, 20), (0.10, 0.05, 20), (0.01, 0.005, 40)]:
    v, _ = verdict_rates(n, 0.02, common, own, seed=16)
    check(v["REGRESSION"] <= 0.015,
          f"2 % slower, noise {100 * common:g} % shared + {100 * own:g} % own, n = {n}: "
          f"REGRESSION in {100 * v['REGRESSION']:.2f} % of runs (<= 1.5 %)")
# At exactly the threshold the false-alarm rate is at most (1 - 0.95) / 2.
v, _ = verdict_rates(10, 0.05, 0.10, 0.05, trials=4000, seed=17)
check(v["REGRESSION"] <= 0.035,
      f"exactly 5 % slower, n = 10: REGRESSION in {100 * v['REGRESSION']:.1f} % of runs (<= 3.5 %)")

# Pairing matters: with 10 % shared load, an unpaired comparison of the medians would be lost in
# it; the paired interval is narrow. (The log-ratio's sd is sqrt(2) * 5 % here.)
rng = np.random.default_rng(18)
b, h = synth(rng, 10, 0.10, 0.10, 0.05)
r = ps.compare(b, h)
check(r["sd_log"] < 0.1, f"paired sd of the log-ratio {100 * r['sd_log']:.1f} % < 10 % under 10 % "
      "shared load")

# min_detectable agrees with the simulation: at its slowdown ~80 % of runs are caught.
md = ps.min_detectable(math.sqrt(2) * 0.05, 10)
v, _ = verdict_rates(10, md, 0.10, 0.05, trials=4000, seed=19)
check(0.72 <= v["REGRESSION"] <= 0.88,
      f"min_detectable(sd 7.1 %, n 10) = {100 * md:.1f} %: caught in {100 * v['REGRESSION']:.1f} % "
      "of runs (~80 %)")

# The end-to-end test's excuse for a slowdown perf-ab did not flag (test_perfab_e2e.py): only
# where perf-ab's stated resolution is coarser than the injected slowdown and its estimate still
# shows the delay; a quiet run, or a verdict "same" or "faster", is never excused.
sys.path.insert(0, HERE)
from test_perfab_e2e import excused_miss  # noqa: E402

rng = np.random.default_rng(20)
b, h = synth(rng, 8, 0.33, 0.05, 0.30)  # one heavily slowed vCPU: sd of the log-ratio ~40 %
noisy = ps.compare(b, h)
quiet = ps.compare(*synth(np.random.default_rng(21), 8, 0.33, 0.05, 0.03))
check(ps.min_detectable(noisy["sd_log"], 8) > 0.33 > ps.min_detectable(quiet["sd_log"], 8),
      f"resolution coarser than 33 % at sd {100 * noisy['sd_log']:.0f} %, finer at "
      f"{100 * quiet['sd_log']:.0f} %")
for verdict, ratio, r, want in [("unconfirmed", 0.70, noisy, True),
                                ("inconclusive", 0.70, noisy, True),
                                ("unconfirmed", 0.70, quiet, False),  # noise no excuse
                                ("same", 0.70, noisy, False),
                                ("faster", 1.10, noisy, False),
                                ("unconfirmed", 0.97, noisy, False)]:  # the delay not seen
    got = bool(excused_miss(dict(r, verdict=verdict, ratio=ratio), 0.33, 0.05))
    check(got == want, f"a missed 33 % slowdown, verdict {verdict}, HEAD/BASE {ratio}, sd "
          f"{100 * r['sd_log']:.0f} %: excused {got} ({want})")

# The command line: usage errors exit 2 before anything is built or run.
perf_ab = os.path.join(REPO, "scripts", "perf-ab")
for args in [[], ["-n", "1", "HEAD"], ["--threshold", "1.5", "HEAD"], ["--threads", "x", "HEAD"],
             ["--base-build", "/nonexistent", "--head-build", "/nonexistent"],
             ["--base-build", "a", "--head-build", "b", "HEAD"],
             ["no-such-commit-xyz", "--cache-dir", os.path.join(os.environ.get("TMPDIR", "/tmp"),
                                                                 "perfab-test-cache")]]:
    rc = subprocess.run([sys.executable, perf_ab, *args], capture_output=True).returncode
    check(rc == 2, f"perf-ab {' '.join(args)}: exit {rc} (2)")
rc = subprocess.run([sys.executable, perf_ab, "--help"], capture_output=True).returncode
check(rc == 0, f"perf-ab --help: exit {rc} (0)")

if failures:
    print(f"{len(failures)} check(s) failed")
    sys.exit(1)
print("all checks passed")
