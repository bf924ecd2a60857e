"""icelattice.psd against scipy.signal.welch, whose estimate it is.

Tolerance: both sum the same products in different orders (the detrend, the FFT,
the mean over up to a few hundred segments), so they agree to round-off of the
largest bin (measured: <= 1e-14 of it over these records). 1e-12 of the PSD's
maximum leaves room for that and fails on any difference of window, scaling,
hop, segment count or one-sided doubling (each a relative change of 1e-3 or more
somewhere).
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from icelattice import psd


def _records():
    rng = np.random.default_rng(7)
    t = np.arange(1037) * 0.01
    yield "noise", rng.normal(size=t.size) * 3e5 + 2e6
    yield "tone on a ramp", 1e6 * (1 + 0.2 * t) + 1e5 * np.sin(2 * np.pi * 3.3 * t)
    yield "steps", np.floor(t * 1.7) * 1e5


@pytest.mark.parametrize("detrend", ["constant", "linear"])
@pytest.mark.parametrize("nperseg", [4, 5, 64, 101, 200, 1037, 5000])
def test_welch_is_scipys_estimate(detrend, nperseg):
    for name, y in _records():
        fs = 100.0
        f_ref, p_ref = signal.welch(y, fs=fs, window="hann", nperseg=min(nperseg, y.size),
                                    noverlap=min(nperseg, y.size) // 2, detrend=detrend,
                                    scaling="density")
        f, p = psd.welch(y, fs, nperseg, detrend=detrend)
        assert f.shape == f_ref.shape and np.array_equal(f, f_ref), name
        np.testing.assert_allclose(p, p_ref, rtol=0, atol=1e-12 * p_ref.max(), err_msg=name)


def test_hann_window_is_scipys():
    for n in (1, 2, 7, 64):
        np.testing.assert_allclose(psd.hann_periodic(n), signal.get_window("hann", n),
                                   rtol=0, atol=1e-15)


def test_welch_integrates_to_the_variance_of_a_tone():
    """Parseval: a bin-centred tone's PSD sums to A^2/2 (a Hann window spreads it over
    three bins and loses nothing at a bin centre)."""
    fs, n, amp = 50.0, 4000, 3.0
    t = np.arange(n) / fs
    f, p = psd.welch(amp * np.sin(2 * np.pi * 5.0 * t), fs, 200)
    assert f[np.argmax(p)] == pytest.approx(5.0)
    assert np.sum(p) * (f[1] - f[0]) == pytest.approx(0.5 * amp ** 2, rel=1e-9)


def test_bad_detrend_and_empty_record_are_refused():
    with pytest.raises(ValueError, match="detrend"):
        psd.welch(np.ones(8), 1.0, 4, detrend="quadratic")
    with pytest.raises(ValueError, match="nperseg"):
        psd.welch(np.ones(0), 1.0, 4)


def test_dominant_frequency_starts_at_first_contact():
    """Before the first contact the record is a loud 9 Hz tone that must not count; after it,
    a 2 Hz tone on a non-uniform time grid (resampled)."""
    rng = np.random.default_rng(3)
    t = np.sort(rng.uniform(0.0, 40.0, 8000))
    force = np.where(t < 10.0, 0.0, 1e6 + 1e5 * np.sin(2 * np.pi * 2.0 * t))
    y = np.where(t < 10.0, 1e9 * np.sin(2 * np.pi * 9.0 * t), force)
    assert psd.dominant_frequency(t, y, force, 4.0) == pytest.approx(2.0, abs=0.25 / 2)
    assert np.isnan(psd.dominant_frequency(t, y, np.zeros_like(t), 4.0))
    assert np.isnan(psd.dominant_frequency(t, np.ones_like(t), force, 4.0))
