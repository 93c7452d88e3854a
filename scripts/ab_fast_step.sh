#!/bin/bash
# Interleaved A/B of the "fast" preset's step (implicit damping at 1e-5 s) between two engine
# binaries, branched from one steady state with --profile: per-phase ms per step and the whole
# step's particle-steps/s, 1 thread pinned to vCPU 0 and 2 threads free, REPS repetitions.
#
#   bash scripts/ab_fast_step.sh OLD_BINARY NEW_BINARY RUN_DIR [REPS] [STEPS]
#
# RUN_DIR is a finished run of the fast preset (e.g. results/runs/a60_D24R__fast); each branch
# runs STEPS steps (default 2000) from its checkpoint into a scratch directory. Time on a quiet
# machine only (docs/performance.md).
set -euo pipefail
old=${1:?old binary} new=${2:?new binary} run=${3:?run directory} reps=${4:-3} steps=${5:-2000}
t0=$(/usr/bin/python3 -c "import json;print(json.load(open('$run/summary.json'))['time_s'])")
dt=1e-5
until=$(/usr/bin/python3 -c "print($t0 + $steps * $dt + 1e-9)")
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
for rep in $(seq 1 "$reps"); do
  for th in 1 2; do
    for side in old new; do
      bin=$([ "$side" = old ] && echo "$old" || echo "$new")
      out=$scratch/${side}_t${th}_r${rep}
      pin=()
      [ "$th" = 1 ] && pin=(taskset -c 0)
      "${pin[@]}" "$bin" run --branch "$run" --out "$out" --until "$until" --threads "$th" --profile -q
      /usr/bin/python3 - "$out/summary.json" "$side" "$th" "$rep" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
p = d["step_profile"]["phases"]
phases = " ".join(f"{k} {'/'.join(f'{x:.3f}' for x in v)}" for k, v in sorted(p.items()))
print(f"{sys.argv[2]:>3} threads {sys.argv[3]} rep {sys.argv[4]}: "
      f"{d['particle_steps_per_second'] / 1e6:.2f} M particle-steps/s; ms per step: {phases}")
PY
    done
  done
done
