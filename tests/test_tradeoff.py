"""The trade-off study: config and plan, metric definitions on synthetic runs, and
`snakemake -j2 tradeoff --configfile config/tradeoff_smoke.yaml` end to end in a
temporary copy of the workflow (one module-scoped run; ~20-40 s on 2 cores)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from _workflow import job_counts as _job_counts, run_snakemake, run_target

from icelattice import tradeoff as to
from icelattice.config import ConfigError, config_hash, defaults, load_config, resolve_config
from icelattice.parquet_io import read_parquet_checked, read_parquet_metadata, write_parquet_atomic

REPO = Path(__file__).resolve().parents[1]
TRADEOFF_FILE = REPO / "config" / "tradeoff.yaml"
SMOKE_FILE = REPO / "config" / "tradeoff_smoke.yaml"


def full_config() -> dict:
    return to.resolve_tradeoff_config(load_config(REPO / "config" / "config.yaml"), TRADEOFF_FILE)


def smoke_config() -> dict:
    return to.resolve_tradeoff_config({"tradeoff": to.read_tradeoff_file(SMOKE_FILE)}, TRADEOFF_FILE)


# --------------------------------------------------------------------------- config and plan

def test_tradeoff_file_is_the_schema_defaults_and_the_paper_config_is_unchanged():
    assert "tradeoff" not in defaults()  # optional section: the paper study's hash is unchanged
    assert to.read_tradeoff_file(TRADEOFF_FILE) == resolve_config({"tradeoff": {}})["tradeoff"]


def test_full_plan():
    cfg = full_config()
    plan = to.plan(cfg)
    ids = [p.id for p in plan]
    base = to.base_config(cfg)
    grids = cfg["tradeoff"]["grids"]
    extra = 0  # tolerance points: only the values other than the base config's are extra runs
    for name in ("cg_tolerance", "newton_tolerance", "lip_stiffness", "search_skin"):
        (axis,) = set(grids[name]) - {"spacing_m", "integrator", "dt_factor"}
        sec, key, _ = to.AXES[axis]
        extra += len(grids[name]["integrator"]) * sum(v != base[sec][key] for v in grids[name][axis])
    # ladders 2 x 3 x 5 + 3 x 3 + 2 x 1, large steps 3 x 2 x 4, the reference at 0.5 m
    assert len(ids) == len(set(ids)) == 30 + 9 + 2 + 24 + 1 + extra
    assert to.spacings(cfg) == [2.0, 1.0, 0.5]
    refs = [p for p in plan if p.is_reference]
    assert [p.id for p in refs] == ["h2_explicit_dt0.0125", "h1_explicit_dt0.0125", "h0.5_explicit_dt0.0125"]
    assert all("reference" in p.grids and "time_step" in p.grids or p.setting.spacing_m == 0.5
               for p in refs)
    by_id = {p.id: p for p in plan}
    # time-step ladders: complete at 2 m and 1 m, cut at 0.5 m (the cost), HHT beyond T_crit/5
    for h in ("2", "1"):
        for integ in to.INTEGRATORS:
            for f in ("0.2", "0.1", "0.05", "0.025", "0.0125"):
                assert f"h{h}_{integ}_dt{f}" in by_id
    assert "h0.5_hht-newton_dt0.025" not in by_id and "h0.5_hht_dt0.025" in by_id
    assert {f"h0.5_hht_dt{f}" for f in ("0.5", "1", "2", "5")} <= set(by_id)
    assert not any(i.startswith("h1_explicit_dt1") for i in by_id)
    # tolerances: base values and axes the integrator does not use are not extra runs
    assert "h1_hht_dt0.1_cg1e-08" in by_id and "h1_hht-newton_dt0.1_nt0.001" in by_id
    assert not any("explicit" in i and "_cg" in i for i in ids)
    for i in ids:  # no id carries its axis's base value
        for part in i.split("_")[3:]:
            axis = next(a for a in to.TOLERANCE_AXES if part.startswith(to.AXES[a][2])
                        and part[len(to.AXES[a][2]):][:1].isdigit())
            sec, key, abbr = to.AXES[axis]
            assert float(part[len(abbr):]) != base[sec][key], i
    assert by_id["h1_hht_dt0.1"].grids == ["time_step"]
    assert set(by_id["h1_explicit_dt0.1"].grids) == {"time_step"}
    # each setting's run config: its keys, and a history row about every record_interval_s
    for pid in ("h0.5_hht-newton_dt0.05", "h1_hht_dt0.1_lk3", "h2_explicit_dt0.0125"):
        s = by_id[pid].setting
        rc = to.run_config(cfg, s)
        assert rc["sheet"]["spacing_m"] == s.spacing_m and rc["solver"]["integrator"] == s.integrator
        assert rc["solver"]["dt_factor"] == s.dt_factor
        assert rc["sheet"]["length_m"] == 70.0 and rc["loading"]["end_time_s"] == 2.0
        dt = to.dt_s(to.base_config(cfg), s)
        assert rc["solver"]["record_every"] * dt == pytest.approx(1e-3, rel=0.5)
    assert to.run_config(cfg, by_id["h1_hht_dt0.1_lk3"].setting)["contact"]["lip_stiffness_factor"] == 3.0
    assert to.sheet_seed(cfg, 1) != to.sheet_seed(cfg, 0) == to.sheet_seed(cfg, 0)


def test_the_base_config_ignores_the_grids_and_the_paper_study_keys():
    cfg = full_config()
    h0 = config_hash(to.base_config(cfg))
    other = dict(cfg, tradeoff=dict(cfg["tradeoff"], grids={"g": {"spacing_m": [1.0],
                                                                   "integrator": ["hht"],
                                                                   "dt_factor": [0.1]}}))
    assert config_hash(to.base_config(other)) == h0  # new grids: no rerun of existing runs
    other = dict(cfg, study=dict(cfg["study"], realisations=5, velocities_m_s=[0.1]))
    assert config_hash(to.base_config(other)) == h0
    other = dict(cfg, tradeoff=dict(cfg["tradeoff"], end_time_s=1.0))
    assert config_hash(to.base_config(other)) != h0


def test_a_tradeoff_section_given_replaces_the_file_keys_it_names():
    cfg = smoke_config()
    t = cfg["tradeoff"]
    assert t["sheets"] == 1 and t["length_m"] == 8.0 and list(t["grids"]) == ["time_step", "refused"]
    assert t["targets"] == [0.01, 0.05, 0.2]  # from config/tradeoff.yaml
    assert len(to.plan(cfg)) == 9


@pytest.mark.parametrize("section, words", [
    ({"grids": {"g": {"spacing_m": [1.0], "integrator": ["hht"]}}}, ["tradeoff.grids.g", "dt_factor"]),
    ({"grids": {"Bad-Name": {"spacing_m": [1.0], "integrator": ["hht"], "dt_factor": [0.1]}}},
     ["tradeoff.grids.Bad-Name", "lower case"]),
    ({"grids": {"reference": {"spacing_m": [1.0], "integrator": ["hht"], "dt_factor": [0.1]}}},
     ["reserved"]),
    ({"grids": {"g": {"spacing_m": [1.0], "integrator": ["hht"], "dt_factor": [-0.1]}}},
     ["tradeoff.grids.g.dt_factor.0", "(0, 100]"]),
    ({"grids": {"g": {"spacing_m": [1.0], "integrator": ["rk4"], "dt_factor": [0.1]}}},
     ["tradeoff.grids.g.integrator.0", "'hht'"]),
    ({"grids": {"g": {"spacing_m": [1.0], "integrator": ["hht"], "dt_factor": [0.1], "mu": [0]}}},
     ["'mu'", "tradeoff.grids.g", "cg_tol"]),
    ({"sheets": 0}, ["tradeoff.sheets"]),
    ({"velocty_m_s": 1}, ["'velocty_m_s'", "velocity_m_s"]),
])
def test_bad_tradeoff_config_is_a_clear_error(section, words):
    with pytest.raises(ConfigError) as err:
        to.plan(to.resolve_tradeoff_config({"tradeoff": section}, TRADEOFF_FILE))
    assert all(w in str(err.value) for w in words), str(err.value)


def test_a_tradeoff_file_holds_only_its_section(tmp_path):
    bad = tmp_path / "t.yaml"
    bad.write_text("tradeoff: {sheets: 1}\nmaterial: {damping_ratio: 0}\n")
    with pytest.raises(ConfigError, match="only a 'tradeoff' section.*'material'"):
        to.read_tradeoff_file(bad)


# --------------------------------------------------------------------------- metrics

def test_force_errors():
    t = np.linspace(0.0, 1.0, 501)
    ref = pd.DataFrame({"time_s": t, "force_normal_N": 1e6 * np.sin(np.pi * t) ** 2})
    same, same_s = to.force_errors(ref, ref, 0.002, 0.05)
    assert same == 0.0 and same_s == 0.0
    scaled = ref.assign(force_normal_N=1.1 * ref.force_normal_N)
    l2, l2s = to.force_errors(scaled, ref, 0.002, 0.05)
    assert l2 == pytest.approx(0.1) and l2s == pytest.approx(0.1)
    # a coarse run (every 5th row) interpolated onto the grid: a small error
    coarse, _ = to.force_errors(ref.iloc[::5], ref, 0.002, 0.0)
    assert 0 < coarse < 1e-3
    # spikes at other times: large raw error, much smaller after the moving average
    spiky = ref.copy()
    spiky.loc[::50, "force_normal_N"] += 3e5
    raw, smooth = to.force_errors(spiky, ref, 0.002, 0.05)
    assert raw > 4 * smooth
    # a run that stopped early is compared over its own span
    short, _ = to.force_errors(ref[ref.time_s <= 0.5], ref, 0.002, 0.0)
    assert short == 0.0


def _fake_runs(tmp_path, cfg, peaks: dict, failed=()):
    """Run folders as tradeoff-run writes them, with a force history F(t) = peak sin^2(pi t)."""
    dirs = []
    t = np.linspace(0.0, cfg["tradeoff"]["end_time_s"], 201)
    for p in to.plan(cfg):
        for k in range(cfg["tradeoff"]["sheets"]):
            d = tmp_path / p.id / f"s{k}"
            d.mkdir(parents=True)
            peak = peaks.get((p.id, k), peaks.get(p.id, 1e6))
            bad = p.id in failed
            work = 1000.0 * (1 + t)
            write_parquet_atomic(pd.DataFrame({
                "time_s": t, "force_normal_N": peak * np.sin(np.pi * t / t[-1]) ** 2,
                "energy_residual_J": 0.01 * work * np.sin(7 * t), "external_work_J": work,
                "initial_energy_J": 0.0, "fracture_energy_J": 50.0 * t}), d / "history.parquet")
            write_parquet_atomic(pd.DataFrame([{
                "status": "failed" if bad else "ok",
                "reason": "UnstableTimeStep: explicit time step ..." if bad else "",
                "peak_force_N": peak, "time_of_peak_s": t[-1] / 2, "n_broken": 10,
                "n_nodes": 100, "n_elements": 250, "n_steps": 50, "runtime_s": 2.0 / p.setting.dt_factor,
                "setup_s": 0.1, "dt_s": 1e-3, "spacing_m": p.setting.spacing_m,
                "integrator": p.setting.integrator, "energy_residual_J": 0.0,
                "energy_residual_rel": 0.002, "solver_iterations_per_step": 3.0,
                "seed": to.sheet_seed(cfg, k)}]), d / "summary.parquet")
            write_parquet_atomic(pd.DataFrame([{
                "setting": p.id, "sheet": k, "seed": to.sheet_seed(cfg, k),
                "cpu_time_s": 1.0 / p.setting.dt_factor, "peak_memory_MB": 300.0,
                "rss_before_run_MB": 290.0, "run_memory_MB": 10.0, "overrides": ""}]),
                d / to.RUN_ROW_FILE)
            dirs.append(d)
    return dirs


def test_tradeoff_table_recommendation_and_spacing(tmp_path):
    cfg = to.resolve_tradeoff_config({"tradeoff": {
        "sheets": 2, "end_time_s": 1.0, "record_interval_s": 0.005, "smoothing_s": 0.0,
        "targets": [0.01, 0.05, 0.2],
        "reference": {"integrator": "explicit", "dt_factor": 0.05},
        "grids": {"g": {"spacing_m": [2.0, 1.0], "integrator": ["hht", "explicit"],
                        "dt_factor": [0.2, 0.05]}}}})
    peaks = {"h1_hht_dt0.2": 1.10e6, "h1_hht_dt0.05": 1.03e6, "h1_explicit_dt0.05": 1.0e6,
             ("h1_hht_dt0.05", 1): 0.96e6, "h2_explicit_dt0.05": 0.8e6, "h2_hht_dt0.2": 0.8e6,
             "h2_hht_dt0.05": 0.8e6}
    dirs = _fake_runs(tmp_path, cfg, peaks, failed={"h2_explicit_dt0.2"})
    table = to.tradeoff_table(cfg, dirs)
    assert len(table) == 8 * 2 and list(table.columns) == to.TABLE_COLUMNS
    row = table.set_index(["setting", "sheet"])
    assert row.loc[("h1_hht_dt0.2", 0), "peak_force_rel_error"] == pytest.approx(0.10)
    assert row.loc[("h1_hht_dt0.2", 0), "force_l2_rel_error"] == pytest.approx(0.10, rel=1e-6)
    assert row.loc[("h1_hht_dt0.05", 1), "peak_force_rel_error"] == pytest.approx(0.04)
    ref = table[table.is_reference]
    assert (ref.peak_force_rel_error == 0).all() and (ref.force_l2_rel_error == 0).all()
    bad = table[table.setting == "h2_explicit_dt0.2"]
    assert (bad.status == "failed").all() and bad.peak_force_rel_error.isna().all()
    assert bad.peak_force_N.isna().all() and bad.reason.str.contains("UnstableTimeStep").all()
    assert row.loc[("h1_hht_dt0.2", 0), "wall_time_s"] == pytest.approx(10.1)
    assert row.loc[("h1_hht_dt0.2", 0), "cost_s"] == pytest.approx(10.1)  # time_measure: wall
    cpu = to.tradeoff_table(dict(cfg, tradeoff=dict(cfg["tradeoff"], time_measure="cpu")), dirs)
    assert cpu.set_index(["setting", "sheet"]).loc[("h1_hht_dt0.2", 0), "cost_s"] == pytest.approx(5.0)
    assert row.loc[("h1_hht_dt0.2", 0), "energy_balance_error"] == pytest.approx(0.002)
    assert 0 < row.loc[("h1_hht_dt0.2", 0), "energy_gain_max_rel"] <= 0.01
    # the spacing as a model change: against the finest spacing's mean reference peak
    assert row.loc[("h2_hht_dt0.2", 0), "peak_force_rel_diff_vs_finest"] == pytest.approx(-0.2)
    rec = to.recommend(table, [0.01, 0.05, 0.2]).set_index(["spacing_m", "target"])
    assert rec.loc[(1.0, 0.2), "setting"] == "h1_hht_dt0.2"  # 10 % error, the cheapest
    assert rec.loc[(1.0, 0.05), "setting"] == "h1_explicit_dt0.2"  # worst sheet counts: hht 0.05 is 4 %
    assert rec.loc[(1.0, 0.01), "setting"] == "h1_explicit_dt0.2"
    assert rec.loc[(2.0, 0.2), "setting"] == "h2_hht_dt0.2"  # explicit 0.2 failed: not a candidate
    md = to.recommendation_markdown(cfg, table)
    assert md.count("| <= ") == 6 and "failed" in md
    sp = to.spacing_table(table)
    assert set(sp.setting_key) == {"hht_dt0.2", "hht_dt0.05", "explicit_dt0.2", "explicit_dt0.05"}
    r = sp[(sp.setting_key == "explicit_dt0.05") & (sp.spacing_m == 2.0)].iloc[0]
    assert r["is_reference"] and r["peak_force_rel_diff_vs_finest"] == pytest.approx(-0.2)
    assert sp[sp.setting_key == "explicit_dt0.2"]["n_ok"].tolist() == [0, 2]
    # a missing or foreign run folder is an error, not a silently short table
    with pytest.raises(ValueError, match="missing: h2_hht_dt0.2 sheet 0"):
        to.tradeoff_table(cfg, [d for d in dirs if not str(d).endswith("h2_hht_dt0.2/s0")])
    with pytest.raises(ValueError, match="does not plan"):
        small = dict(cfg, tradeoff=dict(cfg["tradeoff"], sheets=1))
        to.tradeoff_table(small, dirs)


# --------------------------------------------------------------------------- workflow

def snakemake(repo: Path, workdir: Path, *args: str, check: bool = True):
    return run_snakemake(repo, workdir, *args, check=check, timeout=600,
                         log_glob="results/logs/tradeoff/**/*.log")


@pytest.fixture(scope="module")
def smoke_run(repo, tmp_path_factory):
    return run_target(repo, tmp_path_factory.mktemp("work"), "tradeoff", "tradeoff_smoke.yaml")


def test_dry_run_of_the_full_study(repo, tmp_path):
    proc = snakemake(repo, tmp_path, "-n", "tradeoff")
    n = len(to.plan(full_config())) * 2
    assert _job_counts(proc.stdout) == {
        "tradeoff_base_config": 1, "tradeoff_config": 1, "tradeoff_sheet": 3 * 2, "tradeoff_run": n,
        "tradeoff_aggregate": 1, "tradeoff_plots": 1, "tradeoff": 1, "total": n + 11}


def test_bad_tradeoff_config_fails_in_one_line_before_any_job(repo, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("tradeoff:\n  grids:\n    g: {spacing_m: [1.0], integrator: [hht]}\n")
    proc = snakemake(repo, tmp_path, "-j1", "tradeoff", "--configfile", str(bad), check=False)
    assert proc.returncode != 0
    err = [ln for ln in (proc.stdout + proc.stderr).splitlines() if "icelattice workflow:" in ln]
    assert len(err) == 1 and "tradeoff.grids.g" in err[0] and "dt_factor" in err[0], proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "results").exists()


def test_smoke_outputs(smoke_run):
    work, _, seconds = smoke_run
    print(f"tradeoff smoke workflow: {seconds:.1f} s")
    res = work / "results"
    cfg = smoke_config()
    plan = to.plan(cfg)
    for name in to.PLOT_FILES.values():
        assert (res / "plots" / name).read_bytes()[:4] == b"\x89PNG", name
    table = read_parquet_checked(res / to.TRADEOFF_TABLE, to.TABLE_COLUMNS)
    assert sorted(table.setting) == sorted(p.id for p in plan)  # one sheet: one row per setting
    meta = read_parquet_metadata(res / to.TRADEOFF_TABLE)
    assert meta["config_hash"] == config_hash(cfg) and "icelattice_version" in meta
    ref = table[table.is_reference]
    assert sorted(ref.setting) == ["h1_explicit_dt0.05", "h2_explicit_dt0.05"]
    assert (ref.status == "ok").all() and (ref.peak_force_rel_error == 0).all()
    refused = table[table.setting == "h1_explicit_dt1"].iloc[0]
    assert refused.status == "failed" and "UnstableTimeStep" in refused.reason
    assert math.isnan(refused.peak_force_rel_error) and math.isnan(refused.peak_force_N)
    ok = table[table.status == "ok"]
    assert len(ok) == len(table) - 1
    for col in ("peak_force_N", "time_of_peak_s", "peak_force_rel_error", "force_l2_rel_error",
                "force_l2_smooth_rel_error", "energy_balance_error", "wall_time_s",
                "peak_memory_MB", "peak_force_rel_diff_vs_finest"):
        assert np.isfinite(ok[col].astype(float)).all(), col
    assert (ok.peak_force_N > 1e5).all() and (ok.wall_time_s > 0).all()
    assert (ok.peak_memory_MB > 50).all() and (ok.energy_balance_error < 0.02).all()
    # the same sheet for every setting of a spacing, another one at the other spacing
    assert ok.groupby("spacing_m").seed.nunique().tolist() == [1, 1]
    # the error columns are what they say: recomputed here from the table's own peaks,
    # against the reference of the same spacing (same sheet)
    peaks = table.set_index("setting").peak_force_N
    for _, r in ok[~ok.is_reference].iterrows():
        assert r.reference_setting in set(ref.setting)
        assert table.set_index("setting").spacing_m[r.reference_setting] == r.spacing_m
        f0 = peaks[r.reference_setting]
        assert r.peak_force_rel_error == pytest.approx(abs(r.peak_force_N - f0) / f0, rel=1e-12)
    # and no setting is the reference run again: every other setting changes the integrator,
    # dt or spacing, so its force history differs (a positive L2 distance to the reference)
    assert (ok.force_l2_rel_error[~ok.is_reference] > 0).all()
    assert (ok.force_l2_rel_error[ok.is_reference] == 0).all()
    sp = read_parquet_checked(res / to.SPACING_TABLE, ["spacing_m", "setting_key", "peak_force_mean_N"])
    assert set(sp.spacing_m) == {1.0, 2.0} and "explicit_dt0.05" in set(sp.setting_key)
    md = (res / to.RECOMMENDATION_TABLE).read_text()
    assert md.count("| <= ") == 3 * 2 and "| 1 m | explicit | failed |" in md
    for f in ("config.log", "aggregate.log", "plots.log"):
        assert (res / "logs" / "tradeoff" / f).is_file()
    assert len(list((res / "benchmarks" / "tradeoff" / "runs").glob("*.tsv"))) == len(plan)


def test_second_call_has_nothing_to_do_and_a_new_grid_point_runs_alone(repo, smoke_run, tmp_path):
    work, _, _ = smoke_run
    smoke = str(repo / "config" / "tradeoff_smoke.yaml")
    proc = snakemake(repo, work, "-n", "tradeoff", "--configfile", smoke)
    assert "Nothing to be done" in proc.stdout + proc.stderr, proc.stdout
    more = tmp_path / "more.yaml"
    more.write_text(SMOKE_FILE.read_text().replace("dt_factor: [1.0]", "dt_factor: [1.0, 0.5]")
                    .replace('integrator: ["explicit"]', 'integrator: ["explicit", "hht"]'))
    proc = snakemake(repo, work, "-n", "tradeoff", "--configfile", smoke, "--configfile", str(more))
    counts = _job_counts(proc.stdout)
    assert counts.get("tradeoff_run") == 3, proc.stdout  # hht at 1 and 0.5, explicit at 0.5
    assert "tradeoff_sheet" not in counts and "tradeoff_base_config" not in counts


def test_lint_is_clean_with_the_tradeoff_rules(repo, tmp_path):
    proc = snakemake(repo, tmp_path, "--lint")
    assert "Lints for" not in proc.stdout + proc.stderr, proc.stdout


_WARM_UP_PROBE = """
import sys, tempfile
from pathlib import Path
from icelattice import tradeoff as to
from icelattice.config import resolve_config
from icelattice.numba_cache import _dispatchers
from icelattice.sampling import sample_sheet
from icelattice.scene import build_scene
from icelattice.sheet_io import read_sheet, write_sheet
from icelattice.simulate import simulate

cfg = resolve_config({"sheet": {"length_m": 8.0, "width_m": 5.0}, "loading": {"end_time_s": 0.3},
                      "study": {"velocities_m_s": [0.5]},
                      "solver": {"integrator": sys.argv[1], "dt_factor": 0.05}})
def signatures():
    return {(d.py_func.__qualname__, s) for d in _dispatchers() for s in d.signatures}
to.warm_up(cfg)
before = signatures()
with tempfile.TemporaryDirectory() as tmp:  # a trade-off sheet is read from its Parquet file
    write_sheet(sample_sheet(cfg, 3), Path(tmp) / "s.parquet")
    sheet = read_sheet(Path(tmp) / "s.parquet")
res = simulate(build_scene(cfg, sheet, 0.5))
assert int(res.history["n_broken"].iloc[-1]) > 0  # failure and crack lips were called
print(sorted({name for name, _ in signatures() - before}))
"""


@pytest.mark.parametrize("integrator", ["explicit", "hht"])
def test_the_warm_up_before_a_measured_run_leaves_no_kernel_signature_to_its_set_up(integrator):
    """tradeoff-run warms numba up before it measures: every kernel signature the run then
    calls must already be in the process, else its loading (or, from a cold cache, its
    compilation: 4.6-7.5 s against 0.07 s of set-up in the smoke trade-off) is booked as the
    setting's cost. A fresh process, so that no other test has loaded them already."""
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-c", _WARM_UP_PROBE, integrator], capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip().splitlines()[-1] == "[]", proc.stdout


def test_a_run_labelled_with_one_setting_but_run_with_another_is_refused(tmp_path):
    """tradeoff-run --setting only labels a run: a folder labelled h2_hht_dt0.2 that ran the
    base config (h1, explicit at T_crit/20) entered the table as h2/hht/0.2 with a 24 %
    'error' (the audit of issue 9). The config hash its summary records must be the
    setting's; synthetic summaries without one stay unchecked."""
    cfg = to.resolve_tradeoff_config({"tradeoff": {
        "sheets": 1, "end_time_s": 1.0, "record_interval_s": 0.005, "smoothing_s": 0.0,
        "reference": {"integrator": "explicit", "dt_factor": 0.05},
        "grids": {"g": {"spacing_m": [2.0], "integrator": ["hht"], "dt_factor": [0.2]}}}})
    dirs = _fake_runs(tmp_path, cfg, {})
    planned = {p.id: p.setting for p in to.plan(cfg)}
    for d in dirs:  # as tradeoff-run writes them: the run's config hash in the metadata
        s = planned[d.parent.name]
        df = read_parquet_checked(d / "summary.parquet", ["status"])
        write_parquet_atomic(df, d / "summary.parquet", {"config_hash": config_hash(to.run_config(cfg, s))})
    assert len(to.tradeoff_table(cfg, dirs)) == len(dirs)
    wrong = next(d for d in dirs if d.parent.name == "h2_hht_dt0.2")
    df = read_parquet_checked(wrong / "summary.parquet", ["status"])
    write_parquet_atomic(df, wrong / "summary.parquet",
                         {"config_hash": config_hash(to.run_config(cfg, planned["h2_explicit_dt0.05"]))})
    with pytest.raises(ValueError, match=r"h2_hht_dt0.2.*labelled setting 'h2_hht_dt0.2' but ran another config"):
        to.tradeoff_table(cfg, dirs)
