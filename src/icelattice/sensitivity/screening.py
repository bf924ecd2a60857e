"""SALib Morris screening and Sobol indices of the design points' outputs.

Morris (stage 1): ``SALib.sample.morris.sample`` gives ``trajectories`` one-at-a-time paths
of ``k + 1`` points each over ``levels`` levels; ``SALib.analyze.morris.analyze`` the mean of
the absolute elementary effects ``mu_star`` (with SALib's bootstrap confidence interval),
``mu`` and ``sigma``. SALib gives no interval for ``sigma``: it is the percentile bootstrap
over trajectories (resampled with replacement, the same resampling SALib uses for ``mu_star``).
Sobol (stage 2, the few parameters that matter): ``SALib.sample.sobol.sample`` (Saltelli's
scheme, first and total order) and ``SALib.analyze.sobol.analyze`` (``S1``, ``ST`` with their
bootstrap intervals). A trajectory (Morris) or a whole Saltelli block (Sobol) with a NaN output
(a point whose runs all diverged at that velocity) cannot enter SALib's estimators: Morris drops
that trajectory for that output (``n_points`` says how many were used), Sobol reports NaN.

:func:`indices_table` writes the contract of ``results/sensitivity/indices.parquet``: one row
per (parameter, output, velocity_m_s, method, index) with ``value``, ``ci_low``, ``ci_high``.
"""
from __future__ import annotations

import math
import warnings
from typing import Sequence

import numpy as np
import pandas as pd

from .parameters import Parameter, salib_problem
from .points import salib_column

INDEX_COLUMNS = ["parameter", "output", "velocity_m_s", "method", "index", "value", "ci_low",
                 "ci_high", "n_points"]


def morris_sample(parameters: Sequence[Parameter], trajectories: int, levels: int, seed: int) -> np.ndarray:
    """SALib Morris sample, shape (trajectories * (k + 1), k)."""
    from SALib.sample import morris

    return morris.sample(salib_problem(parameters), int(trajectories), num_levels=int(levels),
                         seed=int(seed))


def sobol_sample(parameters: Sequence[Parameter], base_samples: int, seed: int) -> np.ndarray:
    """SALib Sobol (Saltelli) sample for S1 and ST, shape (base_samples * (k + 2), k)."""
    from SALib.sample import sobol

    with warnings.catch_warnings():  # base_samples need not be a power of 2 for small designs
        warnings.simplefilter("ignore")
        return sobol.sample(salib_problem(parameters), int(base_samples), calc_second_order=False,
                            seed=int(seed))


def _design_X(design: pd.DataFrame, parameters: Sequence[Parameter]) -> np.ndarray:
    d = design.sort_values("point")
    return d[[salib_column(p.key) for p in parameters]].to_numpy(dtype=float)


def _output_series(outputs: pd.DataFrame, design: pd.DataFrame):
    """(output, velocity or NaN, Y over the design's points in order) for each output."""
    points = design.sort_values("point")["point"].to_numpy()
    for (out, v), grp in outputs.groupby(["output", outputs["velocity_m_s"].fillna(-1.0)], sort=True):
        y = grp.set_index("point")["value"].reindex(points).to_numpy(dtype=float)
        yield out, (math.nan if v == -1.0 else float(v)), y


def morris_indices(design: pd.DataFrame, parameters: Sequence[Parameter], outputs: pd.DataFrame, *,
                   levels: int, resamples: int = 1000, seed: int = 0) -> pd.DataFrame:
    """Morris ``mu_star`` and ``sigma`` (with 95 % intervals) of every output (long table)."""
    from SALib.analyze import morris

    problem = salib_problem(parameters)
    k = len(parameters)
    X = _design_X(design, parameters)
    rows = []
    for out, v, y in _output_series(outputs, design):
        Xt = X.reshape(-1, k + 1, k)
        yt = y.reshape(-1, k + 1)
        keep = np.all(np.isfinite(yt), axis=1)
        n_traj = int(keep.sum())
        if n_traj < 2:
            for p in parameters:
                for idx in ("mu_star", "sigma"):
                    rows.append((p.key, out, v, "morris", idx, math.nan, math.nan, math.nan, n_traj * (k + 1)))
            continue
        Xk, yk = Xt[keep].reshape(-1, k), yt[keep].reshape(-1)
        res = morris.analyze(problem, Xk, yk, num_resamples=int(resamples), conf_level=0.95,
                             num_levels=int(levels), seed=int(seed))
        rng = np.random.default_rng(seed)
        boots = []
        for _ in range(max(int(resamples) // 10, 50)):
            pick = rng.integers(0, n_traj, n_traj)
            r = morris.analyze(problem, Xt[keep][pick].reshape(-1, k), yt[keep][pick].reshape(-1),
                               num_resamples=2, num_levels=int(levels), seed=int(seed))
            boots.append(np.asarray(r["sigma"], dtype=float))
        lo_s, hi_s = np.nanpercentile(np.array(boots), [2.5, 97.5], axis=0)
        for j, p in enumerate(parameters):
            ms, conf = float(res["mu_star"][j]), float(res["mu_star_conf"][j])
            rows.append((p.key, out, v, "morris", "mu_star", ms, max(ms - conf, 0.0), ms + conf,
                         n_traj * (k + 1)))
            rows.append((p.key, out, v, "morris", "sigma", float(res["sigma"][j]), float(lo_s[j]),
                         float(hi_s[j]), n_traj * (k + 1)))
    return pd.DataFrame(rows, columns=INDEX_COLUMNS)


def sobol_indices(design: pd.DataFrame, parameters: Sequence[Parameter], outputs: pd.DataFrame, *,
                  resamples: int = 1000, seed: int = 0) -> pd.DataFrame:
    """Sobol ``S1`` and ``ST`` (with 95 % intervals) of every output (long table)."""
    from SALib.analyze import sobol

    problem = salib_problem(parameters)
    rows = []
    for out, v, y in _output_series(outputs, design):
        ok = bool(np.all(np.isfinite(y))) and float(np.nanstd(y)) > 0
        if ok:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = sobol.analyze(problem, y, calc_second_order=False, num_resamples=int(resamples),
                                    conf_level=0.95, seed=int(seed))
        for j, p in enumerate(parameters):
            for idx in ("S1", "ST"):
                if ok:
                    val, conf = float(res[idx][j]), float(res[f"{idx}_conf"][j])
                    rows.append((p.key, out, v, "sobol", idx, val, val - conf, val + conf, len(y)))
                else:
                    rows.append((p.key, out, v, "sobol", idx, math.nan, math.nan, math.nan,
                                 int(np.isfinite(y).sum())))
    return pd.DataFrame(rows, columns=INDEX_COLUMNS)


def ranking(indices: pd.DataFrame) -> pd.DataFrame:
    """Morris ranking: each parameter's ``mu_star`` normalised by the largest of its output, then
    averaged over the outputs (a parameter that matters for any output ranks high)."""
    m = indices[(indices["method"] == "morris") & (indices["index"] == "mu_star")].copy()
    m["key"] = m["output"] + "@" + m["velocity_m_s"].fillna(-1).astype(str)
    mx = m.groupby("key")["value"].transform("max")
    m["normalised"] = np.where(mx > 0, m["value"] / mx, 0.0)
    r = m.groupby("parameter", sort=False)["normalised"].mean().sort_values(ascending=False)
    return r.rename("mean_normalised_mu_star").reset_index()


def select_parameters(indices: pd.DataFrame, top: int) -> list[str]:
    """The ``top`` parameters of :func:`ranking` (ties broken by name, deterministic)."""
    r = ranking(indices).sort_values(["mean_normalised_mu_star", "parameter"], ascending=[False, True])
    return r["parameter"].head(int(top)).tolist()
