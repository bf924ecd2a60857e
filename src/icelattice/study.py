"""The Monte-Carlo velocity study: seeds, batches, aggregation, statistics.

A study runs ``study.realisations`` random sheets at each of the
``study.velocities_m_s``. Realisation ``r`` at velocity index ``v`` is sampled
with ``numpy.random.default_rng(realisation_seed(study.seed, v, r))``, so its
numbers do not depend on how the realisations are grouped into batches or
scheduled. The workflow runs them in batches (:func:`batches`), each batch
writing a ``summary.parquet`` with one row per realisation; :func:`aggregate`
joins those, :func:`statistics` and :func:`history_bands` reduce them per
velocity, :func:`convergence` shows how the mean settles with the number of
realisations.

The folder layout of a study's results is defined here too (:func:`batch_id`,
:func:`run_dir_name`, :func:`sheet_file_name`) so that the workflow and the
plotting command agree on it.
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from icelattice.parquet_io import read_parquet_checked

#: Columns every batch (and the study) summary must carry for the study's reductions.
SUMMARY_REQUIRED = ("velocity_m_s", "realisation", "seed", "peak_force_N", "time_of_peak_s", "status")
#: Columns a run's force history must carry for the history bands.
HISTORY_REQUIRED = ("time_s", "force_normal_N")
#: The quantities reduced per velocity by :func:`statistics`: summary column -> (name stem, unit).
STAT_QUANTITIES = {"peak_force_N": ("peak_force", "N"), "time_of_peak_s": ("time_of_peak", "s")}

#: The paper's Table 2 (Dorival, Metrikine & Simone 2008; one realisation per velocity).
PAPER_TABLE2 = pd.DataFrame({
    "velocity_m_s": [0.1, 0.2, 0.3, 0.4, 0.5],
    "peak_force_N": [1.898e6, 3.122e6, 2.678e6, 2.914e6, 2.670e6],
    "time_of_peak_s": [3.43, 3.38, 1.81, 1.76, 1.71],
})


#: The study plots, by name -> file name inside the plots folder (see :mod:`icelattice.study_plots`).
PLOT_FILES = {
    "peak_force": "peak_force.png",
    "time_of_peak": "time_of_peak.png",
    "force_histories": "force_histories.png",
    "convergence": "convergence.png",
    "crack_patterns": "crack_patterns.png",
}
#: The plots drawn from the study tables (``study-plots --plots``): all but the gallery,
#: which is drawn from the runs of realisation 0 (``icelattice crack-gallery``).
DISTRIBUTION_PLOTS = ("peak_force", "time_of_peak", "force_histories", "convergence")
#: The study tables written by ``icelattice aggregate`` into its output folder.
STUDY_TABLES = {"summary": "summary.parquet", "statistics": "statistics.parquet",
                "history_bands": "history_bands.parquet"}


# --------------------------------------------------------------------------- seeds, batches, layout

def realisation_seed(study_seed: int, velocity_index: int, realisation_index: int) -> int:
    """The sheet seed of one realisation: a non-negative int63 from ``numpy.random.SeedSequence``.

    Keyed by (study seed, velocity index, realisation index) only, so the same
    config gives the same sheets whatever the batching or the scheduling. Use
    it as ``numpy.random.default_rng(seed)``.
    """
    for name, value in (("study_seed", study_seed), ("velocity_index", velocity_index),
                        ("realisation_index", realisation_index)):
        if int(value) != value or value < 0:
            raise ValueError(f"{name} must be a non-negative integer, got {value!r}")
    ss = np.random.SeedSequence([int(study_seed), int(velocity_index), int(realisation_index)])
    return int(ss.generate_state(1, np.uint64)[0] >> np.uint64(1))


def batches(n_realisations: int, batch_size: int) -> list[tuple[int, int]]:
    """Split realisations ``0 .. n_realisations-1`` into ``(first, count)`` batches of ``batch_size``.

    The last batch holds the remainder; together the batches cover every
    realisation exactly once, in order.
    """
    if int(n_realisations) != n_realisations or n_realisations < 0:
        raise ValueError(f"n_realisations must be a non-negative integer, got {n_realisations!r}")
    if int(batch_size) != batch_size or batch_size < 1:
        raise ValueError(f"batch_size must be a positive integer, got {batch_size!r}")
    n, b = int(n_realisations), int(batch_size)
    return [(first, min(b, n - first)) for first in range(0, n, b)]


def batch_id(velocity_index: int, batch_index: int) -> str:
    """The name of one (velocity, batch) job and of its folders: ``v{vi}_b{b}``."""
    return f"v{int(velocity_index)}_b{int(batch_index)}"


def run_dir_name(realisation_index: int) -> str:
    """The folder of one realisation inside a batch's run folder: ``r{ri:05d}``."""
    return f"r{int(realisation_index):05d}"


def sheet_file_name(realisation_index: int) -> str:
    """The sheet file of one realisation inside a batch's sheet folder: ``r{ri:05d}.parquet``."""
    return f"r{int(realisation_index):05d}.parquet"


def batch_of(realisation_index: int, batch_size: int) -> int:
    """The index of the batch that holds ``realisation_index``."""
    return int(realisation_index) // int(batch_size)


# --------------------------------------------------------------------------- aggregation

def aggregate(batch_summary_paths: Iterable[str | os.PathLike], *,
              expected_realisations: int | None = None,
              velocities_m_s: Sequence[float] | None = None) -> pd.DataFrame:
    """Concatenate batch summaries into the study summary: one row per realisation.

    Rows are sorted by ``velocity_m_s`` then ``realisation``; a column
    ``run_dir`` (the realisation's folder, next to the batch summary it came
    from) is added when the batch summary has none. Raises ``ValueError`` if a
    (velocity, realisation) pair appears twice, if realisation numbers per
    velocity are not ``0 .. n-1`` without gaps (or, when given, not exactly
    ``expected_realisations`` of them), or if the velocities differ from
    ``velocities_m_s`` when given.
    """
    frames = []
    for p in batch_summary_paths:
        p = Path(p)
        df = read_parquet_checked(p, SUMMARY_REQUIRED)
        if "run_dir" not in df.columns:
            df["run_dir"] = [str(p.parent / run_dir_name(r)) for r in df["realisation"]]
        frames.append(df)
    if not frames:
        raise ValueError("no batch summaries to aggregate")
    frames = [f for f in frames if len(f)] or frames[:1]
    summary = pd.concat(frames, ignore_index=True)
    summary["realisation"] = summary["realisation"].astype("int64")
    summary = summary.sort_values(["velocity_m_s", "realisation"], kind="stable").reset_index(drop=True)
    check_summary(summary, expected_realisations=expected_realisations, velocities_m_s=velocities_m_s)
    return summary


def check_summary(summary: pd.DataFrame, *, expected_realisations: int | None = None,
                  velocities_m_s: Sequence[float] | None = None) -> None:
    """Raise ``ValueError`` on duplicate or missing realisations (see :func:`aggregate`)."""
    dup = summary.duplicated(["velocity_m_s", "realisation"], keep=False)
    if dup.any():
        pairs = summary.loc[dup, ["velocity_m_s", "realisation"]].drop_duplicates()
        listed = ", ".join(f"(v={v:g} m/s, realisation {r})" for v, r in pairs.itertuples(index=False))
        raise ValueError(f"duplicate realisations in the batch summaries: {listed}")
    if velocities_m_s is not None:
        have = np.sort(summary["velocity_m_s"].unique())
        want = np.sort(np.asarray(velocities_m_s, dtype=float))
        if have.shape != want.shape or not np.allclose(have, want, rtol=1e-12, atol=0):
            raise ValueError(f"the batch summaries hold velocities {have.tolist()} m/s, "
                             f"the config asks for {want.tolist()} m/s")
    for v, grp in summary.groupby("velocity_m_s", sort=True):
        got = set(grp["realisation"].tolist())
        n = expected_realisations if expected_realisations is not None else (max(got) + 1 if got else 0)
        missing = sorted(set(range(n)) - got)
        extra = sorted(got - set(range(n)))
        if missing or extra:
            parts = []
            if missing:
                parts.append(f"missing realisation(s) {_ranges(missing)}")
            if extra:
                parts.append(f"unexpected realisation(s) {_ranges(extra)}")
            raise ValueError(f"velocity {v:g} m/s: " + "; ".join(parts) + f" (expected 0..{n - 1})")


def _ranges(values: list[int]) -> str:
    out, start, prev = [], None, None
    for v in values:
        if start is None:
            start = prev = v
        elif v == prev + 1:
            prev = v
        else:
            out.append(f"{start}" if start == prev else f"{start}-{prev}")
            start = prev = v
    if start is not None:
        out.append(f"{start}" if start == prev else f"{start}-{prev}")
    return ", ".join(out)


# --------------------------------------------------------------------------- statistics

def mean_ci95(values) -> tuple[float, float, float]:
    """Mean of ``values`` and the two-sided 95 % confidence interval of the mean.

    ``mean -/+ t_{0.975, n-1} * s / sqrt(n)`` with ``s`` the sample standard
    deviation (ddof=1) and ``t`` Student's t quantile (``scipy.special.stdtrit``,
    which ``scipy.stats.t.ppf`` calls, bit for bit; scipy.stats would cost each
    aggregate job ~0.8 s of import); the interval is NaN for fewer than two values.
    """
    x = np.asarray(values, dtype=float)
    n = x.size
    if n == 0:
        return math.nan, math.nan, math.nan
    mean = float(x.mean())
    if n < 2:
        return mean, math.nan, math.nan
    from scipy.special import stdtrit

    half = float(stdtrit(n - 1, 0.975) * x.std(ddof=1) / math.sqrt(n))
    return mean, mean - half, mean + half


def statistics(summary: pd.DataFrame) -> pd.DataFrame:
    """Per-velocity statistics of the study summary.

    One row per velocity with ``n_total``, ``n_ok``, ``n_failed`` (rows whose
    ``status`` is not ``"ok"``; they are counted, never averaged) and, for
    ``peak_force_N`` and ``time_of_peak_s`` over the ``ok`` rows only:
    ``<q>_mean_<unit>``, ``_std_`` (ddof=1), ``_median_``, ``_p05_``,
    ``_p95_`` (linear-interpolation percentiles), ``_ci95_low_`` and
    ``_ci95_high_`` (95 % confidence interval of the mean, Student's t),
    e.g. ``peak_force_mean_N``, ``time_of_peak_ci95_high_s``. Statistics of
    an empty set are NaN; std and CI need two ok rows.
    """
    rows = []
    for v, grp in summary.groupby("velocity_m_s", sort=True):
        ok = grp[grp["status"] == "ok"]
        row = {"velocity_m_s": float(v), "n_total": int(len(grp)), "n_ok": int(len(ok)),
               "n_failed": int(len(grp) - len(ok))}
        for col, (stem, unit) in STAT_QUANTITIES.items():
            x = ok[col].to_numpy(dtype=float)
            x = x[np.isfinite(x)]
            mean, lo, hi = mean_ci95(x)
            have = x.size > 0
            row[f"{stem}_mean_{unit}"] = mean
            row[f"{stem}_std_{unit}"] = float(x.std(ddof=1)) if x.size > 1 else math.nan
            row[f"{stem}_median_{unit}"] = float(np.median(x)) if have else math.nan
            row[f"{stem}_p05_{unit}"] = float(np.percentile(x, 5)) if have else math.nan
            row[f"{stem}_p95_{unit}"] = float(np.percentile(x, 95)) if have else math.nan
            row[f"{stem}_ci95_low_{unit}"] = lo
            row[f"{stem}_ci95_high_{unit}"] = hi
        rows.append(row)
    out = pd.DataFrame(rows)
    if out.empty:
        out = pd.DataFrame(columns=["velocity_m_s", "n_total", "n_ok", "n_failed"])
    for c in ("n_total", "n_ok", "n_failed"):
        out[c] = out[c].astype("int64")
    return out


def convergence(summary: pd.DataFrame, column: str = "peak_force_N") -> pd.DataFrame:
    """Running mean of ``column`` and its 95 % CI as ok realisations are added in index order.

    Columns: ``velocity_m_s``, ``n_realisations`` (1..n_ok), ``mean``,
    ``ci95_low``, ``ci95_high`` (in the unit of ``column``).
    """
    rows = []
    for v, grp in summary.groupby("velocity_m_s", sort=True):
        ok = grp[(grp["status"] == "ok") & np.isfinite(grp[column].astype(float))]
        x = ok.sort_values("realisation")[column].to_numpy(dtype=float)
        for n in range(1, x.size + 1):
            mean, lo, hi = mean_ci95(x[:n])
            rows.append({"velocity_m_s": float(v), "n_realisations": n, "mean": mean,
                         "ci95_low": lo, "ci95_high": hi})
    return pd.DataFrame(rows, columns=["velocity_m_s", "n_realisations", "mean", "ci95_low", "ci95_high"])


def history_paths(summary: pd.DataFrame, *, ok_only: bool = True) -> dict[float, list[Path]]:
    """``{velocity: [history.parquet, ...]}`` of the summary's realisations (ok ones by default)."""
    rows = summary[summary["status"] == "ok"] if ok_only else summary
    out: dict[float, list[Path]] = {float(v): [] for v in sorted(summary["velocity_m_s"].unique())}
    for v, d in zip(rows["velocity_m_s"], rows["run_dir"]):
        out[float(v)].append(Path(d) / "history.parquet")
    return out


HISTORY_BAND_COLUMNS = ["velocity_m_s", "time_s", "force_normal_median_N", "force_normal_p05_N",
                        "force_normal_p95_N", "n_runs"]


def history_bands(history_paths_by_velocity: Mapping[float, Sequence[str | os.PathLike]],
                  grid_s) -> pd.DataFrame:
    """Median and 5-95 % band of the force histories per velocity, on a common time grid.

    ``grid_s`` is either the grid spacing in s (the grid is then ``0, grid_s,
    2 grid_s, ...`` up to the latest end of that velocity's runs) or an explicit
    array of times. Each run's ``force_normal_N`` is linearly interpolated onto
    the grid inside its own time span and left out outside it (no
    extrapolation); ``n_runs`` counts the runs that cover a grid time. Rows
    where no run covers the time are dropped. Columns:
    ``velocity_m_s, time_s, force_normal_median_N, force_normal_p05_N,
    force_normal_p95_N, n_runs``.
    """
    frames = []
    for v in sorted(history_paths_by_velocity):
        runs = []
        for p in history_paths_by_velocity[v]:
            h = read_parquet_checked(p, HISTORY_REQUIRED)
            t = h["time_s"].to_numpy(dtype=float)
            f = h["force_normal_N"].to_numpy(dtype=float)
            keep = np.isfinite(t) & np.isfinite(f)
            t, f = t[keep], f[keep]
            if t.size == 0:
                continue
            order = np.argsort(t, kind="stable")
            runs.append((t[order], f[order]))
        if not runs:
            continue
        if np.ndim(grid_s) == 0:
            dt = float(grid_s)
            if not dt > 0:
                raise ValueError(f"history grid spacing must be positive, got {grid_s!r}")
            t_end = max(t[-1] for t, _ in runs)
            grid = np.arange(0.0, t_end + 0.5 * dt, dt)
            grid = grid[grid <= t_end + 1e-9 * max(1.0, t_end)]
        else:
            grid = np.asarray(grid_s, dtype=float)
        vals = np.full((len(runs), grid.size), np.nan)
        for k, (t, f) in enumerate(runs):
            inside = (grid >= t[0]) & (grid <= t[-1])
            vals[k, inside] = np.interp(grid[inside], t, f)
        n = np.isfinite(vals).sum(axis=0)
        cover = n > 0
        sub = vals[:, cover]
        frames.append(pd.DataFrame({
            "velocity_m_s": float(v),
            "time_s": grid[cover],
            "force_normal_median_N": np.nanmedian(sub, axis=0),
            "force_normal_p05_N": np.nanpercentile(sub, 5, axis=0),
            "force_normal_p95_N": np.nanpercentile(sub, 95, axis=0),
            "n_runs": n[cover].astype("int64"),
        }))
    if not frames:
        return pd.DataFrame({c: pd.Series(dtype="int64" if c == "n_runs" else "float64")
                             for c in HISTORY_BAND_COLUMNS})
    return pd.concat(frames, ignore_index=True)


# --------------------------------------------------------------------------- adaptive precision

#: ``stop_reason`` of a velocity of an adaptive study (``study.target_ci_halfwidth_N`` set).
STOP_TARGET = "target_reached"
STOP_MAX = "max_realisations"
STOP_NOT_YET = "not_stopped"
#: The columns :func:`precision_statistics` adds to the statistics of an adaptive study.
PRECISION_COLUMNS = ("ci_halfwidth_peak_force_N", "target_ci_halfwidth_N", "max_realisations",
                     "n_batches", "stop_reason")


def study_batches(n_first: int, batch_size: int, n_max: int | None = None) -> list[tuple[int, int]]:
    """``(first, count)`` of every batch a velocity may run, in order.

    The first wave is :func:`batches` ``(n_first, batch_size)`` (today's study);
    with ``n_max`` (adaptive precision) further batches of ``batch_size``
    realisations follow, from ``n_first`` on, the last one cut so that no
    velocity gets more than ``n_max`` realisations. Realisation ``r`` keeps its
    seed :func:`realisation_seed` whichever batch runs it.
    """
    out = batches(n_first, batch_size)
    if n_max is not None:
        if int(n_max) != n_max or n_max < n_first:
            raise ValueError(f"n_max must be an integer >= n_first = {n_first}, got {n_max!r}")
        out += [(first, min(int(batch_size), int(n_max) - first))
                for first in range(int(n_first), int(n_max), int(batch_size))]
    return out


def ci_halfwidth(values) -> float:
    """Half-width of the two-sided 95 % confidence interval of the mean (NaN below two values)."""
    mean, lo, hi = mean_ci95(values)
    return 0.5 * (hi - lo) if math.isfinite(lo) else math.nan


def precision_state(peak_forces_ok, n_total: int, target_N: float, n_max: int) -> dict:
    """Where one velocity of an adaptive study stands after ``n_total`` realisations.

    ``peak_forces_ok`` are the peak forces (N) of its successful realisations;
    failed ones count towards ``n_max``, not towards the interval. Returns
    ``ci_halfwidth_peak_force_N`` and ``stop_reason``: :data:`STOP_TARGET` when
    the half-width is below ``target_N``, else :data:`STOP_MAX` once ``n_total
    >= n_max``, else :data:`STOP_NOT_YET` (the study adds a batch).
    """
    x = np.asarray(peak_forces_ok, dtype=float)
    half = ci_halfwidth(x[np.isfinite(x)])
    if math.isfinite(half) and half < float(target_N):
        reason = STOP_TARGET
    elif int(n_total) >= int(n_max):
        reason = STOP_MAX
    else:
        reason = STOP_NOT_YET
    return {"ci_halfwidth_peak_force_N": half, "stop_reason": reason}


def _peaks_ok(grp: pd.DataFrame) -> np.ndarray:
    ok = grp[grp["status"] == "ok"]
    return ok["peak_force_N"].to_numpy(dtype=float)


def precision_statistics(stats: pd.DataFrame, summary: pd.DataFrame, *, target_N: float,
                         n_max: int, batch_size: int, n_first: int) -> pd.DataFrame:
    """``stats`` (:func:`statistics`) with the precision an adaptive study reached, per velocity.

    Adds ``ci_halfwidth_peak_force_N`` (N), ``target_ci_halfwidth_N`` (N),
    ``max_realisations``, ``n_batches`` (batches run, first wave included) and
    ``stop_reason`` (see :func:`precision_state`).
    """
    plan = study_batches(n_first, batch_size, n_max)
    ends = np.cumsum([c for _, c in plan])
    out = stats.copy()
    rows = []
    for v in out["velocity_m_s"]:
        grp = summary[np.isclose(summary["velocity_m_s"], v, rtol=1e-12, atol=0)]
        st = precision_state(_peaks_ok(grp), len(grp), target_N, n_max)
        rows.append((st["ci_halfwidth_peak_force_N"], float(target_N), int(n_max),
                     int(np.searchsorted(ends, len(grp)) + 1), st["stop_reason"]))
    for k, col in enumerate(PRECISION_COLUMNS):
        out[col] = [r[k] for r in rows]
    out["max_realisations"] = out["max_realisations"].astype("int64")
    out["n_batches"] = out["n_batches"].astype("int64")
    out["stop_reason"] = out["stop_reason"].astype(str)
    return out


def precision_decision(batch_summary_paths: Iterable[str | os.PathLike], *, velocity_index: int,
                       batch_index: int, target_N: float, n_max: int) -> dict:
    """After batch ``batch_index`` of a velocity: run another batch, or stop, and why.

    Reads the velocity's batch summaries 0..``batch_index`` and returns
    ``{"velocity_index", "batch_index", "n_total", "n_ok",
    "ci_halfwidth_peak_force_N", "target_ci_halfwidth_N", "max_realisations",
    "stop_reason", "continue"}`` (``continue`` is True while the stop reason is
    :data:`STOP_NOT_YET`). The workflow's ``precision`` checkpoint writes it as JSON.
    """
    frames = [read_parquet_checked(p, SUMMARY_REQUIRED) for p in batch_summary_paths]
    summary = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=SUMMARY_REQUIRED)
    st = precision_state(_peaks_ok(summary), len(summary), target_N, n_max)
    half = st["ci_halfwidth_peak_force_N"]
    return {"velocity_index": int(velocity_index), "batch_index": int(batch_index),
            "n_total": int(len(summary)), "n_ok": int((summary["status"] == "ok").sum()),
            "ci_halfwidth_peak_force_N": half if math.isfinite(half) else None,
            "target_ci_halfwidth_N": float(target_N), "max_realisations": int(n_max),
            "stop_reason": st["stop_reason"], "continue": st["stop_reason"] == STOP_NOT_YET}
