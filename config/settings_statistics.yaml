# Solver settings judged by the error of the study's statistics: `snakemake -j2 settings_statistics`.
# The physics is the main config (config/config.yaml, the paper scene); the N sheets per velocity
# are the default study's realisations 0..N-1, run at each setting and at the reference.
# Every key is written out with its schema default (src/icelattice/data/config.schema.yaml).
#
# How many sheets (a power argument). The recommendation rests on the shift of the median,
# median(setting) / median(reference) - 1 over common sheets, and its 95 % bootstrap interval.
# Inputs: sheet-to-sheet scatter of the peak force s = 6 % (README: the 5-95 % band is 8-13 %
# either side of the median, i.e. s ~ 5-7 %), and the per-sheet difference between two settings
# sd_d = 4 % (trade-off study: 1-4 % on single sheets; the issue's 10.5 % is the tail), so the
# two runs of a sheet correlate by rho = 1 - sd_d^2 / (2 s^2) = 0.78. Two sample medians of
# Gaussian values correlated by rho have var(median_x - median_r) = (2 pi s^2 / N) x
# 2 (1/4 - arcsin(rho) / (2 pi)) (the sign indicators correlate by arcsin(rho) / (2 pi) + 1/4):
# sd = 0.070 / sqrt(N) (relative). N = 30: a 95 % half-width of 1.96 x 0.070 / sqrt(30) = 2.5 %,
# so a setting within 2.5 % of the reference is certified for the 5 % target and the 20 % target
# is never in doubt. The 1 % target cannot be certified by any N this machine affords (N ~ 190
# for +-1 %): the table then says "only the reference", honestly. The paired Wilcoxon test (on
# the per-sheet differences, sd_d) detects a 3 % bias at N = 30 with power
# 1 - Phi(1.96 - 0.03 sqrt(30 x 0.955) / 0.04) = 0.98 (a 2 % bias with 0.76). The 5 %/95 % quantiles rest on 1-2
# sheets each side at N = 30: reported with their (wide) intervals, not recommended on.
# (N = 50 would give +-2 % but costs 2.7 h with -j2: more than a session of this machine.)
#
# Cost: time stepping is proportional to the steps; measured explicit T_crit/5: 9.9 s of time
# loops for the 5 velocities of one paper-scene sheet (2026-12-16). Reference (explicit
# T_crit/80): 16x the steps, ~160 s per sheet; HHT T_crit/10 ~130 s per sheet; explicit
# T_crit/10 ~20 s. Total ~ 30 x (160 + 10 + 20 + 130) = 9,600 job-s: about 80 min with -j2.
# HHT at T_crit/5 (~65 s per sheet) is left out: explicit T_crit/10 is 3x cheaper than it, so
# it could be recommended only if both explicit settings failed a target; add it under
# `settings:` to measure it.

settings_statistics:
  sheets: 30                      # common sheets per velocity (the power argument above)
  sheets_per_job: 5
  reference: {solver.integrator: explicit, solver.dt_factor: 0.0125}   # the trade-off study's reference
  settings:
    explicit_dt0.2: {solver.integrator: explicit, solver.dt_factor: 0.2}
    explicit_dt0.1: {solver.integrator: explicit, solver.dt_factor: 0.1}
    hht_dt0.1: {solver.integrator: hht, solver.dt_factor: 0.1}     # the paper's
  targets: [0.01, 0.05, 0.2]      # error of the median peak force of the recommendation table
  bootstrap: 2000
  seed: 2008
  runtime_min_per_sheet: 2
