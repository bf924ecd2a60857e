"""The files of the trade-off study (relative to the results folder) and its cost measures."""
from __future__ import annotations

#: The files of the trade-off study, relative to the results folder.
TRADEOFF_TABLE = "tradeoff.parquet"
SPACING_TABLE = "tradeoff_spacing.parquet"
RECOMMENDATION_TABLE = "tradeoff_table.md"
PLOT_FILES = {"pareto": "tradeoff_pareto.png", "convergence": "tradeoff_convergence.png",
              "spacing": "tradeoff_spacing.png"}
#: ``tradeoff.time_measure`` -> the table column that is a run's cost, and its axis label.
COST_COLUMNS = {"wall": "wall_time_s", "cpu": "cpu_time_s"}
COST_LABELS = {"wall": "wall time of a run (s, set-up + time loop)",
               "cpu": "CPU time of a run (s, set-up + time loop + its files)"}
COST_NOTES = {"wall": "simulate's set-up (with the explicit stability estimate) and time loop",
              "cpu": "the run process's CPU time for set-up, time loop and its files"}
#: The extra row a trade-off run writes next to its summary.parquet.
RUN_ROW_FILE = "tradeoff_run.parquet"
