#!/usr/bin/env bash
# Cost of each setting of the trade (docs/trade.md): wall seconds per simulated second on the
# paper's hopper in steady discharge, 2 threads. Each repetition branches every setting from the
# same checkpoint for SPAN simulated seconds (interleaved: setting after setting, REPS times),
# never two at once; cost = grains / (dt * particle-steps per second of the run's loop).
#
#   bash scripts/trade_timing.sh [SOURCE_RUN] [SPAN] [REPS] > docs/trade_timing.json
set -euo pipefail
cd "$(dirname "$0")/.."
HF=${HOPPERFLOW:-build/hopperflow}
SRC=${1:-runs/trade/source}
SPAN=${2:-0.02}
REPS=${3:-3}
SETTINGS=${SETTINGS:-"gear:1e-6 gear:2e-6 verlet:5e-6 verlet:1e-5 implicit_damping:5e-6 implicit_damping:1e-5 implicit_damping:2e-5 implicit_damping:2.5e-5 implicit_damping:4e-5 implicit_damping:5e-5"}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
t0=$(/usr/bin/python3 -c "import json; print(json.load(open('$SRC/summary.json'))['time_s'])")
until=$(/usr/bin/python3 -c "print($t0 + $SPAN)")
for r in $(seq "$REPS"); do
  for s in $SETTINGS; do
    integ=${s%%:*}
    dt=${s##*:}
    d="$tmp/${integ}_${dt}_$r"
    flock /tmp/hopperflow.lock "$HF" run --branch "$SRC" --out "$d" --dt "$dt" \
      --integrator "$integ" --until "$until" -q --allow-unstable-dt 2>/dev/null || true
    echo "${integ}_${dt} $dt $(/usr/bin/python3 -c "import json; s=json.load(open('$d/summary.json')); print(s['grains'], s['particle_steps_per_second'])" 2>/dev/null || echo "0 0")" >> "$tmp/rows"
    rm -rf "$d"
  done
done
/usr/bin/python3 - "$tmp/rows" <<'PY'
import json, statistics, sys
rows = {}
for line in open(sys.argv[1]):
    name, dt, grains, rate = line.split()
    if float(rate) > 0:
        rows.setdefault(name, []).append(float(grains) / (float(dt) * float(rate)))
out = {k: {"median": statistics.median(v), "min": min(v), "max": max(v), "reps": v,
           "unit": "wall s per simulated s, 2 threads"} for k, v in rows.items()}
print(json.dumps(out, indent=1))
PY
