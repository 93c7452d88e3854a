#!/usr/bin/python3
"""stationarity.analyse_half's cache (ctest workflow_analysis_cache), which drift.py and
window_experiment.py share: a stand-in engine (a shell script that writes a summary.json for
the window it is asked for and counts its calls) shows that an analysis is reused only when the
same engine binary analysed the same run with the same options over the same window, and is
made again when the engine binary changes (a rebuilt engine, e.g. with other error estimates),
when the options or the window change, or when the cache predates its request.json; and that
no old request.json is left to vouch for a summary while the engine rewrites it."""
import os
import shutil
import stat
import sys
import tempfile

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..",
                                "workflow", "scripts"))
import stationarity as S  # noqa: E402

ENGINE = r"""#!/bin/sh
# stand-in for 'hopperflow analyze RUN --t-start T0 --t-end T1 --out OUT ...' (VERSION)
echo call >> "$COUNT"
t0=$4; t1=$6; out=$8
[ -e "$out/request.json" ] && echo "$out" >> "$COUNT.stale"
mkdir -p "$out"
printf '{"steady_state": {"t_start_s": %s, "t_end_s": %s}, "version": "VERSION"}\n' "$t0" "$t1" > "$out/summary.json"
"""


def write_engine(path, version):
    with open(path, "w") as f:
        f.write(ENGINE.replace("VERSION", version))
    os.chmod(path, os.stat(path).st_mode | stat.S_IXUSR)


def main():
    tmp = tempfile.mkdtemp(prefix="analysis_cache_")
    failures = []
    try:
        count = os.path.join(tmp, "count")
        os.environ["COUNT"] = count
        engine = os.path.join(tmp, "hopperflow")
        write_engine(engine, "old")
        run, out = os.path.join(tmp, "run"), os.path.join(tmp, "work", "half")
        os.makedirs(run)
        os.makedirs(os.path.dirname(out))
        calls = lambda: len(open(count).read().split()) if os.path.exists(count) else 0  # noqa

        def step(what, options, t0, t1, expect_calls, expect_version):
            s = S.analyse_half(engine, run, out, t0, t1, options)
            if calls() != expect_calls or s.get("version") != expect_version:
                failures.append(f"{what}: {calls()} engine calls (expected {expect_calls}), "
                                f"summary by {s.get('version')} (expected {expect_version})")

        step("first analysis", ["--quantity", "velocity"], 1.0, 5.0, 1, "old")
        step("same engine, options and window: reused", ["--quantity", "velocity"], 1.0, 5.0, 1,
             "old")
        step("other options: made again", ["--quantity", "speed"], 1.0, 5.0, 2, "old")
        step("other window: made again", ["--quantity", "speed"], 1.0, 6.0, 3, "old")
        write_engine(engine, "new")  # the same path, another binary
        step("rebuilt engine: made again", ["--quantity", "speed"], 1.0, 6.0, 4, "new")
        step("and then reused", ["--quantity", "speed"], 1.0, 6.0, 4, "new")
        os.remove(os.path.join(out, "request.json"))  # a cache from before request.json
        step("no request.json: made again", ["--quantity", "speed"], 1.0, 6.0, 5, "new")
        # While the engine writes a new summary, no old request may vouch for it.
        if os.path.exists(count + ".stale"):
            failures.append("an old request.json was still there while the engine ran")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    if failures:
        sys.exit("FAIL: " + "; ".join(failures))
    print("OK: the cache is keyed by engine binary, run, options and window")


if __name__ == "__main__":
    main()
