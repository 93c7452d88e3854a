# Snakemake 7.21 profile: every job except the quick local ones (table, figures) is submitted
# to Slurm with Snakemake's built-in executor, asking for the rule's threads
# (--cpus-per-task), mem_mb (--mem) and runtime in minutes (-t), as the rules and the study
# config set them; the defaults below are for anything that sets none.
#   snakemake --profile workflow/profiles/slurm [--configfile config/mini.yaml]
# Set slurm_partition to your cluster's partition ("study" is the one of
# workflow/scripts/slurm_localhost.sh). USER must be set in the environment (the executor reads it).
slurm: true
jobs: 16                 # jobs queued in Slurm at once; Slurm runs what fits on the nodes
default-resources:
  - slurm_partition=study
  - runtime=60
  - mem_mb=1000
latency-wait: 60         # seconds to wait for a job's outputs to appear on a shared file system
max-status-checks-per-second: 1
printshellcmds: true
show-failed-logs: true
