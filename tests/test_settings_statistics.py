"""Settings judged by the error of the statistics: the paired shift table on constructed data
with a known shift, the recommendation, and `snakemake -j2 settings_statistics` on the smoke
config end to end (common sheets for every setting), bad input refused before any job."""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from test_sensitivity import snakemake

from icelattice import settings_statistics as ss
from icelattice.config import ConfigError, resolve_config


def _summary(n=40, seed=0):
    rng = np.random.default_rng(seed)
    rows = []
    base = rng.normal(2.0e6, 0.2e6, size=(2, n))
    tp = rng.uniform(1.0, 3.0, size=(2, n))
    for name, factor, cost in (("reference", 1.0, 100.0), ("fast", 1.10, 5.0), ("good", 1.02, 20.0),
                               ("noisy", None, 1.0)):
        for vi, v in enumerate((0.1, 0.5)):
            f = base[vi] * (factor if factor else 1.0 + rng.normal(0.0, 0.04, n))
            for r in range(n):
                rows.append({"setting": name, "velocity_m_s": v, "realisation": r, "peak_force_N": f[r],
                             "time_of_peak_s": tp[vi, r], "status": "ok", "runtime_s": cost})
    return pd.DataFrame(rows)


def test_a_known_shift_is_measured_exactly_and_tested():
    t = ss.shift_table(_summary(), bootstrap=500, seed=1)
    m = t[(t["quantity"] == "peak_force_N")].set_index(["setting", "velocity_m_s", "statistic"])
    # x = 1.02 r on every sheet: every quantile (and every bootstrap resample's) is shifted by
    # exactly 2 %, so the interval collapses onto it (to rounding)
    for stat in ("median", "p05", "p95"):
        row = m.loc[("good", 0.5, stat)]
        assert row["rel_shift"] == pytest.approx(0.02, abs=1e-12)
        assert row["ci_low"] == pytest.approx(0.02, abs=1e-12) and row["ci_high"] == pytest.approx(0.02, abs=1e-12)
    # the signed-rank test sees 40 positive differences out of 40: p = 2 / 2^40 (exact), tiny
    assert m.loc[("good", 0.5, "median"), "wilcoxon_p"] < 1e-6
    # unchanged time of peak: no shift, and the paired test has nothing to test (p = 1)
    tp = t[(t["quantity"] == "time_of_peak_s") & (t["setting"] == "good")]
    assert np.allclose(tp["rel_shift"], 0.0) and np.allclose(tp["wilcoxon_p"], 1.0)
    # the noisy setting (4 % per sheet, no bias, sheet-to-sheet sd s = 10 %): its interval covers
    # 0; its width follows the two sample medians' covariance (Gaussian: the sign indicators
    # correlate by arcsin(rho) / (2 pi) + 1/4, rho = 0.1 / sqrt(0.1^2 + 0.04^2) = 0.93):
    # var = 2 pi s^2 / N x 2 (1/4 - arcsin(rho) / (2 pi)) -> sd 1.4 %, 95 % width 5.4 %;
    # a bootstrap width of one sample scatters, so within a factor of 2
    row = m.loc[("noisy", 0.1, "median")]
    assert row["ci_low"] < 0.005 and row["ci_high"] > -0.005
    rho = 0.1 / np.hypot(0.1, 0.04)
    width = 2 * 1.96 * np.sqrt(2 * np.pi * 0.1 ** 2 / 40 * 2 * (0.25 - np.arcsin(rho) / (2 * np.pi)))
    assert 0.5 * width < row["ci_high"] - row["ci_low"] < 2 * width
    assert (m.loc["good", "speedup"] == 5.0).all()


def test_the_recommendation_takes_the_cheapest_setting_within_each_target():
    t = ss.shift_table(_summary(), bootstrap=500, seed=1)
    rec = ss.recommendation(t, [0.01, 0.05, 0.2]).set_index("target")
    # 1 %: "good" is 2 % off, "noisy" not certified at 1 %, so only the reference
    assert rec.loc[0.01, "setting"] == "reference"
    # 5 %: the noisy one (cost 1, interval within ~4 %) is the cheapest within 5 % at 95 %
    assert rec.loc[0.05, "setting"] == "noisy"
    assert rec.loc[0.2, "setting"] == "noisy" and rec.loc[0.2, "speedup"] == pytest.approx(100.0)


def test_bad_settings_are_refused():
    sec = resolve_config({"settings_statistics": {"settings": {"Bad Name": {"solver.dt_factor": 0.2}}}})
    with pytest.raises(ConfigError, match="bad setting name"):
        ss.check_settings(sec["settings_statistics"])
    sec = resolve_config({"settings_statistics": {"settings": {"a": {"solver.integratr": "hht"}}}})
    with pytest.raises(ConfigError, match=r"settings_statistics.settings.a.solver.integratr"):
        ss.check_settings(sec["settings_statistics"])


def test_smoke_settings_statistics(repo, tmp_path):
    t0 = time.perf_counter()
    snakemake(repo, tmp_path, "-j2", "settings_statistics", "--configfile",
              str(repo / "config" / "settings_statistics_smoke.yaml"))
    print(f"settings_statistics smoke workflow: {time.perf_counter() - t0:.1f} s")
    res = tmp_path / "results" / "settings_statistics"
    summary = pd.read_parquet(res / "summary.parquet")
    assert set(summary["setting"]) == {"reference", "explicit_dt0.2", "hht_dt0.1"}
    # common sheets: every setting ran the same seeds at each velocity
    seeds = summary.groupby(["setting", "velocity_m_s"])["seed"].apply(lambda s: tuple(sorted(s)))
    assert seeds.groupby(level=1).nunique().eq(1).all()
    assert set(summary.loc[summary["setting"] == "hht_dt0.1", "integrator"]) == {"hht"}
    t = pd.read_parquet(res / "settings_statistics.parquet")
    assert set(t.columns) >= set(ss.TABLE_COLUMNS) and len(t) == 2 * 2 * 2 * 3
    assert (t["n_pairs"] == 4).all()
    assert "| 5 % |" in (res / "recommendation.md").read_text()
    assert (res / "plots" / "settings_statistics.png").read_bytes()[:4] == b"\x89PNG"


def test_bad_settings_config_fails_in_one_line_before_any_job(repo, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("settings_statistics:\n  settings:\n    a: {solver.dt_factor: -1}\n")
    proc = snakemake(repo, tmp_path, "-j1", "settings_statistics", "--configfile", str(bad), check=False)
    err = [ln for ln in (proc.stdout + proc.stderr).splitlines() if "icelattice workflow:" in ln]
    assert proc.returncode != 0 and len(err) == 1 and "settings_statistics.settings.a.solver.dt_factor" in err[0]
    assert not (tmp_path / "results").exists()


def test_the_settings_statistics_file_is_the_schema_defaults():
    from icelattice.config import read_yaml

    sec = read_yaml((Path(__file__).resolve().parents[1] / "config" / "settings_statistics.yaml").read_text())
    a = resolve_config({"settings_statistics": {}})["settings_statistics"]
    assert a == resolve_config({"settings_statistics": sec["settings_statistics"]})["settings_statistics"]
