# Global sensitivity study of the paper's open choices: `snakemake -j2 sensitivity`.
# The physics is the main config (config/config.yaml, the paper scene: 70 m x 40 m, h = 1 m,
# v = 0.1..0.5 m/s, pushed 2.5 m); this file's `sensitivity` section says what is explored.
# Every key is written out with its schema default (src/icelattice/data/config.schema.yaml);
# `--config 'sensitivity={morris: {trajectories: 16}}'` gives a section of its own (keys not
# given take these defaults), e.g. the doubled-trajectory run of the ranking-stability check.
#
# Sizing (60 min with -j2 on this machine, 2 shared cores = 7,200 job-seconds):
#   one design point at the cheap setting (explicit, dt = T_crit/5) on the paper scene, one
#   sheet at each of the 5 velocities, measured 2026-12-16 (load ~3.6 from other agents):
#   11.0 s wall in one process (time loops 3.87 + 1.62 + 1.63 + 1.34 + 1.46 s; 13,033 steps
#   at 0.1 m/s), sampling and run files included (python benchmarks/bench_design_point.py).
#   3 sheets per point -> 33 s per design point.
#   Morris: 8 trajectories x (13 + 1) = 112 points -> 3,700 s.
#   Sobol: top 3 by the Morris ranking, N = 8 -> 8 x (3 + 2) = 40 points -> 1,320 s.
#   Jobs: 56 + 20 of 2 points, ~5 s start-up each -> 380 s.
#   Total 5,400 job-s / 2 cores = 45 min; 152 points x 3 sheets x 5 velocities = 2,280 runs.
#   The margin to 60 min covers the load of the shared machine.
#
# Ranges (see README, "Sensitivity and calibration"): around the calibrated defaults, to the
# values the hand calibration found physical or reported.

sensitivity:
  seed: 2008                      # SALib samplers and bootstraps
  sheets: 3                       # common sheets per point and velocity (same seeds at every point)
  parameters:
    material.weak_factor: [0.05, 0.5]            # default 0.1; 0.3-0.5 tried by hand
    material.weak_cluster_radius_m: [0.0, 10.0]  # 0: independent weak elements; 8-10 m: 1-2 big clusters
    material.weak_fraction: [0.05, 0.2]          # Table 1: 10 %
    contact.lip_distance_factor: [0.95, 1.0]     # 0.99 default; < 0.95 collapses the face; 1.0 the upper end
    contact.lip_stiffness_factor: [0.3, 3.0]     # trade-off study's 0.3x and 3x
    material.cov_strength: [0.05, 0.3]           # spread of dl_lim; default 0.1
    material.cov_stiffness: [0.05, 0.3]          # spread of k; default 0.1
    sheet.perturbation: [0.1, 0.3]               # node perturbation, fraction of h; default 0.2
    material.damping_ratio: [0.005, 0.05]        # "damping 0.01" read as a ratio; x0.5 to x5
    sheet.orientation: ["y", "x"]
    sheet.flat_faces: [true, false]
    loading.initial_motion: ["edge", "sheet"]
    material.calibration: ["paper", "youngs"]
  fixed: {solver.integrator: explicit, solver.dt_factor: 0.2, solver.explicit_dt_cap: 0.9}   # the cheap setting (README)
  trend_velocities_m_s: [0.2, 0.1]   # peak_force_median_ratio = median(0.2) / median(0.1)
  points_per_job: 2
  runtime_min_per_point: 2           # scheduler estimate (measured: 0.6 min)
  bootstrap: 1000
  morris: {trajectories: 8, levels: 4}
  sobol: {parameters: null, top: 3, base_samples: 8}
