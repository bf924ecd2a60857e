"""Contact-force spectra (icelattice.spectra) against closed forms.

- A pure tone: the Welch PSD peaks at its frequency and integrates to its mean
  power A^2/2 (Parseval). Tolerance 2 %: a 4 s Hann segment holds 12 periods, and
  the per-segment linear detrend removes the projection of the tone on a line,
  of order 1/(2 pi n_periods)^2 ~ 2e-4 of the power; interpolating the grid adds
  nothing (the tone sits on a bin).
- An Ornstein-Uhlenbeck force (exact AR(1) discretisation) has the one-sided
  Lorentzian PSD S(f) = 4 V tau / (1 + (2 pi f tau)^2), which is Kärnä's form with
  sigma^2 = V, a = 4 tau and K_s = (pi^2 / 2) tau^0.5; the fit recovers b = a v^0.6
  and K_s. Tolerance 15 %: 8 records x 29 half-overlapping segments give each bin
  a relative scatter of about 1/sqrt(8 x 29 x 0.9) = 7 %, the median over 8
  records ~1.25x that, and 40 bins below 5 Hz with two correlated parameters give
  about 4 % per parameter (1 sigma); 15 % is ~3.5 sigma, and bias from the Hann
  window at the lowest bins is below 3 % (seeds 1-3 gave 0.93-1.02).
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy import signal

from icelattice import spectra
from icelattice.parquet_io import write_parquet_atomic


def _write(tmp_path, name, t, f):
    p = tmp_path / f"{name}.parquet"
    write_parquet_atomic(pd.DataFrame({"time_s": t, "force_normal_N": f}), p)
    return p


def test_tone_peaks_at_its_frequency_and_integrates_to_its_power(tmp_path):
    dt, f0, amp = 0.01, 3.0, 2.0e5
    t = np.arange(0.0, 30.0, dt)
    force = np.where(t >= 5.0, 1.0e6 + amp * np.sin(2 * np.pi * f0 * (t - 5.0)), 0.0)
    freq, psd, step = spectra.force_psd(t, force, 4.0)
    assert step == pytest.approx(dt)
    assert freq[np.argmax(psd)] == pytest.approx(f0)
    power = float(np.sum(psd) * (freq[1] - freq[0]))
    assert power == pytest.approx(0.5 * amp ** 2, rel=0.02)
    bands = spectra.spectrum_bands({0.2: [_write(tmp_path, "tone", t, force)]}, 4.0)
    assert bands["dominant_frequency_Hz"].iloc[0] == pytest.approx(f0)
    assert bands["force_variance_median_N2"].iloc[0] == pytest.approx(0.5 * amp ** 2, rel=0.02)
    assert list(bands.columns) == spectra.SPECTRA_COLUMNS


def test_no_contact_gives_no_spectrum(tmp_path):
    t = np.arange(0.0, 2.0, 0.01)
    assert spectra.force_psd(t, np.zeros_like(t), 1.0) is None
    bands = spectra.spectrum_bands({0.1: [_write(tmp_path, "none", t, np.zeros_like(t))]}, 1.0)
    assert bands.empty and list(bands.columns) == spectra.SPECTRA_COLUMNS


@pytest.mark.parametrize("velocity", [0.1, 0.4])
def test_karna_fit_recovers_a_lorentzian(tmp_path, velocity):
    rng = np.random.default_rng(2)
    dt, duration, b_true, sd = 0.01, 120.0, 0.08, 1.0e5
    a = b_true / velocity ** 0.6
    tau = a / 4.0
    phi = math.exp(-dt / tau)
    t = np.arange(0.0, duration, dt)
    paths = []
    for r in range(8):
        x = signal.lfilter([1.0], [1.0, -phi], rng.normal(size=t.size) * sd * math.sqrt(1 - phi * phi))
        paths.append(_write(tmp_path, f"ou{r}", t, 1.0e6 + x))
    bands = spectra.spectrum_bands({velocity: paths}, 8.0)
    fit = spectra.fit_karna(bands, 5.0)
    assert fit["b"] == pytest.approx(b_true, rel=0.15)
    assert fit["K_s"] == pytest.approx(0.5 * math.pi ** 2 * math.sqrt(tau), rel=0.15)
    model = spectra.add_karna(bands, fit)["psd_karna_N2_Hz"]
    assert np.allclose(model, spectra.karna_psd(bands["frequency_Hz"], velocity,
                                                bands["force_variance_median_N2"], fit["b"],
                                                fit["K_s"]))


def test_fit_refuses_too_little_data():
    with pytest.raises(ValueError, match="no spectra"):
        spectra.fit_karna(pd.DataFrame(columns=spectra.SPECTRA_COLUMNS))
