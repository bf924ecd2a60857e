"""``icelattice spectra``: the force spectra of a study (results/force_spectra.parquet + PNG)."""
from __future__ import annotations

import argparse
import contextlib
from pathlib import Path

from icelattice.cli_common import config_args
from icelattice.config import load_config


def add_spectra_command(subparsers) -> None:
    p = subparsers.add_parser("spectra", help="PSD of the contact force per velocity, Kärnä's "
                                              "spectrum fitted (from a study's summary)")
    config_args(p, example="study.psd_segment_s=4")
    p.add_argument("--summary", required=True, metavar="FILE", help="the study's summary.parquet")
    p.add_argument("--out", required=True, metavar="FILE", help="force_spectra.parquet to write")
    p.add_argument("--plot", default=None, metavar="PNG", help="the spectra figure to write")
    p.set_defaults(func=cmd_spectra)


def write_force_spectra(cfg: dict, summary_path, out, plot=None, *,
                        drawing=contextlib.nullcontext()) -> list[str]:
    """What ``icelattice spectra`` does, once the config is loaded: the force spectra table
    ``out`` (and the figure ``plot``) from the study summary at ``summary_path``. Returns the
    lines the command prints. Bad input (summary, histories, nothing to fit) is a ValueError.
    ``drawing``: a context manager held while the figure is drawn (the workflow's in-process
    jobs pass a lock: pyplot's figure state is global)."""
    from icelattice import spectra, study
    from icelattice.atomic_io import stamp_png
    from icelattice.cli_study import _provenance
    from icelattice.parquet_io import read_parquet_checked, write_parquet_atomic

    summary_path = Path(summary_path)
    summary = read_parquet_checked(summary_path, study.SUMMARY_REQUIRED + ("run_dir",))
    # run folders are stored relative to the study tables' folder
    summary["run_dir"] = [str(summary_path.parent / d) for d in summary["run_dir"]]
    bands = spectra.spectrum_bands(study.history_paths(summary), cfg["study"]["psd_segment_s"])
    fit = spectra.fit_karna(bands)
    bands = spectra.add_karna(bands, fit)
    meta = _provenance(cfg) | {"table": "force_spectra",
                               "karna_fit": {k: float(v) for k, v in fit.items()}}
    write_parquet_atomic(bands, Path(out), meta)
    if plot:
        from icelattice.spectra_plots import plot_force_spectra

        meta.pop("config")
        with drawing:
            path = plot_force_spectra(bands, fit, plot)
        stamp_png(path, meta)
    dom = bands.groupby("velocity_m_s")["dominant_frequency_Hz"].first()
    return [f"icelattice spectra: Kärnä fit b = {fit['b']:.4g} s (m/s)^0.6, K_s = {fit['K_s']:.4g}, "
            f"rms misfit {fit['rms_log10']:.3f} decades over {fit['n_points']} points "
            f"(f <= {fit['f_max_Hz']:.3g} Hz); dominant frequency "
            + ", ".join(f"{v:g} m/s: {f:.3g} Hz" for v, f in dom.items())]


def cmd_spectra(args: argparse.Namespace) -> int:
    """Bad input (config, summary, histories, nothing to fit) is a ValueError: one line, exit 2."""
    from icelattice.cli_study import _print

    cfg = load_config(args.config, args.overrides)
    return _print(write_force_spectra(cfg, args.summary, args.out, args.plot))
