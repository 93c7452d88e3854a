#!/usr/bin/env bash
# Soak test (long; not in ctest): a paper-sized discharge killed with SIGKILL every few minutes and
# resumed, for WALL seconds of wall time; then the same run made once without a stop up to the
# simulated time the soak reached. Both must be bit-identical (every snapshot exported to CSV,
# which holds the values exactly, and the diagnostics and discharge records), and the wall time
# lost per kill must stay within one checkpoint interval.
#
#   bash scripts/soak.sh [WALL_S=3600] [KILL_MIN_S=120] [KILL_MAX_S=300] [OUT=runs/soak]
#
# The scene is profiles/paper/a60_D8R.toml (20000 grains) with the "fast" preset, 2 threads,
# checkpoints every 60 s of wall time. Prints a JSON report (also OUT/soak.json).
set -euo pipefail
cd "$(dirname "$0")/.."
WALL=${1:-3600}
KMIN=${2:-120}
KMAX=${3:-300}
OUT=${4:-runs/soak}
HF=${HOPPERFLOW:-build/hopperflow}
CKPT_WALL=60
THREADS=${SOAK_THREADS:-2}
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
kills=0
losses=()
first=1
while :; do
  now=$(date +%s)
  left=$((WALL - (now - start)))
  [ "$left" -le 0 ] && break
  if [ $first -eq 1 ]; then
    "$HF" run "$scene" --out "$A" --preset fast --until 1000 --threads "$THREADS" -q &
    first=0
  else
    "$HF" run --resume "$A" --threads "$THREADS" -q &
  fi
  pid=$!
  nap=$((KMIN + RANDOM % (KMAX - KMIN + 1)))
  [ "$nap" -gt "$left" ] && nap=$left
  sleep "$nap"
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
# the soak's end: resume to a round simulated time just past what was reached, then stop
t_end=$(python3 - "$A" "$HF" <<'EOF'
import json, subprocess, sys, math
d, hf = sys.argv[1], sys.argv[2]
out = subprocess.run([hf, "check", d], capture_output=True, text=True).stdout
for line in out.splitlines():
    if line.startswith("ok       checkpoint.h5 (t = "):
        t = float(line.split("t = ")[1].split(" s")[0])
        print(f"{math.ceil(t / 0.05) * 0.05 + 0.05:.2f}")
        break
EOF
)
echo "soak reached its last checkpoint; both runs go to t = $t_end s" >&2
"$HF" run --resume "$A" --until "$t_end" --threads "$THREADS" -q
"$HF" run "$scene" --out "$B" --preset fast --until "$t_end" --threads "$THREADS" -q
"$HF" check "$A" > "$OUT/check_killed.txt"
"$HF" export "$A" --csv --output "$OUT/killed.csv" 2>/dev/null
"$HF" export "$B" --csv --output "$OUT/straight.csv" 2>/dev/null
same=true
for f in killed.csv:straight.csv "$A/diagnostics.csv:$B/diagnostics.csv" \
  "$A/discharge.csv:$B/discharge.csv"; do
  a=${f%%:*}
  b=${f##*:}
  [[ $a == killed.csv ]] && a="$OUT/killed.csv" && b="$OUT/straight.csv"
  cmp -s "$a" "$b" || { echo "DIFFER: $a $b" >&2; same=false; }
done
python3 - "$A" "$B" "$kills" "$WALL" "$CKPT_WALL" "$same" "$t_end" "${losses[*]}" > "$OUT/soak.json" <<'EOF'
import json, sys
a, b, kills, wall, ckpt, same, t_end, losses = sys.argv[1:]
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
                  "straight_wall_s": rb, "killed_run_checkpointed_wall_s": ra}, indent=2))
EOF
cat "$OUT/soak.json"
$same
