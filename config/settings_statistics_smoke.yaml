# A tiny settings-statistics study exercising every rule in seconds (tests/test_settings_statistics.py):
#   snakemake -j2 settings_statistics --configfile config/settings_statistics_smoke.yaml
# Tiny sheets, a short push, two velocities, 4 common sheets, two settings and a reference.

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

settings_statistics:
  sheets: 4
  sheets_per_job: 4
  reference: {solver.integrator: explicit, solver.dt_factor: 0.05}
  settings:
    explicit_dt0.2: {solver.integrator: explicit, solver.dt_factor: 0.2}
    hht_dt0.1: {solver.integrator: hht, solver.dt_factor: 0.1}
  targets: [0.01, 0.05, 0.2]
  bootstrap: 200
  seed: 1
  runtime_min_per_sheet: 1
