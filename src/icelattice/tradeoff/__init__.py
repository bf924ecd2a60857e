"""Speed-versus-accuracy trade-off study: which integrator, time step, spacing and tolerance.

A fixed set of seeded sheets (``tradeoff.sheets`` per lattice spacing) is pushed at one
velocity for ``tradeoff.end_time_s`` over the union of named grids
(``tradeoff.grids``); each grid is the cross product of its axes (:data:`AXES`:
spacing, integrator, dt factor and optionally alpha, CG/Newton tolerances, crack-lip
stiffness, Verlet skin). The *reference* (``tradeoff.reference``, by default the
explicit scheme at T_crit/80) is run at every spacing; each run is compared with the
reference on the *same sheet*:

- ``peak_force_rel_error`` ``|F - F_ref| / F_ref`` and ``time_of_peak_rel_error``;
- ``force_l2_rel_error``: relative L2 error of the normal force history on a uniform
  grid of ``tradeoff.record_interval_s``, and ``force_l2_smooth_rel_error`` of its
  moving average over ``tradeoff.smoothing_s`` (the raw history is a train of
  break-by-break spikes whose timing no two settings share);
- ``energy_balance_error`` ``|residual| / (initial energy + work)`` at the end, and the
  largest residual (``energy_residual_max_rel``) and energy gain
  (``energy_gain_max_rel``) over the history;
- ``wall_time_s`` (simulate's set-up, including the explicit stability estimate, plus
  the time loop), ``cpu_time_s`` (the run's process CPU time over the same plus writing
  its files: the robust measure when other jobs share the cores; ``cost_s`` is the one
  ``tradeoff.time_measure`` picks for the plots and the table), ``peak_memory_MB`` (the
  run process's peak resident set) and ``run_memory_MB`` (the part of it the run added).

A finer lattice is a different model, not only a more accurate one (another sheet,
other elements and other strength scaling), so the spacing is not folded into these
errors: :func:`spacing_table` compares the spacings by their statistics over the sheets
(and ``peak_force_rel_diff_vs_finest`` in the trade-off table is each run's peak
against the finest spacing's mean reference peak).

The subpackage, one concern a module (every public name is re-exported here):

- :mod:`.plan`: grid axes, settings, the trade-off config, each run's config and seed;
- :mod:`.cost`: the upper cost estimate of a run, its memory, the warm-up;
- :mod:`.metrics`: errors against the reference, the trade-off and spacing tables;
- :mod:`.tables`: the recommendation per error target (Markdown), writing the tables;
- :mod:`.plots`: Pareto, time-step convergence and spacing plots;
- :mod:`.outputs`: the study's file names and cost measures.

Functions here are plain and know nothing of Snakemake: the workflow's job helpers
(wildcards, resources, job paths: ``workflow/icelattice_jobs.py``, ``TradeoffJobs``) and
the command line (:mod:`icelattice.cli_tradeoff`) call them.
"""
from __future__ import annotations

from .cost import (COST_PER_NODE_STEP_S, current_rss_MB, estimate_nodes, estimate_seconds,
                   peak_rss_MB, warm_up)
from .metrics import (TABLE_COLUMNS, force_errors, read_run, setting_summary, spacing_table,
                      tradeoff_table)
from .outputs import (COST_COLUMNS, COST_LABELS, COST_NOTES, PLOT_FILES, RECOMMENDATION_TABLE,
                      RUN_ROW_FILE, SPACING_TABLE, TRADEOFF_TABLE)
from .plan import (AXES, INTEGRATORS, REFERENCE_GRID, REQUIRED_AXES, TOLERANCE_AXES, UNUSED_AXES,
                   PlannedSetting, Setting, base_config, check_grids, dt_s, make_setting, plan,
                   read_tradeoff_file, record_every, reference_setting, resolve_tradeoff_config,
                   run_config, run_overrides, sheet_seed, spacing_id, spacings)
from .plots import make_plots, plot_convergence, plot_pareto, plot_spacing
from .tables import recommend, recommendation_markdown, write_tables

__all__ = [
    "AXES", "COST_COLUMNS", "COST_LABELS", "COST_NOTES", "COST_PER_NODE_STEP_S", "INTEGRATORS",
    "PLOT_FILES", "RECOMMENDATION_TABLE", "REFERENCE_GRID", "REQUIRED_AXES", "RUN_ROW_FILE",
    "SPACING_TABLE", "TABLE_COLUMNS", "TOLERANCE_AXES", "TRADEOFF_TABLE", "UNUSED_AXES",
    "PlannedSetting", "Setting", "base_config", "check_grids", "current_rss_MB", "dt_s",
    "estimate_nodes", "estimate_seconds", "force_errors", "make_plots", "make_setting",
    "peak_rss_MB", "plan", "plot_convergence", "plot_pareto", "plot_spacing", "read_run",
    "read_tradeoff_file", "recommend", "recommendation_markdown", "record_every",
    "reference_setting", "resolve_tradeoff_config", "run_config", "run_overrides",
    "setting_summary", "sheet_seed", "spacing_id", "spacing_table", "spacings", "tradeoff_table", "warm_up",
    "write_tables",
]
