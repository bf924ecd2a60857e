# Default Snakemake profile of the study workflow: what every run should do.
# Snakemake (>= 7.29) applies `profiles/default/` next to the Snakefile, or
# `workflow/profiles/default/` when the Snakefile is workflow/Snakefile, on its own;
# otherwise: snakemake --workflow-profile workflow/profiles/default ...
# (workflow/profiles/local and workflow/profiles/slurm carry the same settings.)
#
# keep-going: a failed job (e.g. a simulate job killed by the scheduler) does not
#   stop the other batches. A diverging or failing realisation never fails its job:
#   it is a row of results/summary.parquet with its status and reason.
# rerun-incomplete: a job an interrupted run left unfinished runs again. Its
#   finished realisations are reused (icelattice run-batch), so nothing is lost.
# force-use-threads: the jobs with a `run:` block (the config jobs, the sample jobs and
#   the aggregate, plots, crack-gallery and spectra jobs) run in a thread of Snakemake's
#   own process, which has the package imported. Without it each is a new Snakemake
#   process that parses the whole workflow again: 2.3 s before the first batch job can
#   start, measured.
keep-going: true
rerun-incomplete: true
force-use-threads: true
