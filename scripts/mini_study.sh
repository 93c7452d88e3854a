#!/usr/bin/env bash
# The miniature study (config/mini.yaml: two demo-sized cases) through the Snakemake workflow:
# run, analyse, compare, table, figure, with --cores 2, in a scratch directory so that nothing is
# written into the repository's results/. Then checks that the table holds both cases.
#   bash scripts/mini_study.sh [WORK_DIR]    # default: a new temporary directory, removed after
# Needs build/hopperflow (scripts/build.sh) and Debian's snakemake (apt-get install snakemake).
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
if ! command -v snakemake >/dev/null; then
  echo "mini_study: installing Debian's snakemake" >&2
  apt-get install -y snakemake >/dev/null
fi
[ -x "$repo/build/hopperflow" ] || { echo "mini_study: build/hopperflow missing (run scripts/build.sh)" >&2; exit 2; }
if [ $# -ge 1 ]; then
  work="$1"; mkdir -p "$work"; keep=1
else
  work="$(mktemp -d /tmp/hopperflow-mini.XXXXXX)"; keep=0
fi
work="$(cd "$work" && pwd)"
echo "mini_study: working in $work"
snakemake --snakefile "$repo/workflow/Snakefile" --configfile "$repo/config/mini.yaml" \
  --directory "$work" --cores 2 --printshellcmds --show-failed-logs
/usr/bin/python3 - "$work/results/study_table.json" <<'PY'
import json, sys
rows = json.load(open(sys.argv[1]))["cases"]
names = sorted(r["case"] for r in rows)
want = ["demo_a45", "demo_a60"]
assert names == want, f"table has {names}, expected {want}"
for r in rows:
    for k in ("n_c", "n_w", "I_MF", "rate_grains_per_s", "window_t_start_s", "wall_seconds"):
        assert r[k] is not None, f"{r['case']}: {k} missing"
    print(f"mini_study: {r['case']}: n_c {r['n_c']:.2f}, n_w {r['n_w']:.2f}, I_MF {r['I_MF']:.2f} "
          f"({r['regime']}), rate {r['rate_grains_per_s']:.0f} grains/s, wall {r['wall_seconds']:.0f} s")
PY
for f in results/study_table.md results/figures/study.png results/compare/demo_alpha/compare.json; do
  [ -s "$work/$f" ] || { echo "mini_study: $f missing" >&2; exit 1; }
done
# docs/python.md's example reads one of the runs with h5py and pandas (and checks what it reads)
/usr/bin/python3 "$repo/docs/read_run.py" "$work/results/runs/demo_a45__fast"
# every file of both runs is sound (hopperflow check)
for r in "$work"/results/runs/*__fast; do "$repo/build/hopperflow" check "$r" > /dev/null; done
echo "mini_study: OK (table, figure and comparison of both cases; Python reader; check)"
[ "$keep" = 1 ] || rm -rf "$work"
