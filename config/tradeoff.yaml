# Speed-versus-accuracy trade-off study: `snakemake -j2 tradeoff` (icelattice.tradeoff,
# workflow/rules/tradeoff.smk). This file holds only the `tradeoff` section; the physics
# (material, contact, structure, solver defaults) is the main config, config/config.yaml
# with any --configfile/--config on top. Every key is written out with its schema default
# (src/icelattice/data/config.schema.yaml); a --configfile with a `tradeoff` section
# replaces the keys it gives (config/tradeoff_smoke.yaml is the tiny variant of the tests).
#
# Cost (`snakemake -j2 tradeoff` on a 2-core machine): 82 settings x 2 sheets = 164 runs;
# 24 min measured with another study sharing the cores (13 CPU-minutes of runs plus ~2 s
# start-up a job: ~10 min idle); peak memory ~380 MB a run. The h = 0.5 m runs dominate
# (the reference, explicit at T_crit/80: ~30 s CPU a sheet; HHT at T_crit/40 ~50 s; Newton at
# T_crit/20 ~40 s; below that on 0.5 m they would cost 2-6 min a sheet each, so they are left
# out). `icelattice tradeoff-plan --tradeoff config/tradeoff.yaml` lists the settings with
# an upper cost estimate. Findings: workflow/report/tradeoff.rst.

tradeoff:
  seed: 2008                     # sheet k: default_rng(realisation_seed(seed, 0, k)), at every spacing
  sheets: 2                      # seeded sheets per spacing; every setting runs on each
  velocity_m_s: 0.5
  end_time_s: 2.0                # the peak force of the first 2 s (the edge moves 1 m; first contact ~0.65 s)
  length_m: 70.0                 # the paper's sheet at every spacing
  width_m: 40.0
  record_interval_s: 0.001       # history row about every 1 ms (force-history errors on this grid)
  smoothing_s: 0.05              # moving-average window of the smoothed force-history error
  targets: [0.01, 0.05, 0.2]     # peak-force error targets of results/tradeoff_table.md
  max_energy_gain: 0.05          # not recommended if a run created more energy than this x what was put in
  time_measure: wall             # cost axis of the plots and the table: wall | cpu (a run's CPU time,
                                 # robust when other jobs share the cores); both are in the table
  reference:                     # the finest setting, run at every spacing
    integrator: explicit
    dt_factor: 0.0125            # T_crit/80
  grids:                         # each the cross product of its axes; their union is run
    time_step:                   # T_crit/5 .. T_crit/80, every integrator
      spacing_m: [2.0, 1.0]
      integrator: ["hht", "hht-newton", "explicit"]
      dt_factor: [0.2, 0.1, 0.05, 0.025, 0.0125]
    time_step_finest:            # h = 0.5 m: the ladder is cut to fit ~20 min (T_crit/80 there
      spacing_m: [0.5]           # costs ~70 s explicit, ~170 s hht, ~330 s hht-newton a sheet)
      integrator: ["hht", "hht-newton", "explicit"]
      dt_factor: [0.2, 0.1, 0.05]
    time_step_finest_small:      # ... down to T_crit/40 for hht and explicit (T_crit/80: the reference)
      spacing_m: [0.5]
      integrator: ["hht", "explicit"]
      dt_factor: [0.025]
    large_step:                  # HHT above T_crit/5 (explicit refuses dt above ~0.55 T_crit)
      spacing_m: [2.0, 1.0, 0.5]
      integrator: ["hht", "hht-newton"]
      dt_factor: [0.5, 1.0, 2.0, 5.0]
    cg_tolerance:                # relative residual of the (contact-projected) CG solve; base: solver.cg_tol
      spacing_m: [1.0]
      integrator: ["hht", "hht-newton"]
      dt_factor: [0.1]
      cg_tol: [1.0e-4, 1.0e-8, 1.0e-10]
    newton_tolerance:            # hht-newton's residual tolerance; base: solver.newton_tol
      spacing_m: [1.0]
      integrator: ["hht-newton"]
      dt_factor: [0.1]
      newton_tol: [1.0e-3, 1.0e-5]
    lip_stiffness:               # crack-lip penalty stiffness / element stiffness; base: 1
      spacing_m: [1.0]
      integrator: ["hht", "explicit"]
      dt_factor: [0.1]
      lip_stiffness_factor: [0.3, 3.0]
    search_skin:                 # Verlet skin of the crack-lip search / h; base: 0.3
      spacing_m: [1.0]
      integrator: ["hht", "explicit"]
      dt_factor: [0.1]
      search_skin_factor: [0.1, 1.0]
