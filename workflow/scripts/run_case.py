#!/usr/bin/env python3
"""Run one case of the study to t_end: start it, resume it, or see that it is done.

    run_case.py --engine build/hopperflow --scene SCENE.toml --dir results/runs/CASE__PRESET
                --preset paper|fast --t-end 5.5 --threads 1 --marker results/runs/CASE__PRESET.done

* DIR/summary.json at t >= t_end: the run is finished; only the marker is (re)written.
* DIR/checkpoint.h5 present, t_end not reached: `hopperflow run --resume DIR --until t_end`.
* no run in DIR: `hopperflow run SCENE --out DIR --preset P --until t_end`. An engine without
  `run --preset` gets a copy of the scene instead (results/scenes/<run>.toml) with
  `preset = "P"` and the [scene] keys dt and integrator removed, which selects the same step.

The engine's exit code is passed on (130 interrupted, 3 blow-up, 2 bad input, 4 clog stop); the
run directory is never deleted, so the next call resumes it. SIGINT/SIGTERM are forwarded to the
engine, which writes a checkpoint before it exits. DIR/workflow.json records which scene file
(and its SHA-256) made the run and every session (command, threads, engine binary SHA-256,
host, Slurm job, wall time, exit code), DIR/workflow.log keeps this script's messages of every
session; a run made from a different scene file is refused rather than continued or reused.
A run directory another engine holds (its run.lock locked: a job of an earlier snakemake still
running) is refused with exit 2 before this script writes anything there.
The marker is JSON: case, preset, t_end, simulated time reached, wall time, particle-steps/s.
"""
import argparse
import datetime
import fcntl
import hashlib
import json
import os
import re
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

EPS_T = 1e-9  # s; summary.json's time_s is n * dt in floating point (0.7999999999999999)


def now():
    return datetime.datetime.now().astimezone().isoformat(timespec="seconds")


LOG_COPY = None  # RUN_DIR/workflow.log: Snakemake replaces the rule's log at every attempt


def log(msg):
    line = f"[run_case {now()}] {msg}"
    print(line, flush=True)
    if LOG_COPY is not None and LOG_COPY.parent.is_dir():
        with open(LOG_COPY, "a") as f:
            f.write(line + "\n")


def sha256(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def read_json(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def write_json_atomically(path, data):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        json.dump(data, f, indent=2)
        f.write("\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def holder_of(run_dir):
    """Who holds the engine's lock on run_dir (its run.lock, flock(2)), or None if nobody does.
    The lock is taken and dropped at once: the engine's own lock is what guards the run; this
    only keeps the script from writing workflow.json or moving the directory under it."""
    path = Path(run_dir) / "run.lock"
    try:
        fd = os.open(path, os.O_RDONLY)
    except FileNotFoundError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            text = path.read_text(errors="replace").strip()
            return text or "its pid not yet written"
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def engine_has_preset_option(engine):
    out = subprocess.run([engine, "run", "--help"], capture_output=True, text=True)
    return re.search(r"^\s*--preset\b", out.stdout, re.M) is not None


def scene_copy_with_preset(scene, preset, out):
    """The scene with preset = P in [scene] and no dt/integrator there (they would override it)."""
    lines = Path(scene).read_text().splitlines(keepends=True)
    result, table, inserted = [], None, False
    header = re.compile(r"^\s*\[\s*([^\]\[]+?)\s*\]\s*(#.*)?$")
    for line in lines:
        m = header.match(line)
        if m and not line.lstrip().startswith("[["):
            table = m.group(1)
            result.append(line)
            if table == "scene":
                result.append(f'preset = "{preset}"  # set by workflow/scripts/run_case.py\n')
                inserted = True
            continue
        if line.lstrip().startswith("[["):
            table = None
        if table == "scene" and re.match(r"^\s*(dt|integrator|preset)\s*=", line):
            result.append("# (workflow) " + line)
            continue
        result.append(line)
    if not inserted:
        raise SystemExit(f"error: {scene} has no [scene] table")
    text = "".join(result)
    parsed = tomllib.loads(text)  # the copy must still be valid TOML with what we meant
    s = parsed["scene"]
    assert s.get("preset") == preset and "dt" not in s and "integrator" not in s, s
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(f"# Copy of {scene} with preset = \"{preset}\" (the engine has no run --preset)\n"
                   + text)
    return out


def run_engine(cmd, threads, heartbeat=None, every_s=60.0):
    """Run the engine, forwarding SIGINT/SIGTERM so that it checkpoints; return its exit code.
    heartbeat() is called every every_s seconds while it runs, so that a session killed with
    the engine (SIGKILL, a lost node) still leaves its wall time up to the last call."""
    env = dict(os.environ)
    env["OMP_NUM_THREADS"] = str(threads)
    proc = subprocess.Popen(cmd, env=env)
    received = []

    def forward(sig, _frame):
        received.append(sig)
        try:
            proc.send_signal(sig)
        except ProcessLookupError:
            pass

    old = {s: signal.signal(s, forward) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        while True:
            try:
                code = proc.wait(timeout=every_s if heartbeat else None)
                break
            except subprocess.TimeoutExpired:
                heartbeat()
            except InterruptedError:
                continue
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    if received and code == 0:
        code = 130
    return code


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--engine", required=True)
    ap.add_argument("--scene", required=True)
    ap.add_argument("--dir", required=True)
    ap.add_argument("--preset", required=True, choices=["paper", "fast"])
    ap.add_argument("--t-end", type=float, required=True)
    ap.add_argument("--threads", type=int, required=True)
    ap.add_argument("--marker", required=True)
    ap.add_argument("--scene-copies", default="results/scenes",
                    help="where scene copies go when the engine lacks run --preset")
    a = ap.parse_args()

    run_dir = Path(a.dir)
    name = run_dir.name
    holder = holder_of(run_dir)
    if holder is not None:
        log(f"error: {run_dir} is in use by another hopperflow ({holder}); nothing was changed. "
            f"Wait for it to end, or stop it with kill -TERM (it writes a checkpoint)")
        return 2
    global LOG_COPY
    LOG_COPY = run_dir / "workflow.log"
    scene_sha = sha256(a.scene)
    record_path = run_dir / "workflow.json"
    record = read_json(record_path)
    summary_path = run_dir / "summary.json"
    checkpoint = run_dir / "checkpoint.h5"
    previous = run_dir / "checkpoint.prev.h5"  # the engine falls back to it when the latest is damaged

    if record is not None:
        if record.get("scene_sha256") != scene_sha or record.get("preset") != a.preset:
            log(f"error: {run_dir} was made from {record.get('scene')} (sha256 "
                f"{record.get('scene_sha256')}, preset {record.get('preset')}), but this case is "
                f"now {a.scene} (sha256 {scene_sha}, preset {a.preset}). The workflow does not "
                f"overwrite a run: move or delete {run_dir} to run the case again.")
            return 2

    summary = read_json(summary_path)
    done = (summary is not None and checkpoint.exists()
            and summary.get("time_s", -1) >= a.t_end - EPS_T)
    if done and record is None:
        # a run made outside the workflow (or before it recorded runs): adopt it, say so
        log(f"{run_dir} holds a finished run not made by this workflow; adopting it as is")
        record = {"scene": str(Path(a.scene).resolve()), "scene_sha256": scene_sha,
                  "preset": a.preset, "adopted": True, "sessions": []}
        write_json_atomically(record_path, record)

    if not done:
        threads = ["--threads", str(a.threads)]
        until = ["--until", repr(a.t_end)]
        if checkpoint.exists() or previous.exists():
            mode = "resume"
            if record is None:
                log(f"error: {run_dir} holds a run (checkpoint.h5) not made by this workflow; "
                    f"move it away or resume it by hand")
                return 2
            cmd = [a.engine, "run", "--resume", str(run_dir)] + until + threads + ["-q"]
        else:
            mode = "start"
            if any((run_dir / f).exists() for f in ("scene.toml", "snapshots")):
                # a start that failed before its first checkpoint: keep it for inspection
                aside = run_dir.with_name(
                    f"{run_dir.name}.failed-{datetime.datetime.now():%Y%m%d-%H%M%S}")
                log(f"{run_dir} holds no checkpoint; moved to {aside}")
                run_dir.rename(aside)
            if engine_has_preset_option(a.engine):
                scene, preset_arg = a.scene, ["--preset", a.preset]
            else:
                scene = scene_copy_with_preset(a.scene, a.preset,
                                               Path(a.scene_copies) / f"{name}.toml")
                preset_arg = []
                log(f"the engine has no 'run --preset': running {scene}, a copy of {a.scene} "
                    f"with preset = \"{a.preset}\" and no dt/integrator")
            cmd = [a.engine, "run", str(scene), "--out", str(run_dir)] + preset_arg + until \
                + threads + ["-q"]
            record = {"scene": str(Path(a.scene).resolve()), "scene_sha256": scene_sha,
                      "preset": a.preset, "scene_run": str(Path(scene).resolve()),
                      "sessions": []}
        log(f"{mode}: {' '.join(cmd)}")
        session = {"mode": mode, "command": cmd, "threads": a.threads, "until": a.t_end,
                   "engine_sha256": sha256(a.engine), "host": os.uname().nodename,
                   "slurm_job_id": os.environ.get("SLURM_JOB_ID"),
                   "started": now(), "wall_seconds": None, "exit_code": None}
        record.setdefault("sessions", []).append(session)
        # recorded before the engine starts, so that even a killed session (SIGKILL, node loss)
        # leaves a directory the next call recognises as this workflow's and resumes
        write_json_atomically(record_path, record)
        t0 = time.monotonic()

        def heartbeat():
            session["wall_seconds_so_far"] = round(time.monotonic() - t0, 1)
            write_json_atomically(record_path, record)

        code = run_engine(cmd, a.threads, heartbeat)
        wall = time.monotonic() - t0
        summary = read_json(summary_path)
        session.pop("wall_seconds_so_far", None)
        session.update({"wall_seconds": round(wall, 3), "exit_code": code,
                        "time_s_reached": summary.get("time_s") if summary else None})
        write_json_atomically(record_path, record)
        meaning = {0: "done", 2: "bad input", 3: "numerical blow-up (last good checkpoint kept)",
                   4: "clog stop (on_clog = \"stop\")", 5: "write failed, e.g. disk full (resumable)",
                   130: "interrupted (checkpoint written)"}
        log(f"engine exit {code} ({meaning.get(code, 'failed')}) after {wall:.1f} s")
        if code != 0:
            if checkpoint.exists() or previous.exists():
                log(f"{run_dir} is kept; the next run of the workflow resumes it")
            return code
        if summary is None or summary.get("time_s", -1) < a.t_end - EPS_T:
            log(f"error: the engine exited 0 but {summary_path} does not reach t_end = {a.t_end}")
            return 1

    marker = {
        "format": "hopperflow-study-run-1",
        "run": name,
        "case": name.split("__")[0],
        "preset": a.preset,
        "scene": str(Path(a.scene).resolve()),
        "scene_sha256": scene_sha,
        "run_dir": str(run_dir.resolve()),
        "t_end_s": a.t_end,
        "time_s": summary.get("time_s"),
        "steps": summary.get("steps"),
        "grains": summary.get("grains"),
        "threads_last_session": summary.get("threads"),
        "wall_seconds_total": summary.get("wall_seconds_total"),
        "particle_steps_per_second_last_session": summary.get("particle_steps_per_second"),
        "sessions": len(record.get("sessions", [])),
        # the binary that made each session (a rebuilt engine does not rerun a finished case)
        "engine_sha256": sorted({x.get("engine_sha256") for x in record.get("sessions", [])
                                 if x.get("engine_sha256")}),
        "written": now(),
    }
    write_json_atomically(a.marker, marker)
    log(f"finished: t = {marker['time_s']} s, wall {marker['wall_seconds_total']:.1f} s in "
        f"{marker['sessions']} session(s); marker {a.marker}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
