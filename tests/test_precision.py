"""Adaptive precision: a study samples each velocity until the mean peak force is known to a target.

Unit tests of the batch plan and the stop rule, and the smoke study run by Snakemake with a
target: each velocity stops at the smallest batch count whose 95 % confidence half-width
is below the target (or at study.max_realisations, the last batch cut to it); the expected
stop is computed here, independently (numpy, scipy.stats.t), from the peak forces of the
same realisations simulated in this process, which must be bit-identical to the study's
(the seed of realisation r does not depend on the batch that ran it). Without a target
the DAG is today's (no precision jobs).
"""
from __future__ import annotations

import math
import subprocess

import numpy as np
import pandas as pd
import pytest
from _workflow import copy_workflow
from scipy import stats as st

from icelattice import study
from icelattice.config import load_config
from test_workflow_smoke import REPO, _solver_cli_ready, snakemake

SMOKE = load_config(REPO / "config" / "smoke.yaml")
N_MAX = 6  # smoke: realisations 3 in batches of 2 -> first wave (0, 2), (2, 1); then (3, 2), (5, 1)


def test_study_batches_first_wave_then_cut_to_the_maximum():
    assert study.study_batches(3, 2) == study.batches(3, 2) == [(0, 2), (2, 1)]
    assert study.study_batches(3, 2, 3) == [(0, 2), (2, 1)]
    assert study.study_batches(3, 2, 6) == [(0, 2), (2, 1), (3, 2), (5, 1)]
    assert study.study_batches(4, 4, 13) == [(0, 4), (4, 4), (8, 4), (12, 1)]
    plan = study.study_batches(30, 7, 101)
    covered = [r for first, n in plan for r in range(first, first + n)]
    assert covered == list(range(101))  # every realisation once, in order, never beyond the maximum
    with pytest.raises(ValueError):
        study.study_batches(5, 2, 4)


def _halfwidth(x):
    # independent of icelattice.study: t quantile times the standard error
    x = np.asarray(x, dtype=float)
    return st.t.ppf(0.975, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size) if x.size > 1 else math.nan


def test_stop_rule():
    x = [1.0e6, 1.1e6, 0.9e6]
    h = _halfwidth(x)
    assert study.ci_halfwidth(x) == pytest.approx(h, rel=1e-12)
    assert study.precision_state(x, 3, h * 1.001, 10)["stop_reason"] == study.STOP_TARGET
    assert study.precision_state(x, 3, h * 0.999, 10)["stop_reason"] == study.STOP_NOT_YET
    assert study.precision_state(x, 10, h * 0.999, 10)["stop_reason"] == study.STOP_MAX
    # one successful realisation has no interval: go on (failed ones count towards the maximum)
    assert study.precision_state([1e6], 3, 1e9, 10)["stop_reason"] == study.STOP_NOT_YET
    assert study.precision_state([1e6], 10, 1e9, 10)["stop_reason"] == study.STOP_MAX


def _peaks_in_process(n):
    """Peak forces of realisations 0..n-1 per velocity, run here through the Python API."""
    from icelattice.sampling import sample_sheet
    from icelattice.scene import build_scene
    from icelattice.simulate import simulate

    out = {}
    for vi, v in enumerate(SMOKE["study"]["velocities_m_s"]):
        out[float(v)] = np.array([
            simulate(build_scene(SMOKE, sample_sheet(SMOKE, study.realisation_seed(SMOKE["study"]["seed"], vi, r)),
                                 v), raise_on_divergence=False).summary["peak_force_N"]
            for r in range(n)])
    return out


def _expected_stop(x, target, plan):
    """(realisations run, stop reason) by the rule: after each batch of the plan (first wave whole)."""
    ends = np.cumsum([c for _, c in plan])
    n_first = len(study.batches(SMOKE["study"]["realisations"], SMOKE["study"]["batch_size"]))
    for n in ends[n_first - 1:]:
        if _halfwidth(x[:n]) < target:
            return int(n), study.STOP_TARGET
    return int(ends[-1]), study.STOP_MAX


def _choose_target(peaks, plan):
    """A target at which the velocities stop differently, one of them by the target after the first wave."""
    ends = np.cumsum([c for _, c in plan])
    hws = sorted({_halfwidth(x[:n]) for x in peaks.values() for n in ends[1:]})
    first_wave = SMOKE["study"]["realisations"]
    for lo, hi in zip(hws[:-1], hws[1:]):
        target = math.sqrt(lo * hi)
        stops = {v: _expected_stop(x, target, plan) for v, x in peaks.items()}
        if (len({s for s in stops.values()}) > 1
                and any(n > first_wave and r == study.STOP_TARGET for n, r in stops.values())):
            return target, stops
    pytest.fail(f"no target separates the smoke velocities' stops; half-widths {hws}")


@pytest.fixture(scope="module")
def adaptive_run(tmp_path_factory):
    assert _solver_cli_ready(), "the `icelattice` CLI is not installed"
    plan = study.study_batches(SMOKE["study"]["realisations"], SMOKE["study"]["batch_size"], N_MAX)
    peaks = _peaks_in_process(N_MAX)
    target, stops = _choose_target(peaks, plan)
    repo = copy_workflow(tmp_path_factory.mktemp("repo"))
    work = tmp_path_factory.mktemp("work")
    cfg = f"study={{target_ci_halfwidth_N: {target!r}, max_realisations: {N_MAX}}}"
    proc = snakemake(repo, work, "-j2", "--config", cfg)
    return {"repo": repo, "work": work, "peaks": peaks, "target": target, "stops": stops,
            "proc": proc, "cfg": cfg}


def test_adaptive_study_stops_at_the_smallest_batch_count_meeting_the_target(adaptive_run):
    work, peaks, target, stops, proc = (adaptive_run[k] for k in ("work", "peaks", "target", "stops", "proc"))
    assert "pre-flight" in proc.stderr and "(adaptive)" in proc.stderr
    summary = pd.read_parquet(work / "results" / "summary.parquet")
    stats = pd.read_parquet(work / "results" / "statistics.parquet")
    for v, (n_expected, reason) in stops.items():
        got = summary[np.isclose(summary["velocity_m_s"], v)].sort_values("realisation")
        assert got["realisation"].tolist() == list(range(n_expected)), (v, target)
        assert len(got) <= N_MAX
        # same seed, same bits, whichever batch (first wave or later) ran the realisation
        assert np.array_equal(got["peak_force_N"].to_numpy(), peaks[v][:n_expected])
        row = stats[np.isclose(stats["velocity_m_s"], v)].iloc[0]
        assert row["stop_reason"] == reason and row["n_total"] == n_expected
        assert row["ci_halfwidth_peak_force_N"] == pytest.approx(_halfwidth(peaks[v][:n_expected]), rel=1e-9)
        assert row["target_ci_halfwidth_N"] == target and row["max_realisations"] == N_MAX
        # the half-width of the whole-velocity CI columns agrees with the new column
        assert 0.5 * (row["peak_force_ci95_high_N"] - row["peak_force_ci95_low_N"]) == pytest.approx(
            row["ci_halfwidth_peak_force_N"], rel=1e-9)
    assert (work / "results" / "plots" / "convergence.png").is_file()


def test_adaptive_study_second_call_has_nothing_to_do(adaptive_run):
    proc = snakemake(adaptive_run["repo"], adaptive_run["work"], "-n", "--config", adaptive_run["cfg"])
    assert "Nothing to be done" in proc.stdout + proc.stderr


def test_without_a_target_the_dag_has_no_precision_jobs(tmp_path):
    repo = copy_workflow(tmp_path / "repo")
    proc = snakemake(repo, tmp_path / "work", "-n")
    out = proc.stdout + proc.stderr
    assert "precision" not in out.replace("pre-flight", "")
    jobs = {ln.split()[0]: int(ln.split()[1]) for ln in out.splitlines()
            if len(ln.split()) == 2 and ln.split()[1].isdigit()}
    n_b = len(study.batches(SMOKE["study"]["realisations"], SMOKE["study"]["batch_size"]))
    n_v = len(SMOKE["study"]["velocities_m_s"])
    assert jobs["simulate"] == n_b * n_v and jobs["sample"] == n_b * n_v and jobs["aggregate"] == 1
