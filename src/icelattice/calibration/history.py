"""History matching: targets, ensembles of the design points, implausibility, waves, best point.

An *output* is one matched quantity (``calibrate.matched``: ``peak_force_N``,
``time_of_peak_s``) at one velocity, named ``<quantity>_v<velocity>`` (e.g.
``peak_force_N_v0.2``). At a design point, the ``calibrate.sheets`` common sheets give the
ensemble mean ``f(x)`` and the sheet-to-sheet variance ``V_ensemble(x)`` (ddof 1) of each
output. Two emulators per output (:class:`~icelattice.calibration.emulator.Emulator`): one of
the mean (its training noise the variance of a mean, ``V_ensemble / n``) and one of
``log V_ensemble`` (so that ``V_ensemble(x)`` is known away from the design points).

Implausibility of a parameter set ``x`` for output ``j`` with target ``z_j`` (one realisation
each in the paper, so its scatter is the ensemble's, not the mean's):

    I_j(x) = |z_j - E[f_j(x)]| / sqrt(V_obs,j + V_ensemble,j(x) + V_emulator,j(x)),

``V_obs,j = (calibrate.observation_rel_sd[quantity] * z_j)^2``. The point's implausibility is
the ``calibrate.implausibility_order``-th largest ``I_j`` (1: the largest); it is ruled out
when that exceeds ``calibrate.cutoff``. Waves refocus: wave ``k`` draws its points from the
candidates that the emulators of *every* earlier wave (each fitted on the waves up to it) leave
in, so a region ruled out once stays out (``icelattice.calibration.cli.refocused``). A design point with a run that is not ``ok`` is kept in
the tables with its status and left out of the emulators (counted in ``n_excluded``).
"""
from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from ..config import ConfigError
from ..sensitivity.parameters import Parameter
from ..sensitivity.points import salib_column
from .emulator import Emulator


def output_name(quantity: str, velocity: float) -> str:
    return f"{quantity}_v{float(velocity):g}"


def targets_table(section: Mapping, velocities: Sequence[float]) -> pd.DataFrame:
    """The targets of every (matched quantity, study velocity): ``output, quantity, velocity_m_s,
    z, v_obs``. A study velocity without a target row, or one with two, is a ConfigError."""
    rows = list(section["targets"])
    have = [float(r["velocity_m_s"]) for r in rows]
    out = []
    for v in velocities:
        hits = [r for r, hv in zip(rows, have) if math.isclose(hv, float(v), rel_tol=1e-9)]
        if not hits:
            raise ConfigError(f"config key 'calibrate.targets' has no row for velocity {float(v):g} m/s "
                              f"(study.velocities_m_s = {list(velocities)!r}; targets given at "
                              f"{sorted(have)!r})")
        if len(hits) > 1:
            raise ConfigError(f"config key 'calibrate.targets' has {len(hits)} rows for velocity "
                              f"{float(v):g} m/s: allowed one")
        for q in section["matched"]:
            z = float(hits[0][q])
            out.append({"output": output_name(q, v), "quantity": q, "velocity_m_s": float(v), "z": z,
                        "v_obs": (section["observation_rel_sd"][q] * z) ** 2})
    return pd.DataFrame(out)


def ensembles(runs: pd.DataFrame, targets: pd.DataFrame) -> pd.DataFrame:
    """Per (wave, point): ``status`` (``ok`` or ``excluded: ...``), and per output the ensemble
    ``<output>_mean``, ``<output>_ensemble_var`` over the point's ok sheets, ``n_sheets``."""
    rows = []
    for (wave, point), grp in runs.groupby(["wave", "point"], sort=True):
        bad = grp[grp["status"] != "ok"]
        row = {"wave": int(wave), "point": int(point), "n_runs": len(grp), "n_not_ok": len(bad),
               "status": "ok" if bad.empty else "excluded: " + ", ".join(sorted(set(bad["status"])))}
        ok = grp[grp["status"] == "ok"]
        for t in targets.itertuples(index=False):
            x = ok.loc[np.isclose(ok["velocity_m_s"], t.velocity_m_s), t.quantity].to_numpy(float)
            x = x[np.isfinite(x)]
            row[f"{t.output}_mean"] = float(x.mean()) if x.size else math.nan
            # floor (1e-3 mean)^2: every sheet giving the same value (a peak at the end time)
            # keeps a finite log-variance for its emulator
            row[f"{t.output}_ensemble_var"] = (max(float(x.var(ddof=1)), (1e-3 * float(x.mean())) ** 2)
                                               if x.size > 1 else math.nan)
            row[f"{t.output}_n"] = int(x.size)
        if row["status"] == "ok" and any(
                not np.isfinite(row[f"{t.output}_ensemble_var"]) for t in targets.itertuples()):
            row["status"] = "excluded: fewer than 2 sheets"
        rows.append(row)
    return pd.DataFrame(rows)


class Emulators:
    """The mean and log-variance emulators of every output, fitted on the ok design points."""

    def __init__(self, parameters: Sequence[Parameter], design: pd.DataFrame, ens: pd.DataFrame,
                 targets: pd.DataFrame, *, seed: int = 0):
        self.parameters = list(parameters)
        self.targets = targets
        d = design.merge(ens, on=["wave", "point"])
        self.n_excluded = int((d["status"] != "ok").sum())
        d = d[d["status"] == "ok"]
        self.train = d
        X = d[[salib_column(p.key) for p in parameters]].to_numpy(float)
        bounds = [p.bounds for p in parameters]
        self.mean, self.logvar = {}, {}
        for t in targets.itertuples(index=False):
            y = d[f"{t.output}_mean"].to_numpy(float)
            v = d[f"{t.output}_ensemble_var"].to_numpy(float)
            n = d[f"{t.output}_n"].to_numpy(float)
            self.mean[t.output] = Emulator(bounds, seed=seed).fit(X, y, v / n)
            # log of a sample variance of n values: its own variance is about 2 / (n - 1)
            self.logvar[t.output] = Emulator(bounds, seed=seed).fit(
                X, np.log(np.maximum(v, 1e-30)), 2.0 / np.maximum(n - 1, 1))

    def evaluate(self, X: np.ndarray, *, order: int = 1, cutoff: float = 3.0) -> pd.DataFrame:
        """Emulator mean/variance, ensemble variance and implausibility of every output at ``X``
        (SALib coordinates, shape (m, d)), plus ``implausibility`` and ``non_implausible``."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        cols, imps = {}, []
        for t in self.targets.itertuples(index=False):
            m, vem = self.mean[t.output].predict(X)
            lm, _ = self.logvar[t.output].predict(X)
            vens = np.exp(lm)
            imp = np.abs(t.z - m) / np.sqrt(t.v_obs + vens + vem)
            cols[f"{t.output}_emulator_mean"] = m
            cols[f"{t.output}_emulator_var"] = vem
            cols[f"{t.output}_ensemble_var_emulated"] = vens
            cols[f"{t.output}_implausibility"] = imp
            imps.append(imp)
        out = pd.DataFrame(cols)
        out["implausibility"] = combined(np.column_stack(imps), order)
        out["non_implausible"] = out["implausibility"] <= cutoff
        return out

    def loo(self) -> pd.DataFrame:
        """Leave-one-out diagnostics of the mean emulators: one row per (output, training point)."""
        rows = []
        for t in self.targets.itertuples(index=False):
            m, v, e = self.mean[t.output].loo()
            for (wave, point), mi, vi, ei, yi in zip(self.train[["wave", "point"]].itertuples(index=False),
                                                     m, v, e, self.mean[t.output].y):
                rows.append({"output": t.output, "wave": int(wave), "point": int(point), "observed": yi,
                             "loo_mean": mi, "loo_var": vi, "standardised_error": ei})
        return pd.DataFrame(rows)


def combined(imp: np.ndarray, order: int = 1) -> np.ndarray:
    """The ``order``-th largest implausibility of each row of ``imp`` (shape (m, n_outputs))."""
    imp = np.atleast_2d(imp)
    k = min(int(order), imp.shape[1])
    return np.sort(imp, axis=1)[:, -k]


def observed_implausibility(ens: pd.DataFrame, targets: pd.DataFrame, order: int = 1) -> np.ndarray:
    """Implausibility of the design points from their own ensembles (no emulator variance)."""
    imps = [np.abs(t.z - ens[f"{t.output}_mean"].to_numpy(float))
            / np.sqrt(t.v_obs + ens[f"{t.output}_ensemble_var"].to_numpy(float))
            for t in targets.itertuples(index=False)]
    return combined(np.column_stack(imps), order)


def choose_points(candidates: np.ndarray, keep: np.ndarray, n: int, seed: int) -> np.ndarray:
    """``n`` of the kept candidate rows (all when fewer), drawn without replacement, seeded."""
    idx = np.flatnonzero(keep)
    if idx.size > n:
        idx = np.sort(np.random.default_rng(seed).choice(idx, size=n, replace=False))
    return candidates[idx]


def band_check(statistics: pd.DataFrame, targets_rows: Sequence[Mapping]) -> pd.DataFrame:
    """Per velocity: each target and whether it lies in the study's 5-95 % band (``statistics``
    of :func:`icelattice.study.statistics`), for peak force and time of peak."""
    rows = []
    for r in targets_rows:
        st = statistics[np.isclose(statistics["velocity_m_s"], float(r["velocity_m_s"]))]
        if st.empty:
            continue
        s = st.iloc[0]
        row = {"velocity_m_s": float(r["velocity_m_s"])}
        for q, stem, unit in (("peak_force_N", "peak_force", "N"), ("time_of_peak_s", "time_of_peak", "s")):
            lo, hi, med = s[f"{stem}_p05_{unit}"], s[f"{stem}_p95_{unit}"], s[f"{stem}_median_{unit}"]
            row |= {f"{q}_target": float(r[q]), f"{stem}_median_{unit}": med, f"{stem}_p05_{unit}": lo,
                    f"{stem}_p95_{unit}": hi, f"{q}_inside": bool(lo <= float(r[q]) <= hi)}
        rows.append(row)
    return pd.DataFrame(rows)
