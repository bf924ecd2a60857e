"""Sensitivity plots: Morris mu*/sigma ranking, indices with intervals, response curves.

All read ``results/sensitivity/{indices,outputs,runs}.parquet``; PNG files named by
:data:`PLOT_FILES` in the output folder.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..parquet_io import read_parquet_checked
from ..atomic_io import save_figure_atomic

PLOT_FILES = {"morris": "morris.png", "indices": "indices.png", "response": "response.png"}
#: The outputs shown (the medians and the trend; the spreads are in the tables).
SHOWN = ("peak_force_median_N", "time_of_peak_median_s", "peak_force_median_ratio",
         "velocity_of_max_peak_force_m_s")


def _label(out, v):
    return out if not np.isfinite(v) else f"{out} @ {v:g} m/s"


def make_sensitivity_plots(results_dir, out_dir) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    results_dir, out_dir = Path(results_dir), Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    idx = read_parquet_checked(results_dir / "indices.parquet")
    outputs = read_parquet_checked(results_dir / "outputs.parquet")
    runs = read_parquet_checked(results_dir / "runs.parquet")
    paths = []

    # 1. Morris mu* against sigma, one panel per shown output (velocities as colours)
    m = idx[idx["method"] == "morris"]
    fig, axes = plt.subplots(1, len(SHOWN), figsize=(4.2 * len(SHOWN), 4.2), squeeze=False)
    for ax, out in zip(axes[0], SHOWN):
        sub = m[m["output"] == out]
        piv = sub.pivot_table(index=["parameter", sub["velocity_m_s"].fillna(-1)], columns="index",
                              values=["value", "ci_low", "ci_high"])
        for (param, v), row in piv.iterrows():
            ms, sg = row[("value", "mu_star")], row[("value", "sigma")]
            ax.errorbar(ms, sg, xerr=[[ms - row[("ci_low", "mu_star")]], [row[("ci_high", "mu_star")] - ms]],
                        yerr=[[sg - row[("ci_low", "sigma")]], [row[("ci_high", "sigma")] - sg]],
                        fmt="o", ms=4, alpha=0.7, color=plt.cm.viridis(0.2 + 1.5 * v) if v > 0 else "k")
        top = sub[sub["index"] == "mu_star"].groupby("parameter")["value"].max().sort_values()[-4:]
        for param, val in top.items():
            sg = sub[(sub["parameter"] == param) & (sub["index"] == "sigma")]["value"].max()
            ax.annotate(param.split(".")[1], (val, sg), fontsize=7)
        ax.set_xlabel("mu* (mean |elementary effect|)")
        ax.set_ylabel("sigma")
        ax.set_title(out, fontsize=9)
    fig.suptitle("Morris screening (colour: velocity, black: trend outputs; bars: 95 % intervals)")
    fig.tight_layout()
    paths.append(out_dir / PLOT_FILES["morris"])
    save_figure_atomic(fig, paths[-1], dpi=110)

    # 2. indices with intervals: normalised mu* (Morris) and S1/ST (Sobol), horizontal bars
    fig, axes = plt.subplots(1, 2, figsize=(12, 0.35 * idx["parameter"].nunique() * 2 + 2.5), squeeze=False)
    ms = m[(m["index"] == "mu_star") & m["output"].isin(SHOWN[:2])].copy()
    ms["mx"] = ms.groupby(["output", "velocity_m_s"])["value"].transform("max").replace(0, np.nan)
    for c in ("value", "ci_low", "ci_high"):
        ms[c] = ms[c] / ms["mx"]
    g = ms.groupby("parameter")[["value", "ci_low", "ci_high"]].mean().sort_values("value")
    ax = axes[0][0]
    ax.barh(g.index, g["value"], xerr=[g["value"] - g["ci_low"], g["ci_high"] - g["value"]], color="C0")
    ax.set_xlabel("mu* / max mu* (median peak force and time of peak, mean over velocities)")
    ax.set_title("Morris ranking")
    s = idx[idx["method"] == "sobol"]
    ax = axes[0][1]
    if len(s) and np.isfinite(s["value"]).any():
        s = s[s["output"] == "peak_force_median_N"].groupby(["parameter", "index"])[
            ["value", "ci_low", "ci_high"]].mean().reset_index()
        params = sorted(s["parameter"].unique())
        for j, ind in enumerate(("S1", "ST")):
            t = s[s["index"] == ind].set_index("parameter").reindex(params)
            y = np.arange(len(params)) + (j - 0.5) * 0.35
            ax.barh(y, t["value"], height=0.35, label=ind,
                    xerr=[t["value"] - t["ci_low"], t["ci_high"] - t["value"]])
        ax.set_yticks(np.arange(len(params)), params)
        ax.legend()
        ax.set_xlabel("Sobol index of the median peak force (mean over velocities)")
    else:
        ax.text(0.5, 0.5, "no Sobol stage", ha="center", transform=ax.transAxes)
    ax.set_title("Sobol indices, 95 % intervals")
    fig.tight_layout()
    paths.append(out_dir / PLOT_FILES["indices"])
    save_figure_atomic(fig, paths[-1], dpi=110)

    # 3. response curves: median peak force of each point against each parameter, per velocity
    params = [c for c in runs.columns if "." in c and not c.startswith("salib:")]
    morris_out = outputs[(outputs["output"] == "peak_force_median_N")]
    vals = runs.drop_duplicates(["stage", "point"])[["stage", "point"] + params]
    d = morris_out.merge(vals, on=["stage", "point"])
    ncol = min(4, max(1, len(params)))
    nrow = int(np.ceil(len(params) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.6 * ncol, 3.0 * nrow), squeeze=False)
    for ax, p in zip(axes.ravel(), params):
        for v, grp in d.groupby("velocity_m_s"):
            x = grp[p]
            if not pd.api.types.is_numeric_dtype(x) or pd.api.types.is_bool_dtype(x):
                cats = sorted(x.astype(str).unique())
                xx = x.astype(str).map({c: i for i, c in enumerate(cats)}).to_numpy(dtype=float)
                ax.set_xticks(range(len(cats)), cats)
            else:
                xx = x.to_numpy(dtype=float)
            ax.plot(xx, grp["value"] / 1e6, "o", ms=3, alpha=0.6, label=f"{v:g} m/s",
                    color=plt.cm.viridis(0.2 + 1.5 * v))
        ax.set_xlabel(p, fontsize=8)
        ax.set_ylabel("median peak force (MN)", fontsize=8)
    for ax in axes.ravel()[len(params):]:
        ax.axis("off")
    axes.ravel()[0].legend(fontsize=6)
    fig.tight_layout()
    paths.append(out_dir / PLOT_FILES["response"])
    save_figure_atomic(fig, paths[-1], dpi=110)
    return paths
