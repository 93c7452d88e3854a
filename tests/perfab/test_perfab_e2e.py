#!/usr/bin/python3
"""End-to-end test of scripts/perf-ab on two real builds of hf_bench from the same source.

  --mode identical   hf_bench_slow with no delay (HF_BENCH_INJECT_DELAY_US=0) against a copy of
                     itself: two identical builds; perf-ab must pass (exit 0). (hf_bench and
                     hf_bench_slow are compiled with different flags, so their code layout
                     differs; measured here, that alone moved the 2-thread step by 3-15 %.)
  --mode slowed      hf_bench against hf_bench_slow with a delay of --fraction (default 0.5) of
                     the measured 1-thread step time busy-waited in every step: HEAD/BASE is
                     ~0.67 on 1 thread and lower on 2 (the delay is serial); perf-ab must catch
                     it (exit 1) at both thread counts. The margin is wide on purpose: this
                     shared VM shows a 10-25 % sd of the log-ratio between runs, and with
                     n = 8 a 33 % slowdown still clears the 5 % threshold. A thread count
                     that perf-ab does not flag is excused only where perf-ab's own stated
                     resolution at the noise it measured is coarser than the injected
                     slowdown and its estimate is still below 1 - threshold (excused_miss);
                     one heavily slowed vCPU did that to the 1-thread figure once.
                     Skipped (exit 77) while the timed benchmark does not call
                     hf_bench_inject_delay() (bench/inject_delay.hpp): then no build is slower.

ctest runs these as perfab_e2e_identical / perfab_e2e_slowed, RUN_SERIAL (timing beside
another test is noise). Each takes well under a minute on the 2-core machine once the benchmark
input state exists; the first run on a machine makes it (hf_bench settles its bed, minutes). The
state is perf-ab's (HF_BENCH_CACHE = $HOPPERFLOW_PERFAB_DIR or
${XDG_CACHE_HOME:-~/.cache}/hopperflow-perfab, then bench-input/hf_bench_state.h5), so nightly
runs and these tests make it once between them.
"""

import argparse
import json
import os
import shutil
import re
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(REPO, "scripts"))
import perfab_stats  # noqa: E402  (scripts/perfab_stats.py)
SKIP = 77


def cache_dir():
    if os.environ.get("HOPPERFLOW_PERFAB_DIR"):
        return os.environ["HOPPERFLOW_PERFAB_DIR"]
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "hopperflow-perfab")


def excused_miss(r, slowdown, threshold):
    """Why a thread count at which perf-ab said no REGRESSION is no failure of perf-ab, or "".

    perf-ab states its resolution: the slowdown it catches with ~80 % probability at the noise
    it measured. When one vCPU of this shared VM is heavily slowed, the sd of the 1-thread
    log-ratio reaches 40 % and the resolution exceeds the injected slowdown; a miss there is
    what perf-ab promises, not a defect. It is excused only when the estimate still lies below
    1 - threshold (the delay was seen) and the verdict is one that says "slower, not proven":
    "same" or "faster" always fail.
    """
    if r["verdict"] not in ("unconfirmed", "inconclusive", "slower"):
        return ""
    if r["ratio"] >= 1.0 - threshold:
        return ""
    resolution = perfab_stats.min_detectable(r["sd_log"], r["n"], threshold)
    if resolution <= slowdown:
        return ""
    return (f"verdict {r['verdict']}, HEAD/BASE {r['ratio']:.3f}, but the resolution at this "
            f"noise (sd of log-ratio {100 * r['sd_log']:.0f} %) is {100 * resolution:.0f} %, above "
            f"the injected {100 * slowdown:.0f} %")


def main():
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--mode", choices=["identical", "slowed"], required=True)
    p.add_argument("--bench", required=True, help="hf_bench")
    p.add_argument("--slow", required=True, help="hf_bench_slow")
    p.add_argument("--perf-ab", default=os.path.join(REPO, "scripts", "perf-ab"))
    p.add_argument("-n", type=int, default=8, help="perf-ab repetitions (default 8)")
    p.add_argument("--min-time", type=float, default=0.1)
    p.add_argument("--fraction", type=float, default=0.5,
                   help="injected delay as a fraction of the 1-thread step time")
    a = p.parse_args()

    bench_cache = os.path.join(cache_dir(), "bench-input", "hf_bench_state.h5")
    os.makedirs(os.path.dirname(bench_cache), exist_ok=True)
    env = dict(os.environ, HF_BENCH_CACHE=bench_cache)
    env.setdefault("OMP_WAIT_POLICY", "passive")
    if not os.path.exists(bench_cache):
        print(f"no benchmark input state at {bench_cache}: hf_bench makes it now (minutes)",
              flush=True)

    # The benchmark perf-ab would time by default: the flowing step if the build has it.
    listed = subprocess.run([a.bench, "--benchmark_list_tests=true"], env=env,
                            stdout=subprocess.PIPE, text=True, check=True).stdout.split()
    name = "BM_FlowingStep" if any(n.startswith("BM_FlowingStep/") for n in listed) else "BM_FullStep"
    regex = f"^{name}/(1|2)(/|$)"

    # One short run of the slow build with no delay: does the timed loop call the hook, and how
    # long is a step?
    r = subprocess.run([a.slow, f"--benchmark_filter={regex}", "--benchmark_format=json",
                        "--benchmark_min_time=0.1"],
                       env=dict(env, HF_BENCH_INJECT_DELAY_US="0", HF_BENCH_INJECT_DELAY_REPORT="1"),
                       capture_output=True, text=True, check=True)
    m = re.search(r"hf_bench_inject_delay: (\d+) calls", r.stderr)
    calls = int(m.group(1)) if m else 0
    step_us = {}
    for b in json.loads(r.stdout)["benchmarks"]:
        scale = {"ns": 1e-3, "us": 1.0, "ms": 1e3, "s": 1e6}[b.get("time_unit", "ns")]
        step_us[b["name"].split("/")[1]] = b["real_time"] * scale
    print(f"{name}: step {step_us.get('1', 0) / 1e3:.2f} ms on 1 thread, "
          f"{step_us.get('2', 0) / 1e3:.2f} ms on 2; hf_bench_inject_delay() called {calls} times",
          flush=True)

    if a.mode == "slowed":
        if calls == 0:
            print(f"SKIP: {name} in bench/ does not call hf_bench_inject_delay() inside "
                  "`for (auto _ : state)`, so hf_bench_slow is not slower; add that line "
                  "(bench/inject_delay.hpp) to enable this test")
            return SKIP
        delay = a.fraction * step_us["1"]
        expect = {t: step_us[t] / (step_us[t] + delay) for t in step_us}
        print(f"injecting {delay:.0f} us per step: expected HEAD/BASE "
              + ", ".join(f"{t}T {v:.2f}" for t, v in sorted(expect.items())), flush=True)
        run_env = dict(env, HF_BENCH_INJECT_DELAY_US=f"{delay:.1f}")
        want_rc = 1
    else:
        run_env = dict(env, HF_BENCH_INJECT_DELAY_US="0")
        want_rc = 0

    with tempfile.TemporaryDirectory(prefix="perfab-e2e-") as tmp:
        out = os.path.join(tmp, "result.json")
        base = a.bench
        if a.mode == "identical":
            base = os.path.join(tmp, "hf_bench_slow_copy")
            shutil.copy2(a.slow, base)
        cmd = [sys.executable, a.perf_ab, "--base-build", base, "--head-build", a.slow,
               "--filter", name, "-n", str(a.n), "--min-time", str(a.min_time),
               "--bench-cache", bench_cache, "--cache-dir", tmp, "--no-history", "--json", out]
        print("$ " + " ".join(cmd), flush=True)
        rc = subprocess.run(cmd, env=run_env).returncode
        if rc not in (0, 1):
            print(f"FAIL: perf-ab exited {rc}")
            return 1
        with open(out) as f:
            record = json.load(f)
        res = record["results"]
    ok = rc == want_rc
    # The vCPUs' cache state at both ends, from the hf_core_probe beside HEAD's hf_bench (where
    # it runs here: it needs 2 CPUs).
    probe_ok = True
    probe = os.path.join(os.path.dirname(os.path.abspath(a.slow)), "hf_core_probe")
    if os.access(probe, os.X_OK) and subprocess.run([probe], capture_output=True).returncode == 0:
        for key in ("llc_start", "llc_end"):
            st = record.get(key)
            if not (isinstance(st, dict) and isinstance(st.get("shared_llc"), bool)
                    and st.get("cross_ns", 0) > 0):
                print(f"FAIL: the record's {key} is {st!r}, not the probe's answer")
                probe_ok = False
    if a.mode == "slowed":
        verdicts = {t: r["verdict"] for t, r in res.items()}
        excused = {t: excused_miss(r, 1.0 - expect[t], a.threshold) for t, r in res.items()
                   if r["verdict"] != "REGRESSION"}
        ok = ok and all(excused.values())
        for t, why in excused.items():
            if why:
                print(f"note: {t}T not flagged, excused: {why}")
        print(f"{'ok' if ok else 'FAIL'}: the slowed build is {'caught' if ok else 'NOT caught'} "
              f"(perf-ab exit {rc}, verdicts {verdicts})")
    else:
        print(f"{'ok' if ok else 'FAIL'}: identical builds {'pass' if ok else 'were flagged'} "
              f"(perf-ab exit {rc})")
    return 0 if ok and probe_ok else 1


if __name__ == "__main__":
    sys.exit(main())
