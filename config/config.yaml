# The paper's study (issue 9): alpha = 45, 60, 75 deg by D = 6, 8, 12, 16, 24 R, 20000 grains
# each (profiles/paper/), run through fill, settling (orifice opens at 0.5 s) and discharge.
# Run it with `snakemake --cores 2` from the repository root (workflow/README.md). A new study is a
# new file like this one, given with `--configfile` (it replaces this file, it is not merged).
# Paths are relative to the repository root.

hopperflow: build/hopperflow   # the engine

# "paper": Gear at 1e-6 s, the paper's scheme and the reference. "fast": implicit_damping at
# 1e-5 s, within the statistical errors of "paper" on a60_D8R (docs/trade.md). Cost on this
# 2-core machine at 2 threads: paper about 880 s of wall time per simulated s (about 1.4 h per
# case at t_end = 5.5, 21 h for the 15 cases), fast about 160 s per simulated s (about 15 min
# per case, 4 h for the 15). This machine does not allow "paper" for every case, so the study
# runs "fast" and a60_D8R also with "paper" over the same window (issue 9).
preset: fast

t_end: 5.5     # s, simulated time to reach; the orifice opens at 0.5 s: 5 s of discharge
t_start: 1.0   # s, start of the steady window for the analysis (it ends at t_end)

# OpenMP threads per run. With `snakemake --cores 2` a 2-thread run goes alone, two 1-thread
# runs would go side by side. 2 is faster here: measured on this 2-core machine (workflow/README.md)
# with two 20000-grain runs from the a60_D8R steady state, one after the other with 2 threads
# against side by side with 1 thread each, interleaved rounds under the timing lock:
#   Gear 1e-6 (paper):            22.7 (22.2-23.3) against 19.3 (17.6-19.9) M particle-steps/s
#   implicit_damping 1e-5 (fast): 12.3 (11.9-13.9) against  9.4 (8.3-10.7) M particle-steps/s
# (sums over the pair; medians and ranges of 4-5 rounds). A 2-thread Gear run makes 2.4 times
# the particle-steps/s of a 1-thread run alone (24.0 against 9.9 M). Caveat: a 2-thread run
# slows down far more than two 1-thread runs when a process outside the study takes a core
# (7.6 against 9-16 M seen once); on a busy machine give `--config threads=1`.
threads: 2

mem_mb: 1000          # per run job (Slurm --mem; snakemake --resources mem_mb=N limits the sum);
                      # a 20000-grain run peaks at 41-49 MB resident
runtime: 2880         # minutes per run job on Slurm (a job stopped by its time limit checkpoints
                      # on SIGTERM and the next snakemake call resumes it)
analyze_mem_mb: 2000  # per analyze/compare job (analyze streams the snapshots: 19 MB for 100
                      # snapshots of 20000 grains; the figures run matplotlib)
analyze_runtime: 120  # minutes per analyze/compare job

# extra `hopperflow analyze` options, one string per word; docs/analysis.md lists them. A case
# may set its own list instead. The study uses the paper's definition of the fields and profiles,
# |<v>|, the modulus of the mean velocity of a cell's grains (issue 9), not analyze's default
# <|v|>, the mean speed, which counts fluctuations as flow.
analyze_options: ["--quantity", "velocity"]

# Each case: name, scene; optional preset, t_end, t_start, threads, mem_mb, runtime,
# analyze_options, label (the legend in the compare figures; default "<name> (<preset>)"),
# turnover (false: workflow/scripts/turnover.py leaves its t_end alone, for an experiment
# compared over the study's window; a number N: N turnovers for this case instead of one).
# A run's directory is results/runs/<name>__<preset>/.
cases:
  - {name: a45_D6R, scene: profiles/paper/a45_D6R.toml}
  # Two turnovers: over its first, n_w still falls as a line, -0.20(5) per turnover (drift.md).
  - {name: a45_D8R, scene: profiles/paper/a45_D8R.toml, turnover: 2}
  - {name: a45_D12R, scene: profiles/paper/a45_D12R.toml}
  - {name: a45_D16R, scene: profiles/paper/a45_D16R.toml}
  - {name: a45_D24R, scene: profiles/paper/a45_D24R.toml}
  - {name: a60_D6R, scene: profiles/paper/a60_D6R.toml}
  - {name: a60_D8R, scene: profiles/paper/a60_D8R.toml}
  - {name: a60_D12R, scene: profiles/paper/a60_D12R.toml}
  - {name: a60_D16R, scene: profiles/paper/a60_D16R.toml}
  - {name: a60_D24R, scene: profiles/paper/a60_D24R.toml}
  - {name: a75_D6R, scene: profiles/paper/a75_D6R.toml}
  - {name: a75_D8R, scene: profiles/paper/a75_D8R.toml}
  - {name: a75_D12R, scene: profiles/paper/a75_D12R.toml}
  - {name: a75_D16R, scene: profiles/paper/a75_D16R.toml}
  - {name: a75_D24R, scene: profiles/paper/a75_D24R.toml}
  # the presets side by side on the same window (issue 9): a60_D8R also with "paper"
  - {name: a60_D8R_paper, scene: profiles/paper/a60_D8R.toml, preset: paper,
     label: "a60_D8R (paper)", turnover: false}
  # the reinsertion experiment: the old placement (above the highest grain) against the
  # paper's (on the local surface), same case, same preset
  - {name: a60_D8R_reinsert_top, scene: profiles/paper_variants/a60_D8R_reinsert_top.toml,
     label: "a60_D8R, reinsertion on top (fast)", turnover: false}
  # the wall experiments (docs/paper/REPRODUCTION.md): the grain-wall E_eff = E instead of E/2,
  # and the grain-wall friction halved
  - {name: a60_D8R_wall_E, scene: profiles/paper_variants/a60_D8R_wall_E.toml,
     label: "a60_D8R, wall E_eff = E (fast)", turnover: false}
  - {name: a60_D8R_wall_mu_half, scene: profiles/paper_variants/a60_D8R_wall_mu_half.toml,
     label: "a60_D8R, wall friction halved (fast)", turnover: false}
  # the fill experiment: the lattice at 4R instead of 3R (the paper: "typically 3R or 4R")
  - {name: a60_D8R_fill_4R, scene: profiles/paper_variants/a60_D8R_fill_4R.toml,
     label: "a60_D8R, fill at 4R (fast)", turnover: false}
  # the clogging question: a45_D6R (clogged at 1.5 s with seed 1) with another seed
  - {name: a45_D6R_seed2, scene: profiles/paper_variants/a45_D6R_seed2.toml,
     label: "a45_D6R, seed 2 (fast)", turnover: false}

# hopperflow compare over these groups of cases: results/compare/<group>/
groups:
  alpha60_every_D: [a60_D6R, a60_D8R, a60_D12R, a60_D16R, a60_D24R]
  D8R_every_alpha: [a45_D8R, a60_D8R, a75_D8R]
  a60_D8R_presets: [a60_D8R, a60_D8R_paper]
  a60_D8R_reinsertion: [a60_D8R, a60_D8R_reinsert_top]
  a60_D8R_wall: [a60_D8R, a60_D8R_wall_E, a60_D8R_wall_mu_half]
  a60_D8R_fill: [a60_D8R, a60_D8R_fill_4R]
  a45_D6R_seeds: [a45_D6R, a45_D6R_seed2]
