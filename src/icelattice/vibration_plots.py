"""Figures of the ice-induced vibration study: the regime map and the force / displacement PSDs.

``plot_regime_map``: four panels against ice velocity (the fraction of runs in each
regime; the failure frequency and the dominant force and displacement frequencies with
the natural frequency; the displacement amplitude; the peak structure velocity over
the ice velocity with the 1-1.5 lock-in range and Toyama's 1.2). ``plot_psds``: the
median Welch PSDs of the contact force, the structure displacement and its dynamic part
``x - F/k`` per velocity, with their 5-95 % bands and the natural frequency marked.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from icelattice.study_plots import _palette, _save, plt, sns
from icelattice.vibration import REGIMES

_REGIME_COLOURS = {"intermittent": "#4c72b0", "lock-in": "#c44e52", "continuous": "#55a868"}


def plot_regime_map(table: pd.DataFrame, regimes: pd.DataFrame, path) -> Path:
    """The regime map: regime fractions, frequencies, amplitude and velocity ratio per velocity.

    ``table``: the vibration table (one row per run); ``regimes``: the per-velocity
    table (:func:`icelattice.vibration.regime_table`). Points: single runs (ok only).
    """
    ok = table[table["status"] == "ok"]
    f_n = float(regimes["natural_frequency_Hz"].iloc[0])
    v = regimes["velocity_m_s"].to_numpy()
    pos = np.arange(len(v))
    labels = [f"{x:g}" for x in v]
    fig, axes = plt.subplots(4, 1, figsize=(7.5, 11.0), sharex=True, layout="constrained")

    ax = axes[0]
    bottom = np.zeros(len(v))
    for r in REGIMES:
        frac = regimes[f"fraction_{r.replace('-', '_')}"].fillna(0.0).to_numpy()
        ax.bar(pos, frac, bottom=bottom, color=_REGIME_COLOURS[r], label=r, width=0.7)
        bottom += frac
    for p, n in zip(pos, regimes["n_ok"]):
        ax.text(p, 1.02, f"n={n}", ha="center", va="bottom", fontsize=7)
    ax.set_ylim(0, 1.12)
    ax.set_ylabel("fraction of runs")
    ax.legend(fontsize=8, ncol=3, loc="upper center", bbox_to_anchor=(0.5, -0.02), frameon=False)
    ax.set_title(f"Ice-induced vibration regimes (structure f$_n$ = {f_n:.3g} Hz)")

    index = {float(x): k for k, x in enumerate(v)}
    xs = ok["velocity_m_s"].map(lambda x: index[float(x)]).to_numpy(dtype=float)
    jitter = np.random.default_rng(0).uniform(-0.15, 0.15, xs.size)  # fixed seed: same figure

    ax = axes[1]
    for col, mark, name in (("failure_frequency_Hz", "o", "failure (load drops)"),
                            ("force_psd_peak_Hz", "s", "force PSD peak"),
                            ("dynamic_displacement_psd_peak_Hz", "^", "dynamic displacement PSD peak")):
        ax.scatter(xs + jitter, ok[col], marker=mark, s=14, alpha=0.7, label=name)
    ax.axhline(f_n, color="k", linestyle="--", linewidth=1, label="natural frequency")
    ax.set_yscale("log")
    ax.set_ylabel("frequency (Hz)")
    ax.legend(fontsize=7, loc="upper left")

    ax = axes[2]
    for r in REGIMES:
        sel = (ok["regime"] == r).to_numpy()
        ax.scatter(xs[sel] + jitter[sel], ok["displacement_amplitude_m"].to_numpy()[sel] * 1e3,
                   s=14, color=_REGIME_COLOURS[r], label=r)
    for r in REGIMES:
        sel = (ok["regime"] == r).to_numpy()
        ax.scatter(xs[sel] + jitter[sel], ok["dynamic_amplitude_m"].to_numpy()[sel] * 1e3,
                   s=14, marker="x", color=_REGIME_COLOURS[r])
    ax.scatter([], [], marker="o", color="0.4", s=14, label="displacement x")
    ax.scatter([], [], marker="x", color="0.4", s=14, label="dynamic part x - F/k")
    ax.legend(fontsize=7, loc="upper left")
    ax.set_yscale("log")
    ax.set_ylabel("amplitude (mm)\n(half the 5-95 % range)")

    ax = axes[3]
    ax.axhspan(1.0, 1.5, color="0.85", label="lock-in range 1-1.5")
    ax.axhline(1.2, color="0.4", linestyle=":", label="Toyama ~1.2")
    for r in REGIMES:
        sel = (ok["regime"] == r).to_numpy()
        ax.scatter(xs[sel] + jitter[sel], ok["velocity_ratio"].to_numpy()[sel], s=14,
                   color=_REGIME_COLOURS[r])
    ax.set_ylabel("peak structure velocity /\nice velocity")
    ax.set_yscale("log")
    ax.legend(fontsize=7, loc="upper right")
    ax.set_xticks(pos, labels)
    ax.set_xlabel("ice velocity (m/s)")
    return _save(fig, path)


def plot_psds(bands: pd.DataFrame, natural_frequency_Hz: float, path) -> Path:
    """Median PSDs of contact force (MN^2/Hz), structure displacement and dynamic displacement
    ``x - F/k`` (mm^2/Hz) per velocity, with the natural frequency dashed."""
    panels = (("force", 1e-12, "MN$^2$/Hz", "contact force"),
              ("displacement", 1e6, "mm$^2$/Hz", "structure displacement"),
              ("dynamic_displacement", 1e6, "mm$^2$/Hz", "dynamic displacement x - F/k"))
    fig, axes = plt.subplots(1, 3, figsize=(16.0, 4.8), layout="constrained")
    colours = _palette(bands["velocity_m_s"].unique()) if len(bands) else {}
    for ax, (name, scale, unit, title) in zip(axes, panels):
        sel = bands[(bands["quantity"] == name) & (bands["frequency_Hz"] > 0)]
        for v, g in sel.groupby("velocity_m_s"):
            c = colours[float(v)]
            ax.fill_between(g["frequency_Hz"], g["psd_p05"] * scale, g["psd_p95"] * scale,
                            color=c, alpha=0.15, linewidth=0)
            ax.plot(g["frequency_Hz"], g["psd_median"] * scale, color=c, linewidth=1.4,
                    label=f"{v:g} m/s (n={int(g['n_runs'].iloc[0])})")
        ax.axvline(natural_frequency_Hz, color="k", linestyle="--", linewidth=1,
                   label=f"f$_n$ = {natural_frequency_Hz:.3g} Hz")
        ax.set_xscale("log")
        if len(sel):
            ax.set_yscale("log")
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel(f"PSD ({unit})")
        ax.set_title(f"{title}: median, 5-95 % band")
    axes[0].legend(fontsize=7, loc="lower left")
    sns.despine(fig)
    return _save(fig, path)
