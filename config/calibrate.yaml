# History matching of the model to the paper's Table 2: `snakemake -j2 calibrate`.
# The physics is the main config (config/config.yaml, the paper scene); this file's `calibrate`
# section: what is calibrated, the targets, the waves and the confirmation study. Every key is
# written out with its schema default (src/icelattice/data/config.schema.yaml).
# Put measured data in `targets` (one row per study velocity; a missing velocity is refused).
#
# Which keys: the continuous keys the sensitivity study's Morris screening ranks first
# (results/sensitivity/summary.md, README "Sensitivity and calibration", 8 trajectories on the
# paper scene): lip_distance_factor (1st), weak_fraction (3rd), weak_cluster_radius_m (4th),
# lip_stiffness_factor (5th; 3rd with the first 4 trajectories). The 2nd, sheet.orientation, is
# a discrete choice of the lattice, held at the paper's (the main config's) here. Ranges as in
# config/sensitivity.yaml, the lip distance narrowed to where the face does not collapse.
#
# Cost (measured like config/sensitivity.yaml: 11 s per point and sheet over the 5 velocities
# at explicit T_crit/5): waves 24 + 12 + 12 = 48 points x 3 sheets x 11 s = 1,600 job-s, about
# 14 min with -j2; the confirmation at HHT T_crit/10, 30 sheets x 5 velocities, is the default
# study's size (16.5 min measured, README): about 30 min in all.

calibrate:
  seed: 2008
  sheets: 3                       # common sheets per point and velocity (V_ensemble needs >= 2)
  parameters:
    contact.lip_distance_factor: [0.97, 1.0]
    material.weak_fraction: [0.05, 0.2]
    material.weak_cluster_radius_m: [0.0, 10.0]
    contact.lip_stiffness_factor: [0.3, 3.0]
  fixed: {solver.integrator: explicit, solver.dt_factor: 0.2, solver.explicit_dt_cap: 0.9}   # the cheap setting
  targets:                        # Table 2 (one realisation per velocity in the paper)
    - {velocity_m_s: 0.1, peak_force_N: 1.898e+6, time_of_peak_s: 3.43}
    - {velocity_m_s: 0.2, peak_force_N: 3.122e+6, time_of_peak_s: 3.38}
    - {velocity_m_s: 0.3, peak_force_N: 2.678e+6, time_of_peak_s: 1.81}
    - {velocity_m_s: 0.4, peak_force_N: 2.914e+6, time_of_peak_s: 1.76}
    - {velocity_m_s: 0.5, peak_force_N: 2.670e+6, time_of_peak_s: 1.71}
  matched: [peak_force_N, time_of_peak_s]
  observation_rel_sd: {peak_force_N: 0.05, time_of_peak_s: 0.1}   # V_obs = (rel_sd z)^2
  waves: 3
  first_wave_points: 24           # Latin hypercube (about 6 per calibrated key)
  wave_points: 12
  candidates: 20000               # screened by the emulators each wave
  cutoff: 3.0                     # Pukelsheim's three-sigma rule
  implausibility_order: 1         # the largest I over the 10 outputs
  points_per_job: 1
  runtime_min_per_point: 10
  confirmation:                   # the best point at the paper's solver setting
    realisations: 30
    batch_size: 1
    fixed: {solver.integrator: hht, solver.dt_factor: 0.1}
