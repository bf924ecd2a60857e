"""Tables of the trade-off study: the recommendation per error target, and the files.

:func:`recommend` picks the cheapest setting per spacing that meets each error target,
:func:`recommendation_markdown` writes it (and the dt-convergence table) as Markdown,
:func:`write_tables` computes and writes ``tradeoff.parquet`` and
``tradeoff_spacing.parquet``.
"""
from __future__ import annotations

import math
import os
from typing import Iterable, Mapping, Sequence

import pandas as pd

from ..config import config_hash
from ..parquet_io import write_parquet_atomic
from .outputs import COST_NOTES
from .metrics import setting_summary, spacing_table, tradeoff_table
from .plan import INTEGRATORS

def recommend(table: pd.DataFrame, targets: Sequence[float],
              max_energy_gain: float = math.inf) -> pd.DataFrame:
    """The cheapest setting per spacing whose worst peak-force error over the sheets is within each target.

    Candidates: the settings that ran ``ok`` on every sheet without creating more than
    ``max_energy_gain`` (fraction of the energy put in, worst over the history and the
    sheets), the reference among them (error 0 by definition; it is picked when nothing
    cheaper meets the target).
    Columns: spacing_m, target, setting (empty when none qualifies), integrator,
    dt_factor, tolerances, peak_force_error_max, force_l2_smooth_error_mean,
    cost_mean_s (mean ``cost_s``: wall or CPU time, ``tradeoff.time_measure``), speedup
    (reference cost / this one).
    """
    st = setting_summary(table)
    rows = []
    for h in sorted(st["spacing_m"].unique(), reverse=True):
        g = st[st.spacing_m == h]
        ref = g[g.is_reference]
        ref_wall = float(ref["cost_mean_s"].iloc[0]) if len(ref) else math.nan
        cand = g[(g.n_ok == g.n_sheets) & (g.energy_gain_max <= max_energy_gain)]
        for e in targets:
            ok = cand[cand["peak_force_error_max"] <= e].sort_values("cost_mean_s", kind="stable")
            row = {"spacing_m": float(h), "target": float(e), "reference_cost_s": ref_wall}
            if len(ok):
                b = ok.iloc[0]
                row.update(setting=b["setting"], is_reference=bool(b["is_reference"]),
                       integrator=b["integrator"],
                           dt_factor=float(b["dt_factor"]), tolerances=b["tolerances"],
                           peak_force_error_max=float(b["peak_force_error_max"]),
                           force_l2_smooth_error_mean=float(b["force_l2_smooth_error_mean"]),
                           cost_mean_s=float(b["cost_mean_s"]),
                           speedup=ref_wall / float(b["cost_mean_s"]))
            else:
                row.update(setting="", is_reference=False, integrator="", dt_factor=math.nan,
                           tolerances="",
                           peak_force_error_max=math.nan, force_l2_smooth_error_mean=math.nan,
                           cost_mean_s=math.nan, speedup=math.nan)
            rows.append(row)
    return pd.DataFrame(rows)


def _dt_label(f: float) -> str:
    if f >= 1:
        return f"{f:g} T_crit"
    inv = 1.0 / f
    return f"T_crit/{inv:.0f}" if abs(inv - round(inv)) < 1e-6 else f"{f:g} T_crit"


def recommendation_markdown(cfg: Mapping, table: pd.DataFrame) -> str:
    """The README table: setting per spacing and peak-force error target, plus the errors by dt."""
    t = cfg["tradeoff"]
    gain_tol = float(t["max_energy_gain"])
    rec = recommend(table, t["targets"], gain_tol)
    st = setting_summary(table)
    ref = t["reference"]
    measure_key = t["time_measure"]
    measure = {"wall": "wall", "cpu": "CPU"}[measure_key]
    lines = [
        f"Trade-off study: {t['sheets']} seeded sheet(s) of {t['length_m']:g} m x {t['width_m']:g} m "
        f"per spacing, v = {t['velocity_m_s']:g} m/s, {t['end_time_s']:g} s; errors against the "
        f"reference ({ref['integrator']} at {_dt_label(ref['dt_factor'])}) on the same sheet, "
        f"worst over the sheets; {measure} time: mean over the sheets, {COST_NOTES[measure_key]} "
        f"(one core). Candidates ran on every sheet and created at most {100 * gain_tol:g} % of "
        f"the energy put in (tradeoff.max_energy_gain).",
        "",
        f"| spacing h | peak-force error | setting | dt | worst error | {measure} time "
        f"| speed-up vs reference |",
        "|---|---|---|---|---|---|---|",
    ]
    for _, r in rec.iterrows():
        if r["setting"]:
            tol = f" ({r['tolerances']})" if r["tolerances"] else ""
            tol += " (the reference)" if r["is_reference"] else ""
            lines.append(f"| {r['spacing_m']:g} m | <= {100 * r['target']:g} % | {r['integrator']}{tol} | "
                         f"{_dt_label(r['dt_factor'])} | {100 * r['peak_force_error_max']:.2f} % | "
                         f"{r['cost_mean_s']:.1f} s | {r['speedup']:.1f}x |")
        else:
            lines.append(f"| {r['spacing_m']:g} m | <= {100 * r['target']:g} % | none (the reference "
                         f"failed) | | | | |")
    lines += ["", "Mean peak-force error (%) by time step, base tolerances (failed/diverged: the "
              f"run's status on some sheet; E+n: created n % of the energy put in, above "
              f"{100 * gain_tol:g} %):", ""]
    base_rows = st[st.tolerances == ""]
    dts = sorted(base_rows["dt_factor"].unique(), reverse=True)
    lines.append("| h | integrator | " + " | ".join(_dt_label(d) for d in dts) + " |")
    lines.append("|---|---|" + "---|" * len(dts))
    base_rows = base_rows.assign(_h=-base_rows["spacing_m"],
                                 _i=base_rows["integrator"].map(INTEGRATORS.index))
    for (_, _, h, integ), g in base_rows.groupby(["_h", "_i", "spacing_m", "integrator"]):
        cells = []
        for d in dts:
            c = g[g.dt_factor == d]
            if not len(c):
                cells.append("")
            elif c["n_ok"].iloc[0] < c["n_sheets"].iloc[0]:
                cells.append(c["status"].iloc[0].replace("ok,", "").replace(",ok", ""))
            elif c["is_reference"].iloc[0]:
                cells.append("ref")
            else:
                cell = f"{100 * c['peak_force_error_mean'].iloc[0]:.2g}"
                gain = float(c["energy_gain_max"].iloc[0])
                cells.append(cell + (f" (E+{100 * gain:.0f})" if gain > gain_tol else ""))
        lines.append(f"| {h:g} m | {integ} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_tables(cfg: Mapping, run_dirs: Iterable[str | os.PathLike], table_path, spacing_path,
                 relative_to=None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Compute and write the trade-off table and the spacing table (atomic Parquet, with provenance)."""
    from .. import __version__

    table = tradeoff_table(cfg, run_dirs)
    if relative_to is not None:
        table["run_dir"] = [os.path.relpath(d, relative_to) for d in table["run_dir"]]
    spacing = spacing_table(table)
    meta = {"icelattice_version": __version__, "config_hash": config_hash(cfg), "config": cfg}
    write_parquet_atomic(table, table_path, meta | {"table": "tradeoff"})
    write_parquet_atomic(spacing, spacing_path, meta | {"table": "tradeoff_spacing"})
    return table, spacing
