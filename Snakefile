# icelattice: Monte-Carlo velocity study of ice-structure interaction
# (Dorival, Metrikine & Simone, OMAE 2008), run as a Snakemake workflow.
#
#   snakemake -j2                                  # the paper study, config/config.yaml
#   snakemake -j2 --configfile config/smoke.yaml   # a tiny study (seconds)
#   snakemake -j2 --configfile config/vibration.yaml   # ice-induced vibration, spring-mounted structure
#   snakemake -j2 --config 'study={realisations: 10}'   # any key, on top of the config
#   snakemake --workflow-profile workflow/profiles/slurm   # on a SLURM cluster
#   snakemake --report report.html                 # the plots with their captions
#
# Jobs (v{vi}_b{b}: velocity index vi, batch b of study.batch_size realisations):
#   study_config          results/config.yaml, the resolved config every job reads
#   warm_cache            results/config/numba_cache.txt: numba kernels compiled once
#   sample  v{vi}_b{b}    results/sheets/v{vi}_b{b}/r{ri:05d}.parquet
#   simulate v{vi}_b{b}   results/runs/v{vi}_b{b}/{summary.parquet, r{ri:05d}/...}
#   precision v{vi}_b{b}  (only with study.target_ci_halfwidth_N) results/precision/*: stop or add a batch
#   aggregate             results/{summary,statistics,history_bands}.parquet
#   plots                 results/plots/*.png
#   spectra               results/force_spectra.parquet, results/plots/force_spectra.png
#   vibration             (only with a `vibration:` section) results/vibration/*.parquet,
#                         results/plots/vibration_*.png
# Logs in results/logs/, benchmarks in results/benchmarks/.

import os

from snakemake.utils import min_version

min_version("9.0")


configfile: os.path.join(workflow.basedir, "config", "config.yaml")


report: "workflow/report/workflow.rst"


include: "workflow/rules/common.smk"
include: "workflow/rules/sample.smk"
include: "workflow/rules/simulate.smk"
include: "workflow/rules/aggregate.smk"
include: "workflow/rules/precision.smk"
include: "workflow/rules/plots.smk"
include: "workflow/rules/spectra.smk"
# Ice-induced vibration (config/vibration.yaml, a `vibration:` section): part of `all`.
include: "workflow/rules/vibration.smk"
# Speed-versus-accuracy trade-off study (config/tradeoff.yaml): `snakemake -j2 tradeoff`,
# rules in workflow/rules/tradeoff.smk.
include: "workflow/rules/tradeoff.smk"
# Sensitivity, calibration and settings statistics: their set-up, then their rules.
include: "workflow/rules/design_jobs.smk"
# Sensitivity study (config/sensitivity.yaml): `snakemake -j2 sensitivity`.
include: "workflow/rules/sensitivity.smk"
# History-matching calibration (config/calibrate.yaml): `snakemake -j2 calibrate`.
include: "workflow/rules/calibrate.smk"
# Solver settings by the error of the statistics (config/settings_statistics.yaml):
# `snakemake -j2 settings_statistics`.
include: "workflow/rules/settings_statistics.smk"


rule all:
    """The paper's velocity study: study tables and plots (and, with a `vibration:`
    section, the vibration analysis)."""
    default_target: True
    input:
        study_targets(),
        VIBRATION_TARGETS,
