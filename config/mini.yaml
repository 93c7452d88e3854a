# A miniature study for CI (scripts/mini_study.sh): two demo-sized cases (2000 grains, preset
# "fast", orifice opening at 0.3 s), run, analysed and compared through the same workflow.
#   snakemake --cores 2 --configfile config/mini.yaml --directory /tmp/mini
hopperflow: build/hopperflow
preset: fast
t_end: 1.0     # s: 0.7 s of discharge
t_start: 0.5   # s
threads: 1     # two cases side by side on --cores 2
mem_mb: 500
runtime: 30
analyze_mem_mb: 1000
analyze_runtime: 15
archive: results/archive   # a miniature study's numbers stay out of docs/paper/data
analyze_options: ["--quantity", "velocity"]   # the paper's |<v>|, as in config/config.yaml
cases:
  - {name: demo_a60, scene: profiles/demo.toml}
  # the 45 deg cone holds the 2000 grains in a shallow pile with a central crater (centre free
  # surface at rho = 0.094 m, orifice rim at 0.035 m): the default fit range (rim + 3d to surface
  # - 3d) is empty, so this case fits from rim + 1d to 0.09 m (a case's analyze_options replace
  # the study's list)
  - name: demo_a45
    scene: profiles/mini/demo_a45.toml
    analyze_options: ["--quantity", "velocity", "--fit-rho-min", "0.045", "--fit-rho-max", "0.09"]
groups:
  demo_alpha: [demo_a45, demo_a60]
