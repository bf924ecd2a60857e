# Snakemake profile for one machine:
#   snakemake --workflow-profile workflow/profiles/local
#   snakemake --workflow-profile workflow/profiles/local --configfile config/smoke.yaml
# Every job is single-threaded (threads: 1), so `cores` is the number of
# realisation batches run at the same time; resources.mem_mb of the running jobs
# stays within `resources: mem_mb` below.
cores: 2
resources:
  mem_mb: 8000                   # total memory the running jobs may claim, MB
printshellcmds: true
show-failed-logs: true           # print a failed job's log (results/logs/...)
keep-going: true                 # finish the other batches when one job fails
rerun-incomplete: true           # redo a job an interrupted run left half-done
force-use-threads: true          # run: jobs (configs, samples, tables, plots) in a thread, not a new Snakemake (2.3 s)
rerun-triggers: [mtime, params, input, code]
