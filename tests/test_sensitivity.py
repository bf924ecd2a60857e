"""Sensitivity study: explored keys checked against the schema, SALib's samplers and Morris /
Sobol analysis on functions with known indices, and `snakemake -j2 sensitivity` on the smoke
config end to end (every rule, the Names contract of indices.parquet and runs.parquet)."""
from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
from _workflow import run_target
from _workflow import run_snakemake as snakemake

from icelattice.config import ConfigError, defaults, load_config, read_yaml
from icelattice.sensitivity.parameters import parse_parameters, point_config
from icelattice.sensitivity.plan import resolve_plan
from icelattice.sensitivity.points import design_table, point_outputs
from icelattice.sensitivity.screening import (morris_indices, morris_sample, select_parameters,
                                              sobol_indices, sobol_sample)

REPO = Path(__file__).resolve().parents[1]


# ------------------------------------------------------------------ parameters and bad input

def test_ranges_and_choices_are_parsed_from_config_keys():
    ps = parse_parameters({"material.weak_factor": [0.05, 0.5], "sheet.orientation": ["x", "y"],
                           "sheet.flat_faces": [True, False], "solver.dt_factor": [0.1, 0.2, 0.4],
                           "solver.record_every": [5, 20]},
                          where="sensitivity.parameters", base=defaults())
    wf, ori, flat, dt, rec = ps
    assert wf.is_range and (wf.low, wf.high) == (0.05, 0.5) and wf.bounds == [0.05, 0.5]
    assert ori.choices == ("x", "y") and ori.bounds == [0.0, 2.0]
    assert flat.choices == (True, False)
    assert dt.choices == (0.1, 0.2, 0.4)  # three numbers: a set of choices
    assert rec.is_range and rec.integer and rec.value(7.4) == 7
    # SALib coordinates onto choices: [0, 1) -> first, [1, 2] -> second
    assert [ori.value(u) for u in (0.0, 0.99, 1.0, 2.0)] == ["x", "x", "y", "y"]
    cfg = point_config(defaults(), ps, [0.2, "x", False, 0.4, 10])
    assert cfg["material"]["weak_factor"] == 0.2 and cfg["sheet"]["orientation"] == "x"
    assert cfg["sheet"]["flat_faces"] is False and cfg["solver"]["dt_factor"] == 0.4


@pytest.mark.parametrize("params, words", [
    ({}, ["sensitivity.parameters", "must not be empty"]),
    ({"material.weak_factor": [0.05, 2.0]}, ["sensitivity.parameters.material.weak_factor", "2.0",
                                             "(0, 1]"]),
    ({"material.cov_strength": [-0.1, 0.3]}, ["material.cov_strength", "[0, 1]"]),
    ({"material.weak_factr": [0.1, 0.2]}, ["weak_factr", "allowed keys"]),
    ({"materials.weak_factor": [0.1, 0.2]}, ["materials", "allowed sections"]),
    ({"study.seed": [1, 2]}, ["study.seed", "not explorable"]),
    ({"weak_factor": [0.1, 0.2]}, ["weak_factor", "section.key"]),
    ({"sheet.orientation": ["x", "z"]}, ["sheet.orientation", "'z'", "one of"]),
    ({"material.weak_factor": [0.3, 0.1]}, ["material.weak_factor", "low < high"]),
    ({"material.weak_factor": [0.3]}, ["material.weak_factor", "at least 2"]),
    ({"sheet.spacing_m": [1.0, 50.0]}, ["sheet.spacing_m", "50", "invalid config", "sheet.length_m"]),
])
def test_bad_parameters_are_one_line_errors_naming_the_key(params, words):
    with pytest.raises(ConfigError) as err:
        parse_parameters(params, where="sensitivity.parameters",
                         base=defaults() | {"sheet": defaults()["sheet"] | {"length_m": 40.0}})
    msg = str(err.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)


def test_the_plan_reads_the_default_file_and_fixes_the_cheap_setting():
    plan = resolve_plan(load_config(REPO / "config" / "config.yaml"), "sensitivity",
                        REPO / "config" / "sensitivity.yaml")
    names = {p.key.split(".")[1] for p in plan.parameters}
    # the list of open choices, at least
    assert {"weak_factor", "weak_cluster_radius_m", "weak_fraction", "lip_distance_factor",
            "lip_stiffness_factor", "cov_strength", "cov_stiffness", "perturbation", "damping_ratio",
            "orientation", "flat_faces", "initial_motion", "calibration"} <= names
    fixed = read_yaml((REPO / "config" / "sensitivity.yaml").read_text())["sensitivity"]["fixed"]
    for key, value in fixed.items():
        s, k = key.split(".")
        assert plan.base[s][k] == value
    assert "sensitivity" not in plan.base


# ------------------------------------------------------------------ SALib on known functions

def _problem():
    return parse_parameters({"material.weak_factor": [0.1, 0.5], "material.cov_strength": [0.0, 1.0],
                             "sheet.orientation": ["y", "x"], "material.weak_fraction": [0.0, 0.2]},
                            where="t")


def _outputs_of(design, f):
    y = f(design)
    return pd.DataFrame({"point": design["point"], "output": "peak_force_median_N",
                         "velocity_m_s": 0.5, "value": y, "n_ok": 1, "n_runs": 1})


def test_morris_of_a_known_function_gives_its_elementary_effects():
    ps = _problem()
    X = morris_sample(ps, trajectories=10, levels=4, seed=1)
    assert X.shape == (10 * 5, 4)
    d = design_table(ps, X)
    # y = 10 x0 + 3 [orientation == x] + x1^2; x3 unused. In SALib's units (effect per unit
    # of the normalised range, step Delta = 4 / (2 (4 - 1)) = 2/3): the linear term's
    # effect is exactly 10 (0.5 - 0.1) = 4; the choice flips at every step of 2/3 of [0, 2]
    # (levels 0, 2/3, 4/3, 2 -> y, y, x, x; a step is 4/3 in u), so its effect is
    # 3 / (2/3) = 4.5; an unused key has effect 0, exactly (same y along its steps).
    f = lambda t: 10 * t["material.weak_factor"] + 3 * (t["sheet.orientation"] == "x") + t["material.cov_strength"] ** 2
    idx = morris_indices(d, ps, _outputs_of(d, f), levels=4, resamples=100, seed=0)
    ms = idx[idx["index"] == "mu_star"].set_index("parameter")
    sg = idx[idx["index"] == "sigma"].set_index("parameter")
    assert ms.loc["material.weak_factor", "value"] == pytest.approx(4.0, rel=1e-9)
    assert sg.loc["material.weak_factor", "value"] == pytest.approx(0.0, abs=1e-9)
    assert ms.loc["sheet.orientation", "value"] == pytest.approx(4.5, rel=1e-9)
    assert ms.loc["material.weak_fraction", "value"] == pytest.approx(0.0, abs=1e-12)
    # x1^2 on [0, 1]: EE = ((x + 2/3)^2 - x^2) / (2/3) = 2x + 2/3 for x in {0, 1/3}: in [2/3, 4/3]
    assert 2 / 3 - 1e-9 <= ms.loc["material.cov_strength", "value"] <= 4 / 3 + 1e-9
    assert (idx["ci_low"] <= idx["value"] + 1e-12).all() and (idx["value"] <= idx["ci_high"] + 1e-12).all()
    assert select_parameters(idx, 2) == ["sheet.orientation", "material.weak_factor"]


def test_sobol_of_an_additive_function_gives_its_variance_shares():
    ps = _problem()[:2] + _problem()[3:]
    X = sobol_sample(ps, 1024, seed=2)
    assert X.shape == (1024 * (3 + 2), 3)
    d = design_table(ps, X)
    # y = 10 x0 + 5 x1 (x0 ~ U(0.1, 0.5), x1 ~ U(0, 1)): Var = 100*0.4^2/12 + 25/12, so
    # S1 = ST = (16/12) / (16/12 + 25/12) = 16/41 for x0 and 25/41 for x1, 0 for the unused x2.
    f = lambda t: 10 * t["material.weak_factor"] + 5 * t["material.cov_strength"]
    idx = sobol_indices(d, ps, _outputs_of(d, f), resamples=100, seed=0)
    v = idx.set_index(["parameter", "index"])["value"]
    # tolerance: Saltelli/Jansen estimators with N = 1024 scrambled Sobol points have an error
    # of order 1/N ~ 1e-3 for an additive function; 0.03 leaves a wide margin
    for key, share in (("material.weak_factor", 16 / 41), ("material.cov_strength", 25 / 41),
                       ("material.weak_fraction", 0.0)):
        assert v[(key, "S1")] == pytest.approx(share, abs=0.03)
        assert v[(key, "ST")] == pytest.approx(share, abs=0.03)


def test_point_outputs_use_the_study_statistics_and_the_trend():
    rows = []
    for point, scale in ((0, 1.0), (1, 2.0)):
        for v, f in ((0.1, 1.0e6), (0.2, 1.5e6), (0.3, 1.2e6)):
            for r in range(3):
                rows.append({"point": point, "velocity_m_s": v, "realisation": r, "seed": r,
                             "peak_force_N": scale * f * (1 + 0.1 * r), "time_of_peak_s": 1.0 + r,
                             "status": "ok"})
    rows[-1]["status"] = "diverged"  # point 1, v 0.3, sheet 2: left out, counted
    out = point_outputs(pd.DataFrame(rows), [0.1, 0.2, 0.3], (0.2, 0.1))
    o = out.set_index(["point", "output", out["velocity_m_s"].fillna(-1)])
    assert o.loc[(0, "peak_force_median_N", 0.1), "value"] == pytest.approx(1.1e6)
    assert o.loc[(1, "peak_force_median_N", 0.3), "value"] == pytest.approx(2 * 1.2e6 * 1.05)
    assert o.loc[(1, "peak_force_median_N", 0.3), "n_ok"] == 2
    assert o.loc[(0, "peak_force_median_ratio", -1), "value"] == pytest.approx(1.5)
    assert o.loc[(0, "velocity_of_max_peak_force_m_s", -1), "value"] == 0.2
    assert o.loc[(0, "time_of_peak_std_s", 0.2), "value"] == pytest.approx(1.0)


def test_the_first_half_of_a_morris_design_is_the_half_size_design():
    """The premise of the ranking-stability check (icelattice.sensitivity.stability)."""
    ps = parse_parameters({"material.weak_factor": [0.05, 0.5], "sheet.orientation": ["x", "y"],
                           "material.cov_strength": [0.05, 0.3]},
                          where="sensitivity.parameters", base=defaults())
    full, half = morris_sample(ps, 8, 4, 11), morris_sample(ps, 4, 4, 11)
    assert (full[: len(half)] == half).all() and len(full) == 2 * len(half)


def test_ranking_stability_of_a_function_with_a_known_ranking():
    """y = 10 x0 + 3 x1^2 + 0.1 x2 (x in [0, 1]): mu* ranks x0, x1, x2 in both halves."""
    from icelattice.sensitivity.stability import ranking_stability, stability_summary

    ps = parse_parameters({"material.weak_factor": [0.0001, 1.0], "material.cov_strength": [0.0, 1.0],
                           "material.cov_stiffness": [0.0, 1.0]},
                          where="sensitivity.parameters", base=defaults())
    X = morris_sample(ps, 8, 4, 5)
    design = design_table(ps, X)
    y = 10 * X[:, 0] + 3 * X[:, 1] ** 2 + 0.1 * X[:, 2]
    outputs = pd.DataFrame({"point": design["point"], "output": "peak_force_median_N",
                            "velocity_m_s": 0.1, "value": y})
    table = ranking_stability(design, ps, outputs, levels=4, resamples=20, seed=1)
    for _, grp in table.groupby("trajectories"):
        assert grp.sort_values("rank")["parameter"].tolist() == [
            "material.weak_factor", "material.cov_strength", "material.cov_stiffness"]
    s = stability_summary(table, top=2)
    assert s["trajectories"] == [4, 8] and s["spearman_rho"] == pytest.approx(1.0) and s["top_same"]
    with pytest.raises(ValueError, match="sensitivity.morris.trajectories"):
        ranking_stability(design[design["point"] < 8], ps, outputs, levels=4)
    # the summary table: same order; mu* of the linear key is its slope over the unit range
    from icelattice.sensitivity.summary import morris_table

    idx = morris_indices(design, ps, outputs, levels=4, resamples=20, seed=1)
    t = morris_table(idx, outputs)
    assert t["parameter"].tolist() == table[table["trajectories"] == 8].sort_values("rank")["parameter"].tolist()
    slope = 10 * (1.0 - 0.0001)
    assert t.loc[0, "median peak force"].startswith(f"{100 * slope / y.mean():.1f} [")


# ------------------------------------------------------------------ the workflow


@pytest.fixture(scope="module")
def smoke_run(repo, tmp_path_factory):
    return run_target(repo, tmp_path_factory.mktemp("work"), "sensitivity", "sensitivity_smoke.yaml")


def test_smoke_sensitivity_outputs(smoke_run, repo):
    work, proc, seconds = smoke_run
    print(f"sensitivity smoke workflow: {seconds:.1f} s")
    res = work / "results" / "sensitivity"
    smoke = read_yaml((repo / "config" / "sensitivity_smoke.yaml").read_text())["sensitivity"]
    k = len(smoke["parameters"])
    n_morris = smoke["morris"]["trajectories"] * (k + 1)
    n_sobol = smoke["sobol"]["base_samples"] * (smoke["sobol"]["top"] + 2)
    runs = pd.read_parquet(res / "runs.parquet")
    n_v = 2
    assert len(runs) == (n_morris + n_sobol) * n_v * smoke["sheets"]
    assert set(runs["stage"]) == {"morris", "sobol"}
    for key in smoke["parameters"]:
        assert key in runs.columns and runs[key].notna().all(), key
    # common random numbers: the same seeds at every point
    seeds = runs.groupby(["stage", "point"])["seed"].apply(lambda s: tuple(sorted(s)))
    assert seeds.nunique() == 1
    idx = pd.read_parquet(res / "indices.parquet")
    for c in ("parameter", "output", "velocity_m_s", "method", "index", "value", "ci_low", "ci_high"):
        assert c in idx.columns
    assert set(idx["index"]) == {"mu_star", "sigma", "S1", "ST"}
    assert set(idx.loc[idx["method"] == "morris", "parameter"]) == set(smoke["parameters"])
    assert idx.loc[idx["method"] == "sobol", "parameter"].nunique() == smoke["sobol"]["top"]
    trend = idx[idx["output"].isin(["peak_force_median_ratio", "velocity_of_max_peak_force_m_s"])]
    assert len(trend) and trend["velocity_m_s"].isna().all()
    assert idx.loc[~idx["output"].isin(trend["output"]), "velocity_m_s"].notna().all()
    for name in ("morris", "indices", "response"):
        assert (res / "plots" / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    stab = pd.read_parquet(res / "ranking_stability.parquet")
    t = smoke["morris"]["trajectories"]
    assert sorted(stab["trajectories"].unique()) == [t // 2, t]
    for _, grp in stab.groupby("trajectories"):  # every explored key ranked once, 1..k
        assert sorted(grp["parameter"]) == sorted(smoke["parameters"])
        assert sorted(grp["rank"]) == list(range(1, k + 1))
    assert "Spearman rho" in (res / "ranking_stability.md").read_text()
    summary = (res / "summary.md").read_text()
    assert all(f"`{key.split('.', 1)[1]}`" in summary for key in smoke["parameters"])
    assert "Sobol indices" in summary
    again = snakemake(repo, work, "-n", "sensitivity", "--configfile",
                      str(repo / "config" / "sensitivity_smoke.yaml"))
    assert "Nothing to be done" in again.stdout + again.stderr


@pytest.mark.parametrize("section, words", [
    ("sensitivity:\n  parameters: {}\n", ["sensitivity.parameters", "must not be empty"]),
    ("sensitivity:\n  parameters: {material.weak_factor: [0.05, 1.5]}\n", ["material.weak_factor", "1.5"]),
    ("sensitivity:\n  parameters: {material.nonsense: [0, 1]}\n", ["nonsense", "allowed keys"]),
    ("sensitivity:\n  fixed: {solver.integrator: rk4}\n", ["sensitivity.fixed.solver.integrator", "rk4"]),
])
def test_bad_sensitivity_config_fails_in_one_line_before_any_job(repo, tmp_path, section, words):
    bad = tmp_path / "bad.yaml"
    bad.write_text(section)
    proc = snakemake(repo, tmp_path, "-j1", "sensitivity", "--configfile", str(bad), check=False)
    assert proc.returncode != 0
    err = [ln for ln in (proc.stdout + proc.stderr).splitlines() if "icelattice workflow:" in ln]
    assert len(err) == 1, proc.stderr
    for w in words:
        assert w in err[0], (w, err[0])
    assert "Traceback" not in proc.stderr and not (tmp_path / "results").exists()


def test_dry_run_of_the_full_sensitivity_study(repo, tmp_path):
    proc = snakemake(repo, tmp_path, "-n", "sensitivity")
    sec = resolve_plan(load_config(repo / "config" / "config.yaml"), "sensitivity",
                       repo / "config" / "sensitivity.yaml").section
    k = len(sec["parameters"])
    n_jobs = -(-sec["morris"]["trajectories"] * (k + 1) // sec["points_per_job"])
    assert f"sensitivity_run" in proc.stdout
    counts = {ln.split()[0]: int(ln.split()[1]) for ln in proc.stdout.split("Job stats:")[1].splitlines()
              if len(ln.split()) == 2 and ln.split()[1].isdigit()}
    assert counts["sensitivity_run"] == n_jobs  # the Sobol stage's jobs appear after the checkpoint


def test_the_sensitivity_file_is_the_schema_defaults():
    from icelattice.config import resolve_config

    file_sec = read_yaml((REPO / "config" / "sensitivity.yaml").read_text())["sensitivity"]
    assert resolve_config({"sensitivity": {}})["sensitivity"] == resolve_config({"sensitivity": file_sec})["sensitivity"]
