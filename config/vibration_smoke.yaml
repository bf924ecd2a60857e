# A tiny vibration study exercising every rule of `snakemake -j2 --configfile
# config/vibration.yaml` in seconds (tests/test_vibration_workflow.py, CI):
#   snakemake -j2 --configfile config/vibration_smoke.yaml
# A 6 m x 4 m sheet pushed for 0.3 s at two velocities, two sheets each, on a spring-mounted
# wall of f_n = sqrt(k/m) / (2 pi) = 10 Hz (a few periods in the record). Keys not given here
# take the values of config/config.yaml (the schema defaults).

study:
  seed: 7
  velocities_m_s: [0.2, 0.5]
  realisations: 2
  batch_size: 2
  history_grid_s: 0.01
  psd_segment_s: 0.1
  runtime_min_per_realisation: 1

sheet:
  length_m: 6.0
  width_m: 4.0
  spacing_m: 1.0

structure:
  mount: spring
  mass_kg: 1.0e+4
  stiffness_N_m: 3.948e+7        # f_n = 10.0 Hz
  damping_ratio: 0.02

loading:
  end_time_s: 0.3

solver:
  record_every: 2
  n_snapshots: 2

vibration:
  segment_s: 0.1
