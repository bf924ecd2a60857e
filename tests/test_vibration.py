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
    feats = vib.run_features(t, f, x, u, v_ice, K, th)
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


def lock_in(v_ice, duration_s=40.0):
    """Resonant response at f_n, peak velocity 1.2 v_ice, driven by a small sawtooth at f_n
    (one ice failure a cycle): the displacement amplitude is far above the quasi-static F/k."""
    t, f = sawtooth(F_N, duration_s, peak_N=1.2e6, low_N=1.0e6)
    w = 2 * np.pi * F_N
    amp = 1.2 * v_ice / w
    x = amp * np.sin(w * t) + 1.1e6 / K
    u = amp * w * np.cos(w * t)
    return t, f, x, u


def test_sinusoid_at_natural_frequency_with_ratio_12_is_lock_in():
    v_ice = 0.2
    t, f, x, u = lock_in(v_ice)
    regime, feats = classify(t, f, x, u, v_ice)
    assert feats["velocity_ratio"] == pytest.approx(1.2, rel=1e-3)
    # Welch with 4 s segments: 0.25 Hz bins, f_n = 1 Hz on the grid
    assert feats["dynamic_displacement_psd_peak_Hz"] == pytest.approx(F_N, abs=0.125)
    assert feats["failure_frequency_Hz"] == pytest.approx(F_N, abs=DT)  # one drop a cycle
    assert regime == "lock-in"
    # the same motion with a velocity ratio of 3 is not lock-in by the 1-1.5 criterion
    assert classify(t, f, x, 2.5 * u, v_ice)[0] != "lock-in"
    # nor when the ice fails at half the structure's frequency (not locked to it)
    t2, f2 = sawtooth(0.5 * F_N, 40.0, peak_N=1.2e6, low_N=1.0e6)
    assert classify(t2, f2, x, u, v_ice)[0] != "lock-in"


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


# --------------------------------------------------------------------------- a synthetic study

def _history(kind, v_ice, seed):
    """A spring-mounted run's history of one regime (the columns the engine writes)."""
    import pandas as pd

    rng = np.random.default_rng(seed)
    if kind == "intermittent":
        t, f = sawtooth(0.2 * F_N, 40.0)
        x = f / K
        u = np.gradient(x, t)
    elif kind == "lock-in":
        t, f, x, u = lock_in(v_ice)
    else:
        t = np.arange(0.0, 40.0, DT)
        f = 1.0e6 + 0.05e6 * rng.standard_normal(t.size)
        x = 1.0e-4 * rng.standard_normal(t.size)
        u = np.gradient(x, t) * 0.01
    return pd.DataFrame({"time_s": t, "force_normal_N": f, "structure_displacement_m": x,
                         "structure_velocity_m_s": u})


@pytest.fixture(scope="module")
def synthetic_study(tmp_path_factory):
    import pandas as pd

    root = tmp_path_factory.mktemp("vibstudy")
    rows = []
    plan = {0.05: "intermittent", 0.2: "lock-in", 0.5: "continuous"}
    for vi, (v, kind) in enumerate(plan.items()):
        for r in range(2):
            d = root / f"runs/v{vi}/r{r}"
            d.mkdir(parents=True)
            _history(kind, v, 10 * vi + r).to_parquet(d / "history.parquet")
            rows.append({"velocity_m_s": v, "realisation": r, "seed": 10 * vi + r,
                         "peak_force_N": 2e6, "time_of_peak_s": 1.0, "status": "ok",
                         "run_dir": str(d), "structure_displacement_max_m": 0.05})
    # a failed run: kept in the table with its status, no regime
    rows.append({"velocity_m_s": 0.5, "realisation": 2, "seed": 99, "peak_force_N": np.nan,
                 "time_of_peak_s": np.nan, "status": "diverged", "run_dir": str(root / "none"),
                 "structure_displacement_max_m": np.nan})
    th = dict(vib.DEFAULTS, natural_frequency_Hz=F_N, stiffness_N_m=K)
    table, psds = vib.analyse_runs(pd.DataFrame(rows), th)
    return root, table, psds, plan


def test_study_table_regimes_and_bands(synthetic_study):
    root, table, psds, plan = synthetic_study
    assert len(table) == 7
    ok = table[table["status"] == "ok"]
    assert list(ok["regime"]) == [plan[v] for v in ok["velocity_m_s"]]
    failed = table[table["status"] != "ok"]
    assert failed["regime"].isna().all() and failed["failure_frequency_Hz"].isna().all()
    assert "structure_displacement_max_m" in table  # the summary's structure columns carried
    reg = vib.regime_table(table)
    assert list(reg["regime"]) == ["intermittent", "lock-in", "continuous"]
    assert list(reg["n_runs"]) == [2, 2, 3] and list(reg["n_ok"]) == [2, 2, 2]
    assert reg.loc[1, "fraction_lock_in"] == 1.0 and reg.loc[1, "fraction_continuous"] == 0.0
    assert reg.loc[1, "velocity_ratio_median"] == pytest.approx(1.2, rel=1e-3)
    bands = vib.psd_bands(psds)
    # the quasi-static runs (x = F/k exactly) have no dynamic displacement spectrum
    assert set(bands["quantity"]) == {"force", "displacement", "dynamic_displacement"}
    assert (bands["n_runs"] == 2).all()
    # the lock-in velocity's median displacement PSD peaks at f_n (Welch resolution 1/4 s = 0.25 Hz)
    g = bands[(bands["velocity_m_s"] == 0.2) & (bands["quantity"] == "displacement")
              & (bands["frequency_Hz"] > 0)]
    assert g["frequency_Hz"].iloc[int(np.argmax(g["psd_median"]))] == pytest.approx(F_N, abs=0.125)
    # Parseval: the PSD integrates to the variance of the signal, amp^2 / 2 of the sinusoid
    # plus the sawtooth's deflection (variance (0.2 MN / k)^2 / 12, 0.6 % of it), within the
    # Hann window's leakage and the per-segment detrend (a few %)
    amp = 1.2 * 0.2 / (2 * np.pi * F_N)
    var = np.trapezoid(g["psd_median"], g["frequency_Hz"])
    assert var == pytest.approx(amp ** 2 / 2, rel=0.05)


def test_study_figures(synthetic_study, tmp_path):
    from icelattice.vibration_plots import plot_psds, plot_regime_map

    _, table, psds, _ = synthetic_study
    reg = vib.regime_table(table)
    for p in (plot_regime_map(table, reg, tmp_path / "map.png"),
              plot_psds(vib.psd_bands(psds), F_N, tmp_path / "psd.png")):
        assert p.stat().st_size > 10_000


def test_settings_refuse_rigid_and_bad_ratio():
    from icelattice.config import ConfigError

    base = {"structure": {"mount": "spring", "mass_kg": 1.0e6, "stiffness_N_m": K},
            "vibration": {}}
    assert vib.settings(base)["natural_frequency_Hz"] == pytest.approx(F_N)
    assert vib.settings(base)["stiffness_N_m"] == K
    with pytest.raises(ConfigError, match="structure.mount: spring"):
        vib.settings({"structure": {"mount": "rigid"}, "vibration": {}})
    with pytest.raises(ConfigError, match="needs a 'vibration:' config section"):
        vib.settings({"structure": base["structure"]})
    with pytest.raises(ConfigError, match=r"vibration.lockin_velocity_ratio.*low < high"):
        vib.settings(base | {"vibration": {"lockin_velocity_ratio": [1.5, 1.0]}})


@pytest.mark.parametrize("key, value, allowed", [
    ("drop_fraction", 1.0, "allowed a number in (0, 1)"),
    ("segment_s", 0, "allowed a number in (0"),
    ("lockin_frequency_band", -0.1, "allowed a number in (0, 1]"),
    ("min_drops", 0, "allowed an integer in [1"),
    ("lockin_velocity_ratio", [1.0], "at least 2"),
    ("colour", 1, "unknown config key"),
])
def test_vibration_section_bad_input(key, value, allowed):
    from icelattice.config import ConfigError, resolve_config

    with pytest.raises(ConfigError) as exc:
        resolve_config({"vibration": {key: value}})
    msg = str(exc.value)
    assert allowed in msg and (key in msg) and len(msg.strip().splitlines()) <= 2


def test_vibration_thresholds_do_not_change_the_runs():
    # the vibration section only analyses finished runs: it is outside the physics hash,
    # so a changed threshold reruns the analysis, not the simulations
    from icelattice.config import config_hash, physics_config, resolve_config

    spring = {"structure": {"mount": "spring", "mass_kg": 1.0e6, "stiffness_N_m": K, "damping_ratio": 0.02}}
    a = resolve_config(spring | {"vibration": {"drop_fraction": 0.1}})
    b = resolve_config(spring | {"vibration": {"drop_fraction": 0.2}})
    assert config_hash(physics_config(a)) == config_hash(physics_config(b))
    assert config_hash(physics_config(a)) == config_hash(physics_config(resolve_config(spring)))
    assert config_hash(a) != config_hash(b)  # the whole config (the analysis' input) differs
