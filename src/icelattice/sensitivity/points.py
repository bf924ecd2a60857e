"""Design points: their table, their runs (several common sheets per point), their outputs.

A *design* is a table with one row per design point: ``point`` (0, 1, ...), one column per
explored parameter named by its config key (the value the point runs with) and one column
``salib:<key>`` with SALib's coordinate (what the analysis reads back). :func:`run_points` runs
points with ``sheets`` sheets at every study velocity; sheet ``r`` at velocity index ``vi`` has
the seed :func:`icelattice.study.realisation_seed` ``(study.seed, vi, r)`` at *every* point
(common random numbers: two points differ by their parameters, not by their luck). Each run
writes its folder as the study does (:func:`icelattice.run.run_realisation`), and a finished
folder of the same config, seed and code is reused when a job is run again.

:func:`point_outputs` reduces the runs of each point with :func:`icelattice.study.statistics`
(the study's own reduction) into the outputs the sensitivity and calibration analyse, named
after the statistics columns they come from (``peak_force_median_N``, ``peak_force_std_N``,
``time_of_peak_median_s``, ``time_of_peak_std_s`` per velocity) plus the velocity trend
(``peak_force_median_ratio``: median at ``trend_velocities[0]`` over the median at
``trend_velocities[1]``, and ``velocity_of_max_peak_force_m_s``: the velocity of the largest
median peak force), with ``velocity_m_s`` null for the trend outputs.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from ..config import config_hash
from ..study import realisation_seed, statistics
from .parameters import Parameter, point_config, point_values

#: Per-velocity outputs: name -> statistics column it is (the same name).
VELOCITY_OUTPUTS = ("peak_force_median_N", "peak_force_std_N", "time_of_peak_median_s",
                    "time_of_peak_std_s")
#: Trend outputs (velocity_m_s null).
TREND_OUTPUTS = ("peak_force_median_ratio", "velocity_of_max_peak_force_m_s")
OUTPUT_COLUMNS = ["point", "output", "velocity_m_s", "value", "n_ok", "n_runs"]


def salib_column(key: str) -> str:
    return f"salib:{key}"


def design_table(parameters: Sequence[Parameter], X: np.ndarray, *, first_point: int = 0) -> pd.DataFrame:
    """The design table of a SALib sample ``X`` (rows = points)."""
    X = np.atleast_2d(np.asarray(X, dtype=float)).reshape(-1, len(parameters))
    values = point_values(parameters, X)
    df = pd.DataFrame({"point": np.arange(first_point, first_point + len(X), dtype=np.int64)})
    for j, p in enumerate(parameters):
        df[p.key] = [row[j] for row in values]
        df[salib_column(p.key)] = X[:, j]
    return df


def design_values(design: pd.DataFrame, parameters: Sequence[Parameter], point: int) -> list:
    row = design.loc[design["point"] == point]
    if len(row) != 1:
        raise ValueError(f"design point {point} is not in the design (points "
                         f"{int(design['point'].min())}..{int(design['point'].max())})")
    vals = []
    for p in parameters:
        v = row[p.key].iloc[0]
        vals.append(v.item() if hasattr(v, "item") else v)
    return vals


def run_dir_of(out_dir, point: int, velocity_index: int, realisation: int) -> Path:
    return Path(out_dir) / f"p{int(point):04d}" / f"v{int(velocity_index)}" / f"r{int(realisation):05d}"


def run_points(design: pd.DataFrame, parameters: Sequence[Parameter], base: Mapping,
               points: Sequence[int], *, sheets: int, out_dir, log=None) -> pd.DataFrame:
    """Run design ``points``: ``sheets`` common sheets at every velocity of ``base``'s study.

    Returns one row per run: the run summary's columns (:data:`icelattice.run.SUMMARY_COLUMNS`)
    plus ``point``, ``run_dir`` and the parameter values. A run that diverges or fails is a row
    with its status and reason; a point whose config cannot be built fails all its runs.
    """
    # here, not at the top: the Snakefile imports this module, and the solver (numba,
    # scipy.signal) would cost its serial start-up ~1.4 s
    from ..run import reusable_summary, run_realisation, summary_row

    from ..sampling import sample_sheet

    rows = []
    for point in points:
        values = design_values(design, parameters, point)
        cfg = point_config(base, parameters, values)
        h = config_hash(cfg)
        for vi, v in enumerate(cfg["study"]["velocities_m_s"]):
            for ri in range(int(sheets)):
                seed = realisation_seed(cfg["study"]["seed"], vi, ri)
                rd = run_dir_of(out_dir, point, vi, ri)
                row = reusable_summary(rd, config_hash_=h, seed=seed)
                if row is None:
                    try:
                        sheet = sample_sheet(cfg, seed)
                    except Exception as exc:  # a parameter set the sampler refuses: recorded
                        row = summary_row(None, velocity_m_s=v, realisation=ri, seed=seed, config=cfg,
                                          sheet=None, status="failed",
                                          reason=f"sampling: {type(exc).__name__}: {exc}")
                    else:
                        row = run_realisation(cfg, sheet, v, rd, realisation=ri, seed=seed)
                row = dict(row, point=int(point), run_dir=str(rd))
                row.update({p.key: val for p, val in zip(parameters, values)})
                rows.append(row)
                if log is not None:
                    print(f"point {point} v={v:g} sheet {ri}: {row['status']}, peak "
                          f"{row['peak_force_N'] / 1e6:.4f} MN at {row['time_of_peak_s']:.3f} s "
                          f"({row['runtime_s']:.2f} s)", file=log, flush=True)
    df = pd.DataFrame(rows)
    for col in ("realisation", "seed", "point"):
        if col in df:
            df[col] = df[col].astype(np.int64)
    for col in ("integrator", "status", "reason", "config_hash", "icelattice_version"):
        if col in df:
            df[col] = df[col].astype(str)
    return df


def point_outputs(runs: pd.DataFrame, velocities_m_s: Sequence[float],
                  trend_velocities_m_s: Sequence[float] = (0.2, 0.1)) -> pd.DataFrame:
    """Outputs of every point of ``runs`` (long table, :data:`OUTPUT_COLUMNS`).

    Per velocity the statistics of the point's ``ok`` runs (:func:`icelattice.study.statistics`);
    a velocity without an ``ok`` run gives NaN, and so do the trend outputs that need it.
    ``n_ok``/``n_runs`` count the runs behind each value (for the trend: over all velocities).
    """
    vels = [float(v) for v in velocities_m_s]
    va, vb = (float(v) for v in trend_velocities_m_s)
    rows = []
    for point, grp in runs.groupby("point", sort=True):
        stats = statistics(grp).set_index("velocity_m_s")
        med = {}
        for v in vels:
            have = [s for s in stats.index if math.isclose(s, v, rel_tol=1e-9)]
            st = stats.loc[have[0]] if have else None
            n_ok = int(st["n_ok"]) if st is not None else 0
            n_runs = int(st["n_total"]) if st is not None else 0
            for out in VELOCITY_OUTPUTS:
                val = float(st[out]) if st is not None and out in st and n_ok else math.nan
                rows.append((int(point), out, v, val, n_ok, n_runs))
            med[v] = float(st["peak_force_median_N"]) if st is not None and n_ok else math.nan
        n_ok = int((grp["status"] == "ok").sum())
        a = next((m for v, m in med.items() if math.isclose(v, va, rel_tol=1e-9)), math.nan)
        b = next((m for v, m in med.items() if math.isclose(v, vb, rel_tol=1e-9)), math.nan)
        rows.append((int(point), "peak_force_median_ratio", math.nan, a / b if b else math.nan,
                     n_ok, len(grp)))
        m = np.array([med[v] for v in vels])
        vmax = vels[int(np.argmax(m))] if np.all(np.isfinite(m)) else math.nan
        rows.append((int(point), "velocity_of_max_peak_force_m_s", math.nan, vmax, n_ok, len(grp)))
    out = pd.DataFrame(rows, columns=OUTPUT_COLUMNS)
    out["point"] = out["point"].astype(np.int64)
    return out


def check_trend_velocities(trend: Sequence[float], velocities: Sequence[float], *, where: str) -> None:
    """The two trend velocities must be study velocities (one-line ConfigError otherwise)."""
    from ..config import ConfigError

    for t in trend:
        if not any(math.isclose(float(t), float(v), rel_tol=1e-9) for v in velocities):
            raise ConfigError(f"config key '{where}' = {list(trend)!r}: {t:g} m/s is not one of "
                              f"study.velocities_m_s = {list(velocities)!r}")
