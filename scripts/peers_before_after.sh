#!/bin/bash
# Two hopperflow builds and LAMMPS on the identical work, interleaved in one run: the before/after
# form of ../shared/peers/side_by_side.sh (same state, same LAMMPS input, same table), for a
# speed change's closing note.
#
# Usage: bash scripts/peers_before_after.sh BEFORE_BINARY AFTER_BINARY [REPS] [STEPS] [OUTDIR]
#   REPS  interleaved repetitions (default 3); STEPS per run (default 20000, as side_by_side.sh)
# Order within a repetition: LAMMPS 1 rank, LAMMPS 2 ranks, before 1 thread, before 2 threads,
# after 1 thread, after 2 threads. Needs the peers' set-up (side_by_side.sh makes it once).
set -euo pipefail
BEFORE=$(realpath "${1:?usage: peers_before_after.sh BEFORE AFTER [REPS] [STEPS] [OUTDIR]}")
AFTER=$(realpath "${2:?usage: peers_before_after.sh BEFORE AFTER [REPS] [STEPS] [OUTDIR]}")
REPS=${3:-3}
STEPS=${4:-20000}
peers=$(cd "$(dirname "$0")/../../shared/peers" && pwd)
out=$(realpath -m "${5:-before_after.$(date +%Y%m%d-%H%M%S)}")
work=${PEERS_WORK:-${XDG_CACHE_HOME:-$HOME/.cache}/hopperflow-peers}
[ -f "$work/flowing.data" ] || SETUP_ONLY=1 bash "$peers/side_by_side.sh" "$AFTER" > /dev/null
mkdir -p "$out"
cp -u "$peers"/lammps/*.lmp "$peers"/lammps/in.* "$work"/
MPIRUN="mpirun --allow-run-as-root -np 2 --bind-to core"
export OMP_NUM_THREADS=1
for t in 1 2; do python3 "$peers/data_to_scene.py" "$work/flowing.data" "$out/hf_t$t.toml" $t "$STEPS"; done
# Whether the two CPUs share a last-level cache (the 2-thread figures depend on it; README).
probe=$(dirname "$AFTER")/hf_core_probe
llc() { if [ -x "$probe" ]; then "$probe" || true; else echo "unknown (no $probe)"; fi; }
llc > "$out/llc_start.txt"
for r in $(seq 1 "$REPS"); do
  (cd "$work" &&
   lmp -in in.discharge -var model hertzhist -var nsteps "$STEPS" -log "$out/lmp.np1.run$r" > /dev/null &&
   $MPIRUN lmp -in in.discharge -var model hertzhist -var nsteps "$STEPS" -log "$out/lmp.np2.run$r" > /dev/null)
  for side in before after; do
    bin=$BEFORE; [ $side = after ] && bin=$AFTER
    for t in 1 2; do
      rm -rf "$out/$side.t$t.run$r"
      "$bin" run "$out/hf_t$t.toml" --out "$out/$side.t$t.run$r" -q
    done
  done
done
llc > "$out/llc_end.txt"
python3 - "$out" "$REPS" "$STEPS" <<'PY'
import json, re, statistics, sys
out, reps, steps = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
def lmp(path):
    log = open(path).read()
    loop = float(re.findall(r"Loop time of ([0-9.eE+-]+)", log)[-1])
    n = [int(x) for x in re.findall(r"^\s*\d+\s+[0-9.e+-]+\s+(\d+)\s", log, re.M)]
    return statistics.mean(n[-5:]) * steps / loop
def hf(path):
    return json.load(open(path + "/summary.json"))["particle_steps_per_second"]
R = range(1, reps + 1)
rows = [("LAMMPS gran/hertz/history, 1 rank", 1, [lmp(f"{out}/lmp.np1.run{r}") for r in R]),
        ("LAMMPS gran/hertz/history, 2 ranks", 2, [lmp(f"{out}/lmp.np2.run{r}") for r in R]),
        ("hopperflow before, 1 thread", 1, [hf(f"{out}/before.t1.run{r}") for r in R]),
        ("hopperflow before, 2 threads", 2, [hf(f"{out}/before.t2.run{r}") for r in R]),
        ("hopperflow after, 1 thread", 1, [hf(f"{out}/after.t1.run{r}") for r in R]),
        ("hopperflow after, 2 threads", 2, [hf(f"{out}/after.t2.run{r}") for r in R])]
ref = {1: rows[0][2], 2: rows[1][2]}
lines = [f"{reps} interleaved repetitions of {steps} steps; ratios per repetition against LAMMPS on "
         "the same cores in the same repetition, median and range",
         "", "| engine | runs (M particle-steps/s) | median | vs LAMMPS, same cores (median, range) |",
         "|---|---|---|---|"]
for name, c, v in rows:
    q = [x / l for x, l in zip(v, ref[c])]
    lines.append(f"| {name} | {', '.join(f'{x / 1e6:.2f}' for x in v)} | {statistics.median(v) / 1e6:.2f} M "
                 f"| {statistics.median(q):.2f}x ({min(q):.2f}-{max(q):.2f}) |")
for side in ("before", "after"):
    v1 = [r for n, c, r in rows if n == f"hopperflow {side}, 1 thread"][0]
    v2 = [r for n, c, r in rows if n == f"hopperflow {side}, 2 threads"][0]
    s = [b / a for a, b in zip(v1, v2)]
    lines.append(f"\n{side}: 2-thread scaling {statistics.median(s):.2f}x ({min(s):.2f}-{max(s):.2f})")
l = [b / a for a, b in zip(rows[0][2], rows[1][2])]
lines.append(f"LAMMPS: 2-rank scaling {statistics.median(l):.2f}x ({min(l):.2f}-{max(l):.2f})")
for when in ("start", "end"):
    lines.append(f"last-level cache at the {when}: " + open(f"{out}/llc_{when}.txt").read().strip())
open(f"{out}/RESULT.md", "w").write("\n".join(lines) + "\n")
print("\n".join(lines))
PY
