#!/usr/bin/env bash
# Do two 1-thread runs side by side beat two 2-thread runs one after the other? (config threads)
# Each round runs both ways, in alternating order, from one run's checkpoint (run --branch):
#   flock /tmp/hopperflow.lock bash workflow/scripts/threads_timing.sh \
#       [SRC=/work/runs/trade/source] [INTEGRATOR=implicit_damping] [DT=1e-5] [UNTIL=0.85] [ROUNDS=5]
# SRC's checkpoint time must be a whole number of DT steps. Prints per-run particle-steps/s
# (from each run's summary.json), the pair's throughput per round, and medians with ranges.
# Measured results: workflow/README.md ("Threads").
set -euo pipefail
repo="$(cd "$(dirname "$0")/../.." && pwd)"
E="$repo/build/hopperflow"
SRC=${1:-/work/runs/trade/source}
INTEGRATOR=${2:-implicit_damping}
DT=${3:-1e-5}
UNTIL=${4:-0.85}
ROUNDS=${5:-5}
OUT="$(mktemp -d /tmp/threads_timing.XXXXXX)"
run() {  # NAME THREADS
  "$E" run --branch "$SRC" --out "$OUT/$1" --dt "$DT" --integrator "$INTEGRATOR" \
    --until "$UNTIL" --threads "$2" -q
}
now() { date +%s.%N; }
for round in $(seq "$ROUNDS"); do
  for mode in $( [ $((round % 2)) = 1 ] && echo "side seq" || echo "seq side"); do
    t0=$(now)
    if [ "$mode" = side ]; then run "side${round}a" 1 & run "side${round}b" 1 & wait
    else run "seq${round}a" 2; run "seq${round}b" 2; fi
    echo "$mode $round $(echo "$(now) - $t0" | bc)" >> "$OUT/pairs.txt"
  done
done
/usr/bin/python3 - "$OUT" <<'PY'
import json, statistics as st, sys
from pathlib import Path
out = Path(sys.argv[1])
per, pair = {"side": [], "seq": []}, {"side": [], "seq": []}
steps = {}
for d in sorted(p for p in out.iterdir() if p.is_dir()):
    j = json.load(open(d / "summary.json"))
    per["side" if d.name.startswith("side") else "seq"].append(j["particle_steps_per_second"] / 1e6)
    # this session's particle-steps: its wall time times its rate
    steps[d.name] = j["particle_steps_per_second"] * j["wall_seconds_this_session"]
for line in open(out / "pairs.txt"):
    mode, rnd, wall = line.split()
    ps = steps[f"{mode}{rnd}a"] + steps[f"{mode}{rnd}b"]
    pair[mode].append(ps / float(wall) / 1e6)
    print(f"round {rnd} {mode:4s}: pair {ps / float(wall) / 1e6:5.1f} M particle-steps/s ({float(wall):.1f} s)")
name = {"side": "1 thread each, side by side", "seq": "2 threads, one at a time"}
for m in ("seq", "side"):
    print(f"{name[m]}: per run median {st.median(per[m]):.1f} M ({min(per[m]):.1f}-{max(per[m]):.1f}), "
          f"pair median {st.median(pair[m]):.1f} M ({min(pair[m]):.1f}-{max(pair[m]):.1f})")
PY
rm -rf "$OUT"
