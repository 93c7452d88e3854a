#!/usr/bin/env bash
# Nightly performance regression check: HEAD against the last good commit, with scripts/perf-ab,
# then the history drawn as a PNG trend (scripts/perf_trend.py).
#
#   scripts/nightly.sh [--base REV] [--accept] [--force] [-- PERF-AB OPTIONS...]
#
#   --base REV   compare against REV this time instead of the last good commit
#   --accept     record HEAD as the good commit even if it is slower (a slowdown you accept)
#   --force      run even when HEAD is the last good commit (a noise check of the machine)
#   after --     options for perf-ab, e.g. -- -n 20 --threshold 0.03
#
# State, in DIR = $HOPPERFLOW_PERFAB_DIR or ${XDG_CACHE_HOME:-~/.cache}/hopperflow-perfab:
#   DIR/last-good            sha of the last good commit. Without it the base is
#                            $HOPPERFLOW_NIGHTLY_BASE (default HEAD~1).
#   DIR/perf-history.jsonl   perf-ab's history (one JSON line per run)
#   DIR/perf-trend.png       the trend: HEAD/BASE with its interval, and particle-steps/s
#   DIR/nightly-last.json    the last run's full result
# HEAD becomes the good commit when perf-ab passes and HEAD is not significantly slower
# (verdict "same" or "faster" at every thread count). A pass that is "slower" (significantly,
# but by less than the threshold), "inconclusive" or "unconfirmed" keeps the old base, so that
# small slowdowns on consecutive nights add up against it instead of each passing alone.
#
# Exit status: 0 no regression; 1 HEAD is slower than the base beyond the noise (perf-ab's
# verdict REGRESSION; the good commit is kept); 2 error (no base commit, build or benchmark
# failure, bad option, or the trend could not be drawn). The work tree is never changed: pull
# before, e.g. `git pull --ff-only && scripts/nightly.sh`.
set -uo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
dir=${HOPPERFLOW_PERFAB_DIR:-${XDG_CACHE_HOME:-$HOME/.cache}/hopperflow-perfab}
python=/usr/bin/python3
[ -x "$python" ] || python=python3

base_rev="" accept=0 force=0
while [ $# -gt 0 ]; do
  case "$1" in
    --base) [ $# -ge 2 ] || { echo "nightly: --base needs a commit" >&2; exit 2; }
            base_rev=$2; shift 2 ;;
    --accept) accept=1; shift ;;
    --force) force=1; shift ;;
    --) shift; break ;;
    -h|--help) sed -n '2,/^set -uo/p' "$0" | sed '$d; s/^# \{0,1\}//'; exit 0 ;;
    *) echo "nightly: unknown option $1 (perf-ab options go after --)" >&2; exit 2 ;;
  esac
done

mkdir -p "$dir" || exit 2
state=$dir/last-good
hist=$dir/perf-history.jsonl
png=$dir/perf-trend.png
last=$dir/nightly-last.json

head=$(git -C "$repo" rev-parse --verify HEAD^{commit}) || exit 2
if [ -z "$base_rev" ]; then
  if [ -s "$state" ] && git -C "$repo" cat-file -e "$(cat "$state")^{commit}" 2>/dev/null; then
    base_rev=$(cat "$state")
  else
    [ -s "$state" ] && echo "nightly: the recorded good commit $(cat "$state") is not in this repository"
    base_rev=${HOPPERFLOW_NIGHTLY_BASE:-HEAD~1}
    echo "nightly: no good commit recorded yet; comparing against $base_rev"
  fi
fi
base=$(git -C "$repo" rev-parse --verify --quiet "$base_rev^{commit}") || {
  echo "nightly: base '$base_rev' is not a commit" >&2; exit 2; }

draw() {
  [ -s "$hist" ] || return 0
  if ! "$python" "$repo/scripts/perf_trend.py" --history "$hist" --out "$png"; then
    echo "nightly: could not draw the trend $png" >&2
    return 2
  fi
}

echo "nightly: $(date -u +%FT%TZ) HEAD ${head:0:10} against base ${base:0:10} on $(hostname)"
if [ "$base" = "$head" ] && [ $force -eq 0 ]; then
  echo "nightly: HEAD is the last good commit; nothing to compare (--force runs anyway)"
  draw || exit 2
  exit 0
fi

"$python" "$repo/scripts/perf-ab" "$base" "$head" --history "$hist" --json "$last" "$@"
rc=$?
if [ $rc -ne 0 ] && [ $rc -ne 1 ]; then
  echo "nightly: perf-ab failed (exit $rc)" >&2
  exit 2
fi

# Verdicts of this run: advance the good commit only if no thread count is slower at all.
verdicts=$("$python" -c 'import json,sys; r=json.load(open(sys.argv[1]))["results"]
print(" ".join(sorted({v["verdict"] for v in r.values()})))' "$last") || exit 2
if [ $accept -eq 1 ]; then
  echo "$head" > "$state.tmp" && mv "$state.tmp" "$state"
  echo "nightly: HEAD ${head:0:10} recorded as the good commit (--accept; verdicts: $verdicts)"
elif [ $rc -eq 0 ] && [[ ! " $verdicts " =~ \ (slower|inconclusive|unconfirmed)\  ]]; then
  echo "$head" > "$state.tmp" && mv "$state.tmp" "$state"
  echo "nightly: pass; HEAD ${head:0:10} recorded as the good commit"
elif [ $rc -eq 0 ]; then
  echo "nightly: pass, but HEAD is $verdicts; the good commit stays ${base:0:10} so that small" \
       "slowdowns add up against it (--accept records HEAD)"
else
  echo "nightly: REGRESSION: HEAD ${head:0:10} is slower than ${base:0:10} beyond the noise;" \
       "the good commit stays ${base:0:10}"
fi
draw || { [ $rc -eq 1 ] && exit 1; exit 2; }
echo "nightly: trend in $png"
exit $rc
