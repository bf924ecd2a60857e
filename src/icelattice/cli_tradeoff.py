"""Trade-off study subcommands of the ``icelattice`` command line (see :mod:`icelattice.tradeoff`).

``icelattice tradeoff-plan [--config CFG] [--tradeoff FILE] [--set k=v ...]``
    lists the settings of the study with their id, grids and estimated cost.

``icelattice tradeoff-run --config BASE --sheet FILE --setting ID --sheet-index K [--set k=v ...] --out DIR``
    runs one setting on one sheet (``icelattice run`` plus the memory and setting
    bookkeeping): DIR gets the run folder files and ``tradeoff_run.parquet``
    (setting, sheet, peak resident memory), written last.

``icelattice tradeoff-aggregate --config CFG --out-dir DIR RUNDIR...``
    computes the metrics: ``DIR/tradeoff.parquet`` and ``DIR/tradeoff_spacing.parquet``.

``icelattice tradeoff-plots --config CFG --results DIR --out DIR [--table FILE]``
    the Pareto, convergence and spacing plots, and the recommendation table (Markdown).

``CFG`` is a resolved trade-off config (the workflow's ``results/tradeoff/config.yaml``)
or any config with a ``tradeoff`` section; :func:`add_tradeoff_commands` adds the
subcommands to the main parser.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from icelattice.cli_common import config_args, fail
from icelattice.config import ConfigError, load_config


def add_tradeoff_commands(subparsers) -> None:
    """Add ``tradeoff-plan``, ``tradeoff-run``, ``tradeoff-aggregate`` and ``tradeoff-plots``."""
    p = subparsers.add_parser("tradeoff-plan", help="list the trade-off study's settings and cost",
                              description="List every setting of the trade-off study (the union of "
                                          "tradeoff.grids plus the reference at each spacing) with "
                                          "its grids and an upper estimate of its cost.")
    config_args(p, example="tradeoff.sheets=1", tradeoff_file=True)
    p.set_defaults(func=cmd_tradeoff_plan)

    p = subparsers.add_parser("tradeoff-run", help="run one trade-off setting on one sheet")
    config_args(p, example="tradeoff.sheets=1")
    p.add_argument("--sheet", required=True, metavar="FILE", help="sheet file (icelattice sample)")
    p.add_argument("--setting", required=True, metavar="ID", help="setting id (tradeoff-plan)")
    p.add_argument("--sheet-index", required=True, type=int, metavar="K")
    p.add_argument("--out", required=True, metavar="DIR", help="run folder")
    p.set_defaults(func=cmd_tradeoff_run)

    p = subparsers.add_parser("tradeoff-aggregate", help="trade-off metrics from the run folders",
                              description="Compare every run with the reference on the same sheet "
                                          "and write DIR/tradeoff.parquet and "
                                          "DIR/tradeoff_spacing.parquet.")
    config_args(p, example="tradeoff.sheets=1")
    p.add_argument("--out-dir", required=True, metavar="DIR")
    p.add_argument("run_dirs", nargs="+", metavar="RUNDIR")
    p.set_defaults(func=cmd_tradeoff_aggregate)

    p = subparsers.add_parser("tradeoff-plots", help="trade-off plots and recommendation table")
    config_args(p, example="tradeoff.sheets=1")
    p.add_argument("--results", required=True, metavar="DIR",
                   help="folder holding tradeoff.parquet and tradeoff_spacing.parquet")
    p.add_argument("--out", required=True, metavar="DIR", help="folder of the PNG files")
    p.add_argument("--table", default=None, metavar="FILE",
                   help="recommendation table, Markdown (default: RESULTS/tradeoff_table.md)")
    p.set_defaults(func=cmd_tradeoff_plots)


def _load(args):
    """The resolved trade-off config of ``--config`` (+ ``--tradeoff`` file, ``--set``).

    The config file is read as written (not resolved first), so that the trade-off
    file's keys are replaced only by the keys the config itself gives; a config without
    a ``tradeoff`` section and no ``--tradeoff`` file gives the schema's defaults
    (the full study of config/tradeoff.yaml).
    """
    from icelattice import tradeoff as to
    from icelattice.config import apply_overrides, read_yaml

    load_config(args.config, ())  # a clear error for a missing or invalid file
    raw = (read_yaml(Path(args.config).read_text()) or {}) if args.config else {}
    raw = apply_overrides(raw, args.overrides)
    return to.resolve_tradeoff_config(raw, getattr(args, "tradeoff", None))


def cmd_tradeoff_plan(args: argparse.Namespace) -> int:
    """``icelattice tradeoff-plan``: the settings, their grids and estimated cost."""
    from icelattice import tradeoff as to

    cfg = _load(args)
    t = cfg["tradeoff"]
    base = to.base_config(cfg)
    settings = to.plan(cfg)
    total = 0.0
    print(f"{'setting':<34} {'grids':<30} {'dt_s':>10} {'steps':>8} {'nodes':>7} {'est_s':>8}")
    for p in settings:
        s = p.setting
        dt = to.dt_s(base, s)
        est = to.estimate_seconds(cfg, s)
        total += est * t["sheets"]
        print(f"{p.id:<34} {','.join(p.grids):<30} {dt:>10.3e} {t['end_time_s'] / dt:>8.0f} "
              f"{to.estimate_nodes(base, s.spacing_m):>7d} {est:>8.1f}")
    n = len(settings)
    print(f"{n} settings x {t['sheets']} sheet(s) = {n * t['sheets']} runs; time loops at most about "
          f"{total / 60:.1f} core-minutes, plus ~2 s start-up per run")
    return 0


def cmd_tradeoff_run(args: argparse.Namespace) -> int:
    """``icelattice tradeoff-run``: one setting on one sheet, with its peak memory."""
    import math
    import time

    import pandas as pd

    from icelattice import tradeoff as to
    from icelattice.parquet_io import read_parquet_metadata, write_parquet_atomic
    from icelattice.run import run_realisation
    from icelattice.sheet_io import read_sheet

    cfg = load_config(args.config, args.overrides)
    sheet = read_sheet(args.sheet)
    meta = read_parquet_metadata(args.sheet)
    if abs(sheet.spacing_m - cfg["sheet"]["spacing_m"]) > 1e-9 * max(1.0, sheet.spacing_m):
        raise ConfigError(f"sheet file {args.sheet!r} has spacing {sheet.spacing_m:g} m, the run's "
                          f"sheet.spacing_m is {cfg['sheet']['spacing_m']:g} m")
    seed = int(meta.get("seed", 0))
    v = float(cfg["study"]["velocities_m_s"][0])
    out = Path(args.out)
    (out / to.RUN_ROW_FILE).unlink(missing_ok=True)
    to.warm_up(cfg)  # numba's cache loads now, outside the measured set-up and memory
    rss0 = to.current_rss_MB()
    cpu0 = time.process_time()
    row = run_realisation(cfg, sheet, v, out, realisation=args.sheet_index, seed=seed,
                          progress=False, raise_errors=getattr(args, "debug", False))
    cpu = time.process_time() - cpu0
    peak = to.peak_rss_MB()
    extra = pd.DataFrame([{
        "setting": args.setting, "sheet": int(args.sheet_index), "seed": seed,
        "cpu_time_s": cpu, "peak_memory_MB": peak, "rss_before_run_MB": rss0,
        "run_memory_MB": peak - rss0 if math.isfinite(peak) and math.isfinite(rss0) else math.nan,
        "overrides": " ".join(args.overrides)}])
    write_parquet_atomic(extra, out / to.RUN_ROW_FILE, {"setting": args.setting, "seed": seed})
    print(f"{args.setting} sheet {args.sheet_index}: {row['status']}, peak "
          f"{row['peak_force_N'] / 1e6:.4f} MN at {row['time_of_peak_s']:.3f} s, {row['n_steps']} steps "
          f"in {row['runtime_s']:.2f} s ({cpu:.2f} s CPU), peak memory {peak:.0f} MB"
          + (f" ({row['reason']})" if row["status"] != "ok" else ""), flush=True)
    return 0


def cmd_tradeoff_aggregate(args: argparse.Namespace) -> int:
    """``icelattice tradeoff-aggregate``: the trade-off and spacing tables."""
    from icelattice import tradeoff as to

    cfg = _load(args)  # bad input (ConfigError, ValueError): one line from icelattice.cli.main
    out = Path(args.out_dir)
    table, spacing = to.write_tables(cfg, args.run_dirs, out / to.TRADEOFF_TABLE,
                                     out / to.SPACING_TABLE, relative_to=out)
    n_bad = int((table["status"] != "ok").sum())
    print(f"icelattice tradeoff-aggregate: {len(table)} runs of {table['setting'].nunique()} settings "
          f"({n_bad} not ok) -> {out / to.TRADEOFF_TABLE}", file=sys.stderr)
    return 0


def cmd_tradeoff_plots(args: argparse.Namespace) -> int:
    """``icelattice tradeoff-plots``: the plots and the recommendation table."""
    from icelattice import tradeoff as to
    from icelattice.atomic_io import write_text_atomic
    from icelattice.parquet_io import read_parquet_checked

    cfg = _load(args)
    res = Path(args.results)
    try:  # bad input (ConfigError, ValueError): one line from icelattice.cli.main
        table = read_parquet_checked(res / to.TRADEOFF_TABLE, to.TABLE_COLUMNS)
        spacing = read_parquet_checked(res / to.SPACING_TABLE)
        paths = to.make_plots(cfg, table, spacing, args.out, results_dir=res)
        md = to.recommendation_markdown(cfg, table)
    except RuntimeError as exc:  # e.g. nothing to plot
        return fail("tradeoff-plots", exc)
    target = Path(args.table) if args.table else res / to.RECOMMENDATION_TABLE
    write_text_atomic(md, target)
    print(f"icelattice tradeoff-plots: wrote {len(paths)} plots -> {args.out}, table -> {target}",
          file=sys.stderr)
    return 0


def main(argv=None) -> int:
    """The trade-off subcommands on their own (``python -m icelattice.cli_tradeoff ...``):
    the ``icelattice`` command line, which has them."""
    from icelattice.cli import main as icelattice_main

    return icelattice_main(argv)


if __name__ == "__main__":
    sys.exit(main())
