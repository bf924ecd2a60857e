"""The sensitivity study in two Markdown tables (``results/sensitivity/summary.md``).

Morris: one row per explored key, in the order of the ranking
(:func:`icelattice.sensitivity.screening.ranking`), with mu* per output. A per-velocity output
(median peak force, its sheet-to-sheet spread, median time of peak) is given relative to the
output's mean over the design points at that velocity (mu* / mean, %), then averaged over the
velocities, with the same average of the 95 % interval's ends; the trend outputs in their own
units (the ratio median(v_a)/median(v_b), the velocity of the largest median in m/s).
Sobol: per output and velocity the first-order and total indices of the Sobol stage's keys
with their 95 % intervals.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from .screening import ranking

#: (output, column title, relative to the mean) of the Morris table
MORRIS_COLUMNS = [
    ("peak_force_median_N", "median peak force", True),
    ("peak_force_std_N", "peak-force spread", True),
    ("time_of_peak_median_s", "median time of peak", True),
    ("peak_force_median_ratio", "trend ratio", False),
    ("velocity_of_max_peak_force_m_s", "velocity of the max (m/s)", False),
]


def _short(key: str) -> str:
    return key.split(".", 1)[1]


def _fmt(value: float, lo: float, hi: float, pct: bool) -> str:
    if not math.isfinite(value):
        return "n/a"
    if pct:
        return f"{100 * value:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]"
    return f"{value:.3g} [{lo:.3g}, {hi:.3g}]"


def morris_table(indices: pd.DataFrame, outputs: pd.DataFrame) -> pd.DataFrame:
    """One row per parameter: rank, mean normalised mu* and mu* [95 % CI] per output column."""
    m = indices[(indices["method"] == "morris") & (indices["index"] == "mu_star")]
    o = outputs[outputs["stage"] == "morris"] if "stage" in outputs.columns else outputs
    rank = ranking(indices)
    rows = []
    for i, r in enumerate(rank.itertuples(index=False), start=1):
        row = {"parameter": r.parameter, "rank": i, "mean normalised mu*": r.mean_normalised_mu_star}
        for out, title, relative in MORRIS_COLUMNS:
            sel = m[(m["parameter"] == r.parameter) & (m["output"] == out)]
            if sel.empty:
                row[title] = "n/a"
                continue
            if relative:
                means = (o[o["output"] == out].groupby("velocity_m_s")["value"].mean())
                scale = sel["velocity_m_s"].map(means).to_numpy(float)
                vals = [np.nanmean(sel[c].to_numpy(float) / scale) for c in ("value", "ci_low", "ci_high")]
            else:
                vals = [float(sel[c].iloc[0]) for c in ("value", "ci_low", "ci_high")]
            row[title] = _fmt(*vals, pct=relative)
        rows.append(row)
    return pd.DataFrame(rows)


def sobol_table(indices: pd.DataFrame) -> pd.DataFrame:
    """One row per (output, velocity): ``S1 / ST`` [95 % CI] of each Sobol key."""
    s = indices[indices["method"] == "sobol"]
    if s.empty:
        return pd.DataFrame()
    keys = list(dict.fromkeys(s["parameter"]))
    rows = []
    order = [c[0] for c in MORRIS_COLUMNS]
    for (out, v), grp in s.groupby(["output", s["velocity_m_s"].fillna(-1.0)], sort=False):
        row = {"output": out, "velocity_m_s": "-" if v == -1.0 else f"{v:g}"}
        for k in keys:
            cell = []
            for idx in ("S1", "ST"):
                g = grp[(grp["parameter"] == k) & (grp["index"] == idx)]
                val, lo, hi = (float(g[c].iloc[0]) for c in ("value", "ci_low", "ci_high"))
                cell.append(f"{idx} {val:.2f} [{lo:.2f}, {hi:.2f}]" if math.isfinite(val) else f"{idx} n/a")
            row[_short(k)] = "; ".join(cell)
        row["_order"] = (order.index(out) if out in order else len(order), v)
        rows.append(row)
    return pd.DataFrame(rows).sort_values("_order").drop(columns="_order")


def _markdown(df: pd.DataFrame) -> list[str]:
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, r in df.iterrows():
        cells = []
        for c in cols:
            v = r[c]
            cells.append(f"`{_short(v)}`" if c == "parameter" else
                         (f"{v:.3f}" if isinstance(v, float) else str(v)))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def summary_markdown(indices: pd.DataFrame, outputs: pd.DataFrame) -> str:
    """Both tables with a line saying how to read them."""
    n_points = outputs.groupby("stage")["point"].nunique().to_dict() if "stage" in outputs.columns else {}
    lines = [f"Morris screening ({n_points.get('morris', '?')} points): mu* [95 % CI]; per-velocity "
             "outputs in % of the output's mean over the points, averaged over the velocities.", ""]
    lines += _markdown(morris_table(indices, outputs))
    sob = sobol_table(indices)
    if not sob.empty:
        lines += ["", f"Sobol indices ({n_points.get('sobol', '?')} points): first order S1 and "
                  "total ST [95 % CI].", ""]
        lines += _markdown(sob)
    return "\n".join(lines) + "\n"
