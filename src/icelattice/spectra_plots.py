"""The force-spectra figure of a study: median PSD per velocity, its 5-95 % band, Kärnä's fit."""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

import pandas as pd

from icelattice.study_plots import _palette, _save, plt


def plot_force_spectra(bands: pd.DataFrame, fit: Mapping, path) -> Path:
    """Log-log PSD of the contact force (N^2/Hz -> MN^2/Hz) against frequency, one colour per velocity.

    Solid: median over the realisations; shaded: 5-95 % band; dashed: Kärnä's
    spectrum with the fitted (b, K_s); the dotted line marks the fit's upper
    frequency.
    """
    fig, ax = plt.subplots(figsize=(7.5, 5.0), layout="constrained")
    colours = _palette(bands["velocity_m_s"].unique())
    scale = 1e-12  # N^2/Hz -> MN^2/Hz
    for v, g in bands.groupby("velocity_m_s"):
        g = g[g["frequency_Hz"] > 0]
        c = colours[float(v)]
        ax.fill_between(g["frequency_Hz"], g["psd_p05_N2_Hz"] * scale, g["psd_p95_N2_Hz"] * scale,
                        color=c, alpha=0.18, linewidth=0)
        ax.plot(g["frequency_Hz"], g["psd_median_N2_Hz"] * scale, color=c, linewidth=1.6,
                label=f"{v:g} m/s (median of {int(g['n_runs'].iloc[0])})")
        ax.plot(g["frequency_Hz"], g["psd_karna_N2_Hz"] * scale, color=c, linewidth=1.2,
                linestyle="--")
    ax.axvline(fit["f_max_Hz"], color="0.4", linestyle=":", linewidth=1)
    ax.plot([], [], color="0.3", linestyle="--",
            label=f"Kärnä: b = {fit['b']:.3g}, K_s = {fit['K_s']:.3g} ({fit['rms_log10']:.2f} decades rms)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("PSD of the contact force (MN$^2$/Hz)")
    ax.set_title("Contact-force spectra: median and 5-95 % band per velocity")
    ax.legend(fontsize=8, loc="lower left")
    return _save(fig, path)
