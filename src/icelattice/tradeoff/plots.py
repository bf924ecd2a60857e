"""Plots of the trade-off study (PNG): Pareto front, time-step convergence, spacing.

:func:`make_plots` writes all three from the trade-off and spacing tables.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np
import pandas as pd

from ..atomic_io import save_figure_atomic
from ..parquet_io import read_parquet_checked
from .metrics import setting_summary
from .outputs import COST_LABELS, PLOT_FILES
from .plan import INTEGRATORS

# --------------------------------------------------------------------------- plots

_MARKERS = ["o", "s", "^", "D", "v", "P", "X"]


def _colours():
    import seaborn as sns

    pal = sns.color_palette("colorblind", 3)
    return dict(zip(INTEGRATORS, pal))


def _save(fig, path) -> Path:
    return save_figure_atomic(fig, path, dpi=150, bbox_inches="tight")


def _pareto_front(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Indices of the non-dominated points (smaller x and y are better), by increasing x."""
    order = np.argsort(x, kind="stable")
    front, best = [], np.inf
    for i in order:
        if y[i] < best:
            front.append(i)
            best = y[i]
    return np.array(front, dtype=int)


def plot_pareto(table: pd.DataFrame, path, measure: str = "wall") -> Path:
    """Error against the cost of a run (log-log; ``measure``: "wall" or "cpu" time, as the
    table's ``cost_s``), one colour per integrator, one marker per spacing."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import seaborn as sns
    from matplotlib.lines import Line2D
    from matplotlib.ticker import NullFormatter

    sns.set_theme(style="whitegrid", context="notebook")
    st = setting_summary(table)
    col = _colours()
    hs = sorted(st["spacing_m"].unique(), reverse=True)
    mk = {h: _MARKERS[k % len(_MARKERS)] for k, h in enumerate(hs)}
    panels = [("peak_force_error_mean", "peak_force_rel_error", "relative error of the peak force"),
              ("force_l2_smooth_error_mean", "force_l2_smooth_rel_error",
               "relative L2 error of the force history\n(moving average)"),
              ("force_l2_error_mean", "force_l2_rel_error", "relative L2 error of the force history (raw)")]
    fig, axes = plt.subplots(1, 3, figsize=(17, 5.4), layout="constrained")
    plotted = st[(~st.is_reference) & (st.n_ok > 0)]
    n_failed = int((st.n_ok < st.n_sheets).sum())
    for ax, (mean_col, run_col, label) in zip(axes, panels):
        ok = table[(table.status == "ok") & (~table.is_reference)]
        floor = 1e-6
        for h in hs:
            s = plotted[(plotted.spacing_m == h) & np.isfinite(plotted[mean_col])]
            for integ in INTEGRATORS:
                si = s[s.integrator == integ]
                if len(si):
                    ax.scatter(si["cost_mean_s"], np.maximum(si[mean_col], floor), s=46,
                               marker=mk[h], color=col[integ], edgecolor="black", linewidth=0.5,
                               zorder=4)
                runs = ok[(ok.spacing_m == h) & (ok.integrator == integ)]
                ax.scatter(runs["cost_s"], np.maximum(runs[run_col], floor), s=10,
                           marker=mk[h], color=col[integ], alpha=0.3, linewidth=0, zorder=3)
            if len(s):
                fr = _pareto_front(s["cost_mean_s"].to_numpy(float), s[mean_col].to_numpy(float))
                xs = s["cost_mean_s"].to_numpy(float)[fr]
                ys = np.maximum(s[mean_col].to_numpy(float)[fr], floor)
                ax.step(xs, ys, where="post", color="0.35", lw=1.0, ls="--", zorder=2)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(COST_LABELS[measure])
        ax.set_ylabel(label)
    handles = [Line2D([], [], ls="", marker="o", color=col[i], markeredgecolor="black",
                      label=i) for i in INTEGRATORS if i in set(st.integrator)]
    handles += [Line2D([], [], ls="", marker=mk[h], color="0.6", markeredgecolor="black",
                       label=f"h = {h:g} m") for h in hs]
    handles += [Line2D([], [], ls="--", color="0.35", label="Pareto front per spacing"),
                Line2D([], [], ls="", marker="o", color="0.5", alpha=0.35, markersize=4,
                       label="single sheets (large: mean)")]
    axes[-1].legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9)
    ref = table[table.is_reference]["setting"].iloc[0] if table.is_reference.any() else "?"
    ref_label = ref.split("_", 1)[1].replace("_dt", " at dt/T_crit = ")
    fig.suptitle("Speed against accuracy: every setting vs the reference on the same sheet "
                 f"({ref_label}, at each spacing)"
                 + (f"; {n_failed} setting(s) failed or diverged on some sheet (left out)"
                    if n_failed else ""),
                 fontsize=11)
    return _save(fig, path)


def plot_convergence(table: pd.DataFrame, path) -> Path:
    """Errors against dt / T_crit per integrator (base tolerances), one column per spacing."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import seaborn as sns
    from matplotlib.lines import Line2D

    sns.set_theme(style="whitegrid", context="notebook")
    col = _colours()
    st = setting_summary(table)
    st = st[st.tolerances == ""]
    hs = sorted(st["spacing_m"].unique(), reverse=True)
    metrics = [("peak_force_error_mean", "peak force\nrel. error"),
               ("time_of_peak_error_mean", "time of peak\nrel. error"),
               ("force_l2_smooth_error_mean", "force history\nL2 error (smoothed)"),
               ("energy_balance_error_max", "|energy residual|\n/ work (worst sheet)")]
    fig, axes = plt.subplots(len(metrics), len(hs), figsize=(4.3 * len(hs), 2.5 * len(metrics)),
                             sharex=True, sharey="row", squeeze=False, layout="constrained")
    floor = 1e-6
    for j, h in enumerate(hs):
        sh = st[st.spacing_m == h]
        for i, (c, label) in enumerate(metrics):
            ax = axes[i, j]
            for integ in INTEGRATORS:
                si = sh[sh.integrator == integ].sort_values("dt_factor")
                if not len(si):
                    continue
                good = si[(si.n_ok == si.n_sheets) & ~si.is_reference]
                ax.plot(good["dt_factor"], np.maximum(good[c].to_numpy(float), floor), "-o",
                        color=col[integ], ms=4, lw=1.3)
                bad = si[si.n_ok < si.n_sheets]
                if len(bad):
                    ax.scatter(bad["dt_factor"], np.full(len(bad), 1.0), marker="x", s=40,
                               color=col[integ], zorder=5, clip_on=False)
            ax.set_xscale("log")
            ax.set_yscale("log")
            if j == 0:
                ax.set_ylabel(label)
            if i == 0:
                ax.set_title(f"h = {h:g} m")
            if i == len(metrics) - 1:
                ax.set_xlabel("dt / T_crit")
    handles = [Line2D([], [], color=col[i], marker="o", label=i) for i in INTEGRATORS
               if i in set(st.integrator)]
    handles.append(Line2D([], [], ls="", marker="x", color="0.3",
                          label="failed/diverged on a sheet (drawn at 1)"))
    axes[0, -1].legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=9)
    fig.suptitle("Time-step convergence at each spacing: mean over the sheets, against the "
                 "reference on the same sheet", fontsize=11)
    return _save(fig, path)


def plot_spacing(table: pd.DataFrame, spacing: pd.DataFrame, path, results_dir=None) -> Path:
    """The spacing as a model change: peak force, time of peak, broken fraction against h, and
    the reference force histories of sheet 0 at each spacing."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import seaborn as sns
    from matplotlib.ticker import FuncFormatter, NullFormatter

    sns.set_theme(style="whitegrid", context="notebook")
    col = _colours()
    fig = plt.figure(figsize=(15, 8.5), layout="constrained")
    gs = fig.add_gridspec(2, 3)
    panels = [("peak_force_N", 1e6, "peak force (MN)"), ("time_of_peak_s", 1.0, "time of peak (s)"),
              ("broken_fraction", 1.0, "broken fraction of the elements")]
    t = table.copy()
    t["broken_fraction"] = t["n_broken"].astype(float) / t["n_elements"].astype(float)
    keys = list(dict.fromkeys(spacing["setting_key"])) if len(spacing) else []
    # the reference first, then the paper's setting and two more run at every spacing
    ref_keys = [k for k in keys if spacing[spacing.setting_key == k]["is_reference"].any()]
    preferred = [k for k in ("hht_dt0.1", "explicit_dt0.1", "hht-newton_dt0.1") if k in keys]
    others = [k for k in preferred + keys if k not in ref_keys]
    show = ref_keys + list(dict.fromkeys(others))[:3]
    styles = ["-", "--", ":", "-."]
    for p, (c, scale, label) in enumerate(panels):
        ax = fig.add_subplot(gs[0, p])
        for n, key in enumerate(show):
            sids = spacing[spacing.setting_key == key]["setting"]
            rows = t[t.setting.isin(sids) & (t.status == "ok")]
            if not len(rows):
                continue
            integ = rows["integrator"].iloc[0]
            ax.scatter(rows["spacing_m"], rows[c] / scale, color=col[integ], s=16, alpha=0.5)
            m = rows.groupby("spacing_m")[c].mean() / scale
            ax.plot(m.index, m.values, styles[n % 4], marker="o", color=col[integ], lw=1.5,
                    label=key.replace("_", " ") + (" (reference)" if key in ref_keys else ""))
        ax.set_xscale("log")
        ax.set_xticks(sorted(t["spacing_m"].unique()))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("lattice spacing h (m)")
        ax.set_ylabel(label)
        if p == 0:
            ax.legend(fontsize=8)
    ax = fig.add_subplot(gs[1, :])
    refs = t[t.is_reference & (t.sheet == 0)].sort_values("spacing_m", ascending=False)
    pal = sns.color_palette("viridis", max(len(refs), 1))
    for n, (_, r) in enumerate(refs.iterrows()):
        d = Path(r["run_dir"])
        if results_dir is not None and not d.is_absolute():
            d = Path(results_dir) / d
        hp = d / "history.parquet"
        if not hp.exists():
            continue
        h = read_parquet_checked(hp, ("time_s", "force_normal_N"))
        ax.plot(h["time_s"], h["force_normal_N"] / 1e6, color=pal[n], lw=0.9,
                label=f"h = {r['spacing_m']:g} m ({int(r['n_nodes'])} nodes), {r['status']}")
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("normal force (MN)")
    ax.set_title("reference force history of sheet 0 at each spacing (a different lattice, not a "
                 "refined one)", fontsize=10)
    ax.legend(fontsize=8, loc="upper left")
    fig.suptitle("Lattice spacing changes the model: statistics over the sheets at each spacing",
                 fontsize=11)
    return _save(fig, path)


def make_plots(cfg: Mapping, table: pd.DataFrame, spacing: pd.DataFrame, out_dir,
               results_dir=None) -> list[Path]:
    out = Path(out_dir)
    return [plot_pareto(table, out / PLOT_FILES["pareto"], cfg["tradeoff"]["time_measure"]),
            plot_convergence(table, out / PLOT_FILES["convergence"]),
            plot_spacing(table, spacing, out / PLOT_FILES["spacing"], results_dir=results_dir)]
