"""History-matching calibration: implausibility against a hand computation, the GP emulator on
known functions (LOO standardised errors), targets and bad input, excluded (diverged) points,
and `snakemake -j2 calibrate` on the smoke config end to end (best.yaml a config that
`snakemake --configfile` accepts, the confirmation study's tables and plots)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from _workflow import job_counts, run_target
from _workflow import run_snakemake as snakemake

from icelattice.calibration.emulator import Emulator
from icelattice.calibration.history import (Emulators, band_check, combined, ensembles,
                                            observed_implausibility, targets_table)
from icelattice.config import ConfigError, load_config, read_yaml, resolve_config
from icelattice.sensitivity.parameters import parse_parameters
from icelattice.sensitivity.points import design_table

REPO = Path(__file__).resolve().parents[1]


def _section(**kw):
    return resolve_config({"calibrate": kw})["calibrate"]


def test_targets_cover_every_study_velocity_or_are_refused():
    sec = _section()
    t = targets_table(sec, [0.1, 0.2, 0.3, 0.4, 0.5])
    assert len(t) == 10 and set(t["quantity"]) == {"peak_force_N", "time_of_peak_s"}
    row = t.set_index("output").loc["peak_force_N_v0.2"]
    assert row["z"] == 3.122e6 and row["v_obs"] == pytest.approx((0.05 * 3.122e6) ** 2)
    sec = _section(targets=[{"velocity_m_s": 0.1, "peak_force_N": 1.9e6, "time_of_peak_s": 3.4}])
    with pytest.raises(ConfigError, match=r"'calibrate.targets' has no row for velocity 0.2 m/s"):
        targets_table(sec, [0.1, 0.2])


def _runs(values):
    """Runs frame: {(point, velocity): [peak forces]} with time of peak = 1 s + 0.1 s * sheet."""
    rows = []
    for (point, v), fs in values.items():
        for r, f in enumerate(fs):
            rows.append({"wave": 0, "point": point, "velocity_m_s": v, "realisation": r,
                         "peak_force_N": f, "time_of_peak_s": 1.0 + 0.1 * r, "status": "ok"})
    return pd.DataFrame(rows)


def test_observed_implausibility_by_hand():
    sec = _section(targets=[{"velocity_m_s": 0.1, "peak_force_N": 2.0e6, "time_of_peak_s": 1.2}],
                   matched=["peak_force_N"])
    t = targets_table(sec, [0.1])
    ens = ensembles(_runs({(0, 0.1): [1.7e6, 1.8e6, 1.9e6]}), t)
    # mean 1.8e6, sample variance (ddof 1) 1e10; V_obs = (0.05 * 2e6)^2 = 1e10:
    # I = |2.0e6 - 1.8e6| / sqrt(1e10 + 1e10) = 2e5 / 1.41421e5 = sqrt(2)
    assert ens["peak_force_N_v0.1_ensemble_var"].iloc[0] == pytest.approx(1e10)
    assert observed_implausibility(ens, t)[0] == pytest.approx(math.sqrt(2), rel=1e-12)
    # order: the largest, then the second largest implausibility of a row
    imp = np.array([[0.5, 4.0, 2.0], [1.0, 1.0, 3.5]])
    assert combined(imp, 1).tolist() == [4.0, 3.5] and combined(imp, 2).tolist() == [2.0, 1.0]


def test_emulated_implausibility_is_the_formula_of_its_parts_and_excludes_diverged_points():
    params = parse_parameters({"material.weak_factor": [0.0 + 1e-3, 1.0]}, where="t")
    X = np.linspace(0.05, 0.95, 7)[:, None]
    design = design_table(params, X)
    design.insert(0, "wave", 0)
    vals = {(p, 0.1): [1e6 * (1 + x) - 1e4, 1e6 * (1 + x), 1e6 * (1 + x) + 1e4]
            for p, x in zip(design["point"], X[:, 0])}
    runs = _runs(vals)
    runs.loc[(runs["point"] == 3) & (runs["realisation"] == 1), "status"] = "diverged"
    sec = _section(targets=[{"velocity_m_s": 0.1, "peak_force_N": 1.5e6, "time_of_peak_s": 1.1}])
    t = targets_table(sec, [0.1])
    ens = ensembles(runs, t)
    assert ens.set_index("point").loc[3, "status"] == "excluded: diverged"  # recorded, not dropped
    em = Emulators(params, design, ens, t, seed=0)
    assert em.n_excluded == 1 and len(em.train) == 6
    ev = em.evaluate(np.array([[0.2], [0.5], [0.9]]), order=1, cutoff=3.0)
    for out in t["output"]:
        z, vobs = t.set_index("output").loc[out, ["z", "v_obs"]]
        hand = np.abs(z - ev[f"{out}_emulator_mean"]) / np.sqrt(
            vobs + ev[f"{out}_ensemble_var_emulated"] + ev[f"{out}_emulator_var"])
        np.testing.assert_allclose(ev[f"{out}_implausibility"], hand, rtol=1e-12)
    np.testing.assert_allclose(ev["implausibility"], ev[[f"{o}_implausibility" for o in t["output"]]].max(axis=1))
    # the peak-force emulator of a linear function: the mean at x = 0.5 is 1.5e6 to well within
    # the ensemble scatter (sd 1e4), and x = 0.5 is the target: non-implausible
    assert ev["peak_force_N_v0.1_emulator_mean"].iloc[1] == pytest.approx(1.5e6, abs=1e4)
    assert bool(ev["non_implausible"].iloc[1])
    # ensemble variance: every point has sd 1e4 -> emulated V_ensemble about 1e8
    assert ev["peak_force_N_v0.1_ensemble_var_emulated"].iloc[1] == pytest.approx(1e8, rel=0.3)


def test_gp_emulator_on_a_known_function():
    from scipy.stats import qmc

    rng = np.random.default_rng(1)
    X = qmc.LatinHypercube(d=2, seed=2).random(30)
    f = lambda x: np.sin(2 * np.pi * x[:, 0]) + x[:, 1] ** 2
    noise_sd = 0.05
    y = f(X) + rng.normal(0, noise_sd, len(X))
    em = Emulator([[0, 1], [0, 1]], seed=0).fit(X, y, np.full(len(X), noise_sd ** 2))
    _, _, err = em.loo()
    # standardised LOO errors of a well-specified emulator are ~N(0, 1): mostly within +-3
    assert np.mean(np.abs(err) <= 3) >= 0.9 and 0.4 < np.std(err) < 2.0
    Xt = qmc.LatinHypercube(d=2, seed=3).random(200)
    m, v = em.predict(Xt)
    z = (f(Xt) - m) / np.sqrt(v + 1e-12)
    assert np.mean(np.abs(z) <= 3) >= 0.9  # the emulator's variance covers its error
    assert np.sqrt(np.mean((f(Xt) - m) ** 2)) < 0.15  # vs the function's range of 3


def test_band_check():
    stats = pd.DataFrame({"velocity_m_s": [0.1, 0.2], "peak_force_median_N": [2e6, 2e6],
                          "peak_force_p05_N": [1.8e6, 1.8e6], "peak_force_p95_N": [2.2e6, 2.2e6],
                          "time_of_peak_median_s": [3.0, 3.0], "time_of_peak_p05_s": [2.0, 2.0],
                          "time_of_peak_p95_s": [4.0, 4.0]})
    chk = band_check(stats, [{"velocity_m_s": 0.1, "peak_force_N": 1.9e6, "time_of_peak_s": 5.0},
                             {"velocity_m_s": 0.2, "peak_force_N": 3.1e6, "time_of_peak_s": 3.4}])
    assert chk["peak_force_N_inside"].tolist() == [True, False]
    assert chk["time_of_peak_s_inside"].tolist() == [False, True]


def test_the_calibrate_file_is_the_schema_defaults():
    sec = read_yaml((REPO / "config" / "calibrate.yaml").read_text())["calibrate"]
    assert resolve_config({"calibrate": {}})["calibrate"] == resolve_config({"calibrate": sec})["calibrate"]


# ------------------------------------------------------------------ the workflow


@pytest.fixture(scope="module")
def smoke_run(repo, tmp_path_factory):
    return run_target(repo, tmp_path_factory.mktemp("work"), "calibrate", "calibrate_smoke.yaml")


def test_smoke_calibration_outputs(smoke_run, repo):
    work, _, seconds = smoke_run
    print(f"calibration smoke workflow: {seconds:.1f} s")
    res = work / "results" / "calibration"
    smoke = read_yaml((repo / "config" / "calibrate_smoke.yaml").read_text())["calibrate"]
    waves = pd.read_parquet(res / "waves.parquet")
    assert set(waves["wave"]) == set(range(smoke["waves"]))  # every wave ran points
    assert (waves["wave"] == 0).sum() == smoke["first_wave_points"]
    for key in smoke["parameters"]:
        assert waves[key].notna().all()
    for v in (0.2, 0.5):
        for q in ("peak_force_N", "time_of_peak_s"):
            for c in ("emulator_mean", "emulator_var", "implausibility"):
                assert f"{q}_v{v:g}_{c}" in waves.columns
    assert waves["non_implausible"].dtype == bool and "implausibility" in waves
    # wave 1's points were drawn where the wave-0 emulators did not rule them out
    loo = pd.read_parquet(res / "loo.parquet")
    assert np.mean(np.abs(loo["standardised_error"]) <= 3) >= 0.8
    region = pd.read_parquet(res / "region.parquet")
    assert region["non_implausible"].all()
    best = load_config(res / "best.yaml")
    assert best["solver"]["integrator"] == "hht" and best["solver"]["dt_factor"] == 0.1
    assert best["study"]["realisations"] == smoke["confirmation"]["realisations"]
    assert "calibrate" not in best and "sensitivity" not in best
    conf = res / "confirmation"
    for name in ("summary", "statistics", "history_bands"):
        assert len(pd.read_parquet(conf / f"{name}.parquet"))
    for name in ("peak_force", "time_of_peak", "force_histories", "convergence", "crack_patterns"):
        assert (conf / "plots" / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    chk = pd.read_parquet(conf / "table2_check.parquet")
    assert len(chk) == 2 and "peak_force_N_inside" in chk
    # best.yaml is a config `snakemake -j2 --configfile` accepts: a dry run of the default study
    dry = snakemake(repo, work / "as_study", "-n", "--configfile", str(res / "best.yaml"))
    assert "simulate" in dry.stdout


def test_bad_calibrate_config_fails_in_one_line_before_any_job(repo, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("calibrate:\n  targets:\n    - {velocity_m_s: 0.1, peak_force_N: 1.9e+6, time_of_peak_s: 3.4}\n")
    proc = snakemake(repo, tmp_path, "-j1", "calibrate", "--configfile", str(bad), check=False)
    assert proc.returncode != 0
    err = [ln for ln in (proc.stdout + proc.stderr).splitlines() if "icelattice workflow:" in ln]
    assert len(err) == 1 and "calibrate.targets" in err[0] and "0.2 m/s" in err[0], proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "results").exists()


def test_dry_run_of_a_fresh_calibration_plans_the_first_wave(repo, tmp_path):
    """``snakemake -n calibrate`` before any wave has run: the analyse (and later design)
    jobs wait for a checkpoint, so they have no named inputs yet; the plan must still print
    (it failed on ``{input.designs}``)."""
    proc = snakemake(repo, tmp_path, "-n", "calibrate", "--configfile",
                     str(repo / "config" / "calibrate_smoke.yaml"))
    counts = job_counts(proc.stdout)
    assert counts["calibrate_design"] == 1 and counts["calibrate_analyse"] == 1, proc.stdout
    assert "will result in alteration of the DAG" in proc.stdout
    assert not (tmp_path / "results").exists()


def test_other_velocities_refuse_only_the_calibrate_target(repo, tmp_path):
    cfg = tmp_path / "v.yaml"
    cfg.write_text("study:\n  velocities_m_s: [0.1, 0.15]\n")
    # the default study does not need targets: it plans as usual
    proc = snakemake(repo, tmp_path, "-n", "--configfile", str(cfg))
    assert "simulate" in proc.stdout and "icelattice workflow:" not in proc.stdout + proc.stderr
    proc = snakemake(repo, tmp_path, "-n", "calibrate", "--configfile", str(cfg), check=False)
    err = [ln for ln in (proc.stdout + proc.stderr).splitlines() if "icelattice workflow:" in ln]
    assert proc.returncode != 0 and len(err) == 1 and "0.15 m/s" in err[0]


def test_waves_refocus_a_region_ruled_out_once_stays_out():
    from icelattice.calibration.cli import refocused
    from icelattice.sensitivity.plan import Plan

    params = parse_parameters({"material.weak_factor": [0.01, 1.0]}, where="t")
    sec = _section(targets=[{"velocity_m_s": 0.1, "peak_force_N": 1.5e6, "time_of_peak_s": 1.1}],
                   matched=["peak_force_N"])
    plan = Plan("calibrate", {}, sec, {"study": {"velocities_m_s": [0.1]}}, params)
    X0 = np.linspace(0.05, 0.95, 6)[:, None]
    X1 = np.array([[0.45], [0.5], [0.55]])
    frames, runs = [], {}
    for w, X in ((0, X0), (1, X1)):
        d = design_table(params, X)
        d.insert(0, "wave", w)
        frames.append(d)
        for p, x in zip(d["point"], X[:, 0]):
            # wave 0: f = 1e6 (1 + x); wave 1 reports a different (shifted) response, so its
            # own emulator alone would admit other x, but wave 0's ruled-out region stays out
            f = 1e6 * (1 + x) if w == 0 else 1e6 * (1.5 + 0.0 * x)
            runs[(w, p)] = [f - 1e4, f, f + 1e4]
    design = pd.concat(frames, ignore_index=True)
    rows = [{"wave": w, "point": p, "velocity_m_s": 0.1, "realisation": r, "peak_force_N": f,
             "time_of_peak_s": 1.0, "status": "ok"} for (w, p), fs in runs.items() for r, f in enumerate(fs)]
    runs = pd.DataFrame(rows)
    cand = np.linspace(0.01, 1.0, 200)[:, None]
    ev0, _ = refocused(plan, design, runs, cand, 0)
    ev1, em1 = refocused(plan, design, runs, cand, 1)
    alone = em1.evaluate(cand, cutoff=3.0)["non_implausible"].to_numpy()
    both = ev1["non_implausible"].to_numpy()
    assert both.sum() > 0
    assert not np.any(both & ~ev0["non_implausible"].to_numpy())  # never outside wave 0's region
    assert np.array_equal(both, alone & ev0["non_implausible"].to_numpy())
    # wave 0's region by hand: |1.5e6 - 1e6 (1 + x)| <= 3 sqrt(V_obs + V_ens) with
    # V_obs = (0.05 x 1.5e6)^2 = 5.625e9 and V_ens = 1e8 (sd 1e4): x in 0.5 -+ 0.2270 =
    # [0.2730, 0.7270]; tolerance: the candidate grid step (0.005) plus the emulator variance
    # of a linear function fitted on 6 points (a small widening)
    half = 3 * np.sqrt(5.625e9 + 1e8) / 1e6
    x0 = cand[ev0["non_implausible"].to_numpy(), 0]
    assert x0.min() == pytest.approx(0.5 - half, abs=0.01) and x0.max() == pytest.approx(0.5 + half, abs=0.01)
