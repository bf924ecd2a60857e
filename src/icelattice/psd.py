"""Welch power spectral densities of recorded histories, over numpy alone.

:func:`welch` is the estimate of ``scipy.signal.welch(y, fs, window="hann",
nperseg, noverlap=nperseg // 2, detrend=..., scaling="density")``: periodic Hann
segments of ``nperseg`` samples at a hop of ``nperseg - nperseg // 2``, each
detrended (its mean or its least-squares line removed), their one-sided
periodograms averaged, in (unit of y)^2 / Hz. ``tests/test_psd.py`` holds it to
``scipy.signal.welch`` at round-off.

Why not scipy.signal itself: importing it (scipy 1.17) takes ~0.7 s, most of it
parsing docstrings and loading scipy.stats, and every simulate job paid that once
for the two dominant frequencies of its run summaries (:func:`dominant_frequency`).

:func:`dominant_frequency` is the run summary's ``force_frequency_Hz`` and
``structure_frequency_Hz``; :func:`icelattice.spectra.force_psd` builds the study's
force spectra on the same record (:func:`from_first_contact`, :func:`uniform_record`,
:func:`segment_samples`) and :func:`welch`.
"""
from __future__ import annotations

import math

import numpy as np

DETRENDS = ("constant", "linear")


def hann_periodic(n: int) -> np.ndarray:
    """The periodic (DFT-even) Hann window of n samples, ``scipy.signal.get_window("hann", n)``."""
    if n == 1:
        return np.ones(1)
    return 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(n) / n)


def welch(y, fs: float, nperseg: int, detrend: str = "constant"):
    """One-sided Welch PSD of a uniformly sampled record.

    ``y``: (n,) samples, any unit; ``fs``: sampling frequency, Hz; ``nperseg``:
    segment length, samples (cut to n when longer, as scipy does); ``detrend``:
    ``"constant"`` or ``"linear"`` per segment. Returns ``(frequency_Hz (m,), psd (m,))``
    with ``m = nperseg // 2 + 1``, the PSD in (unit of y)^2 / Hz.
    """
    if detrend not in DETRENDS:
        raise ValueError(f"detrend must be one of {DETRENDS}, got {detrend!r}")
    y = np.asarray(y, dtype=float)
    n = y.size
    nperseg = int(min(nperseg, n))
    if nperseg < 1:
        raise ValueError(f"welch needs at least one sample and nperseg >= 1, got n = {n}, "
                         f"nperseg = {nperseg}")
    hop = nperseg - nperseg // 2
    n_seg = (n - nperseg // 2) // hop
    segs = np.lib.stride_tricks.sliding_window_view(y, nperseg)[::hop][:n_seg]
    segs = segs - segs.mean(axis=1, keepdims=True)
    if detrend == "linear" and nperseg > 1:
        s = np.arange(nperseg) - 0.5 * (nperseg - 1)
        segs = segs - np.outer(segs @ s / (s @ s), s)
    win = hann_periodic(nperseg)
    spec = np.fft.rfft(segs * win, axis=1)
    p = (spec.real ** 2 + spec.imag ** 2).mean(axis=0) / (fs * float(win @ win))
    p[1:nperseg // 2 + (nperseg % 2)] *= 2.0  # one-sided: every bin but 0 and Nyquist twice
    return np.fft.rfftfreq(nperseg, 1.0 / fs), p


def uniform_record(time_s, y):
    """``y`` on a uniform grid of the median sample interval from ``time_s[0]`` on.

    ``time_s``, ``y``: (n,) arrays (s, any unit), n >= 2, finite, increasing times.
    Returns ``(y on the grid (m,), dt_s)``; dt_s <= 0 when the times do not increase.
    """
    t = np.asarray(time_s, dtype=float)
    dt = float(np.median(np.diff(t)))
    if not dt > 0:
        return np.asarray(y, dtype=float), dt
    grid = t[0] + dt * np.arange(int(math.floor((t[-1] - t[0]) / dt + 1e-9)) + 1)
    return np.interp(grid, t, y), dt


def from_first_contact(time_s, y, force_N):
    """``(time_s, y)`` from the first sample with ``force_N > 0`` on (the first contact),
    the samples where any of the three is not finite dropped; None when fewer than four
    samples are left. ``time_s``, ``y``, ``force_N``: (n,) arrays."""
    t = np.asarray(time_s, dtype=float)
    f = np.asarray(force_N, dtype=float)
    y = np.asarray(y, dtype=float)
    keep = np.isfinite(t) & np.isfinite(f) & np.isfinite(y)
    t, f, y = t[keep], f[keep], y[keep]
    touching = np.flatnonzero(f > 0.0)
    if touching.size == 0 or t.size - touching[0] < 4:
        return None
    return t[touching[0]:], y[touching[0]:]


def segment_samples(n: int, segment_s: float, dt: float) -> int:
    """Welch segment length in samples: ``segment_s / dt``, at least 4, at most the record's n."""
    return int(min(n, max(4, round(segment_s / dt))))


def dominant_frequency(time_s, y, force_N, segment_s: float) -> float:
    """Frequency (Hz) of the largest nonzero-frequency peak of the Welch PSD of ``y`` (any
    unit), from the first sample with ``force_N > 0`` on (the first contact), on the
    uniform grid of :func:`uniform_record`, in Hann segments of ``segment_s`` (cut to the
    record), half overlap, the mean removed per segment; NaN when the record after the
    first contact is shorter than four samples or flat.

    ``time_s``, ``y``, ``force_N``: (n,) arrays; samples where any is not finite are dropped.
    """
    record = from_first_contact(time_s, y, force_N)
    if record is None:
        return float("nan")
    yy, dt = uniform_record(*record)
    if not dt > 0:
        return float("nan")
    freq, psd = welch(yy, 1.0 / dt, segment_samples(yy.size, segment_s, dt), detrend="constant")
    psd = psd[1:]
    if psd.size == 0 or not np.any(psd > 0):
        return float("nan")
    return float(freq[1:][int(np.argmax(psd))])
