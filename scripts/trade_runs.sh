#!/usr/bin/env bash
# The speed/accuracy trade on the paper's hopper (docs/trade.md): one steady state, then the same
# stretch of discharge at each (integrator, dt), each run analysed.
#
#   bash scripts/trade_runs.sh [RUNS_DIR] [T_BRANCH] [T_END]
#
# RUNS_DIR (default runs/trade) gets `source` (profiles/paper/a60_D8R.toml run to T_BRANCH,
# default 0.8 s: filled, settled, opened at 0.5 s, 0.3 s of discharge) and one branch per setting,
# `<integrator>_<dt>`, continued from the source's checkpoint to T_END (default 1.3 s) with
# `hopperflow run --branch`. Existing finished runs are kept; an interrupted one is resumed.
# Each run is timed (wall seconds in its summary.json) and analysed (`hopperflow analyze`).
# Settings: SETTINGS="gear:1e-6 implicit_damping:1e-5 ..." overrides the list below.
set -euo pipefail
cd "$(dirname "$0")/.."
HF=${HOPPERFLOW:-build/hopperflow}
RUNS=${1:-runs/trade}
T_BRANCH=${2:-0.8}
T_END=${3:-1.3}
SETTINGS=${SETTINGS:-"gear:1e-6 gear:2e-6 verlet:5e-6 verlet:1e-5 implicit_damping:5e-6 implicit_damping:1e-5 implicit_damping:2e-5 implicit_damping:2.5e-5 implicit_damping:4e-5 implicit_damping:5e-5"}
mkdir -p "$RUNS"
lock() { flock /tmp/hopperflow.lock "$@"; }  # never time two runs at once

src="$RUNS/source"
if [[ -f "$src/checkpoint.h5" ]]; then
  lock "$HF" run --resume "$src" --until "$T_BRANCH" -q || true
else
  lock "$HF" run profiles/paper/a60_D8R.toml --out "$src" --until "$T_BRANCH" -q
fi
for s in $SETTINGS; do
  integ=${s%%:*}
  dt=${s##*:}
  d="$RUNS/${integ}_${dt}"
  echo "== $integ dt = $dt -> $d"
  set +e
  if [[ -f "$d/checkpoint.h5" ]]; then
    lock "$HF" run --resume "$d" --until "$T_END" -q
  else
    rm -rf "$d"
    # --allow-unstable-dt: the trade maps where a setting fails, too. The branch time must be a
    # whole number of steps of dt.
    lock "$HF" run --branch "$src" --out "$d" --dt "$dt" --integrator "$integ" --until "$T_END" \
      -q --allow-unstable-dt
  fi
  rc=$?
  set -e
  mkdir -p "$d"
  echo "$rc" > "$d/exit_code"
  if [[ $rc -eq 0 ]]; then
    lock "$HF" analyze "$d" > "$d/analyze.log" 2>&1 || echo "analyze failed: $d/analyze.log"
  else
    echo "   exit $rc (3 = numerical blow-up: see $d/log.txt)"
  fi
done
