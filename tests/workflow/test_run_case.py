#!/usr/bin/python3
"""workflow/scripts/run_case.py against a run directory another engine holds: while the
directory's run.lock is locked (here by this test, in a running engine's place) the script
refuses with exit 2, names the holder, starts no engine and writes nothing into the directory;
once the lock is free the same call starts the engine and writes the marker. The engine is a
stand-in script that records its calls and writes what a finished run leaves."""
import fcntl
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
RUN_CASE = HERE.parent.parent / "workflow" / "scripts" / "run_case.py"

FAKE_ENGINE = r'''#!/usr/bin/python3
import json, sys
from pathlib import Path
args = sys.argv[1:]
if args[:2] == ["run", "--help"]:
    print("--preset TEXT  paper or fast")
    sys.exit(0)
calls = Path(__file__).with_name("calls.txt")
with open(calls, "a") as f:
    f.write(" ".join(args) + "\n")
out = Path(args[args.index("--out") + 1])
out.mkdir(parents=True, exist_ok=True)
(out / "checkpoint.h5").write_bytes(b"stand-in")
t_end = float(args[args.index("--until") + 1])
(out / "summary.json").write_text(json.dumps({"time_s": t_end, "steps": 1, "grains": 1, "threads": 1,
                                            "wall_seconds_total": 0.1,
                                            "particle_steps_per_second": 10.0}))
'''


def run_case(engine, scene, run_dir, marker):
    cmd = [sys.executable, str(RUN_CASE), "--engine", str(engine), "--scene", str(scene),
           "--dir", str(run_dir), "--preset", "fast", "--t-end", "0.5", "--threads", "1",
           "--marker", str(marker)]
    return subprocess.run(cmd, capture_output=True, text=True)


def main():
    failures = []

    def check(cond, what):
        if not cond:
            failures.append(what)

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        engine = tmp / "engine.py"
        engine.write_text(FAKE_ENGINE)
        engine.chmod(0o755)
        scene = tmp / "case.toml"
        scene.write_text("[scene]\nname = \"case\"\n")
        run_dir = tmp / "runs" / "case__fast"
        run_dir.mkdir(parents=True)
        marker = tmp / "runs" / "case__fast.done"
        lock = run_dir / "run.lock"
        lock.write_text("pid 4242: hopperflow run --resume " + str(run_dir) + "\n")

        fd = os.open(lock, os.O_RDWR)
        fcntl.flock(fd, fcntl.LOCK_EX)  # the running engine's lock
        before = sorted(p.name for p in run_dir.iterdir())
        r = run_case(engine, scene, run_dir, marker)
        check(r.returncode == 2, f"locked: exit {r.returncode}, want 2\n{r.stdout}{r.stderr}")
        check("in use by another hopperflow" in r.stdout and "pid 4242" in r.stdout,
              f"locked: the message does not name the holder: {r.stdout!r}")
        check(not (tmp / "calls.txt").exists(), "locked: the engine was started")
        check(sorted(p.name for p in run_dir.iterdir()) == before,
              f"locked: the directory changed: {sorted(p.name for p in run_dir.iterdir())}")
        check(not marker.exists(), "locked: a marker was written")
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)

        r = run_case(engine, scene, run_dir, marker)
        check(r.returncode == 0, f"free: exit {r.returncode}, want 0\n{r.stdout}{r.stderr}")
        calls = (tmp / "calls.txt").read_text().splitlines() if (tmp / "calls.txt").exists() else []
        check(len(calls) == 1 and calls[0].startswith("run "), f"free: engine calls {calls}")
        check(marker.exists() and json.loads(marker.read_text()).get("time_s") == 0.5,
              "free: no marker at t_end")

    if failures:
        print("FAIL:\n" + "\n".join(failures))
        return 1
    print("ok: a held run directory is refused untouched; a free one runs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
