# A tiny calibration exercising every calibration rule in seconds (tests/test_calibration.py):
#   snakemake -j2 calibrate --configfile config/calibrate_smoke.yaml
# Tiny sheets and a short push, two velocities with made-up targets of the tiny sheet's scale (so that wave 1 has points),
# two calibrated keys, 2 waves (6 Latin-hypercube points, then up to 3 not ruled out), 2 sheets
# per point, a confirmation study of 3 realisations per velocity.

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
  n_snapshots: 2

calibrate:
  seed: 5
  sheets: 2
  parameters:
    material.weak_factor: [0.05, 0.5]
    contact.lip_distance_factor: [0.95, 1.0]
  fixed: {solver.integrator: explicit, solver.dt_factor: 0.2, solver.explicit_dt_cap: 0.9}
  targets:
    - {velocity_m_s: 0.2, peak_force_N: 1.8e+5, time_of_peak_s: 0.19}
    - {velocity_m_s: 0.5, peak_force_N: 2.3e+5, time_of_peak_s: 0.1}
  observation_rel_sd: {peak_force_N: 0.1, time_of_peak_s: 0.3}
  waves: 2
  first_wave_points: 6
  wave_points: 3
  candidates: 400
  cutoff: 3.0
  points_per_job: 6                # one run job per wave
  runtime_min_per_point: 1
  confirmation:
    realisations: 3
    batch_size: 3                  # one sample and one simulate job per velocity
    fixed: {solver.integrator: hht, solver.dt_factor: 0.1}
