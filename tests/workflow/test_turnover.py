#!/usr/bin/python3
"""turnover.py's t_end per case (ctest workflow_turnover), from a config and an archive of
summaries made up for the test (W and N chosen so the answers are exact):
- a case with W = 400 grains/s and N = 20000 in the hopper: one turnover, t_end = 1 + 50 s
  = 51 s;
- `turnover: 2` on the same numbers: 101 s, beyond --max-t-end 70 s, which a count the config
  asks for explicitly overrides;
- a case needing 1 + 100 s without an explicit count: beyond --max-t-end, keeps 5.5 s;
- `turnover: false`, a clogged case and a case with no analysis: keep 5.5 s;
- a run that already holds 99.95 % of its turnover is not extended;
- `turnover: -1` is refused, naming the case, and the output file is not written."""
import json
import os
import shutil
import subprocess
import sys
import tempfile

import yaml

HERE = os.path.dirname(os.path.abspath(__file__))
SCRIPT = os.path.join(HERE, "..", "..", "workflow", "scripts", "turnover.py")


def summary(W, n, t_end=5.5, clog=0.0):
    return {"discharge": {"rate_grains_per_s": W, "mean_in_hopper": n,
                          "interruptions": {"total_s": clog}},
            "steady_state": {"t_start_s": 1.0, "t_end_s": t_end}}


def run(tmp, cases, archive):
    cfg = {"t_end": 5.5, "t_start": 1.0, "preset": "fast", "cases": cases}
    with open(os.path.join(tmp, "config.yaml"), "w") as f:
        yaml.safe_dump(cfg, f)
    for run_name, s in archive.items():
        os.makedirs(os.path.join(tmp, "data", run_name), exist_ok=True)
        with open(os.path.join(tmp, "data", run_name, "summary.json"), "w") as f:
            json.dump(s, f)
    out = os.path.join(tmp, "turnover.yaml")
    r = subprocess.run([sys.executable, SCRIPT, "--config", os.path.join(tmp, "config.yaml"),
                        "--results", os.path.join(tmp, "results"), "--archive",
                        os.path.join(tmp, "data"), "--out", out], capture_output=True, text=True)
    got = None
    if os.path.isfile(out):
        with open(out) as f:
            got = (yaml.safe_load(f) or {}).get("t_end") or {}
    return r, got


def main():
    failures = []
    tmp = tempfile.mkdtemp(prefix="turnover_test_")
    try:
        cases = [{"name": "one", "scene": "s"}, {"name": "two", "scene": "s", "turnover": 2},
                 {"name": "long", "scene": "s"}, {"name": "off", "scene": "s", "turnover": False},
                 {"name": "clog", "scene": "s"}, {"name": "none", "scene": "s"},
                 {"name": "nearly", "scene": "s"}]
        archive = {"one__fast": summary(400.0, 20000.0), "two__fast": summary(400.0, 20000.0),
                   "long__fast": summary(200.0, 20000.0), "off__fast": summary(400.0, 20000.0),
                   "clog__fast": summary(400.0, 20000.0, clog=0.3),
                   "nearly__fast": summary(400.0, 20000.0, t_end=50.975)}
        r, got = run(tmp, cases, archive)
        if r.returncode != 0 or got is None:
            failures.append(f"turnover.py failed: {r.stderr}")
        else:
            want = {"one": 51.0, "two": 101.0, "nearly": 50.975}
            if got != want:
                failures.append(f"t_end overrides {got}, want {want}")
        shutil.rmtree(tmp)
        os.makedirs(tmp)
        r, got = run(tmp, [{"name": "bad", "scene": "s", "turnover": -1}],
                     {"bad__fast": summary(400.0, 20000.0)})
        if r.returncode == 0 or "bad" not in r.stderr or "-1" not in r.stderr:
            failures.append(f"turnover: -1 not refused with the case named: rc {r.returncode}, "
                            f"{r.stderr!r}")
        if got is not None:
            failures.append("turnover: -1 still wrote the output file")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    if failures:
        print("\n".join(failures))
        sys.exit(1)
    print("turnover: all checks passed")


if __name__ == "__main__":
    main()
