"""The Snakemake workflow end to end on config/smoke.yaml, in a temporary copy of the workflow.

Runs `snakemake -j2` once (module fixture), then checks every output, that a second
call has nothing to do, that `snakemake --lint` is clean, that a bad config fails in
one line before any job, and (slow) that the cluster-generic executor gives the same
numbers as the local run.
"""
from __future__ import annotations

import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from _workflow import run_snakemake
from _workflow import workflow_env as _env

from icelattice import study
from icelattice.config import config_hash, defaults, load_config
from icelattice.parquet_io import read_parquet_checked, read_parquet_metadata

REPO = Path(__file__).resolve().parents[1]
SMOKE = load_config(REPO / "config" / "smoke.yaml")
N_V = len(SMOKE["study"]["velocities_m_s"])
N_B = len(study.batches(SMOKE["study"]["realisations"], SMOKE["study"]["batch_size"]))


def _solver_cli_ready() -> bool:
    exe = shutil.which("icelattice", path=_env()["PATH"])
    if exe is None:
        return False
    out = subprocess.run([exe, "--help"], capture_output=True, text=True, env=_env())
    return out.returncode == 0 and "run-batch" in out.stdout and "aggregate" in out.stdout




def snakemake(repo: Path, workdir: Path, *args: str, check: bool = True) -> subprocess.CompletedProcess:
    return run_snakemake(repo, workdir, "--configfile", str(repo / "config" / "smoke.yaml"), *args,
                         check=check, timeout=600)


@pytest.fixture(scope="module")
def smoke_run(repo, tmp_path_factory):
    assert _solver_cli_ready(), "the `icelattice` CLI (sample, run-batch, aggregate) is not installed"
    work = tmp_path_factory.mktemp("work")
    t0 = time.perf_counter()
    proc = snakemake(repo, work, "-j2")
    return work, proc, time.perf_counter() - t0


# ----------------------------------------------------------------------------- fast checks

def test_paper_config_is_the_schema_defaults():
    assert load_config(REPO / "config" / "config.yaml") == defaults()


def test_dry_run_dag(repo, tmp_path):
    proc = snakemake(repo, tmp_path, "-n")
    table = proc.stdout.split("Job stats:")[1].split("\n\n")[0]
    counts = {}
    for line in table.splitlines():
        parts = line.split()
        if len(parts) == 2 and parts[1].isdigit():
            counts[parts[0]] = int(parts[1])
    assert counts == {"run_config": 1, "study_config": 1, "warm_cache": 1, "sample": N_V * N_B,
                      "simulate": N_V * N_B, "aggregate": 1, "plots": 1, "crack_gallery": 1,
                      "spectra": 1, "all": 1, "total": 8 + 2 * N_V * N_B}


def test_lint_is_clean(repo, tmp_path):
    proc = snakemake(repo, tmp_path, "--lint")
    assert "Lints for" not in proc.stdout + proc.stderr
    assert "in a good condition" in proc.stdout + proc.stderr


def test_bad_config_fails_in_one_line_before_any_job(repo, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("study:\n  realisations: 0\nsheet:\n  perturbation: 0.9\n")
    proc = snakemake(repo, tmp_path, "-j1", "--configfile", str(bad), check=False)
    assert proc.returncode != 0
    err = [ln for ln in (proc.stdout + proc.stderr).splitlines() if "icelattice workflow:" in ln]
    assert len(err) == 1, proc.stderr
    assert "sheet.perturbation" in err[0] and "study.realisations" in err[0]
    assert "Traceback" not in proc.stderr and not (tmp_path / "results").exists()


# ----------------------------------------------------------------------------- end to end

def test_every_output_exists(smoke_run):
    work, proc, seconds = smoke_run
    print(f"smoke workflow: {seconds:.1f} s")
    res = work / "results"
    for name in list(study.STUDY_TABLES.values()) + ["config.yaml"]:
        assert (res / name).is_file(), name
    for name in study.PLOT_FILES.values():
        assert (res / "plots" / name).read_bytes()[:4] == b"\x89PNG", name
    assert (res / "plots" / "force_spectra.png").read_bytes()[:4] == b"\x89PNG"
    spectra = read_parquet_checked(res / "force_spectra.parquet")
    assert sorted(spectra["velocity_m_s"].unique()) == sorted(SMOKE["study"]["velocities_m_s"])
    assert (spectra["psd_median_N2_Hz"] >= 0).all() and spectra["psd_karna_N2_Hz"].notna().all()
    for vi in range(N_V):
        for b, (first, count) in enumerate(study.batches(SMOKE["study"]["realisations"],
                                                         SMOKE["study"]["batch_size"])):
            bid = study.batch_id(vi, b)
            for r in range(first, first + count):
                assert (res / "sheets" / bid / study.sheet_file_name(r)).is_file()
                for f in ("history.parquet", "summary.parquet", "breaks.parquet", "snapshots.parquet",
                          "run.log"):
                    assert (res / "runs" / bid / study.run_dir_name(r) / f).is_file(), (bid, r, f)
            assert (res / "runs" / bid / "summary.parquet").is_file()
            for rule in ("sample", "simulate"):
                assert (res / "logs" / rule / f"{bid}.log").is_file()
                assert (res / "benchmarks" / rule / f"{bid}.tsv").is_file()
            # after the warm_cache job every simulate job loads its kernels, compiling none
            cache = [ln for ln in (res / "logs" / "simulate" / f"{bid}.log").read_text().splitlines()
                     if ln.startswith("numba cache:")]
            assert len(cache) == 1 and cache[0].split(", ")[1].startswith("0 compiled"), (bid, cache)
    for rule in ("aggregate", "plots", "crack_gallery", "spectra"):
        assert (res / "logs" / f"{rule}.log").is_file()
        assert (res / "benchmarks" / f"{rule}.tsv").is_file()
    assert len(list((res / "config").glob("run_*.yaml"))) == 1


def test_study_tables_content(smoke_run):
    work, _, _ = smoke_run
    res = work / "results"
    summary = read_parquet_checked(res / "summary.parquet", study.SUMMARY_REQUIRED)
    n = SMOKE["study"]["realisations"]
    assert len(summary) == N_V * n
    for vi, v in enumerate(SMOKE["study"]["velocities_m_s"]):
        rows = summary[np.isclose(summary.velocity_m_s, v)]
        assert rows.realisation.tolist() == list(range(n))
        assert rows.seed.tolist() == [study.realisation_seed(SMOKE["study"]["seed"], vi, r) for r in range(n)]
    # every realisation is a row (counted above); the smoke sheets are small and stable at
    # dt = T_crit / 10 and no fault is injected, so each one must have finished "ok"
    assert summary.status.tolist() == ["ok"] * (N_V * n), summary[["realisation", "status", "reason"]]
    assert (summary.reason.fillna("") == "").all()
    assert (summary.peak_force_N > 0).all() and (summary.n_steps > 0).all()
    st = read_parquet_checked(res / "statistics.parquet", ["velocity_m_s", "n_total", "n_ok", "n_failed"])
    assert st.n_total.tolist() == [n] * N_V and (st.n_ok + st.n_failed == st.n_total).all()
    assert st.n_ok.tolist() == [n] * N_V and st.n_failed.tolist() == [0] * N_V
    meta = read_parquet_metadata(res / "summary.parquet")
    resolved = load_config(res / "config.yaml")
    assert meta["config_hash"] == config_hash(resolved) == config_hash(SMOKE)
    assert "icelattice_version" in meta


def test_run_summaries_use_the_configured_welch_segment(smoke_run):
    """force_frequency_Hz is the dominant frequency over Welch segments of study.psd_segment_s
    (docs/data-contract.md). The run config the jobs read once dropped that key, so every run
    used the schema default (2 s, here 5.1 Hz against 20.0 Hz at the smoke config's 0.05 s;
    config/vibration.yaml's 4 s likewise): the audit of issue 9."""
    from icelattice.spectra import dominant_frequency

    work, _, _ = smoke_run
    res = work / "results"
    summary = read_parquet_checked(res / "summary.parquet", study.SUMMARY_REQUIRED)
    seg = SMOKE["study"]["psd_segment_s"]
    assert seg != defaults()["study"]["psd_segment_s"]
    for r in summary.itertuples():
        h = read_parquet_checked(res / r.run_dir / "history.parquet", ["time_s", "force_normal_N"])
        f = h["force_normal_N"].to_numpy()
        assert r.force_frequency_Hz == dominant_frequency(h["time_s"].to_numpy(), f, f, seg), r.run_dir


def test_second_call_has_nothing_to_do(repo, smoke_run):
    work, _, _ = smoke_run
    proc = snakemake(repo, work, "-n")
    assert "Nothing to be done" in proc.stdout + proc.stderr, proc.stdout
    proc = snakemake(repo, work, "-j2")
    assert "Nothing to be done" in proc.stdout + proc.stderr


@pytest.mark.slow
def test_cluster_generic_executor_gives_the_same_numbers(repo, smoke_run, tmp_path):
    work_local, _, _ = smoke_run
    submit = tmp_path / "submit.sh"  # a stand-in for sbatch: run the job script in the background
    submit.write_text('#!/bin/bash\nnohup bash "$1" > "$1.out" 2>&1 < /dev/null &\necho $!\n')
    submit.chmod(0o755)
    work = tmp_path / "work"
    work.mkdir()
    # the study tables only: the numbers; the plots come from them as in the local run
    snakemake(repo, work, "-j2", "--executor", "cluster-generic",
              "--cluster-generic-submit-cmd", str(submit), "--latency-wait", "10",
              "--seconds-between-status-checks", "1", *study_tables_targets())
    cols = ["velocity_m_s", "realisation", "seed", "status", "peak_force_N", "time_of_peak_s", "n_broken"]
    a = read_parquet_checked(work_local / "results" / "summary.parquet", cols)[cols]
    b = read_parquet_checked(work / "results" / "summary.parquet", cols)[cols]
    assert a.equals(b)  # same config, other scheduling: same numbers
    pd.testing.assert_frame_equal(read_parquet_checked(work_local / "results" / "statistics.parquet"),
                                  read_parquet_checked(work / "results" / "statistics.parquet"))


def study_tables_targets() -> list[str]:
    """The study tables as Snakemake targets (paths relative to the working folder)."""
    return [f"results/{name}" for name in study.STUDY_TABLES.values()]
