#!/usr/bin/env bash
# "Model only what a scene requires": the speed each compiled variant buys on one state, the
# peer comparison's flowing hopper (19975 grains, ../shared/peers; made by
# `SETUP_ONLY=1 bash ../shared/peers/side_by_side.sh build/hopperflow`), 2 threads.
# Variants: the paper's law with Gear (reference), Verlet, implicit damping (at the same dt, so
# the cost per step is compared), no normal damping, no friction, no walls. Each runs STEPS
# steps; variants interleaved, REPS repetitions; median particle-steps/s and range.
#
#   bash scripts/variant_speed.sh [STEPS] [REPS] > docs/variant_speed.json
set -euo pipefail
cd "$(dirname "$0")/.."
HF=${HOPPERFLOW:-build/hopperflow}
DATA=${PEER_DATA:-$HOME/.cache/hopperflow-peers/flowing.data}
STEPS=${1:-3000}
REPS=${2:-3}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
/usr/bin/python3 ../shared/peers/data_to_scene.py "$DATA" "$tmp/base.toml" 2 >&2
dur=$(/usr/bin/python3 -c "print($STEPS * 1e-6)")
sed -i "s/^duration = .*/duration = $dur/" "$tmp/base.toml"
mk() {  # name, sed expression
  sed -e "$2" "$tmp/base.toml" > "$tmp/$1.toml"
}
mk paper_gear 's/^integrator = "gear"/integrator = "gear"/'
mk verlet 's/^integrator = "gear"/integrator = "verlet"/'
mk implicit_damping 's/^integrator = "gear"/integrator = "implicit_damping"/'
mk no_damping 's/^\[output\]/[physics]\nnormal_damping = false\n\n[output]/'
mk frictionless 's/^\[output\]/[physics]\nfriction = false\n\n[output]/'
# No walls: the [[cone]] table removed (grains then fall freely through where it was).
/usr/bin/python3 - "$tmp/base.toml" "$tmp/no_walls.toml" <<'PY'
import re, sys
s = open(sys.argv[1]).read()
s = re.sub(r"\[\[cone\]\]\n(?:[a-z_]+ = [^\n]*\n)+", "", s, count=1)
open(sys.argv[2], "w").write(s)
PY
for r in $(seq "$REPS"); do
  for v in paper_gear verlet implicit_damping no_damping frictionless no_walls; do
    rm -rf "$tmp/run_$v"
    flock /tmp/hopperflow.lock "$HF" run "$tmp/$v.toml" --out "$tmp/run_$v" -q 2>/dev/null || true
    echo "$v $(/usr/bin/python3 -c "import json; print(json.load(open('$tmp/run_$v/summary.json'))['particle_steps_per_second'])" 2>/dev/null || echo 0)" >> "$tmp/rows"
  done
done
/usr/bin/python3 - "$tmp/rows" <<'PY'
import json, statistics, sys
rows = {}
for line in open(sys.argv[1]):
    name, rate = line.split()
    rows.setdefault(name, []).append(float(rate))
ref = statistics.median(rows["paper_gear"])
out = {k: {"median": statistics.median(v), "min": min(v), "max": max(v), "reps": v,
           "vs_paper_gear": statistics.median(v) / ref, "unit": "particle-steps/s, 2 threads"}
       for k, v in rows.items()}
print(json.dumps(out, indent=1))
PY
