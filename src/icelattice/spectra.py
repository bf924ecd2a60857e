"""Spectra of the contact force: per-run Welch PSDs, per-velocity bands, Kärnä's model fitted.

A run's force history (``time_s``, ``force_normal_N``, one row every
``solver.record_every`` steps) is resampled onto a uniform grid from its first
contact to its end and reduced to a one-sided power spectral density by
:func:`icelattice.psd.welch` (``scipy.signal.welch``'s estimate: Hann segments of
``segment_s`` seconds, half overlap, linear trend removed per segment), in N^2/Hz.
Per velocity, :func:`spectrum_bands` gives the median PSD over the realisations with
its 5-95 % band and the median force variance ``sigma^2 = integral of the PSD`` (the
variance the spectrum carries).

Kärnä's random-crushing spectrum (Kärnä & Qu 2006; ISO 19906, A.8.2.6.3)

    S(f) = a sigma^2 / (1 + K_s a^1.5 f^2),   a = b / v^0.6

is fitted (:func:`fit_karna`) to the median PSDs of every velocity at once, by
least squares on the logarithms over ``0 < f <= f_max`` (half the Nyquist
frequency of the records by default, away from aliasing), with the sigma^2 of
each velocity held at its median. ``a`` is in s (S / sigma^2 is in 1/Hz), ``b``
in s (m/s)^0.6, ``K_s`` in s^-1/2.
"""
from __future__ import annotations

import math
import os
from typing import Mapping, Sequence

import numpy as np
import pandas as pd
from scipy import integrate, optimize

from icelattice.parquet_io import read_parquet_checked
# dominant_frequency: the run summary's estimate, kept importable from here
from icelattice.psd import (dominant_frequency, from_first_contact,  # noqa: F401
                            segment_samples, uniform_record, welch)

#: Columns of the force-spectra table (``results/force_spectra.parquet``).
SPECTRA_COLUMNS = ["velocity_m_s", "frequency_Hz", "psd_median_N2_Hz", "psd_p05_N2_Hz",
                   "psd_p95_N2_Hz", "psd_karna_N2_Hz", "n_runs", "force_variance_median_N2",
                   "dominant_frequency_Hz"]


def force_psd(time_s, force_N, segment_s: float):
    """One-sided Welch PSD of one force history from its first contact on.

    ``time_s``, ``force_N``: (n,) arrays, s and N, increasing times. Returns
    ``(frequency_Hz (m,), psd_N2_Hz (m,), dt_s)``, or ``None`` when the record
    after the first contact is shorter than four samples. The segment is cut to
    the record's length when the record is shorter than ``segment_s``.
    """
    record = from_first_contact(time_s, force_N, force_N)
    if record is None:
        return None
    y, dt = uniform_record(*record)
    if not dt > 0:
        raise ValueError("force history times must increase")
    freq, psd = welch(y, 1.0 / dt, segment_samples(y.size, segment_s, dt), detrend="linear")
    return freq, psd, dt


def spectrum_bands(history_paths_by_velocity: Mapping[float, Sequence[str | os.PathLike]],
                   segment_s: float) -> pd.DataFrame:
    """Median PSD of the contact force per velocity, with the 5-95 % band over realisations.

    Every run of one velocity is put on the frequency grid of that velocity's
    shortest segment (linear interpolation of the PSD, which keeps its integral
    to the resolution of the grid). Columns: :data:`SPECTRA_COLUMNS` without the
    Kärnä model (NaN until :func:`add_karna` fills it).
    """
    if not segment_s > 0:
        raise ValueError(f"study.psd_segment_s must be positive, got {segment_s!r}")
    frames = []
    for v in sorted(history_paths_by_velocity):
        runs = []
        for p in history_paths_by_velocity[v]:
            h = read_parquet_checked(p, ("time_s", "force_normal_N"))
            out = force_psd(h["time_s"].to_numpy(), h["force_normal_N"].to_numpy(), segment_s)
            if out is not None:
                runs.append(out)
        if not runs:
            continue
        ref = min(runs, key=lambda r: (r[0].size, -r[0][-1]))[0]
        vals = np.vstack([np.interp(ref, fr, ps, right=np.nan) for fr, ps, _ in runs])
        variance = np.array([integrate.trapezoid(ps, fr) for fr, ps, _ in runs])
        med = np.nanmedian(vals, axis=0)
        pos = ref > 0
        dominant = float(ref[pos][np.nanargmax(med[pos])]) if pos.any() else float("nan")
        frames.append(pd.DataFrame({
            "velocity_m_s": float(v), "frequency_Hz": ref, "psd_median_N2_Hz": med,
            "psd_p05_N2_Hz": np.nanpercentile(vals, 5, axis=0),
            "psd_p95_N2_Hz": np.nanpercentile(vals, 95, axis=0),
            "psd_karna_N2_Hz": np.nan, "n_runs": np.int64(len(runs)),
            "force_variance_median_N2": float(np.median(variance)),
            "dominant_frequency_Hz": dominant,
        }))
    if not frames:
        return pd.DataFrame({c: pd.Series(dtype="int64" if c == "n_runs" else "float64")
                             for c in SPECTRA_COLUMNS})
    return pd.concat(frames, ignore_index=True)[SPECTRA_COLUMNS]


def karna_psd(frequency_Hz, velocity_m_s, variance_N2, b, K_s):
    """Kärnä's spectrum ``a sigma^2 / (1 + K_s a^1.5 f^2)`` with ``a = b / v^0.6``, N^2/Hz."""
    a = b / np.asarray(velocity_m_s, dtype=float) ** 0.6
    f = np.asarray(frequency_Hz, dtype=float)
    return a * variance_N2 / (1.0 + K_s * a ** 1.5 * f * f)


def fit_karna(bands: pd.DataFrame, f_max_Hz: float | None = None) -> dict:
    """Least-squares fit of (b, K_s) to the median PSDs, on log S over ``0 < f <= f_max_Hz``.

    ``f_max_Hz`` defaults to half the Nyquist frequency of the coarsest record
    (the grid's highest frequency is the Nyquist frequency). Returns
    ``{"b": ..., "K_s": ..., "rms_log10": ..., "f_max_Hz": ..., "n_points": ...}``
    (``rms_log10``: root-mean-square misfit in decades).
    """
    if bands.empty:
        raise ValueError("no spectra to fit")
    if f_max_Hz is None:
        f_max_Hz = 0.5 * float(bands.groupby("velocity_m_s")["frequency_Hz"].max().min())
    sel = bands[(bands["frequency_Hz"] > 0) & (bands["frequency_Hz"] <= f_max_Hz)
                & (bands["psd_median_N2_Hz"] > 0) & np.isfinite(bands["psd_median_N2_Hz"])]
    if len(sel) < 2:
        raise ValueError(f"fewer than two positive PSD values below {f_max_Hz:g} Hz to fit")
    f = sel["frequency_Hz"].to_numpy()
    v = sel["velocity_m_s"].to_numpy()
    var = sel["force_variance_median_N2"].to_numpy()
    logs = np.log(sel["psd_median_N2_Hz"].to_numpy())

    def residual(p):
        return np.log(karna_psd(f, v, var, math.exp(p[0]), math.exp(p[1]))) - logs

    # start: a from the low-frequency plateau S(0) = a sigma^2, K_s from the half-power point
    low = sel.groupby("velocity_m_s").head(3)
    a0 = float(np.median(low["psd_median_N2_Hz"] / low["force_variance_median_N2"]))
    b0 = a0 * float(np.median(v)) ** 0.6
    fc = float(np.median(f))
    k0 = 1.0 / (max(a0, 1e-12) ** 1.5 * fc * fc)
    fit = optimize.least_squares(residual, [math.log(max(b0, 1e-12)), math.log(k0)], method="lm")
    b, K_s = (math.exp(x) for x in fit.x)
    return {"b": b, "K_s": K_s, "rms_log10": float(np.sqrt(np.mean(fit.fun ** 2)) / math.log(10)),
            "f_max_Hz": float(f_max_Hz), "n_points": int(len(sel))}


def add_karna(bands: pd.DataFrame, fit: Mapping) -> pd.DataFrame:
    """``bands`` with ``psd_karna_N2_Hz`` filled from a :func:`fit_karna` result."""
    out = bands.copy()
    out["psd_karna_N2_Hz"] = karna_psd(out["frequency_Hz"], out["velocity_m_s"],
                                       out["force_variance_median_N2"], fit["b"], fit["K_s"])
    return out
