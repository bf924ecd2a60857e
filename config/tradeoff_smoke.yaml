# A tiny trade-off study exercising every trade-off rule in seconds (tests/test_tradeoff.py):
#   snakemake -j2 tradeoff --configfile config/tradeoff_smoke.yaml
# Its `tradeoff` keys replace those of config/tradeoff.yaml; the physics is config/config.yaml's.
# Two spacings x two integrators x two time steps (the reference, explicit at T_crit/20,
# among them) and one explicit step above the stability limit (dt_factor 1: refused, a
# "failed" row with its reason); one sheet, 8 m x 5 m, 0.3 s.

tradeoff:
  seed: 7
  sheets: 1
  end_time_s: 0.3
  length_m: 8.0
  width_m: 5.0
  record_interval_s: 0.002
  smoothing_s: 0.02
  reference:
    integrator: explicit
    dt_factor: 0.05
  grids:
    time_step:
      spacing_m: [2.0, 1.0]
      integrator: ["hht", "explicit"]
      dt_factor: [0.2, 0.05]
    refused:
      spacing_m: [1.0]
      integrator: ["explicit"]
      dt_factor: [1.0]
