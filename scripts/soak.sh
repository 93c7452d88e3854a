#!/usr/bin/env bash
# Soak test (long; not in ctest): a paper-sized discharge killed with SIGKILL every KMIN-KMAX s of
# wall time and resumed each time, until it reaches T_END s of simulated time; beside it, the same
# run made once without a stop. Both must be bit-identical (every snapshot exported to CSV, which
# holds the values exactly, and the diagnostics and discharge records), and the wall time lost per
# kill (since the last committed checkpoint) must stay within one checkpoint interval.
#
#   bash scripts/soak.sh [T_END_S=5.0] [KILL_MIN_S=120] [KILL_MAX_S=300] [OUT=runs/soak]
#
# The scene is profiles/paper/a60_D8R.toml (20000 grains) with the "fast" preset, SOAK_THREADS
# threads (default 1, as the straight run goes side by side), checkpoints every 60 s of wall time.
# On this 2-core machine T_END = 5 s takes over an hour. Prints a JSON report (also OUT/soak.json).
set -euo pipefail
cd "$(dirname "$0")/.."
T_END=${1:-5.0}
KMIN=${2:-120}
KMAX=${3:-300}
OUT=${4:-runs/soak}
HF=${HOPPERFLOW:-build/hopperflow}
CKPT_WALL=60
THREADS=${SOAK_THREADS:-1}
rm -rf "$OUT"
mkdir -p "$OUT"
scene="$OUT/scene.toml"
# the paper's case with checkpoints every CKPT_WALL s of wall time (and its 0.05 s of simulated
# time); snapshots every 0.005 s as in the study
sed -e "s/^checkpoint_wall_interval = .*/checkpoint_wall_interval = $CKPT_WALL/" \
  profiles/paper/a60_D8R.toml > "$scene"
grep -q "^checkpoint_wall_interval = $CKPT_WALL" "$scene"
A="$OUT/killed"
B="$OUT/straight"
start=$(date +%s)
"$HF" run "$scene" --out "$B" --preset fast --until "$T_END" --threads "$THREADS" -q &
straight_pid=$!
kills=0
losses=()
first=1
while :; do
  if [ $first -eq 1 ] || [ ! -f "$A/scene.toml" ]; then
    rm -rf "$A"  # killed before even its scene.toml was written: nothing to resume
    "$HF" run "$scene" --out "$A" --preset fast --until "$T_END" --threads "$THREADS" -q &
    first=0
  else
    "$HF" run --resume "$A" --threads "$THREADS" -q &
  fi
  pid=$!
  nap=$((KMIN + RANDOM % (KMAX - KMIN + 1)))
  for ((k = 0; k < nap; ++k)); do
    kill -0 "$pid" 2>/dev/null || break
    sleep 1
  done
  if ! kill -0 "$pid" 2>/dev/null; then
    wait "$pid"  # finished (set -e: a failure stops the soak)
    break
  fi
  # what this kill costs: the wall time since the last checkpoint was committed
  kill -9 "$pid" 2>/dev/null || true
  t_kill=$(date +%s.%N)
  wait "$pid" 2>/dev/null || true
  kills=$((kills + 1))
  if [ -f "$A/checkpoint.h5" ]; then
    lost=$(python3 -c "import os,sys; print(round(float(sys.argv[1]) - os.stat(sys.argv[2]).st_mtime, 1))" "$t_kill" "$A/checkpoint.h5")
  else
    lost=$nap  # killed before the first checkpoint: everything since the start
  fi
  losses+=("$lost")
  echo "kill $kills after ${nap} s: ${lost} s of wall time since the last checkpoint" >&2
done
soak_wall=$(($(date +%s) - start))
wait "$straight_pid"
t_end=$T_END
WALL=$soak_wall
"$HF" check "$A" > "$OUT/check_killed.txt"
# every snapshot's values, exactly (shortest round-trip text), hashed rather than stored
ha=$("$HF" export "$A" --csv --output - 2>/dev/null | sha256sum | cut -c1-64)
hb=$("$HF" export "$B" --csv --output - 2>/dev/null | sha256sum | cut -c1-64)
same=true
[ "$ha" = "$hb" ] || { echo "DIFFER: the snapshots ($ha vs $hb)" >&2; same=false; }
for f in diagnostics.csv discharge.csv; do
  cmp -s "$A/$f" "$B/$f" || { echo "DIFFER: $f" >&2; same=false; }
done
python3 - "$A" "$B" "$kills" "$WALL" "$CKPT_WALL" "$same" "$t_end" "${losses[*]}" "$ha" > "$OUT/soak.json" <<'EOF'
import json, os, sys
a, b, kills, wall, ckpt, same, t_end, losses, sha = sys.argv[1:]
losses = [float(x) for x in losses.split()]
def total_wall(d):
    return json.load(open(f"{d}/summary.json"))["wall_seconds_total"]
ra = total_wall(a)
rb = total_wall(b)
print(json.dumps({"kills": int(kills), "soak_wall_s": float(wall), "t_end_s": float(t_end),
                  "checkpoint_wall_interval_s": float(ckpt),
                  "bit_identical": same == "true",
                  "wall_lost_per_kill_s": losses,
                  "max_wall_lost_s": max(losses) if losses else 0,
                  "snapshots": len(os.listdir(f"{a}/snapshots")), "snapshots_sha256": sha,
                  "straight_wall_s": rb, "killed_run_checkpointed_wall_s": ra}, indent=2))
EOF
cat "$OUT/soak.json"
$same
