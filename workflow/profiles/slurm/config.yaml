# Snakemake profile for a SLURM cluster (snakemake-executor-plugin-slurm):
#   snakemake --workflow-profile workflow/profiles/slurm
#   snakemake --workflow-profile workflow/profiles/slurm --configfile my_study.yaml
# Each (velocity, batch) job is one SLURM job: choose study.batch_size so that a
# simulate job runs for minutes to hours (a paper-size realisation takes of the
# order of minutes). Edit slurm_account / slurm_partition for your cluster, or
# pass them: --default-resources slurm_account=abc123 slurm_partition=short
# The run directory (results/, .snakemake/) must be on a file system the compute
# nodes share, and `icelattice` must be on PATH there (activate the venv/conda
# environment before calling snakemake; jobs inherit the environment).
executor: slurm
jobs: 100                        # SLURM jobs queued or running at the same time
latency-wait: 60                 # s to wait for outputs to appear on the shared file system
retries: 1                       # resubmit a failed job once (e.g. a node failure)
keep-going: true
rerun-incomplete: true
printshellcmds: true
show-failed-logs: true
force-use-threads: true          # the submit host's run: jobs (configs, samples, tables, plots) in a thread, not a new Snakemake
rerun-triggers: [mtime, params, input, code]

# Resources of every job unless its rule or set-resources says otherwise.
# runtime in minutes, mem_mb in MB; threads are 1 for every rule.
default-resources:
  # slurm_account: "abc123"      # your project/account, if the cluster needs one
  # slurm_partition: "short"     # default: the cluster's default partition
  mem_mb: 1000
  runtime: 30

# Per rule (these override the rules' own values; delete a line to use the rule's):
#   study_config  runs on the submit host (localrule), no SLURM job
#   sample        draws study.batch_size sheets: small and quick
#   simulate      the time stepping; the rule asks for
#                 runtime = 5 + count x study.runtime_min_per_realisation minutes
#                 (set that key to your measured time per realisation, with a margin);
#                 a paper-size sheet (3,340 nodes) needs well under 1 GB
#   aggregate     reads every batch summary and force history once
#   plots         one job writing all PNGs
set-resources:
  sample:
    mem_mb: 1000
  simulate:
    mem_mb: 2000
  aggregate:
    mem_mb: 4000
    runtime: 30
  plots:
    mem_mb: 4000
    runtime: 30
