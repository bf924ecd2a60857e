"""One realisation end to end: sheet -> scene -> simulate -> files.

:func:`run_realisation` writes into its output folder, each file atomically:

- ``history.parquet``: one row per recorded step (:data:`~icelattice.simulate.HISTORY_COLUMNS`);
- ``summary.parquet``: one row (velocity, realisation, seed, peak force, ...,
  status, reason);
- ``breaks.parquet``: time, step, element, nodes and position of each break;
- ``snapshots.parquet``: node positions at a few times and at the peak;
- ``run.log``: what the run did (LAMMPS-style thermo table).

Every Parquet file carries the package version, config hash and seed in its
metadata. A realisation that diverges or fails is written with its status and
reason; it never raises out of :func:`run_realisation` unless asked to.
"""
from __future__ import annotations

import json
import os
import tempfile
import time
import traceback
from pathlib import Path

import numpy as np
import pandas as pd

from . import __version__
from .config import config_hash
from .parquet_io import write_parquet_atomic
from .scene import build_scene
from .sheet import Sheet
from .simulate import Result, simulate

SUMMARY_COLUMNS = [
    "velocity_m_s", "realisation", "seed", "peak_force_N", "time_of_peak_s", "n_broken",
    "n_nodes", "n_elements", "n_steps", "runtime_s", "integrator", "dt_s", "spacing_m",
    "status", "reason", "alpha", "dt_factor", "time_per_step_s", "setup_s", "end_time_s",
    "max_penetration_m", "final_force_normal_N", "energy_residual_J", "energy_residual_rel",
    "solver_iterations_per_step", "lip_list_builds", "config_hash", "icelattice_version",
]


def write_text_atomic(text: str, path: str | os.PathLike) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def summary_row(result: Result | None, *, velocity_m_s, realisation, seed, config,
                sheet: Sheet, status="ok", reason="") -> dict:
    """The one-row summary of a realisation (also for one that failed before running)."""
    row = {c: np.nan for c in SUMMARY_COLUMNS}
    if result is not None:
        row.update({k: v for k, v in result.summary.items() if k in row})
    row.update(velocity_m_s=float(velocity_m_s), realisation=int(realisation), seed=int(seed),
               n_nodes=sheet.n_nodes if sheet is not None else np.nan,
               n_elements=sheet.n_elements if sheet is not None else np.nan,
               integrator=config["solver"]["integrator"],
               spacing_m=config["sheet"]["spacing_m"] if sheet is None else sheet.spacing_m,
               status=status if result is None else result.status,
               reason=reason if result is None else result.error,
               config_hash=config_hash(config), icelattice_version=__version__)
    if result is None or row["status"] != "ok":
        for k in ("peak_force_N", "time_of_peak_s"):
            row[k] = row[k] if result is not None else np.nan
    return row


def summary_frame(rows: list[dict]) -> pd.DataFrame:
    df = pd.DataFrame(rows, columns=SUMMARY_COLUMNS)
    for col in ("realisation", "seed"):
        df[col] = df[col].astype(np.int64)
    for col in ("integrator", "status", "reason", "config_hash", "icelattice_version"):
        df[col] = df[col].astype(str)
    return df


def run_realisation(config: dict, sheet: Sheet, velocity_m_s: float, out_dir, *,
                    realisation: int = 0, seed: int = 0, progress: bool = False,
                    raise_errors: bool = False) -> dict:
    """Simulate ``sheet`` pushed at ``velocity_m_s`` and write the run folder.

    Returns the summary row (dict). Errors during the simulation are recorded
    (status ``diverged`` or ``failed`` with the reason) unless ``raise_errors``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    meta = {"config_hash": config_hash(config), "seed": int(seed), "realisation": int(realisation),
            "velocity_m_s": float(velocity_m_s), "config": config}
    result = None
    status, reason = "ok", ""
    try:
        scene = build_scene(config, sheet, velocity_m_s)
        result = simulate(scene, progress=progress, raise_on_divergence=raise_errors)
    except Exception as exc:
        if raise_errors:
            raise
        status, reason = "failed", f"{type(exc).__name__}: {exc}"
        log = [f"FAILED before or during the run: {reason}", traceback.format_exc()]
    row = summary_row(result, velocity_m_s=velocity_m_s, realisation=realisation, seed=seed,
                      config=config, sheet=sheet, status=status, reason=reason)
    if result is not None:
        for name, df in (("history", result.history), ("breaks", result.breaks),
                         ("snapshots", result.snapshots)):
            write_parquet_atomic(df, out / f"{name}.parquet", meta)
        log = result.log
    header = [f"# icelattice {__version__}  config {meta['config_hash']}  seed {seed}  "
              f"realisation {realisation}  v {velocity_m_s:g} m/s  "
              f"written {time.strftime('%Y-%m-%dT%H:%M:%S')}",
              "# config: " + json.dumps(config, sort_keys=True)]
    write_text_atomic("\n".join(header + log) + "\n", out / "run.log")
    # the summary last: its presence marks the run folder complete
    write_parquet_atomic(summary_frame([row]), out / "summary.parquet", meta)
    return row
