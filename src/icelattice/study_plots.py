"""Plots of a Monte-Carlo velocity study (PNG, matplotlib Agg backend, seaborn style).

Each figure is meant to be read without a caption: it has a title, axis
labels with units and a legend. Forces are shown in MN, times in s.

- :func:`plot_peak_force` / :func:`plot_time_of_peak`: distribution over the
  realisations per velocity (box + every realisation + mean with its 95 % CI),
  with the paper's Table 2 (one realisation per velocity) overlaid;
- :func:`plot_force_histories`: median force history per velocity with the
  5-95 % band over realisations (the paper's Figure 10, statistically);
- :func:`plot_convergence`: running mean of the peak force and its 95 % CI as
  realisations are added, one panel per velocity;
- :func:`plot_crack_gallery`: crack patterns of realisation 0 per velocity,
  at the end of the run and at the force peak side by side, each with its
  time, drawn by :func:`icelattice.plotting.draw_crack_pattern`.

:func:`make_study_plots` reads a study's results folder and writes them all (or some);
:func:`make_distribution_plots` draws the first four from the study tables and
:func:`make_crack_gallery` the gallery from the summary rows of realisation 0, so that the
workflow can draw the gallery as soon as the batches holding realisation 0 are done.
"""
from __future__ import annotations

import math
import re
import warnings
from pathlib import Path
from typing import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import seaborn as sns  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from icelattice.atomic_io import save_figure_atomic  # noqa: E402
from icelattice.parquet_io import read_parquet_checked  # noqa: E402
from icelattice.study import (DISTRIBUTION_PLOTS, HISTORY_BAND_COLUMNS, PAPER_TABLE2,  # noqa: E402
                              PLOT_FILES, SUMMARY_REQUIRED, convergence, mean_ci95)

_DPI = 150
_PAPER_STYLE = dict(marker="*", s=220, color="crimson", edgecolor="black", linewidth=0.8, zorder=6)
_PAPER_LABEL = "paper, Table 2 (one realisation)"


def _palette(velocities: Sequence[float]) -> dict[float, tuple]:
    vs = sorted(float(v) for v in velocities)
    colours = sns.color_palette("viridis", max(len(vs), 1))
    return {v: colours[k] for k, v in enumerate(vs)}


def _save(fig, path) -> Path:
    return save_figure_atomic(fig, path, dpi=_DPI, bbox_inches="tight")


def _counts_note(summary: pd.DataFrame) -> str:
    n_total = len(summary)
    n_fail = int((summary["status"] != "ok").sum())
    n_v = summary["velocity_m_s"].nunique()
    per_v = summary.groupby("velocity_m_s").size()
    per = f"{per_v.iloc[0]}" if per_v.nunique() == 1 else f"{per_v.min()}-{per_v.max()}"
    note = f"{per} realisations per velocity, {n_v} velocities"
    note += f"; {n_fail} of {n_total} runs failed (left out)" if n_fail else "; no failed runs"
    return note


# --------------------------------------------------------------------------- distributions

def _distribution(summary: pd.DataFrame, column: str, scale: float, unit_label: str,
                  title: str, path, paper: pd.DataFrame | None) -> Path:
    sns.set_theme(style="whitegrid", context="notebook")
    ok = summary[(summary["status"] == "ok") & np.isfinite(summary[column].astype(float))].copy()
    ok["value"] = ok[column].astype(float) / scale
    vs = sorted(float(v) for v in summary["velocity_m_s"].unique())
    pal = _palette(vs)
    fig, ax = plt.subplots(figsize=(8, 5.2))
    handles = []
    paper_v = list(paper["velocity_m_s"]) if paper is not None else []
    xs = sorted(set(round(float(x), 10) for x in vs + paper_v))
    step = float(min(np.diff(xs))) if len(xs) > 1 else max(xs[0], 0.1)
    box_w = 0.45 * step  # box width in m/s
    if len(ok):
        # seaborn's native-scale widths are fractions of the smallest spacing of the plotted x
        ok_v = np.unique(ok["velocity_m_s"].to_numpy(dtype=float))
        native = float(np.min(np.diff(ok_v))) if ok_v.size > 1 else 1.0
        with warnings.catch_warnings():  # seaborn 0.13 passes matplotlib 3.11's deprecated `vert`
            warnings.simplefilter("ignore", matplotlib.MatplotlibDeprecationWarning)
            sns.boxplot(data=ok, x="velocity_m_s", y="value", hue="velocity_m_s", palette=pal,
                        native_scale=True, width=box_w / native, fliersize=0, linewidth=1.0,
                        boxprops={"alpha": 0.45}, legend=False, ax=ax)
        sns.stripplot(data=ok, x="velocity_m_s", y="value", native_scale=True,
                      jitter=0.3 * box_w / native, color="0.15", size=3.5, alpha=0.7, ax=ax)
        means = ok.groupby("velocity_m_s")["value"].apply(lambda s: mean_ci95(s.to_numpy()))
        mv = np.array(means.index, dtype=float)
        m = np.array([t[0] for t in means])
        lo = np.array([t[1] for t in means])
        hi = np.array([t[2] for t in means])
        err = np.vstack([m - np.where(np.isfinite(lo), lo, m), np.where(np.isfinite(hi), hi, m) - m])
        ax.errorbar(mv + 0.5 * box_w + 0.08 * step, m, yerr=err, fmt="D", color="black",
                    markerfacecolor="white", markersize=6, capsize=4, lw=1.3, zorder=5)
        handles += [
            Patch(facecolor="0.75", edgecolor="0.3", label="this study: quartiles, whiskers 1.5 IQR"),
            Line2D([], [], marker="o", ls="", color="0.15", alpha=0.7, markersize=5,
                   label=f"this study: each realisation (n = {len(ok)})"),
            Line2D([], [], marker="D", ls="-", color="black", markerfacecolor="white",
                   label="this study: mean and 95 % CI of the mean"),
        ]
    else:
        ax.text(0.5, 0.5, "no successful realisation", transform=ax.transAxes, ha="center")
    if paper is not None and len(paper):
        ax.scatter(paper["velocity_m_s"], paper[column] / scale, label=_PAPER_LABEL, **_PAPER_STYLE)
        handles.append(Line2D([], [], ls="", marker="*", markersize=14, markerfacecolor="crimson",
                              markeredgecolor="black", label=_PAPER_LABEL))
    ax.set_xlim(min(xs) - 0.7 * step, max(xs) + 0.7 * step)
    ax.set_xticks(xs)
    ax.set_xlabel("ice velocity v (m/s)")
    ax.set_ylabel(unit_label)
    ax.set_ylim(bottom=0)
    ax.set_title(f"{title}\n{_counts_note(summary)}", fontsize=11)
    ax.legend(handles=handles, loc="best", fontsize=8.5, framealpha=0.9)
    return _save(fig, path)


def plot_peak_force(summary: pd.DataFrame, path, paper: pd.DataFrame | None = PAPER_TABLE2) -> Path:
    """Peak contact force (MN) per velocity: box, realisations, mean +/- 95 % CI, paper's Table 2."""
    return _distribution(summary, "peak_force_N", 1e6, "peak normal contact force (MN)",
                         "Peak ice force on the structure vs ice velocity", path, paper)


def plot_time_of_peak(summary: pd.DataFrame, path, paper: pd.DataFrame | None = PAPER_TABLE2) -> Path:
    """Time of the peak force (s) per velocity, as :func:`plot_peak_force`."""
    return _distribution(summary, "time_of_peak_s", 1.0, "time of the peak force (s)",
                         "Time of the peak ice force vs ice velocity", path, paper)


# --------------------------------------------------------------------------- histories

def plot_force_histories(bands: pd.DataFrame, path, paper: pd.DataFrame | None = PAPER_TABLE2) -> Path:
    """Median normal contact force history per velocity with its 5-95 % band over realisations."""
    sns.set_theme(style="whitegrid", context="notebook")
    fig, ax = plt.subplots(figsize=(9, 5.2))
    vs = sorted(float(v) for v in bands["velocity_m_s"].unique())
    pal = _palette(vs)
    handles = []
    t_max = float(bands["time_s"].max()) if len(bands) else 1.0
    shown_paper = False
    for v in vs:
        b = bands[bands["velocity_m_s"] == v].sort_values("time_s")
        c = pal[v]
        t = b["time_s"].to_numpy()
        ax.fill_between(t, b["force_normal_p05_N"] / 1e6, b["force_normal_p95_N"] / 1e6,
                        color=c, alpha=0.22, lw=0)
        ax.plot(t, b["force_normal_median_N"] / 1e6, color=c, lw=1.6)
        handles.append(Line2D([], [], color=c, lw=2.5,
                              label=f"v = {v:g} m/s (n = {int(b['n_runs'].max())} runs)"))
        if paper is not None:
            row = paper[np.isclose(paper["velocity_m_s"], v) & (paper["time_of_peak_s"] <= t_max)]
            if len(row):
                shown_paper = True
                ax.scatter(row["time_of_peak_s"], row["peak_force_N"] / 1e6, marker="*", s=200,
                           color=c, edgecolor="black", linewidth=0.8, zorder=6)
    handles.append(Patch(facecolor="0.6", alpha=0.35, label="5-95 % band over realisations"))
    if shown_paper:
        handles.append(Line2D([], [], ls="", marker="*", markersize=13, markerfacecolor="0.8",
                              markeredgecolor="black", label="paper, Table 2 peak (one realisation)"))
    if not vs:
        ax.text(0.5, 0.5, "no successful realisation", transform=ax.transAxes, ha="center")
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("normal contact force (MN)")
    ax.set_xlim(0, t_max)
    ax.set_ylim(bottom=0)
    ax.set_title("Ice force on the structure over time: median (line) and 5-95 % band per velocity",
                 fontsize=11)
    ax.legend(handles=handles, loc="best", fontsize=8.5, framealpha=0.9)
    return _save(fig, path)


# --------------------------------------------------------------------------- convergence

def plot_convergence(summary: pd.DataFrame, path, paper: pd.DataFrame | None = PAPER_TABLE2,
                     target_N: float | None = None) -> Path:
    """Running mean peak force (MN) and its 95 % CI against the number of realisations, per velocity.

    ``target_N`` (adaptive precision, ``study.target_ci_halfwidth_N``): the
    target half-width is drawn around each velocity's final mean.
    """
    sns.set_theme(style="whitegrid", context="notebook")
    conv = convergence(summary, "peak_force_N")
    vs = sorted(float(v) for v in summary["velocity_m_s"].unique())
    pal = _palette(vs)
    ncols = min(len(vs), 3) or 1
    nrows = max(1, math.ceil(len(vs) / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 3.4 * nrows), sharex=True,
                             sharey=True, squeeze=False, layout="constrained")
    for k, v in enumerate(vs):
        ax = axes.flat[k]
        c = conv[conv["velocity_m_s"] == v]
        col = pal[v]
        if len(c):
            n = c["n_realisations"].to_numpy()
            ax.fill_between(n, c["ci95_low"] / 1e6, c["ci95_high"] / 1e6, color=col, alpha=0.25, lw=0,
                            label="95 % CI of the mean")
            ax.plot(n, c["mean"] / 1e6, color=col, lw=1.8, marker="o", markersize=2.5,
                    label="mean of the first n")
            ax.axhline(c["mean"].iloc[-1] / 1e6, color=col, ls="--", lw=1,
                       label=f"final mean {c['mean'].iloc[-1] / 1e6:.3g} MN")
            if target_N is not None:
                for sign in (-1, 1):
                    ax.axhline((c["mean"].iloc[-1] + sign * target_N) / 1e6, color="0.3", ls=":", lw=1,
                               label=f"final mean +/- target half-width {target_N / 1e6:.3g} MN"
                               if sign > 0 else None)
        else:
            ax.text(0.5, 0.5, "no successful realisation", transform=ax.transAxes, ha="center")
        if paper is not None:
            row = paper[np.isclose(paper["velocity_m_s"], v)]
            if len(row):
                ax.axhline(float(row["peak_force_N"].iloc[0]) / 1e6, color="crimson", ls=":", lw=1.5,
                           label="paper, Table 2 (one realisation)")
        n_fail = int(((summary["velocity_m_s"] == v) & (summary["status"] != "ok")).sum())
        ax.set_title(f"v = {v:g} m/s" + (f" ({n_fail} failed, left out)" if n_fail else ""), fontsize=10)
        ax.legend(fontsize=7, loc="best", framealpha=0.9)
        ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
    for ax in axes.flat[len(vs):]:
        ax.set_visible(False)
    # one y range for all panels (shared): from 0 to the largest mean, CI bound or paper value
    tops = [conv[c].to_numpy(dtype=float) / 1e6 for c in ("mean", "ci95_high")]
    if paper is not None:
        sel = np.array([np.isclose(v, vs).any() for v in paper["velocity_m_s"]], dtype=bool)
        tops.append(paper.loc[sel, "peak_force_N"].to_numpy(dtype=float) / 1e6)
    top = np.concatenate([t[np.isfinite(t)] for t in tops] + [np.array([0.0])]).max()
    axes.flat[0].set_ylim(0, 1.1 * top if top > 0 else 1.0)
    for ax in axes[-1, :]:
        ax.set_xlabel("number of realisations n")
    for ax in axes[:, 0]:
        ax.set_ylabel("mean peak force (MN)")
    fig.suptitle("Convergence of the mean peak ice force with the number of realisations", fontsize=12)
    return _save(fig, path)


# --------------------------------------------------------------------------- crack patterns

def _draw_crack_pattern():
    try:
        from icelattice.plotting import draw_crack_pattern
    except ImportError as exc:  # the solver's drawing function is the one to use
        raise RuntimeError("icelattice.plotting.draw_crack_pattern is not available; "
                           "the crack-pattern gallery needs it") from exc
    return draw_crack_pattern


def plot_crack_gallery(panels: Sequence[Mapping], path) -> Path:
    """Gallery of crack patterns: one row per velocity, its end state (left) and its state at the peak (right).

    ``panels`` come in the order of :func:`crack_panels` (end, peak) per
    velocity, filled row by row into two columns. Each panel is a mapping with
    ``velocity_m_s``, ``title`` (the lines under the velocity: state and its
    time) and either the drawing data ``positions_m`` (N, 2), ``elements``
    (E, 2), ``broken_mask`` (E,), ``structure_segments`` (S, 2, 2), or
    ``message`` (why there is nothing to draw).
    """
    draw = _draw_crack_pattern()
    sns.set_theme(style="white", context="notebook")
    n = max(len(panels), 1)
    ncols = min(n, len(GALLERY_STATES))
    nrows = math.ceil(n / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(6.4 * ncols, 4.8 * nrows + 0.9), squeeze=False,
                             layout="constrained")
    legend_handles = None
    for k, p in enumerate(panels):
        ax = axes.flat[k]
        if "message" in p:
            ax.text(0.5, 0.5, p["message"], transform=ax.transAxes, ha="center", va="center", wrap=True)
            ax.set_xticks([])
            ax.set_yticks([])
        else:
            draw(ax, np.asarray(p["positions_m"]), np.asarray(p["elements"]),
                 np.asarray(p["broken_mask"], dtype=bool), np.asarray(p["structure_segments"]))
            ax.set_aspect("equal")
            ax.set_xlabel("x (m)")
            ax.set_ylabel("y (m)")
            h, lab = ax.get_legend_handles_labels()
            if h and legend_handles is None:  # labels without per-panel counts such as " (12)"
                legend_handles = {re.sub(r"\s*\(\d+\)$", "", lb): hd for lb, hd in zip(lab, h)}
        ax.set_title(f"v = {p['velocity_m_s']:g} m/s\n{p.get('title', '')}", fontsize=10)
    for ax in axes.flat[len(panels):]:
        ax.set_visible(False)
    for r in range(nrows):  # the states of one run on the same axes, so that they compare
        drawn = [axes[r, c] for c in range(ncols) if r * ncols + c < len(panels)
                 and "message" not in panels[r * ncols + c]]
        if len(drawn) > 1:
            xs = np.array([a.get_xlim() for a in drawn])
            ys = np.array([a.get_ylim() for a in drawn])
            for a in drawn:
                a.set_xlim(xs[:, 0].min(), xs[:, 1].max())
                a.set_ylim(ys[:, 0].min(), ys[:, 1].max())
    for ax in axes.flat[:len(panels)]:
        if ax.get_legend() is not None:
            ax.get_legend().remove()
    if not legend_handles:
        legend_handles = {
            "intact element": Line2D([], [], color="0.55", lw=0.6),
            "broken element": Line2D([], [], color="red", lw=1.5),
            "structure": Line2D([], [], color="black", lw=4),
        }
    fig.legend(list(legend_handles.values()), list(legend_handles.keys()), loc="outside lower center",
               markerscale=4, ncol=len(legend_handles), fontsize=9, frameon=False)
    fig.suptitle("Crack patterns of realisation 0 of each velocity: at the end of the run (left) and "
                 "at the peak force (right);\nthe sheet is pushed from the left against the structure",
                 fontsize=12)
    return _save(fig, path)


def read_sheet_checked(sheet_path):
    """A sheet file, with a clear error if it cannot be read."""
    from icelattice.sheet_io import read_sheet

    try:
        return read_sheet(sheet_path)
    except (OSError, KeyError) as exc:
        raise ValueError(f"sheet file {str(sheet_path)!r} cannot be read: {exc}") from None


#: The two states of each run the gallery shows, left to right: (key, label).
GALLERY_STATES = (("end", "end of the run"), ("peak", "at the force peak"))


def crack_panels(velocity_m_s: float, run_dir, sheet_path, config: Mapping, *,
                 status: str = "ok", realisation: int = 0,
                 peak_force_N: float | None = None) -> list[dict]:
    """The gallery panels of one run: its end state and its state at the force peak, in that order.

    End: the snapshot of the last step the run took (the run's last regular
    snapshot, ``is_peak`` False, largest step), as the paper's Figs. 9 and
    11-14 show the sheets after crushing. Peak: the snapshot ``simulate``
    stores at the step of the peak force (``is_peak`` True). Each panel has the
    elements broken by its time, the structure and a title with the time (and
    the peak force); see :func:`plot_crack_gallery` for the keys.
    """
    run_dir = Path(run_dir)
    snap_file, breaks_file = run_dir / "snapshots.parquet", run_dir / "breaks.parquet"
    head = f"realisation {realisation}"
    snaps = None
    if snap_file.exists():
        snaps = read_parquet_checked(snap_file, ("snapshot", "time_s", "node", "x_m", "y_m"))
    if snaps is None or snaps.empty:
        return [{"velocity_m_s": velocity_m_s, "title": f"{head}, {label}",
                 "message": f"no snapshot written (run status: {status})"} for _, label in GALLERY_STATES]
    sheet = read_sheet_checked(sheet_path)
    elements = np.asarray(sheet.elements)
    br = read_parquet_checked(breaks_file, ("time_s", "element")) if breaks_file.exists() else None
    from icelattice.plotting import structure_segments_for_sheet

    segments = structure_segments_for_sheet(dict(config), sheet)
    if "is_peak" not in snaps.columns:  # a snapshot table without the peak's (older or other code)
        snaps = snaps.assign(is_peak=False)
    order = "step" if "step" in snaps.columns else "time_s"
    per = snaps.groupby("snapshot", sort=True).first()[list(dict.fromkeys([order, "time_s", "is_peak"]))]
    regular = per[~per["is_peak"].astype(bool)]
    chosen = {"end": regular[order].idxmax() if len(regular) else per.index.max(),
              "peak": per.index[per["is_peak"].astype(bool)].max() if per["is_peak"].any() else None}
    panels = []
    for key, label in GALLERY_STATES:
        q = chosen[key]
        if q is None:
            panels.append({"velocity_m_s": velocity_m_s, "title": f"{head}, {label}",
                           "message": "no peak snapshot written"})
            continue
        one = snaps[snaps["snapshot"] == q].sort_values("node")
        t = float(one["time_s"].iloc[0])
        pos = np.full((int(one["node"].max()) + 1, 2), np.nan)
        pos[one["node"].to_numpy(dtype=np.int64)] = one[["x_m", "y_m"]].to_numpy(dtype=float)
        broken = np.zeros(len(elements), dtype=bool)
        if br is not None:
            hit = br.loc[br["time_s"] <= t * (1 + 1e-12) + 1e-12, "element"].to_numpy(dtype=np.int64)
            broken[hit[(hit >= 0) & (hit < len(elements))]] = True
        title = f"{head}, {label}: t = {t:.3g} s"
        if key == "peak" and peak_force_N is not None and np.isfinite(peak_force_N):
            title += f", F = {peak_force_N / 1e6:.3g} MN"
        title += f"\n{int(broken.sum())} of {len(elements)} elements broken"
        if status != "ok":
            title += f" (run status: {status})"
        panels.append({"velocity_m_s": velocity_m_s, "title": title, "state": key, "time_s": t,
                       "positions_m": pos, "elements": elements, "broken_mask": broken,
                       "structure_segments": segments})
    return panels


def crack_panel(velocity_m_s: float, run_dir, sheet_path, config: Mapping, *,
                status: str = "ok", realisation: int = 0, state: str = "end") -> dict:
    """One panel of :func:`crack_panels`: ``state`` ``"end"`` (the run's end) or ``"peak"``."""
    keys = [k for k, _ in GALLERY_STATES]
    if state not in keys:
        raise ValueError(f"state must be one of {keys}, got {state!r}")
    return crack_panels(velocity_m_s, run_dir, sheet_path, config, status=status,
                        realisation=realisation)[keys.index(state)]


# --------------------------------------------------------------------------- all of them

def make_distribution_plots(config: Mapping, summary: pd.DataFrame, bands: pd.DataFrame,
                            out_dir, plots: Sequence[str] = DISTRIBUTION_PLOTS) -> list[Path]:
    """Write the plots of the study tables named in ``plots`` (of
    :data:`icelattice.study.DISTRIBUTION_PLOTS`:
    peak force, time of peak, force-history bands, convergence) into ``out_dir``.
    ``summary`` is the study summary (one row per realisation), ``bands`` the history
    bands. Returns the paths, in that order."""
    out_dir = Path(out_dir)
    target_N = (config.get("study") or {}).get("target_ci_halfwidth_N")
    draw = {
        "peak_force": lambda path: plot_peak_force(summary, path),
        "time_of_peak": lambda path: plot_time_of_peak(summary, path),
        "force_histories": lambda path: plot_force_histories(bands, path),
        "convergence": lambda path: plot_convergence(summary, path, target_N=target_N),
    }
    return [draw[k](out_dir / PLOT_FILES[k]) for k in DISTRIBUTION_PLOTS if k in plots]


def make_crack_gallery(config: Mapping, summary: pd.DataFrame, results_dir, sheets_dir, path) -> Path:
    """Write the crack-pattern gallery of realisation 0 of each velocity to ``path``.

    ``summary`` needs the rows of realisation 0 only (any study summary or batch
    summaries joined by :func:`icelattice.study.aggregate`); a row's ``run_dir`` is
    absolute or relative to ``results_dir``, its sheet file is
    ``sheets_dir/<batch folder>/r00000.parquet``.
    """
    results_dir, sheets_dir = Path(results_dir), Path(sheets_dir)
    panels = []
    for v in sorted(summary["velocity_m_s"].unique()):
        rows = summary[summary["velocity_m_s"] == v].sort_values("realisation")
        r = rows.iloc[0]
        run_dir = Path(r["run_dir"])
        if not run_dir.is_absolute():
            run_dir = results_dir / run_dir
        sheet = sheets_dir / run_dir.parent.name / f"{run_dir.name}.parquet"
        panels += crack_panels(float(v), run_dir, sheet, config, status=str(r["status"]),
                               realisation=int(r["realisation"]), peak_force_N=float(r["peak_force_N"]))
    return plot_crack_gallery(panels, path)


def make_study_plots(config: Mapping, results_dir, out_dir, *, sheets_dir=None,
                     plots: Sequence[str] | None = None) -> list[Path]:
    """Read ``results_dir/{summary,history_bands}.parquet`` and write the study plots into ``out_dir``.

    ``plots`` names the ones to write (keys of :data:`icelattice.study.PLOT_FILES`;
    default: all). The gallery takes realisation 0 of each velocity
    (:func:`make_crack_gallery`): its run folder is the summary's ``run_dir``
    (relative to ``results_dir``), its sheet file
    ``sheets_dir/<batch folder>/r00000.parquet`` (``sheets_dir`` defaults to
    ``results_dir/sheets``). Returns the written paths, named as
    :data:`icelattice.study.PLOT_FILES`.
    """
    wanted = list(PLOT_FILES) if plots is None else list(plots)
    unknown = sorted(set(wanted) - set(PLOT_FILES))
    if unknown:
        raise ValueError(f"unknown study plot(s) {', '.join(unknown)}; allowed: {', '.join(PLOT_FILES)}")
    results_dir, out_dir = Path(results_dir), Path(out_dir)
    sheets_dir = Path(sheets_dir) if sheets_dir is not None else results_dir / "sheets"
    summary = read_parquet_checked(results_dir / "summary.parquet", SUMMARY_REQUIRED + ("run_dir",))
    out = []
    if any(k in wanted for k in DISTRIBUTION_PLOTS):
        bands = read_parquet_checked(results_dir / "history_bands.parquet", HISTORY_BAND_COLUMNS)
        out = make_distribution_plots(config, summary, bands, out_dir, wanted)
    if "crack_patterns" in wanted:
        out.append(make_crack_gallery(config, summary, results_dir, sheets_dir,
                                      out_dir / PLOT_FILES["crack_patterns"]))
    return out
