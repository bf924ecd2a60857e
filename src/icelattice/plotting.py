"""Pictures of one run: the force history (paper Fig. 5) and crack patterns (Figs. 6-9).

Matplotlib with the Agg backend; every figure has a title, axis labels with
units and a legend, so it reads without a caption.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402

from .atomic_io import save_figure_atomic  # noqa: E402
from .parquet_io import read_parquet_checked, read_parquet_metadata  # noqa: E402


def draw_crack_pattern(ax, positions_m, elements, broken_mask, structure_segments=None, *,
                       intact_color="0.35", broken_color="tab:red", lw=0.4):
    """Draw a lattice state on ``ax``.

    positions_m : (N, 2) node positions (m); elements : (E, 2) node indices;
    broken_mask : (E,) bool, True for broken elements (drawn as red marks at
    their midpoints); structure_segments : (S, 2, 2) segment end points (m),
    drawn as a thick black line.
    """
    positions_m = np.asarray(positions_m)
    elements = np.asarray(elements)
    broken_mask = np.asarray(broken_mask, dtype=bool)
    seg = positions_m[elements]
    ax.add_collection(LineCollection(seg[~broken_mask], colors=intact_color, linewidths=lw,
                                     label="intact elements"))
    if broken_mask.any():
        mid = seg[broken_mask].mean(axis=1)
        ax.plot(mid[:, 0], mid[:, 1], ".", color=broken_color, ms=2.0,
                label=f"broken elements ({int(broken_mask.sum())})")
    if structure_segments is not None:
        for k, s in enumerate(np.asarray(structure_segments)):
            ax.plot(s[:, 0], s[:, 1], "-", color="black", lw=3,
                    label="structure" if k == 0 else None)
    lo = positions_m.min(axis=0)
    hi = positions_m.max(axis=0)
    pad = 0.05 * max(hi - lo) + 1.0
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def structure_segments_for_sheet(config: dict, sheet) -> np.ndarray:
    """The structure's segments (S, 2, 2), m, placed as the scene places it, cut for drawing.

    Uses :func:`icelattice.scene.structure_for_sheet` (the same placement the
    simulation used) and trims infinite-looking walls to the sheet's extent
    plus 10 %.
    """
    from .scene import structure_for_sheet

    segs = structure_for_sheet(config, sheet).segments_m.copy()
    w = sheet.width_m
    lo, hi = -0.1 * w, 1.1 * w
    for s in segs:
        d = s[1] - s[0]
        if abs(d[1]) > 1e-12:
            t0, t1 = sorted(((lo - s[0, 1]) / d[1], (hi - s[0, 1]) / d[1]))
            t0, t1 = max(t0, 0.0), min(t1, 1.0)
            if t1 > t0:
                s[:] = [s[0] + t0 * d, s[0] + t1 * d]
    return segs


def plot_force_history(history, path, *, title="Contact force on the structure",
                       structure_motion=False):
    """Normal and tangential contact force against time (paper Fig. 5), PNG.

    ``structure_motion`` (a spring-mounted structure): a second panel under it, sharing
    the time axis, with the structure's displacement ``structure_displacement_m`` (mm)."""
    if structure_motion:
        fig, (ax, ax_u) = plt.subplots(2, 1, figsize=(8, 6.4), sharex=True,
                                       gridspec_kw={"height_ratios": [2, 1]})
    else:
        fig, ax = plt.subplots(figsize=(8, 4.2))
    ax.plot(history["time_s"], history["force_normal_N"] / 1e6, lw=1.0, label="normal force")
    ax.plot(history["time_s"], history["force_tangential_N"] / 1e6, lw=0.8,
            label="tangential (friction) force")
    i = int(np.nanargmax(history["force_normal_N"].to_numpy()))
    ax.plot(history["time_s"].iloc[i], history["force_normal_N"].iloc[i] / 1e6, "v",
            color="tab:red", label=f"recorded peak {history['force_normal_N'].iloc[i] / 1e6:.3f} MN "
                                   f"at {history['time_s'].iloc[i]:.2f} s")
    ax2 = ax.twinx()
    ax2.plot(history["time_s"], history["n_broken"], color="0.5", lw=0.8, ls="--",
             label="broken elements")
    ax2.set_ylabel("broken elements")
    ax.set_ylabel("force (MN)")
    ax.set_title(title)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)
    if structure_motion:
        ax_u.plot(history["time_s"], 1e3 * history["structure_displacement_m"], lw=0.9,
                  color="tab:green", label="structure displacement (spring mount)")
        ax_u.set_ylabel("displacement (mm)")
        ax_u.set_xlabel("time (s)")
        ax_u.legend(loc="upper right", fontsize=8)
        ax_u.grid(alpha=0.3)
    else:
        ax.set_xlabel("time (s)")
    fig.tight_layout()
    _save(fig, path)


def _save(fig, path):
    save_figure_atomic(fig, path, dpi=130)


def plot_run(run_dir, sheet, *, times_s=None, out_dir=None) -> list[Path]:
    """Force history and crack-pattern PNGs of a run folder.

    sheet : the run's :class:`~icelattice.sheet.Sheet` (elements and face).
    times_s : snapshot times to draw (the nearest stored snapshots); default:
    every stored snapshot, the peak included. Returns the written paths.
    """
    run_dir = Path(run_dir)
    out_dir = Path(out_dir) if out_dir is not None else run_dir
    hist = read_parquet_checked(run_dir / "history.parquet", ("time_s", "force_normal_N",
                                                              "force_tangential_N", "n_broken"))
    snaps = read_parquet_checked(run_dir / "snapshots.parquet",
                                 ("snapshot", "time_s", "node", "x_m", "y_m", "is_peak"))
    breaks = read_parquet_checked(run_dir / "breaks.parquet", ("time_s", "element"))
    meta = read_parquet_metadata(run_dir / "history.parquet")
    config = meta.get("config")
    v = meta.get("velocity_m_s")
    written = []
    label = f" (v = {v:g} m/s)" if v is not None else ""
    p = out_dir / "force_history.png"
    spring = bool(config) and (config.get("structure") or {}).get("mount") == "spring"
    if spring:
        hist = read_parquet_checked(run_dir / "history.parquet",
                                    ("time_s", "force_normal_N", "force_tangential_N",
                                     "n_broken", "structure_displacement_m"))
    plot_force_history(hist, p, title="Contact force on the structure" + label,
                       structure_motion=spring)
    written.append(p)
    segs = structure_segments_for_sheet(config, sheet) if config else None
    stored = snaps.groupby("snapshot").first()[["time_s", "is_peak"]]
    if times_s is None:
        chosen = list(stored.index)
    else:
        chosen = sorted({int((stored["time_s"] - t).abs().idxmin()) for t in times_s})
    for q in chosen:
        t = float(stored.loc[q, "time_s"])
        pos = snaps.loc[snaps["snapshot"] == q].sort_values("node")[["x_m", "y_m"]].to_numpy()
        if pos.shape[0] != sheet.n_nodes:
            raise ValueError(f"{run_dir / 'snapshots.parquet'}: snapshot {q} has {pos.shape[0]} "
                             f"nodes, the sheet {sheet.n_nodes}")
        broken = np.zeros(sheet.n_elements, dtype=bool)
        broken[breaks.loc[breaks["time_s"] <= t + 1e-12, "element"].to_numpy(dtype=np.int64)] = True
        fig, ax = plt.subplots(figsize=(9, 5.6))
        draw_crack_pattern(ax, pos, sheet.elements, broken, segs)
        peak = " (peak force)" if bool(stored.loc[q, "is_peak"]) else ""
        ax.set_title(f"Crack pattern at t = {t:.3f} s{peak}{label}")
        ax.legend(loc="upper left", fontsize=8)
        fig.tight_layout()
        name = "crack_pattern_peak.png" if peak else f"crack_pattern_t{t:09.4f}s.png"
        _save(fig, out_dir / name)
        written.append(out_dir / name)
    return written
