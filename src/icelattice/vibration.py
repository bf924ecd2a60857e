"""Ice-induced vibration: the ice failure frequency, the regime of a run, per-velocity tables.

The failure frequency (load-drop rate)
--------------------------------------
The contact-force PSD of the paper's scene is red, with no peak (README, "Force
spectra"), so the frequency at which the ice fails is measured in the time domain,
as the rate of *load drops*: :func:`load_drops` walks the force history from its
first contact with a hysteresis (a peak-valley, "rainflow-like" turning-point
detector). A drop is a fall from a local maximum to the following local minimum by
at least ``drop_fraction`` x the run's peak force, where a minimum only counts once
the force has risen again by the same amount (so wiggles smaller than the threshold
neither count nor split a drop). The failure frequency is

    f_fail = (number of drops) / (duration of the record from the first contact on)

in Hz (:func:`failure_frequency`). For a sawtooth of ``n`` teeth over ``T`` seconds
it is ``n / T``. The default threshold, 10 % of the peak force, is above the
element-scale chatter of the histories (single-element breaks move the force by
about one element's force, ~1e4 N, 0.5 % of a 2 MN peak) and below the load cycles
of the crushing front (drops of 0.3-1 MN).

The regime of a run (:func:`classify`)
--------------------------------------
From the literature on ice-induced vibration (Sodhi 2001; Kärnä et al.; ISO 19906
A.8.2.6; Toyama et al. 1983), with the structure's natural frequency
``f_n = sqrt(k/m) / (2 pi)``:

- *frequency lock-in*: the structure's displacement oscillates near ``f_n``
  (``|f_x / f_n - 1| <= lockin_frequency_band``), the force at the same frequency
  (``|f_F / f_x - 1| <= lockin_frequency_band``), and the peak structure velocity is
  comparable with the ice velocity (``lockin_velocity_ratio`` range: 1-1.5 is the range
  observed at full scale, Toyama's criterion ~1.2);
- *intermittent crushing*: not lock-in; a sawtooth force (at least ``min_drops`` load
  drops) at a rate well below the natural frequency (``f_fail <=
  intermittent_frequency_ratio_max x f_n``), the displacement following the load
  build-up and release quasi-statically (correlation of displacement and force
  ``>= intermittent_correlation_min``);
- *continuous brittle crushing*: the rest (small random displacement, force frequency
  above or unrelated to ``f_n``).

Here ``f_x`` and ``f_F`` are the dominant (peak, f > 0) frequencies of the Welch PSDs
of the structure displacement and of the contact force
(:func:`icelattice.spectra.force_psd`), from the first contact on.
"""
from __future__ import annotations

import math
import os
from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from icelattice import spectra
from icelattice.parquet_io import read_parquet_checked

#: The regimes, in the order of the regime-map plot.
REGIMES = ("intermittent", "lock-in", "continuous")

#: Defaults of the ``vibration:`` config section (also in the schema; see the module doc).
DEFAULTS = {
    "drop_fraction": 0.1,
    "segment_s": 4.0,
    "lockin_frequency_band": 0.2,
    "lockin_velocity_ratio": [1.0, 1.5],
    "intermittent_frequency_ratio_max": 0.5,
    "intermittent_correlation_min": 0.7,
    "min_drops": 2,
}

#: History columns the vibration analysis reads from a spring-mounted run.
HISTORY_REQUIRED = ("time_s", "force_normal_N", "structure_displacement_m", "structure_velocity_m_s")


# --------------------------------------------------------------------------- load drops

def _contact_window(time_s, force_N):
    """(t, F) from the first sample with F > 0 on, non-finite samples dropped; None without contact."""
    t = np.asarray(time_s, dtype=float)
    f = np.asarray(force_N, dtype=float)
    if t.shape != f.shape or t.ndim != 1:
        raise ValueError(f"time and force must be 1-D arrays of one length, got {t.shape} and {f.shape}")
    keep = np.isfinite(t) & np.isfinite(f)
    t, f = t[keep], f[keep]
    touching = np.flatnonzero(f > 0.0)
    if touching.size == 0:
        return None
    return t[touching[0]:], f[touching[0]:]


def load_drops(time_s, force_N, drop_fraction: float = DEFAULTS["drop_fraction"]) -> pd.DataFrame:
    """The load drops of a force history, from its first contact on.

    ``time_s``, ``force_N``: (n,) arrays, s and N. ``drop_fraction`` in (0, 1): the
    hysteresis, as a fraction of the record's peak force. Returns one row per drop:
    ``t_peak_s``, ``force_peak_N``, ``t_valley_s``, ``force_valley_N``, ``drop_N``
    (> 0). A drop still falling at the end of the record counts once it has
    fallen by the threshold (its valley is the lowest force reached).
    """
    if not (0.0 < drop_fraction < 1.0):
        raise ValueError(f"vibration.drop_fraction = {drop_fraction!r} is invalid: allowed (0, 1)")
    cols = ["t_peak_s", "force_peak_N", "t_valley_s", "force_valley_N", "drop_N"]
    win = _contact_window(time_s, force_N)
    if win is None:
        return pd.DataFrame({c: pd.Series(dtype=float) for c in cols})
    t, f = win
    h = drop_fraction * float(f.max())
    rows = []
    # state: rising (tracking the running maximum) or falling (tracking the running minimum)
    rising = True
    i_max = 0
    i_min = 0
    for i in range(1, f.size):
        if rising:
            if f[i] > f[i_max]:
                i_max = i
            elif f[i_max] - f[i] >= h:
                rising, i_min = False, i
        else:
            if f[i] < f[i_min]:
                i_min = i
            elif f[i] - f[i_min] >= h:
                rows.append((t[i_max], f[i_max], t[i_min], f[i_min]))
                rising, i_max = True, i
    if not rising:
        rows.append((t[i_max], f[i_max], t[i_min], f[i_min]))
    out = pd.DataFrame(rows, columns=cols[:4], dtype=float)
    out["drop_N"] = out["force_peak_N"] - out["force_valley_N"]
    return out


def failure_frequency(time_s, force_N, drop_fraction: float = DEFAULTS["drop_fraction"]) -> float:
    """The ice failure frequency of a force history: load drops per second of contact, Hz.

    Number of :func:`load_drops` over the duration from the first contact to the
    end of the record; NaN without contact or with a record of one sample.
    """
    drops = load_drops(time_s, force_N, drop_fraction)
    win = _contact_window(time_s, force_N)
    if win is None or win[0][-1] <= win[0][0]:
        return float("nan")
    return len(drops) / float(win[0][-1] - win[0][0])


# --------------------------------------------------------------------------- frequencies

def natural_frequency_Hz(mass_kg: float, stiffness_N_m: float) -> float:
    """Undamped natural frequency ``sqrt(k / m) / (2 pi)`` of the spring-mounted structure, Hz."""
    if not (mass_kg > 0 and stiffness_N_m > 0):
        raise ValueError(f"structure mass and stiffness must be positive, got {mass_kg!r} kg, "
                         f"{stiffness_N_m!r} N/m")
    return math.sqrt(stiffness_N_m / mass_kg) / (2.0 * math.pi)


def dominant_frequency(time_s, signal_values, segment_s: float) -> float:
    """Frequency of the largest Welch PSD value at f > 0 of a signal, Hz (NaN: too short).

    Reuses :func:`icelattice.spectra.force_psd` (uniform resampling, Hann segments
    of ``segment_s``, linear detrend per segment): the signal is shifted to be
    positive first, which the per-segment detrend removes again, so that the
    whole record is kept.
    """
    t = np.asarray(time_s, dtype=float)
    y = np.asarray(signal_values, dtype=float)
    keep = np.isfinite(t) & np.isfinite(y)
    t, y = t[keep], y[keep]
    if t.size < 4:
        return float("nan")
    out = spectra.force_psd(t, y - y.min() + 1.0, segment_s)
    if out is None:
        return float("nan")
    freq, psd, _ = out
    pos = freq > 0
    if not pos.any() or not np.any(psd[pos] > 0):
        return float("nan")
    return float(freq[pos][np.argmax(psd[pos])])


# --------------------------------------------------------------------------- one run

def run_features(time_s, force_N, displacement_m, velocity_m_s, ice_velocity_m_s: float,
                 thresholds: Mapping) -> dict:
    """The quantities the regime classification uses, from one spring-mounted history.

    Arrays (n,): time s, contact force N, structure displacement m and velocity m/s.
    From the first contact on: ``failure_frequency_Hz``, ``n_drops``,
    ``force_frequency_Hz`` and ``displacement_frequency_Hz`` (dominant Welch
    frequencies), ``displacement_amplitude_m`` (half the 5-95 % range),
    ``velocity_ratio`` (max |structure velocity| / ice velocity),
    ``force_displacement_correlation`` (Pearson; NaN for a constant signal).
    """
    th = {**DEFAULTS, **dict(thresholds)}
    t = np.asarray(time_s, dtype=float)
    f = np.asarray(force_N, dtype=float)
    x = np.asarray(displacement_m, dtype=float)
    u = np.asarray(velocity_m_s, dtype=float)
    if not (t.shape == f.shape == x.shape == u.shape):
        raise ValueError("time, force, displacement and velocity must have one length")
    nan = float("nan")
    feats = {"failure_frequency_Hz": nan, "n_drops": 0, "force_frequency_Hz": nan,
             "displacement_frequency_Hz": nan, "displacement_amplitude_m": nan,
             "velocity_ratio": nan, "force_displacement_correlation": nan}
    ok = np.isfinite(t) & np.isfinite(f) & np.isfinite(x) & np.isfinite(u)
    t, f, x, u = t[ok], f[ok], x[ok], u[ok]
    touching = np.flatnonzero(f > 0.0)
    if touching.size < 2:
        return feats
    s = slice(touching[0], None)
    t, f, x, u = t[s], f[s], x[s], u[s]
    drops = load_drops(t, f, th["drop_fraction"])
    feats["n_drops"] = int(len(drops))
    if t[-1] > t[0]:
        feats["failure_frequency_Hz"] = len(drops) / float(t[-1] - t[0])
    feats["force_frequency_Hz"] = dominant_frequency(t, f, th["segment_s"])
    feats["displacement_frequency_Hz"] = dominant_frequency(t, x, th["segment_s"])
    p5, p95 = np.percentile(x, [5, 95])
    feats["displacement_amplitude_m"] = 0.5 * float(p95 - p5)
    feats["velocity_ratio"] = float(np.max(np.abs(u))) / float(ice_velocity_m_s)
    if np.std(f) > 0 and np.std(x) > 0:
        feats["force_displacement_correlation"] = float(np.corrcoef(f, x)[0, 1])
    return feats


def classify(features: Mapping, natural_frequency: float, thresholds: Mapping) -> str:
    """The regime of one run (``"intermittent"``, ``"lock-in"`` or ``"continuous"``).

    ``features``: :func:`run_features`' dict; ``natural_frequency``: f_n, Hz;
    ``thresholds``: the ``vibration:`` config section (module doc for the criteria).
    """
    th = {**DEFAULTS, **dict(thresholds)}
    band = th["lockin_frequency_band"]
    r_lo, r_hi = th["lockin_velocity_ratio"]
    fx = features["displacement_frequency_Hz"]
    ff = features["force_frequency_Hz"]
    r = features["velocity_ratio"]
    # NaN comparisons are False: a run without a measurable frequency is never lock-in
    if (abs(fx / natural_frequency - 1.0) <= band and abs(ff / fx - 1.0) <= band
            and r_lo <= r <= r_hi):
        return "lock-in"
    if (features["n_drops"] >= th["min_drops"]
            and features["failure_frequency_Hz"] <= th["intermittent_frequency_ratio_max"] * natural_frequency
            and features["force_displacement_correlation"] >= th["intermittent_correlation_min"]):
        return "intermittent"
    return "continuous"
