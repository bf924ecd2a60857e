"""The ``icelattice`` command line.

    icelattice run --config FILE --velocity V --seed N --out DIR [--set key=value ...]
    icelattice run --sheet FILE --config FILE --velocity V --out DIR
    icelattice sample --config FILE --seed N --out FILE
    icelattice sample --config FILE --velocity-index VI --first R0 --count N --out DIR
    icelattice run-batch --config FILE --velocity-index VI --sheets DIR --out DIR
    icelattice plot DIR [--times T ...]
    icelattice warm-cache --config FILE [--out FILE]
    icelattice spectra --config FILE --summary FILE --out FILE [--plot PNG]
    icelattice vibration --config FILE --summary FILE --out-dir DIR [--plots-dir DIR]
    icelattice aggregate ... / icelattice study-plots ...   (see cli_study)

Bad input is reported in one line naming the key, value and allowed range,
with exit status 2 and no traceback (``--debug`` shows one).
"""
from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path

from . import __version__
from .cli_common import config_args as _config_args
from .cli_common import debug_arg as _debug_arg
from .cli_common import fail
from .config import ConfigError, config_hash, load_config


def _velocity(cfg, args) -> float:
    if args.velocity is not None:
        v = float(args.velocity)
    else:
        v = float(cfg["study"]["velocities_m_s"][0])
    if not (0.0 < v <= 50.0):
        raise ConfigError(f"--velocity = {v!r} is invalid: allowed a number in (0, 50] m/s")
    return v


def _non_negative(option: str, value: int) -> int:
    """``value`` of the command-line ``option``, or a :class:`ConfigError` naming it if < 0
    (numpy's own words for a negative seed name no option)."""
    if value < 0:
        raise ConfigError(f"{option} = {value} is invalid: allowed an integer >= 0")
    return value


def _check_sheet_is_pushed(sheet, cfg, path) -> None:
    """Raise ``ValueError`` if ``loading.initial_motion`` is ``edge`` but the sheet file has no
    pushed node: nothing would move, and the run would end ``ok`` with zero force."""
    import numpy as np

    from .sheet import ROLE_PUSHED

    if cfg["loading"]["initial_motion"] == "edge" and not np.any(sheet.role == ROLE_PUSHED):
        raise ValueError(f"sheet file {str(path)!r} has no node of role 'pushed': with "
                         f"loading.initial_motion = 'edge' nothing would push the sheet; allowed a "
                         f"sheet with a pushed edge, or loading.initial_motion = 'sheet'")


def cmd_run(args) -> int:
    # the solver is imported after the pre-flight: a refused run answers at once
    from .preflight import check, estimate_run

    cfg = load_config(args.config, args.overrides)
    v = _velocity(cfg, args)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {str(out)!r} is a file; allowed: a run folder (new, or one to "
                          f"write the run into)")
    _non_negative("--realisation", args.realisation)
    if args.sheet:
        from .sheet_io import read_sheet

        sheet = read_sheet(args.sheet)
        _check_sheet_is_pushed(sheet, cfg, args.sheet)
        recorded = sheet.meta.get("seed")
        if args.seed is not None and recorded is not None and int(recorded) != args.seed:
            raise ConfigError(f"--seed = {args.seed} differs from the seed {recorded} the sheet file "
                              f"{args.sheet!r} was sampled with; allowed: --seed {recorded} or no "
                              f"--seed with --sheet")
        seed = int(recorded if recorded is not None else (args.seed if args.seed is not None else 0))
    else:
        sheet = None
        seed = _non_negative("--seed", int(args.seed if args.seed is not None
                                           else cfg["study"]["seed"]))
    # pre-flight from the config (or the given sheet) before the sheet is built
    est = estimate_run(cfg, v, sheet)
    if args.dry_run:
        print(est.line())
        check(est, cfg)  # a run that would be refused: its reason, exit status 2
        print(f"{out}: dry run, nothing written")
        return 0
    check(est, cfg)
    from .run import run_realisation
    from .sampling import sample_sheet
    from .sheet_io import write_sheet

    if sheet is None:
        sheet = sample_sheet(cfg, seed)
        est = estimate_run(cfg, v, sheet)
        check(est, cfg)
    write_sheet(sheet, out / "sheet.parquet", {"seed": seed, "config_hash": config_hash(cfg)})
    row = run_realisation(cfg, sheet, v, out, realisation=args.realisation, seed=seed,
                          progress=not args.quiet, raise_errors=args.debug, estimate=est)
    if row["status"] != "ok" and not row["n_steps"] >= 0:  # refused or failed before the first step
        print(f"{out}: status {row['status']}: {row['reason']}")
        return 1
    print(f"{out}: status {row['status']}, peak force {row['peak_force_N'] / 1e6:.4f} MN at "
          f"{row['time_of_peak_s']:.3f} s, {row['n_broken']} broken, {row['n_steps']} steps in "
          f"{row['runtime_s']:.2f} s" + (f" ({row['reason']})" if row["status"] != "ok" else ""))
    return 0 if row["status"] == "ok" else 1


def cmd_sample(args) -> int:
    from .sampling import sample_batch, sample_sheet
    from .sheet_io import write_sheet

    cfg = load_config(args.config, args.overrides)
    if args.velocity_index is None:
        seed = _non_negative("--seed", int(args.seed if args.seed is not None
                                           else cfg["study"]["seed"]))
        write_sheet(sample_sheet(cfg, seed), args.out, {"seed": seed, "config_hash": config_hash(cfg)})
        return 0
    vi = args.velocity_index
    nv = len(cfg["study"]["velocities_m_s"])
    if not (0 <= vi < nv):
        raise ConfigError(f"--velocity-index = {vi} is invalid: allowed 0..{nv - 1} "
                          f"(study.velocities_m_s has {nv} entries)")
    if args.first < 0 or args.count < 1:
        raise ConfigError(f"--first = {args.first}, --count = {args.count} are invalid: allowed "
                          f"--first >= 0 and --count >= 1")
    sample_batch(cfg, vi, args.first, args.count, args.out)
    return 0


def _batch_sheets(sheets_dir: str) -> list[tuple[int, Path]]:
    """(realisation, path) of the ``r{ri:05d}.parquet`` files of a batch's sheet folder, in order."""
    folder = Path(sheets_dir)
    if not folder.is_dir():
        raise ValueError(f"sheet folder {sheets_dir!r} does not exist")
    out = []
    for path in sorted(folder.glob("r*.parquet")):
        m = re.fullmatch(r"r(\d+)\.parquet", path.name)
        if m is None:
            raise ValueError(f"sheet file {str(path)!r}: the name must be r<realisation>.parquet")
        out.append((int(m.group(1)), path))
    if not out:
        raise ValueError(f"no sheet files r*.parquet in {sheets_dir!r}")
    return out


def _read_batch_sheet(path: Path, *, realisation: int, seed: int, config=None):
    """The sheet of one realisation, checked against the seed the config gives it (and, with
    ``config``, against its loading: :func:`_check_sheet_is_pushed`)."""
    from .parquet_io import read_parquet_metadata
    from .sheet_io import read_sheet

    meta = read_parquet_metadata(path)
    if "realisation" in meta and int(meta["realisation"]) != realisation:
        raise ValueError(f"sheet file {str(path)!r} holds realisation {meta['realisation']}, "
                         f"its name says {realisation}")
    if "seed" in meta and int(meta["seed"]) != seed:
        raise ValueError(f"sheet file {str(path)!r} was sampled with seed {meta['seed']}, but this "
                         f"config gives realisation {realisation} the seed {seed} "
                         f"(study.seed, velocity index, realisation index)")
    sheet = read_sheet(path)
    if config is not None:
        _check_sheet_is_pushed(sheet, config, path)
    return sheet


def cmd_run_batch(args) -> int:
    from .parquet_io import write_parquet_atomic
    from .run import (clear_run_dir, code_fingerprint, injected_fault, remove_stale_temp_files,
                      reusable_summary, run_realisation, summary_frame, summary_row)
    from .study import realisation_seed, run_dir_name

    cfg = load_config(args.config, args.overrides)
    h = config_hash(cfg)
    vi = args.velocity_index
    velocities = cfg["study"]["velocities_m_s"]
    if not (0 <= vi < len(velocities)):
        raise ConfigError(f"--velocity-index = {vi} is invalid: allowed 0..{len(velocities) - 1}")
    v = float(velocities[vi])
    from .preflight import preflight

    preflight(cfg, v)  # the batch's runs, from the config: refused before any sheet is read
    sheets = _batch_sheets(args.sheets)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    remove_stale_temp_files(out)
    (out / "summary.parquet").unlink(missing_ok=True)  # written again, last, when all rows are in
    rows = []
    for ri, path in sheets:
        seed = realisation_seed(cfg["study"]["seed"], vi, ri)
        run_dir = out / run_dir_name(ri)
        fault = injected_fault(vi, ri)
        old = None if (fault or args.no_reuse) else reusable_summary(run_dir, config_hash_=h, seed=seed)
        if old is not None:  # finished by an earlier, interrupted job: same config, seed and code
            rows.append(old)
            print(f"v={v:g} realisation {ri}: {old['status']} (finished earlier, reused)", flush=True)
            continue
        try:
            sheet = _read_batch_sheet(path, realisation=ri, seed=seed, config=cfg)
        except ValueError as exc:
            clear_run_dir(run_dir)  # no stale files of an earlier run next to a failed row
            rows.append(summary_row(None, velocity_m_s=v, realisation=ri, seed=seed, config=cfg,
                                    sheet=None, status="failed", reason=f"bad sheet file: {exc}"))
            print(f"v={v:g} realisation {ri}: failed ({rows[-1]['reason']})", flush=True)
            continue
        rows.append(run_realisation(cfg, sheet, v, run_dir, realisation=ri, seed=seed,
                                    progress=False, raise_errors=args.debug, fault=fault))
        r = rows[-1]
        print(f"v={v:g} realisation {ri}: {r['status']}, peak {r['peak_force_N'] / 1e6:.4f} MN "
              f"at {r['time_of_peak_s']:.3f} s, {r['n_steps']} steps in {r['runtime_s']:.2f} s"
              + (f" ({r['reason']})" if r["status"] != "ok" else ""), flush=True)
    write_parquet_atomic(summary_frame(rows), out / "summary.parquet",
                         {"config_hash": h, "velocity_index": vi, "seed": cfg["study"]["seed"],
                          "icelattice_code": code_fingerprint(), "config": cfg})
    from .numba_cache import cache_report
    print(cache_report(), flush=True)
    return 0


def cmd_warm_cache(args) -> int:
    from .numba_cache import warm_up
    from .atomic_io import write_text_atomic
    from .provenance import code_fingerprint

    cfg = load_config(args.config, args.overrides)
    stats = warm_up(cfg)
    line = (f"icelattice {__version__} code {code_fingerprint()}, integrator "
            f"{cfg['solver']['integrator']}: {stats['loaded']} kernel signatures loaded from "
            f"numba's cache, {stats['compiled']} compiled")
    print(line, flush=True)
    if args.out:
        write_text_atomic(line + "\n", Path(args.out))
    return 0


def cmd_plot(args) -> int:
    from .plotting import plot_run
    from .sheet_io import read_sheet

    run_dir = Path(args.run_dir)
    sheet_path = Path(args.sheet) if args.sheet else run_dir / "sheet.parquet"
    if not sheet_path.exists():
        raise ValueError(f"no sheet file {str(sheet_path)!r}; give --sheet FILE")
    from .atomic_io import stamp_png
    from .parquet_io import read_parquet_metadata

    meta = read_parquet_metadata(run_dir / "history.parquet") if (run_dir / "history.parquet").exists() else {}
    prov = {k: meta[k] for k in ("icelattice_version", "icelattice_code", "config_hash", "seed",
                                 "realisation", "velocity_m_s") if k in meta}
    for p in plot_run(run_dir, read_sheet(sheet_path), times_s=args.times, out_dir=args.out):
        stamp_png(p, prov)
        print(p)
    return 0


def build_parser() -> argparse.ArgumentParser:
    from .cli_study import add_study_commands

    parser = argparse.ArgumentParser(
        prog="icelattice",
        description="Breakable 2D lattice model of ice-structure interaction "
                    "(Dorival, Metrikine & Simone, OMAE 2008) and its Monte-Carlo study.")
    parser.add_argument("--version", action="version", version=f"icelattice {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("run", help="simulate one realisation and write its run folder")
    _config_args(p)
    p.add_argument("--velocity", type=float, default=None, metavar="V",
                   help="ice velocity, m/s (default: the first of study.velocities_m_s)")
    p.add_argument("--seed", type=int, default=None, metavar="N",
                   help="seed of the random sheet (default: study.seed)")
    p.add_argument("--sheet", default=None, metavar="FILE", help="run this sheet file instead")
    p.add_argument("--realisation", type=int, default=0, help="realisation index to record")
    p.add_argument("--out", required=True, metavar="DIR", help="run folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--dry-run", action="store_true",
                   help="print the pre-flight estimate (steps, memory, CPU time) and write nothing")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("sample", help="sample random sheets into Parquet files")
    _config_args(p)
    p.add_argument("--seed", type=int, default=None, help="seed of one sheet (with --out FILE)")
    p.add_argument("--velocity-index", type=int, default=None,
                   help="study velocity index: sample realisations --first..+--count into DIR")
    p.add_argument("--first", type=int, default=0)
    p.add_argument("--count", type=int, default=1)
    p.add_argument("--out", required=True, help="sheet file, or folder with --velocity-index")
    p.set_defaults(func=cmd_sample)

    p = sub.add_parser("run-batch", help="simulate every sheet of a batch folder")
    _config_args(p)
    p.add_argument("--velocity-index", type=int, required=True)
    p.add_argument("--sheets", required=True, metavar="DIR")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--no-reuse", action="store_true",
                   help="run every realisation again, even those an interrupted job finished "
                        "(by default a realisation folder with the same config hash, seed, "
                        "package version and code is reused)")
    p.set_defaults(func=cmd_run_batch)

    p = sub.add_parser("plot", help="force history and crack-pattern PNGs of a run folder")
    _debug_arg(p)
    p.add_argument("run_dir", metavar="DIR")
    p.add_argument("--sheet", default=None, metavar="FILE", help="default: DIR/sheet.parquet")
    p.add_argument("--times", type=float, nargs="+", default=None, metavar="T",
                   help="crack patterns at the stored snapshots nearest these times, s")
    p.add_argument("--out", default=None, metavar="DIR", help="default: the run folder")
    p.set_defaults(func=cmd_plot)

    p = sub.add_parser("warm-cache", help="compile (or load) the kernels a run of this config "
                                          "needs into numba's cache, on a tiny sheet")
    _config_args(p)
    p.add_argument("--out", default=None, metavar="FILE", help="write the one-line report here")
    p.set_defaults(func=cmd_warm_cache)

    add_study_commands(sub)
    from .cli_spectra import add_spectra_command; add_spectra_command(sub)  # noqa: E702
    from .cli_vibration import add_vibration_command; add_vibration_command(sub)  # noqa: E702
    from .cli_tradeoff import add_tradeoff_commands; add_tradeoff_commands(sub)  # noqa: E702
    from .sensitivity.cli import add_sensitivity_commands; add_sensitivity_commands(sub)  # noqa: E702
    from .calibration.cli import add_calibration_commands; add_calibration_commands(sub)  # noqa: E702
    from .cli_settings_statistics import add_settings_statistics_commands; add_settings_statistics_commands(sub)  # noqa: E702,E501
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    debug = getattr(args, "debug", False)
    args.debug = debug
    previous = _terminate_as_interrupt()
    try:
        return int(args.func(args) or 0)
    except (ConfigError, ValueError, FileNotFoundError) as exc:
        if debug:
            raise
        return fail(args.command, exc)
    except KeyboardInterrupt:
        if debug:
            raise
        print(f"icelattice {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # anything else: still one line, the traceback with --debug
        if debug:
            raise
        print(f"icelattice {args.command}: error: {type(exc).__name__}: {exc} "
              f"(rerun with --debug for the traceback)", file=sys.stderr)
        return 1
    finally:
        if previous is not None:
            import signal

            signal.signal(signal.SIGTERM, previous)


def _terminate_as_interrupt():
    """SIGTERM (how schedulers and Snakemake stop a job) unwinds like Ctrl-C, so that atomic
    writers remove their temporary files; a second signal is not delayed."""
    import signal

    def handler(signum, frame):
        signal.signal(signum, signal.SIG_DFL)
        raise KeyboardInterrupt(f"signal {signum}")

    try:
        return signal.signal(signal.SIGTERM, handler)  # the previous handler, restored after
    except (ValueError, OSError):  # not the main thread (e.g. called from a test runner thread)
        return None


if __name__ == "__main__":
    sys.exit(main())
