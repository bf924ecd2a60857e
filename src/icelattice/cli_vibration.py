"""``icelattice vibration``: the ice-induced vibration analysis of a spring-mounted study.

    icelattice vibration --config FILE --summary results/summary.parquet --out-dir results/vibration
        [--plots-dir results/plots]

Writes ``vibration.parquet`` (one row per run), ``regimes.parquet`` (per velocity) and
``psd.parquet`` (median force and displacement PSDs) into ``--out-dir``, and, with
``--plots-dir``, ``vibration_regimes.png`` and ``vibration_psd.png`` there.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from icelattice.cli_common import config_args
from icelattice.config import load_config

#: Files written by ``icelattice vibration`` into its output and plots folders.
TABLE_FILES = {"runs": "vibration.parquet", "regimes": "regimes.parquet", "psd": "psd.parquet"}
PLOT_FILES = {"regimes": "vibration_regimes.png", "psd": "vibration_psd.png"}


def add_vibration_command(subparsers) -> None:
    p = subparsers.add_parser("vibration", help="ice-induced vibration: failure frequency, regime "
                                                "per run and velocity, force/displacement PSDs")
    config_args(p, example="vibration.drop_fraction=0.2")
    p.add_argument("--summary", required=True, metavar="FILE", help="the study's summary.parquet")
    p.add_argument("--out-dir", required=True, metavar="DIR", help="folder of the three tables")
    p.add_argument("--plots-dir", default=None, metavar="DIR", help="folder of the two figures")
    p.set_defaults(func=cmd_vibration)


def cmd_vibration(args: argparse.Namespace) -> int:
    """Bad input (config, summary, histories without structure columns): one line, exit 2."""
    from icelattice import study, vibration
    from icelattice.atomic_io import stamp_png
    from icelattice.cli_study import _provenance
    from icelattice.parquet_io import read_parquet_checked, write_parquet_atomic

    cfg = load_config(args.config, args.overrides)
    th = vibration.settings(cfg)
    summary_path = Path(args.summary)
    summary = read_parquet_checked(summary_path, study.SUMMARY_REQUIRED + ("run_dir",))
    # run folders are stored relative to the study tables' folder
    summary["run_dir"] = [str(summary_path.parent / d) for d in summary["run_dir"]]
    table, psds = vibration.analyse_runs(summary, th)
    regimes = vibration.regime_table(table)
    bands = vibration.psd_bands(psds)
    out = Path(args.out_dir)
    meta = _provenance(cfg) | {"natural_frequency_Hz": th["natural_frequency_Hz"]}
    for key, frame in (("runs", table), ("regimes", regimes), ("psd", bands)):
        write_parquet_atomic(frame, out / TABLE_FILES[key], meta | {"table": f"vibration_{key}"})
    if args.plots_dir:
        from icelattice.vibration_plots import plot_psds, plot_regime_map

        plots = Path(args.plots_dir)
        meta.pop("config")
        stamp_png(plot_regime_map(table, regimes, plots / PLOT_FILES["regimes"]), meta)
        stamp_png(plot_psds(bands, th["natural_frequency_Hz"], plots / PLOT_FILES["psd"]), meta)
    print(f"icelattice vibration: f_n = {th['natural_frequency_Hz']:.4g} Hz; "
          + "; ".join(f"{r.velocity_m_s:g} m/s: {r.regime} (failure {r.failure_frequency_Hz_median:.3g} Hz, "
                      f"velocity ratio {r.velocity_ratio_median:.3g})"
                      for r in regimes.itertuples()), file=sys.stderr)
    return 0
