# A tiny sensitivity study exercising every sensitivity rule in seconds (tests/test_sensitivity.py):
#   snakemake -j2 sensitivity --configfile config/sensitivity_smoke.yaml
# Tiny sheets and a short push (the main config's physics otherwise), three explored keys
# (a range, a set of choices, a boolean), Morris with 4 trajectories (16 points: the
# ranking-stability check compares the first 2 with all 4), Sobol on the
# top 2 by the Morris ranking with N = 2 (8 points), 2 common sheets per point and velocity.

study:
  seed: 7
  velocities_m_s: [0.2, 0.5]

sheet:
  length_m: 6.0
  width_m: 4.0

loading:
  end_time_s: 0.2

solver:
  record_every: 5
  n_snapshots: 0

sensitivity:
  seed: 3
  sheets: 2
  parameters:
    material.weak_factor: [0.05, 0.5]
    sheet.orientation: ["y", "x"]
    sheet.flat_faces: [true, false]
  fixed: {solver.integrator: explicit, solver.dt_factor: 0.2, solver.explicit_dt_cap: 0.9}
  trend_velocities_m_s: [0.5, 0.2]
  points_per_job: 16               # one run job per stage
  runtime_min_per_point: 1
  bootstrap: 50
  morris: {trajectories: 4, levels: 4}
  sobol: {top: 2, base_samples: 2}
