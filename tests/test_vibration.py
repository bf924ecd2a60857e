"""The vibration analysis on synthetic signals: load-drop rate, dominant frequencies, regimes.

Each signal is built with a known answer (a sawtooth of n teeth, a sinusoid at f_n, a
small broadband noise); tolerances follow from the sampling and the Welch resolution.
"""
import math

import numpy as np
import pytest

from icelattice import vibration as vib

DT = 0.01  # s, about the paper scene's record interval (10 steps of 0.96 ms)


def sawtooth(rate_Hz, duration_s, peak_N=2.0e6, low_N=0.2e6, noise_N=0.0, seed=0):
    """Linear build-up to peak_N, sudden release to low_N, rate_Hz teeth per second."""
    t = np.arange(0.0, duration_s, DT)
    phase = (t * rate_Hz) % 1.0
    f = low_N + (peak_N - low_N) * phase
    if noise_N:
        f = f + np.random.default_rng(seed).uniform(-noise_N, noise_N, t.size)
    return t, f


@pytest.mark.parametrize("rate", [0.1, 0.5, 2.0])
def test_sawtooth_drop_rate(rate):
    # T = 40 s: rate x T teeth; the last tooth is still building up at the end (phase < 1),
    # so the count is floor(rate x T) or one less when the record ends right after a drop
    T = 40.0
    t, f = sawtooth(rate, T)
    drops = vib.load_drops(t, f, 0.1)
    n_expected = math.floor(rate * (T - DT) + 1e-9)
    assert n_expected - 1 <= len(drops) <= n_expected
    ff = vib.failure_frequency(t, f, 0.1)
    # n / T with n within one tooth of rate x T: |ff - rate| <= 1 / T
    assert abs(ff - rate) <= 1.0 / (T - DT) + 1e-12
    # each drop falls the full tooth: peak - low within one sample's ramp (dt x slope)
    slope = (2.0e6 - 0.2e6) * rate
    assert np.allclose(drops["drop_N"], 1.8e6, atol=slope * DT * 1.01)


def test_wiggles_below_threshold_are_not_drops():
    # noise of +-3 % of the peak (6 % peak to peak) under a 10 % hysteresis: still one drop a tooth
    t, f = sawtooth(0.5, 40.0, noise_N=0.03 * 2.0e6)
    assert len(vib.load_drops(t, f, 0.1)) == len(vib.load_drops(*sawtooth(0.5, 40.0), 0.1))
    # and with a 2 % hysteresis the same noise adds drops (the threshold is what filters them)
    assert len(vib.load_drops(t, f, 0.02)) > 2 * len(vib.load_drops(t, f, 0.1))


def test_record_before_contact_is_ignored():
    t, f = sawtooth(1.0, 20.0)
    t2 = np.concatenate([np.arange(-5.0, 0.0, DT), t])
    f2 = np.concatenate([np.zeros(int(round(5.0 / DT))), f])
    # the contact window, hence the rate, is the same: the 5 s without contact do not count
    assert vib.failure_frequency(t2, f2, 0.1) == pytest.approx(vib.failure_frequency(t, f, 0.1))


def test_no_contact_and_bad_fraction():
    t = np.arange(0.0, 1.0, DT)
    assert math.isnan(vib.failure_frequency(t, np.zeros_like(t)))
    assert len(vib.load_drops(t, np.zeros_like(t))) == 0
    with pytest.raises(ValueError, match="drop_fraction"):
        vib.load_drops(t, np.ones_like(t), 1.5)


def test_dominant_frequency_of_a_sinusoid():
    # Welch with 4 s segments: resolution 0.25 Hz; 1.5 Hz lies on the grid
    t = np.arange(0.0, 40.0, DT)
    y = 0.03 * np.sin(2 * np.pi * 1.5 * t) + 0.001 * t  # a drift the detrend removes
    assert vib.dominant_frequency(t, y, 4.0) == pytest.approx(1.5, abs=0.25 / 2)


def test_natural_frequency():
    assert vib.natural_frequency_Hz(1.0e6, (2 * np.pi) ** 2 * 1.0e6) == pytest.approx(1.0, rel=1e-12)
    with pytest.raises(ValueError):
        vib.natural_frequency_Hz(0.0, 1.0)


# --------------------------------------------------------------------------- regimes

F_N = 1.0  # Hz, the synthetic structure's natural frequency
K = 1.0e6 * (2 * np.pi * F_N) ** 2  # N/m for m = 1e6 kg


def classify(t, f, x, u, v_ice, **th):
    feats = vib.run_features(t, f, x, u, v_ice, th)
    return vib.classify(feats, F_N, th), feats


def test_sawtooth_with_quasistatic_displacement_is_intermittent():
    # sawtooth at 0.2 f_n; the structure follows the load, x = F / k
    t, f = sawtooth(0.2 * F_N, 60.0)
    x = f / K
    u = np.gradient(x, t)
    regime, feats = classify(t, f, x, u, 0.05)
    assert regime == "intermittent"
    assert feats["failure_frequency_Hz"] == pytest.approx(0.2 * F_N, abs=1.0 / 60.0)
    assert feats["force_displacement_correlation"] > 0.99


def test_sinusoid_at_natural_frequency_with_ratio_12_is_lock_in():
    v_ice = 0.2
    t = np.arange(0.0, 40.0, DT)
    w = 2 * np.pi * F_N
    amp = 1.2 * v_ice / w  # peak velocity amp x w = 1.2 v_ice
    x = amp * np.sin(w * t) + 1.0e6 / K
    u = amp * w * np.cos(w * t)
    f = K * x  # the force follows at the same frequency
    regime, feats = classify(t, f, x, u, v_ice)
    assert feats["velocity_ratio"] == pytest.approx(1.2, rel=1e-3)
    assert feats["displacement_frequency_Hz"] == pytest.approx(F_N, abs=0.125)
    assert regime == "lock-in"
    # the same motion with a velocity ratio of 3 is not lock-in by the 1-1.5 criterion
    assert classify(t, f, x, 2.5 * u, v_ice)[0] != "lock-in"


def test_small_broadband_noise_is_continuous():
    rng = np.random.default_rng(1)
    t = np.arange(0.0, 40.0, DT)
    f = 1.0e6 + 0.05e6 * rng.standard_normal(t.size)  # random crushing load, no sawtooth
    x = 1.0e-4 * rng.standard_normal(t.size)           # small random displacement, unrelated
    u = np.gradient(x, t) * 0.01
    regime, feats = classify(t, f, x, u, 0.4)
    assert regime == "continuous"
    assert abs(feats["force_displacement_correlation"]) < 0.1  # 4000 independent samples: |r| ~ 0.016


def test_fast_sawtooth_is_not_intermittent():
    # drops at 2 f_n are not "well below the natural frequency": continuous
    t, f = sawtooth(2.0 * F_N, 40.0)
    x = f / K
    assert classify(t, f, x, np.gradient(x, t), 0.5)[0] == "continuous"
