"""Study subcommands of the ``icelattice`` command line: ``aggregate``, ``study-plots`` and
``crack-gallery``.

``icelattice aggregate --config CFG [--set k=v ...] --out-dir DIR RUNDIR...``
    joins the batch run folders' ``summary.parquet`` into ``DIR/summary.parquet``
    (one row per realisation), reduces it per velocity into
    ``DIR/statistics.parquet`` and the force histories into
    ``DIR/history_bands.parquet``; each file carries the config hash, the
    package version and the resolved config (JSON) in its metadata.

``icelattice study-plots --config CFG [--set k=v ...] --results DIR --out DIR [--plots NAME ...]``
    writes the study's PNG plots (all, or those named) from an aggregated results folder.

``icelattice crack-gallery --config CFG [--set k=v ...] --sheets DIR --out PNG RUNDIR...``
    writes the crack-pattern gallery (realisation 0 of each velocity) from the batch
    run folders that hold realisation 0, before the study is aggregated.

:func:`add_study_commands` adds them to the main parser's subparsers; each
sets ``func`` to a function of the parsed namespace returning the exit code.
"""
from __future__ import annotations

import argparse
import contextlib
import os
import sys
from pathlib import Path

from icelattice.atomic_io import stamp_png
from icelattice.cli_common import config_args, fail
from icelattice.config import config_hash, load_config


def add_study_commands(subparsers) -> None:
    """Add the ``aggregate``, ``study-plots`` and ``crack-gallery`` subcommands to ``subparsers``."""
    from icelattice.study import PLOT_FILES

    p = subparsers.add_parser(
        "aggregate", help="join batch summaries; per-velocity statistics and force-history bands",
        description="Join the batch run folders' summary.parquet into DIR/summary.parquet "
                    "(one row per realisation), and write DIR/statistics.parquet (per velocity) "
                    "and DIR/history_bands.parquet (median and 5-95 % band of the force "
                    "histories on the study.history_grid_s grid).")
    config_args(p, example="study.realisations=10")
    p.add_argument("--out-dir", required=True, metavar="DIR", help="folder of the study tables")
    p.add_argument("batch_dirs", nargs="+", metavar="RUNDIR",
                   help="batch run folders written by 'icelattice run-batch' (or their "
                        "summary.parquet files)")
    p.set_defaults(func=cmd_aggregate)

    p = subparsers.add_parser(
        "study-plots", help="PNG plots of an aggregated study",
        description="Write the study's plots (peak force and time of peak per velocity, force "
                    "history bands, convergence of the mean, crack-pattern gallery) as PNG.")
    config_args(p, example="study.realisations=10")
    p.add_argument("--results", required=True, metavar="DIR",
                   help="folder written by 'icelattice aggregate' (with runs/ and sheets/ below it)")
    p.add_argument("--sheets", default=None, metavar="DIR",
                   help="folder of the batch sheet folders (default: RESULTS/sheets)")
    p.add_argument("--out", required=True, metavar="DIR", help="folder of the PNG files")
    p.add_argument("--plots", nargs="+", default=None, metavar="NAME", choices=list(PLOT_FILES),
                   help="write only these plots, of: " + ", ".join(PLOT_FILES) + " (default: all)")
    p.set_defaults(func=cmd_study_plots)

    p = subparsers.add_parser(
        "crack-gallery", help="PNG crack-pattern gallery of realisation 0 of each velocity",
        description="Write the crack-pattern gallery (realisation 0 of each velocity, at the end "
                    "of its run and at its force peak) from the batch run folders that hold "
                    "realisation 0; it is study-plots' crack_patterns.png, drawn without waiting "
                    "for the other batches.")
    config_args(p, example="study.realisations=10")
    p.add_argument("--sheets", required=True, metavar="DIR",
                   help="folder of the batch sheet folders (results/sheets)")
    p.add_argument("--out", required=True, metavar="PNG", help="the gallery's PNG file")
    p.add_argument("batch_dirs", nargs="+", metavar="RUNDIR",
                   help="batch run folders written by 'icelattice run-batch' (or their "
                        "summary.parquet files)")
    p.set_defaults(func=cmd_crack_gallery)


def _provenance(cfg: dict) -> dict:
    from icelattice import __version__
    from icelattice.provenance import code_fingerprint

    return {"icelattice_version": __version__, "icelattice_code": code_fingerprint(),
            "config_hash": config_hash(cfg), "seed": cfg["study"]["seed"], "config": cfg}


def _leaves(node, prefix=""):
    """``{"section.key": value}`` of a nested mapping."""
    if not isinstance(node, dict):
        return {prefix: node}
    out = {}
    for k, v in node.items():
        out.update(_leaves(v, f"{prefix}.{k}" if prefix else str(k)))
    return out


def _check_batches_ran_this_config(cfg: dict, paths) -> None:
    """Refuse batch summaries whose runs had other physics than ``cfg``.

    The study tables carry ``cfg`` (its hash and the config itself) as their provenance,
    so the rows must come from runs of the same numbers-determining part of it
    (:func:`icelattice.config.run_numbers_config`: every section but the study's keys other
    than its seed, and the analysis-only sections; and ``study.psd_segment_s``, the Welch
    segment of the summaries' dominant frequencies). A batch summary written without its
    config in the metadata (older files, hand-made tables) is not checked. Raises
    :class:`~icelattice.config.ConfigError` naming the file and the keys that differ.
    """
    import json

    from icelattice.config import ConfigError, run_numbers_config
    from icelattice.parquet_io import read_parquet_metadata

    def numbers_part(c):  # as JSON holds it (the metadata's config went through JSON)
        return json.loads(json.dumps(run_numbers_config(c), default=float))

    want = numbers_part(cfg)
    for path in paths:
        if not Path(path).is_file():
            continue  # study.aggregate names the missing file
        ran = read_parquet_metadata(path).get("config")
        if not isinstance(ran, dict) or "study" not in ran:
            continue
        got = numbers_part(ran)
        if got == want:
            continue
        a, b = _leaves(got), _leaves(want)
        keys = sorted(k for k in set(a) | set(b) if a.get(k, "(absent)") != b.get(k, "(absent)"))
        diff = "; ".join(f"{k} = {a.get(k, '(absent)')!r} there, {b.get(k, '(absent)')!r} here"
                         for k in keys[:5]) + (f" and {len(keys) - 5} more" if len(keys) > 5 else "")
        raise ConfigError(f"batch summary {str(path)!r} was run with another config than this one "
                          f"({diff}); aggregate it with the config it ran (its metadata 'config')")


def _batch_summary_paths(batch_dirs) -> list[Path]:
    """The batch summaries named on the command line: a run folder or its summary.parquet."""
    return [Path(d) if Path(d).suffix == ".parquet" else Path(d) / "summary.parquet"
            for d in batch_dirs]


def write_study_tables(cfg: dict, batch_summaries, out_dir) -> list[str]:
    """What ``icelattice aggregate`` does, once the config is loaded: join the batch summaries
    (run folders or their summary.parquet files) into the study tables in ``out_dir``
    (:data:`icelattice.study.STUDY_TABLES`). Returns the lines the command prints.
    Bad input raises ConfigError or ValueError."""
    from icelattice import study
    from icelattice.parquet_io import write_parquet_atomic

    out_dir = Path(out_dir)
    st = cfg["study"]
    adaptive = st["target_ci_halfwidth_N"] is not None  # each velocity ran its own number
    paths = _batch_summary_paths(batch_summaries)
    _check_batches_ran_this_config(cfg, paths)
    summary = study.aggregate(paths,
                              expected_realisations=None if adaptive else st["realisations"],
                              velocities_m_s=st["velocities_m_s"])
    stats = study.statistics(summary)
    if adaptive:
        stats = study.precision_statistics(stats, summary, target_N=st["target_ci_halfwidth_N"],
                                           n_max=st["max_realisations"], batch_size=st["batch_size"],
                                           n_first=st["realisations"])
    bands = study.history_bands(study.history_paths(summary), cfg["study"]["history_grid_s"])
    # the realisation folders, relative to the study tables' folder (portable with it)
    summary["run_dir"] = [os.path.relpath(d, out_dir) for d in summary["run_dir"]]
    meta = _provenance(cfg)
    n = {"summary": len(summary), "statistics": len(stats), "history_bands": len(bands)}
    for name, df in (("summary", summary), ("statistics", stats), ("history_bands", bands)):
        write_parquet_atomic(df, out_dir / study.STUDY_TABLES[name], meta | {"table": name})
    failed = summary[summary["status"] != "ok"]
    lines = [f"icelattice aggregate: {n['summary']} realisations at {n['statistics']} velocities "
             f"({len(failed)} failed, left out of the statistics) -> {out_dir}"]
    lines += [f"  v={r.velocity_m_s:g} m/s realisation {r.realisation}: {r.status}: "
              f"{getattr(r, 'reason', '')}" for r in failed.itertuples(index=False)]
    return lines


def write_study_plots(cfg: dict, results, out, *, sheets=None, plots=None,
                      drawing=contextlib.nullcontext()) -> list[str]:
    """What ``icelattice study-plots`` does, once the config is loaded: the study's PNGs
    (:func:`icelattice.study_plots.make_study_plots`), each stamped with the provenance.
    Returns the lines the command prints; RuntimeError when there is nothing to plot.
    ``drawing``: a context manager held while the figures are drawn (the workflow's
    in-process jobs pass a lock: pyplot's figure state is global)."""
    from icelattice.study_plots import make_study_plots

    with drawing:
        paths = make_study_plots(cfg, results, out, sheets_dir=sheets, plots=plots)
    meta = _provenance(cfg)
    meta.pop("config")
    for p in paths:
        stamp_png(p, meta)
    return [f"icelattice study-plots: wrote {len(paths)} plots -> {out}"]


def write_crack_gallery(cfg: dict, batch_summaries, sheets, out, *,
                        drawing=contextlib.nullcontext()) -> list[str]:
    """What ``icelattice crack-gallery`` does, once the config is loaded: the gallery PNG of
    realisation 0 of each velocity from the batch summaries that hold it (run folders are
    taken relative to the current folder). Returns the lines the command prints;
    RuntimeError when the gallery cannot be drawn. ``drawing``: as
    :func:`write_study_plots`'."""
    from icelattice import study
    from icelattice.study_plots import make_crack_gallery

    paths = [p.resolve() for p in _batch_summary_paths(batch_summaries)]
    _check_batches_ran_this_config(cfg, paths)
    summary = study.aggregate(paths, velocities_m_s=cfg["study"]["velocities_m_s"])
    with drawing:
        path = make_crack_gallery(cfg, summary, Path.cwd(), sheets, out)
    meta = _provenance(cfg)
    meta.pop("config")
    stamp_png(path, meta)
    return [f"icelattice crack-gallery: {len(summary['velocity_m_s'].unique())} velocities -> {path}"]


def _print(lines) -> int:
    for line in lines:
        print(line, file=sys.stderr)
    return 0


def cmd_aggregate(args: argparse.Namespace) -> int:
    """``icelattice aggregate``: write summary, statistics and history bands; return the exit code."""
    # bad input (ConfigError, ValueError): one line, exit 2, from icelattice.cli.main
    return _print(write_study_tables(load_config(args.config, args.overrides), args.batch_dirs,
                                     args.out_dir))


def cmd_study_plots(args: argparse.Namespace) -> int:
    """``icelattice study-plots``: write the study's PNGs; return the exit code."""
    cfg = load_config(args.config, args.overrides)  # bad input: one line from icelattice.cli.main
    try:
        return _print(write_study_plots(cfg, args.results, args.out, sheets=args.sheets,
                                        plots=args.plots))
    except RuntimeError as exc:  # e.g. nothing to plot
        return fail("study-plots", exc)


def cmd_crack_gallery(args: argparse.Namespace) -> int:
    """``icelattice crack-gallery``: write the gallery PNG from batch summaries; return the exit code."""
    # bad input (ConfigError, ValueError): one line, exit 2, from icelattice.cli.main
    cfg = load_config(args.config, args.overrides)
    try:
        return _print(write_crack_gallery(cfg, args.batch_dirs, args.sheets, args.out))
    except RuntimeError as exc:
        return fail("crack-gallery", exc)


def main(argv=None) -> int:
    """The study subcommands on their own (``python -m icelattice.cli_study ...``): the
    ``icelattice`` command line, which has them."""
    from icelattice.cli import main as icelattice_main

    return icelattice_main(argv)


if __name__ == "__main__":
    sys.exit(main())
