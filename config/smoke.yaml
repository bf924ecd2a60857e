# A tiny study exercising every rule in seconds (CI, tests/test_workflow_smoke.py):
#   snakemake -j2 --configfile config/smoke.yaml
# Keys not given here take the values of config/config.yaml (the schema defaults).

study:
  seed: 7
  velocities_m_s: [0.2, 0.5]
  realisations: 3
  batch_size: 2                  # batches (0, 2) and (2, 1): a full and a partial one
  history_grid_s: 0.01
  psd_segment_s: 0.05
  runtime_min_per_realisation: 1

sheet:
  length_m: 6.0
  width_m: 4.0
  spacing_m: 1.0

loading:
  end_time_s: 0.2                # a short push instead of 2.5 m

solver:
  record_every: 2
  n_snapshots: 2
