"""Metrics of the trade-off study: each run against the reference on the same sheet.

:func:`read_run` reads a run folder (summary, history, the trade-off row);
:func:`force_errors` compares two force histories; :func:`tradeoff_table` is one row a
run (:data:`TABLE_COLUMNS`), :func:`setting_summary` one row a setting (worst and mean
over the sheets), :func:`spacing_table` one row a spacing (statistics over the sheets).
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np
import pandas as pd

from ..parquet_io import read_parquet_checked
from .outputs import COST_COLUMNS, RUN_ROW_FILE
from .plan import AXES, TOLERANCE_AXES, base_config, dt_s, plan, reference_setting, sheet_seed, spacings

# --------------------------------------------------------------------------- metrics

#: Columns of a run's one-row summary the table needs.
_RUN_COLUMNS = ("status", "reason", "peak_force_N", "time_of_peak_s", "n_broken", "n_nodes",
                "n_elements", "n_steps", "runtime_s", "setup_s", "dt_s", "spacing_m",
                "integrator", "energy_residual_J", "energy_residual_rel",
                "solver_iterations_per_step")
_HISTORY_COLUMNS = ("time_s", "force_normal_N", "energy_residual_J", "external_work_J",
                    "initial_energy_J", "fracture_energy_J")

TABLE_COLUMNS = [
    "setting", "grids", "is_reference", "sheet", "seed", "spacing_m", "integrator", "dt_factor",
    "dt_s", *TOLERANCE_AXES, "velocity_m_s", "end_time_s", "n_nodes", "n_elements", "n_steps",
    "status", "reason", "peak_force_N", "time_of_peak_s", "n_broken", "fracture_energy_J",
    "reference_setting", "reference_status", "peak_force_rel_error", "time_of_peak_rel_error",
    "force_l2_rel_error", "force_l2_smooth_rel_error", "energy_balance_error",
    "energy_residual_rel", "energy_residual_max_rel", "energy_gain_max_rel", "wall_time_s",
    "runtime_s", "setup_s", "cpu_time_s", "cost_s", "time_per_step_s",
    "solver_iterations_per_step", "peak_memory_MB",
    "run_memory_MB", "peak_force_rel_diff_vs_finest", "time_of_peak_rel_diff_vs_finest",
    "run_dir",
]


def _uniform_grid(t_end: float, step: float) -> np.ndarray:
    n = int(math.floor(t_end / step + 1e-9))
    return np.arange(n + 1) * step


def _moving_average(f: np.ndarray, window: int) -> np.ndarray:
    if window <= 1:
        return f
    c = np.concatenate([[0.0], np.cumsum(f)])
    half = window // 2
    idx = np.arange(f.size)
    lo = np.clip(idx - half, 0, f.size)
    hi = np.clip(idx + half + 1, 0, f.size)
    return (c[hi] - c[lo]) / (hi - lo)


def force_errors(history: pd.DataFrame, reference: pd.DataFrame, step_s: float,
                 smoothing_s: float = 0.0) -> tuple[float, float]:
    """(L2, smoothed L2) relative error of ``history``'s normal force against ``reference``'s.

    Both are interpolated linearly onto ``0, step_s, 2 step_s, ...`` up to the earlier
    of their ends; the error is ``||F - F_ref|| / ||F_ref||``; the smoothed one compares
    moving averages over ``smoothing_s`` (NaN when ``smoothing_s`` is 0). NaN if the
    reference force is zero throughout.
    """
    t1, f1 = history["time_s"].to_numpy(float), history["force_normal_N"].to_numpy(float)
    t0, f0 = reference["time_s"].to_numpy(float), reference["force_normal_N"].to_numpy(float)
    k1, k0 = np.isfinite(t1) & np.isfinite(f1), np.isfinite(t0) & np.isfinite(f0)
    t1, f1, t0, f0 = t1[k1], f1[k1], t0[k0], f0[k0]
    if t1.size < 2 or t0.size < 2:
        return math.nan, math.nan
    grid = _uniform_grid(min(t1[-1], t0[-1]), step_s)
    a, b = np.interp(grid, t1, f1), np.interp(grid, t0, f0)
    norm = float(np.sqrt(np.sum(b * b)))
    if norm == 0.0:
        return math.nan, math.nan
    l2 = float(np.sqrt(np.sum((a - b) ** 2)) / norm)
    if smoothing_s <= 0:
        return l2, math.nan
    w = max(1, int(round(smoothing_s / step_s)))
    sa, sb = _moving_average(a, w), _moving_average(b, w)
    ns = float(np.sqrt(np.sum(sb * sb)))
    return l2, (float(np.sqrt(np.sum((sa - sb) ** 2)) / ns) if ns > 0 else math.nan)


def _text(value) -> str:
    return "" if value is None or (isinstance(value, float) and math.isnan(value)) else str(value)


def _energy_columns(history: pd.DataFrame | None) -> dict:
    if history is None or history.empty:
        return {"energy_residual_max_rel": math.nan, "energy_gain_max_rel": math.nan,
                "fracture_energy_J": math.nan}
    res = history["energy_residual_J"].to_numpy(float)
    put_in = (history["external_work_J"] + history["initial_energy_J"]).to_numpy(float)
    scale = float(np.nanmax(np.abs(put_in))) if np.isfinite(put_in).any() else math.nan
    if not scale > 0:
        return {"energy_residual_max_rel": math.nan, "energy_gain_max_rel": math.nan,
                "fracture_energy_J": float(history["fracture_energy_J"].iloc[-1])}
    return {"energy_residual_max_rel": float(np.nanmax(np.abs(res)) / scale),
            "energy_gain_max_rel": float(max(np.nanmax(res), 0.0) / scale),
            "fracture_energy_J": float(history["fracture_energy_J"].iloc[-1])}


def read_run(run_dir: str | os.PathLike) -> tuple[dict, pd.DataFrame | None]:
    """One trade-off run folder: (its summary merged with its tradeoff_run row, its history or None)."""
    d = Path(run_dir)
    summary = read_parquet_checked(d / "summary.parquet", _RUN_COLUMNS).iloc[0].to_dict()
    extra = read_parquet_checked(d / RUN_ROW_FILE, ("setting", "sheet")).iloc[0].to_dict()
    row = {**summary, **extra, "run_dir": str(d)}
    hist_path = d / "history.parquet"
    history = read_parquet_checked(hist_path, _HISTORY_COLUMNS) if hist_path.exists() else None
    return row, history


def _check_run_config(cfg: Mapping, setting, run_dir) -> None:
    """Raise ``ValueError`` if the run in ``run_dir`` ran another config than ``setting``'s.

    ``tradeoff-run --setting ID`` only labels the run; the setting is made by the ``--set``
    arguments (:func:`~icelattice.tradeoff.plan.run_overrides`). A run labelled with one
    setting but run with another's keys would enter the table under the wrong integrator,
    time step and spacing, so the config hash its summary records must be the setting's
    (:func:`~icelattice.tradeoff.plan.run_config`). Summaries without one are not checked.
    """
    from ..config import config_hash
    from ..parquet_io import read_parquet_metadata
    from .plan import run_config

    got = read_parquet_metadata(Path(run_dir) / "summary.parquet").get("config_hash")
    want = config_hash(run_config(cfg, setting))
    if got is not None and str(got) != want:
        raise ValueError(f"run folder {str(run_dir)!r} is labelled setting {setting.id!r} but ran "
                         f"another config (hash {got}, the setting's is {want}): run it with the "
                         f"setting's --set arguments (icelattice tradeoff-plan, "
                         f"icelattice.tradeoff.run_overrides)")


def tradeoff_table(cfg: Mapping, run_dirs: Iterable[str | os.PathLike]) -> pd.DataFrame:
    """The trade-off table: one row per (setting, sheet) of :func:`plan`, with the metrics.

    Raises ``ValueError`` if a planned run is missing, or a folder holds a run the plan
    does not have (a stale folder of another config).
    """
    t = cfg["tradeoff"]
    base = base_config(cfg)
    planned = {p.id: p for p in plan(cfg)}
    rows, hists = {}, {}
    for d in run_dirs:
        row, hist = read_run(d)
        key = (str(row["setting"]), int(row["sheet"]))
        if key[0] not in planned or not (0 <= key[1] < t["sheets"]):
            raise ValueError(f"run folder {str(d)!r} holds setting {key[0]!r}, sheet {key[1]}, "
                             f"which this trade-off config does not plan")
        if key in rows:
            raise ValueError(f"setting {key[0]!r}, sheet {key[1]} appears twice ({rows[key]['run_dir']!r}, "
                             f"{str(d)!r})")
        _check_run_config(cfg, planned[key[0]].setting, d)
        rows[key], hists[key] = row, hist
    missing = [(s, k) for s in planned for k in range(t["sheets"]) if (s, k) not in rows]
    if missing:
        listed = ", ".join(f"{s} sheet {k}" for s, k in missing[:8])
        raise ValueError(f"{len(missing)} planned trade-off run(s) missing: {listed}"
                         + (" ..." if len(missing) > 8 else ""))
    out = []
    for (sid, k), row in rows.items():
        p = planned[sid]
        s = p.setting
        ref = reference_setting(cfg, s.spacing_m)
        ref_row, ref_hist = rows[(ref.id, k)], hists[(ref.id, k)]
        hist = hists[(sid, k)]
        ok = row["status"] == "ok"
        ref_ok = ref_row["status"] == "ok"
        values = {a: base[AXES[a][0]][AXES[a][1]] for a in TOLERANCE_AXES}
        values.update(dict(s.tolerances))
        r = {"setting": sid, "grids": ",".join(p.grids), "is_reference": p.is_reference,
             "sheet": k, "seed": int(row.get("seed", sheet_seed(cfg, k))),
             "spacing_m": s.spacing_m, "integrator": s.integrator, "dt_factor": s.dt_factor,
             "dt_s": dt_s(base, s), **values,
             "velocity_m_s": float(t["velocity_m_s"]), "end_time_s": float(t["end_time_s"]),
             "status": str(row["status"]), "reason": _text(row.get("reason")),
             "reference_setting": ref.id, "reference_status": str(ref_row["status"]),
             "run_dir": row["run_dir"]}
        for c in ("n_nodes", "n_elements", "n_steps", "n_broken", "runtime_s", "setup_s",
                  "cpu_time_s", "solver_iterations_per_step", "peak_memory_MB", "run_memory_MB",
                  "energy_residual_rel"):
            r[c] = float(row.get(c, math.nan)) if row.get(c) is not None else math.nan
        r["peak_force_N"] = float(row["peak_force_N"]) if ok else math.nan
        r["time_of_peak_s"] = float(row["time_of_peak_s"]) if ok else math.nan
        r["wall_time_s"] = r["runtime_s"] + r["setup_s"]
        steps = r["n_steps"]
        r["time_per_step_s"] = r["runtime_s"] / steps if steps and steps > 0 else math.nan
        r.update(_energy_columns(hist))
        r["energy_balance_error"] = abs(r["energy_residual_rel"])
        errs = dict(peak_force_rel_error=math.nan, time_of_peak_rel_error=math.nan,
                    force_l2_rel_error=math.nan, force_l2_smooth_rel_error=math.nan)
        if ok and ref_ok:
            f0, t0 = float(ref_row["peak_force_N"]), float(ref_row["time_of_peak_s"])
            if f0 > 0:
                errs["peak_force_rel_error"] = abs(r["peak_force_N"] - f0) / f0
            if t0 > 0:
                errs["time_of_peak_rel_error"] = abs(r["time_of_peak_s"] - t0) / t0
            if hist is not None and ref_hist is not None:
                l2, l2s = force_errors(hist, ref_hist, t["record_interval_s"], t["smoothing_s"])
                errs.update(force_l2_rel_error=l2, force_l2_smooth_rel_error=l2s)
        r.update(errs)
        out.append(r)
    table = pd.DataFrame(out)
    table["cost_s"] = table[COST_COLUMNS[t["time_measure"]]]
    # the spacing as a model change: each run against the finest spacing's mean reference
    finest = min(spacings(cfg))
    ref_f = table[(table.setting == reference_setting(cfg, finest).id) & (table.status == "ok")]
    mf, mt = ref_f["peak_force_N"].mean(), ref_f["time_of_peak_s"].mean()
    table["peak_force_rel_diff_vs_finest"] = table["peak_force_N"] / mf - 1.0 if mf > 0 else math.nan
    table["time_of_peak_rel_diff_vs_finest"] = table["time_of_peak_s"] / mt - 1.0 if mt > 0 else math.nan
    order = {sid: n for n, sid in enumerate(planned)}
    table["_o"] = table["setting"].map(order)
    table = table.sort_values(["_o", "sheet"], kind="stable").drop(columns="_o").reset_index(drop=True)
    for c in ("sheet", "seed"):
        table[c] = table[c].astype("int64")
    for c in ("n_nodes", "n_elements", "n_steps", "n_broken"):
        table[c] = table[c].astype("Int64") if table[c].isna().any() else table[c].astype("int64")
    table["is_reference"] = table["is_reference"].astype(bool)
    return table[TABLE_COLUMNS]


def setting_summary(table: pd.DataFrame) -> pd.DataFrame:
    """One row per setting: mean/max errors and mean cost over the sheets, and how many ran ok."""
    g = table.groupby("setting", sort=False)
    first = g.first()
    out = pd.DataFrame({
        "spacing_m": first["spacing_m"], "integrator": first["integrator"],
        "dt_factor": first["dt_factor"], "grids": first["grids"],
        "is_reference": first["is_reference"],
        "tolerances": [_tolerance_label(s) for s in first.index],
        "n_sheets": g.size(), "n_ok": g["status"].apply(lambda s: int((s == "ok").sum())),
        "peak_force_error_mean": g["peak_force_rel_error"].mean(),
        "peak_force_error_max": g["peak_force_rel_error"].max(),
        "time_of_peak_error_mean": g["time_of_peak_rel_error"].mean(),
        "force_l2_error_mean": g["force_l2_rel_error"].mean(),
        "force_l2_smooth_error_mean": g["force_l2_smooth_rel_error"].mean(),
        "energy_balance_error_max": g["energy_balance_error"].max(),
        "energy_gain_max": g["energy_gain_max_rel"].max(),
        "wall_time_mean_s": g["wall_time_s"].mean(),
        "cpu_time_mean_s": g["cpu_time_s"].mean(),
        "cost_mean_s": g["cost_s"].mean(),
        "peak_memory_max_MB": g["peak_memory_MB"].max(),
        "status": g["status"].apply(lambda s: ",".join(sorted(set(s)))),
        "reason": g["reason"].apply(lambda s: next((x for x in s if x), "")),
    })
    out.index.name = "setting"
    return out.reset_index()


def _tolerance_label(setting_id: str) -> str:
    parts = setting_id.split("_")[3:]
    return " ".join(parts)


def spacing_table(table: pd.DataFrame) -> pd.DataFrame:
    """The spacing as a model change: per (spacing, setting) run at every spacing, statistics over the sheets.

    Settings are those with the same (integrator, dt factor, tolerances) at every spacing
    of the table (the reference among them). ``*_rel_diff_vs_finest`` compare the mean
    with the same setting's mean at the finest spacing.
    """
    t = table.copy()
    t["key"] = [s.split("_", 1)[1] for s in t["setting"]]
    hs = sorted(t["spacing_m"].unique())
    common = [k for k, g in t.groupby("key", sort=False) if set(g["spacing_m"]) == set(hs)]
    rows = []
    for key in common:
        g = t[t["key"] == key]
        fin = g[(g.spacing_m == hs[0]) & (g.status == "ok")]
        for h in sorted(hs, reverse=True):
            gh = g[g.spacing_m == h]
            ok = gh[gh.status == "ok"]
            frac = ok["n_broken"].astype(float) / ok["n_elements"].astype(float)
            row = {"spacing_m": float(h), "setting_key": key, "setting": gh["setting"].iloc[0],
                   "is_reference": bool(gh["is_reference"].iloc[0]),
                   "integrator": gh["integrator"].iloc[0], "dt_factor": float(gh["dt_factor"].iloc[0]),
                   "n_sheets": len(gh), "n_ok": len(ok),
                   "n_nodes": float(gh["n_nodes"].astype(float).mean()),
                   "n_elements": float(gh["n_elements"].astype(float).mean()),
                   "peak_force_mean_N": ok["peak_force_N"].mean(),
                   "peak_force_std_N": ok["peak_force_N"].std(ddof=1) if len(ok) > 1 else math.nan,
                   "peak_force_min_N": ok["peak_force_N"].min(),
                   "peak_force_max_N": ok["peak_force_N"].max(),
                   "time_of_peak_mean_s": ok["time_of_peak_s"].mean(),
                   "time_of_peak_std_s": ok["time_of_peak_s"].std(ddof=1) if len(ok) > 1 else math.nan,
                   "broken_fraction_mean": frac.mean(),
                   "fracture_energy_mean_J": ok["fracture_energy_J"].mean(),
                   "wall_time_mean_s": gh["wall_time_s"].mean(),
                   "cpu_time_mean_s": gh["cpu_time_s"].mean(),
                   "peak_memory_mean_MB": gh["peak_memory_MB"].mean()}
            for q, col in (("peak_force", "peak_force_N"), ("time_of_peak", "time_of_peak_s"),
                           ("fracture_energy", "fracture_energy_J")):
                m0 = fin[col].mean()
                row[f"{q}_rel_diff_vs_finest"] = ok[col].mean() / m0 - 1.0 if m0 > 0 else math.nan
            rows.append(row)
    return pd.DataFrame(rows)
