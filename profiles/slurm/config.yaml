# Run the workflow on a Slurm cluster (snakemake-executor-plugin-slurm 2.8.0):
#
#     snakemake --workflow-profile profiles/slurm [--configfile ...]
#
# Every rule declares only mem_mb, runtime (minutes) and threads; the plugin
# turns them into sbatch --mem, -t and --cpus-per-task.  Run Snakemake itself on
# a login node (or in a small job); it submits one Slurm job per rule instance
# (the sweep: one per shard) and polls their state with sacct.
executor: slurm
jobs: 64                         # Slurm jobs in the queue at once
latency-wait: 60                 # shared file systems can show outputs late
printshellcmds: true
show-failed-logs: true
rerun-incomplete: true
retries: 1                       # a node failure should not lose the sweep
default-resources:
  mem_mb: 1024
  runtime: 30
  # Site settings: uncomment and fill in (or pass --default-resources ...).
  # Without an account the plugin guesses one from sacct; without a partition
  # Slurm uses the cluster's default partition.
  # slurm_account: "my_group"
  # slurm_partition: "normal"
slurm-init-seconds-before-status-checks: 20
slurm-logdir: logs/slurm         # sbatch output of every job (kept on failure)
# slurm-array-jobs: sweep_shard  # submit the shards as one job array (fewer sbatch calls)
