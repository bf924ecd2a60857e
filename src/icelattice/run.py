"""One realisation end to end: sheet -> scene -> simulate -> files.

:func:`run_realisation` writes into its output folder, each file atomically:

- ``history.parquet``: one row per recorded step (:data:`~icelattice.simulate.HISTORY_COLUMNS`);
- ``summary.parquet``: one row (velocity, realisation, seed, peak force, ...,
  status, reason);
- ``breaks.parquet``: time, step, element, nodes and position of each break;
- ``snapshots.parquet``: node positions at a few times and at the peak;
- ``run.log``: what the run did (LAMMPS-style thermo table).

Every Parquet file carries the package version, a fingerprint of the package's
source code, the config hash and the seed in its metadata. A realisation that
diverges or fails is written with its status and reason; it never raises out of
:func:`run_realisation` unless asked to.

:func:`reusable_summary` tells whether a run folder holds a finished
realisation of the same config, seed and code (a batch resumed after a kill
reuses it instead of running it again).

Testing hook: the environment variable ``ICELATTICE_FAULT_INJECTION``
(:data:`FAULT_INJECTION_ENV`) makes chosen realisations of ``icelattice
run-batch`` diverge or fail on purpose, to test the failure handling of a
study; see :func:`injected_fault`. Never set it for real studies.
"""
from __future__ import annotations

import dataclasses
import json
import os
import re
import time
import traceback
from pathlib import Path

import numpy as np
import pandas as pd

from . import __version__
from .config import config_hash
from .parquet_io import (read_parquet_checked, read_parquet_metadata, write_parquet_atomic,
                         write_text_atomic)
from .preflight import Estimate, preflight
from .provenance import code_fingerprint
from .scene import build_scene
from .sheet import Sheet
from .simulate import Result, simulate

SUMMARY_COLUMNS = [
    "velocity_m_s", "realisation", "seed", "peak_force_N", "time_of_peak_s", "n_broken",
    "n_nodes", "n_elements", "n_steps", "runtime_s", "integrator", "dt_s", "spacing_m",
    "status", "reason", "alpha", "dt_factor", "time_per_step_s", "setup_s", "end_time_s",
    "max_penetration_m", "final_force_normal_N", "energy_residual_J", "energy_residual_rel",
    "solver_iterations_per_step", "lip_list_builds",
    "structure_displacement_max_m", "structure_velocity_max_m_s", "force_frequency_Hz",
    "structure_frequency_Hz", "structure_velocity_ratio", "config_hash", "icelattice_version",
]


#: Environment variable of the fault-injection testing hook (see :func:`injected_fault`).
FAULT_INJECTION_ENV = "ICELATTICE_FAULT_INJECTION"
#: Statuses a resumed batch may reuse: outcomes that the same config, seed and code reproduce.
REUSABLE_STATUSES = ("ok", "diverged")
#: The files a finished run folder holds (summary.parquet last).
RUN_FILES = ("history.parquet", "breaks.parquet", "snapshots.parquet", "run.log", "summary.parquet")


def injected_fault(velocity_index: int, realisation: int) -> str | None:
    """Testing hook: the fault ``ICELATTICE_FAULT_INJECTION`` asks for at this realisation, if any.

    The variable holds comma-separated ``KIND:VI:RI`` entries (``*`` matches any
    index), KIND ``diverge`` (every dashpot of the sheet is reversed and made
    20x stronger: negative damping pumps energy in, the run really blows up and
    the solver's divergence checks stop it) or ``fail`` (an exception before
    the time loop). Example:
    ``ICELATTICE_FAULT_INJECTION=diverge:0:1`` makes realisation 1 of velocity
    index 0 diverge. A run hit by it says so in its reason and metadata and is
    never reused by a resumed batch.
    """
    text = os.environ.get(FAULT_INJECTION_ENV, "").strip()
    if not text:
        return None
    for entry in text.split(","):
        m = re.fullmatch(r"\s*(diverge|fail):(\d+|\*):(\d+|\*)\s*", entry)
        if m is None:
            raise ValueError(f"{FAULT_INJECTION_ENV} = {text!r}: entry {entry!r} is invalid; allowed "
                             f"comma-separated KIND:VI:RI, KIND diverge or fail, VI/RI integer or *")
        kind, vi, ri = m.groups()
        if vi in ("*", str(int(velocity_index))) and ri in ("*", str(int(realisation))):
            return kind
    return None


def _inject(scene, fault: str):
    if fault == "fail":
        raise RuntimeError(f"injected failure ({FAULT_INJECTION_ENV} testing hook)")
    # negative damping: the lattice gains energy it is not given, a genuine blow-up
    sheet = dataclasses.replace(scene.sheet, c_N_s_m=-20.0 * np.abs(scene.sheet.c_N_s_m))
    return dataclasses.replace(scene, sheet=sheet)


def remove_stale_temp_files(folder: str | os.PathLike) -> list[Path]:
    """Delete the ``.NAME.*.tmp`` files an atomic write killed half-way left in ``folder``."""
    removed = []
    for p in Path(folder).glob(".*.tmp"):
        if p.is_file():
            try:
                p.unlink()
                removed.append(p)
            except FileNotFoundError:
                pass
    return removed


def clear_run_dir(run_dir: str | os.PathLike) -> None:
    """Remove a run folder's files (summary first) and stale temporary files before it is rewritten."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        return
    for name in RUN_FILES[::-1]:
        (run_dir / name).unlink(missing_ok=True)
    remove_stale_temp_files(run_dir)


def reusable_summary(run_dir: str | os.PathLike, *, config_hash_: str, seed: int) -> dict | None:
    """The summary row of a finished realisation in ``run_dir`` that may be reused, else None.

    Reusable: ``summary.parquet`` (written last) and the other Parquet files are
    readable, and it was computed from the same config hash and seed by the
    same package version and code (:func:`code_fingerprint`), with a status in
    :data:`REUSABLE_STATUSES` and no injected fault. Anything else is run again.
    """
    run_dir = Path(run_dir)
    done = run_dir / "summary.parquet"
    if not done.is_file():
        return None
    try:
        meta = read_parquet_metadata(done)
        old = read_parquet_checked(done, SUMMARY_COLUMNS)
        if not (len(old) == 1 and meta.get("config_hash") == config_hash_
                and int(meta.get("seed", -1)) == int(seed) and int(old["seed"].iloc[0]) == int(seed)
                and meta.get("icelattice_version") == __version__
                and meta.get("icelattice_code") == code_fingerprint()
                and not meta.get("fault_injection")
                and old["status"].iloc[0] in REUSABLE_STATUSES):
            return None
        for name in RUN_FILES[:3]:
            read_parquet_metadata(run_dir / name)  # present and not truncated
    except (ValueError, TypeError):
        return None
    return {k: (v.item() if hasattr(v, "item") else v) for k, v in old.iloc[0].to_dict().items()}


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
                    raise_errors: bool = False, fault: str | None = None,
                    estimate: "Estimate | None" = None) -> dict:
    """Simulate ``sheet`` pushed at ``velocity_m_s`` and write the run folder.

    Returns the summary row (dict). Errors during the simulation are recorded
    (status ``diverged`` or ``failed`` with the reason) unless ``raise_errors``.
    ``fault`` (``"diverge"`` or ``"fail"``) is the testing hook of
    :func:`injected_fault`. Before anything is written or allocated the run is
    pre-flighted (:func:`icelattice.preflight.preflight`, or ``estimate`` when
    the caller did it): a run that needs more than ``solver.max_steps`` steps
    or more memory than available raises
    :class:`~icelattice.preflight.PreflightError` and writes nothing; the
    estimate is the first line of ``run.log`` after the header.
    """
    if estimate is None:
        estimate = preflight(config, velocity_m_s, sheet)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    clear_run_dir(out)  # complete again only when its summary is written, at the end
    meta = {"config_hash": config_hash(config), "seed": int(seed), "realisation": int(realisation),
            "velocity_m_s": float(velocity_m_s), "icelattice_code": code_fingerprint(),
            "config": config}
    if fault is not None:
        meta["fault_injection"] = fault
    result = None
    status, reason = "ok", ""
    try:
        scene = build_scene(config, sheet, velocity_m_s)
        if fault is not None:
            scene = _inject(scene, fault)
        result = simulate(scene, progress=progress, raise_on_divergence=raise_errors)
    except Exception as exc:
        if raise_errors:
            raise
        status, reason = "failed", f"{type(exc).__name__}: {exc}"
        log = [f"FAILED before or during the run: {reason}", traceback.format_exc()]
    row = summary_row(result, velocity_m_s=velocity_m_s, realisation=realisation, seed=seed,
                      config=config, sheet=sheet, status=status, reason=reason)
    if fault is not None and FAULT_INJECTION_ENV not in row["reason"]:
        row["reason"] = f"{row['reason']} [fault injected by the {FAULT_INJECTION_ENV} testing hook]"
    if result is not None:
        for name, df in (("history", result.history), ("breaks", result.breaks),
                         ("snapshots", result.snapshots)):
            write_parquet_atomic(df, out / f"{name}.parquet", meta)
        log = result.log
    header = [f"# icelattice {__version__} (code {meta['icelattice_code']})  "
              f"config {meta['config_hash']}  seed {seed}  "
              f"realisation {realisation}  v {velocity_m_s:g} m/s  "
              f"written {time.strftime('%Y-%m-%dT%H:%M:%S')}",
              "# config: " + json.dumps(config, sort_keys=True),
              estimate.line()]
    write_text_atomic("\n".join(header + log) + "\n", out / "run.log")
    # the summary last: its presence marks the run folder complete
    write_parquet_atomic(summary_frame([row]), out / "summary.parquet", meta)
    return row
