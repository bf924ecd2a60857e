"""A study survives diverging and failing realisations, writes atomically, records provenance.

- the fault-injection testing hook (``ICELATTICE_FAULT_INJECTION``) makes a realisation
  really diverge (negative damping: the solver's energy check stops it) or fail;
- ``run-batch`` records such rows with status and reason and goes on; a resumed batch
  reuses finished realisations (same config, seed, version, code) and recomputes the
  rest to the same numbers; a sheet that does not match the config is a failed row;
- statistics count only ok realisations and say how many failed;
- atomic writes: an interrupted write leaves the old file, a killed sample job no
  half-filled folder;
- every output carries the package version, config hash and seed;
- end to end: the smoke workflow with one realisation forced to diverge completes, with
  that row marked ``diverged`` and the statistics counting it as failed.
"""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from _workflow import copy_workflow, workflow_env
from PIL import Image

from icelattice import __version__, study
from icelattice.cli import main
from icelattice.config import config_hash, load_config, write_config_atomic
from icelattice.parquet_io import read_parquet_checked, read_parquet_metadata, write_parquet_atomic
from icelattice.run import FAULT_INJECTION_ENV, injected_fault, run_realisation
from icelattice.sampling import sample_sheet

REPO = Path(__file__).resolve().parents[1]
SMOKE = REPO / "config" / "smoke.yaml"
ONE_V = ["--set", "study.velocities_m_s=[0.2]"]  # one velocity, the smoke study's three realisations
TIMING = {"runtime_s", "time_per_step_s", "setup_s"}  # the only columns that differ between runs


def _same_numbers(a, b):
    cols = [c for c in a.columns if c not in TIMING]
    assert list(a.columns) == list(b.columns)
    assert a[cols].equals(b[cols]), (a[cols], b[cols])


# --------------------------------------------------------------------------- the hook

def test_fault_injection_hook_parsing(monkeypatch):
    monkeypatch.delenv(FAULT_INJECTION_ENV, raising=False)
    assert injected_fault(0, 1) is None
    monkeypatch.setenv(FAULT_INJECTION_ENV, "diverge:0:1, fail:*:3")
    assert injected_fault(0, 1) == "diverge" and injected_fault(0, 2) is None
    assert injected_fault(4, 3) == "fail"
    monkeypatch.setenv(FAULT_INJECTION_ENV, "explode:0:1")
    with pytest.raises(ValueError, match="ICELATTICE_FAULT_INJECTION.*'explode:0:1' is invalid"):
        injected_fault(0, 1)


def test_forced_divergence_is_detected_by_the_solver(tmp_path):
    cfg = load_config(SMOKE)
    sheet = sample_sheet(cfg, 5)
    row = run_realisation(cfg, sheet, 0.2, tmp_path, realisation=1, seed=5, fault="diverge")
    assert row["status"] == "diverged"
    assert "diverged at step" in row["reason"] and "mechanical energy" in row["reason"]
    assert FAULT_INJECTION_ENV in row["reason"]
    summary = read_parquet_checked(tmp_path / "summary.parquet", study.SUMMARY_REQUIRED)
    assert summary.status.tolist() == ["diverged"] and summary.reason[0] == row["reason"]
    assert read_parquet_metadata(tmp_path / "summary.parquet")["fault_injection"] == "diverge"
    hist = read_parquet_checked(tmp_path / "history.parquet", study.HISTORY_REQUIRED)
    assert len(hist) >= 1 and hist.time_s.max() < 0.2  # written up to the divergence, not beyond
    assert "DIVERGED" in (tmp_path / "run.log").read_text()


# --------------------------------------------------------------------------- run-batch

@pytest.fixture(scope="module")
def sheets(tmp_path_factory):
    d = tmp_path_factory.mktemp("sheets") / "v0_b0"
    assert main(["sample", "--config", str(SMOKE), *ONE_V, "--velocity-index", "0",
                 "--first", "0", "--count", "3", "--out", str(d)]) == 0
    return d


def _run_batch(sheets_dir, out, *extra):
    return main(["run-batch", "--config", str(SMOKE), *ONE_V, "--velocity-index", "0",
                 "--sheets", str(sheets_dir), "--out", str(out), *extra])


def test_failures_are_rows_and_the_batch_goes_on(sheets, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv(FAULT_INJECTION_ENV, "diverge:0:1,fail:0:2")
    out = tmp_path / "runs" / "v0_b0"
    assert _run_batch(sheets, out) == 0
    batch = read_parquet_checked(out / "summary.parquet", study.SUMMARY_REQUIRED)
    assert batch.realisation.tolist() == [0, 1, 2]
    assert batch.status.tolist() == ["ok", "diverged", "failed"]
    assert "diverged at step" in batch.reason[1] and "injected failure" in batch.reason[2]
    assert batch.reason[0] == ""

    # the study: statistics over the ok row only, with the failures counted
    assert main(["aggregate", "--config", str(SMOKE), *ONE_V, "--out-dir", str(tmp_path), str(out)]) == 0
    err = capsys.readouterr().err
    assert "2 failed, left out of the statistics" in err and "realisation 1: diverged" in err
    summary = read_parquet_checked(tmp_path / "summary.parquet", ("status", "reason"))
    assert summary.status.tolist() == ["ok", "diverged", "failed"] and summary.reason[1] == batch.reason[1]
    st = read_parquet_checked(tmp_path / "statistics.parquet", ["n_total", "n_ok", "n_failed"])
    assert (st.n_total[0], st.n_ok[0], st.n_failed[0]) == (3, 1, 2)
    assert st.peak_force_mean_N[0] == pytest.approx(batch.peak_force_N[0], rel=1e-12)
    bands = read_parquet_checked(tmp_path / "history_bands.parquet", ["n_runs"])
    assert bands.n_runs.max() == 1  # only the ok run's history


def test_resumed_batch_reuses_finished_work_and_recomputes_the_rest(sheets, tmp_path, monkeypatch, capsys):
    monkeypatch.delenv(FAULT_INJECTION_ENV, raising=False)
    ref, out = tmp_path / "ref", tmp_path / "out"
    assert _run_batch(sheets, ref) == 0
    reference = read_parquet_checked(ref / "summary.parquet")

    # an interrupted batch: r0 finished, r1 killed half-way (its summary missing, temp files left),
    # r2 not started, no batch summary
    shutil.copytree(ref / "r00000", out / "r00000")
    shutil.copytree(ref / "r00001", out / "r00001")
    (out / "r00001" / "summary.parquet").unlink()
    (out / "r00001" / ".history.parquet.abc123.tmp").write_bytes(b"half")
    (out / ".summary.parquet.def456.tmp").write_bytes(b"half")
    capsys.readouterr()
    assert _run_batch(sheets, out) == 0
    log = capsys.readouterr().out
    assert "realisation 0: ok (finished earlier, reused)" in log
    assert "realisation 1: ok, peak" in log and "realisation 2: ok, peak" in log
    _same_numbers(read_parquet_checked(out / "summary.parquet"), reference)
    assert not list(out.rglob("*.tmp"))

    # a damaged finished realisation is not reused: recomputed, to the same numbers
    p = out / "r00000" / "history.parquet"
    p.write_bytes(p.read_bytes()[:100])
    capsys.readouterr()
    assert _run_batch(sheets, out) == 0
    log = capsys.readouterr().out
    assert "realisation 0: ok, peak" in log and "realisation 1: ok (finished earlier, reused)" in log
    _same_numbers(read_parquet_checked(out / "summary.parquet"), reference)

    # --no-reuse, or another config: everything runs again
    capsys.readouterr()
    assert _run_batch(sheets, out, "--no-reuse") == 0
    assert "reused" not in capsys.readouterr().out
    _same_numbers(read_parquet_checked(out / "summary.parquet"), reference)


def test_sheet_that_does_not_match_the_config_is_a_failed_row(sheets, tmp_path, monkeypatch):
    monkeypatch.delenv(FAULT_INJECTION_ENV, raising=False)
    bad = tmp_path / "sheets"
    shutil.copytree(sheets, bad)
    shutil.copy2(bad / "r00000.parquet", bad / "r00001.parquet")  # realisation 0's sheet as 1
    (bad / "r00002.parquet").write_bytes(b"PAR1 not really")
    out = tmp_path / "out"
    assert _run_batch(bad, out) == 0
    batch = read_parquet_checked(out / "summary.parquet", study.SUMMARY_REQUIRED)
    assert batch.status.tolist() == ["ok", "failed", "failed"]
    assert "holds realisation 0, its name says 1" in batch.reason[1]
    assert "r00002.parquet" in batch.reason[2] and "truncated or corrupt" in batch.reason[2]


# --------------------------------------------------------------------------- atomic writes

def test_interrupted_write_leaves_the_old_file(tmp_path, monkeypatch):
    import pandas as pd

    path = write_parquet_atomic(pd.DataFrame({"x": [1.0, 2.0]}), tmp_path / "t.parquet", {"seed": 1})
    real = pq.write_table

    def half_then_killed(table, where, **kw):
        real(table, where, **kw)
        where.truncate(10)
        raise KeyboardInterrupt

    monkeypatch.setattr(pq, "write_table", half_then_killed)
    with pytest.raises(KeyboardInterrupt):
        write_parquet_atomic(pd.DataFrame({"x": [3.0]}), path, {"seed": 2})
    assert read_parquet_checked(path)["x"].tolist() == [1.0, 2.0]
    assert read_parquet_metadata(path)["seed"] == 1
    assert [p.name for p in tmp_path.iterdir()] == ["t.parquet"]


def test_sample_folder_appears_complete_or_not_at_all(tmp_path, monkeypatch):
    import icelattice.sampling as sampling

    real, calls = sampling.sample_sheet, []

    def killed_at_the_second(cfg, seed):
        calls.append(seed)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(cfg, seed)

    monkeypatch.setattr(sampling, "sample_sheet", killed_at_the_second)
    out = tmp_path / "sheets" / "v0_b0"
    assert main(["sample", "--config", str(SMOKE), "--velocity-index", "0", "--count", "3",
                 "--out", str(out)]) == 130
    assert not out.exists() and not list((tmp_path / "sheets").iterdir())
    monkeypatch.setattr(sampling, "sample_sheet", real)
    assert main(["sample", "--config", str(SMOKE), "--velocity-index", "0", "--count", "3",
                 "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["r00000.parquet", "r00001.parquet", "r00002.parquet"]


# --------------------------------------------------------------------------- provenance

def test_every_output_records_version_config_hash_and_seed(sheets, tmp_path, monkeypatch):
    monkeypatch.delenv(FAULT_INJECTION_ENV, raising=False)
    cfg = load_config(SMOKE, ONE_V[1:])
    h = config_hash(cfg)
    out = tmp_path / "runs" / "v0_b0"
    assert _run_batch(sheets, out) == 0
    assert main(["aggregate", "--config", str(SMOKE), *ONE_V, "--out-dir", str(tmp_path), str(out)]) == 0
    files = list(out.rglob("*.parquet")) + [tmp_path / n for n in study.STUDY_TABLES.values()]
    files += list(sheets.glob("*.parquet"))
    assert len(files) == 4 * 3 + 1 + 3 + 3
    for f in files:
        meta = read_parquet_metadata(f)
        assert meta["icelattice_version"] == __version__, f
        assert meta["config_hash"] == h, f
        assert isinstance(meta["seed"], int), f
    r0 = out / "r00000"
    seed = study.realisation_seed(cfg["study"]["seed"], 0, 0)
    assert read_parquet_metadata(r0 / "history.parquet")["seed"] == seed
    assert f"icelattice {__version__}" in (r0 / "run.log").read_text().splitlines()[0]
    assert f"seed {seed}" in (r0 / "run.log").read_text().splitlines()[0]
    # the run pictures
    shutil.copy2(sheets / "r00000.parquet", r0 / "sheet.parquet")
    assert main(["plot", str(r0)]) == 0
    pngs = sorted(r0.glob("*.png"))
    assert pngs
    for p in pngs:
        with Image.open(p) as im:
            assert im.text["icelattice_version"] == __version__ and im.text["config_hash"] == h
            assert int(im.text["seed"]) == seed
    # the resolved config the workflow writes
    write_config_atomic(cfg, tmp_path / "config.yaml")
    head = (tmp_path / "config.yaml").read_text().splitlines()[1]
    assert head == f"# icelattice {__version__}, config hash {h}, study seed {cfg['study']['seed']}"
    assert load_config(tmp_path / "config.yaml") == cfg


# --------------------------------------------------------------------------- end to end

def _env(**extra):
    return workflow_env(always_prepend=True, **extra)


def test_workflow_with_a_diverging_realisation_completes(tmp_path):
    repo, work = tmp_path / "repo", tmp_path / "work"
    copy_workflow(repo)
    work.mkdir()
    cmd = [sys.executable, "-m", "snakemake", "--snakefile", str(repo / "Snakefile"), "--directory", str(work),
           "--configfile", str(SMOKE), "-j2"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600,
                          env=_env(**{FAULT_INJECTION_ENV: "diverge:0:1"}))
    assert proc.returncode == 0, proc.stderr[-3000:]
    res = work / "results"
    smoke = load_config(SMOKE)
    summary = read_parquet_checked(res / "summary.parquet", study.SUMMARY_REQUIRED + ("reason",))
    n = smoke["study"]["realisations"]
    assert len(summary) == 2 * n
    bad = summary[summary.status != "ok"]
    assert bad[["velocity_m_s", "realisation", "status"]].values.tolist() == [[0.2, 1, "diverged"]]
    assert "diverged at step" in bad.reason.iloc[0] and FAULT_INJECTION_ENV in bad.reason.iloc[0]
    st = read_parquet_checked(res / "statistics.parquet", ["velocity_m_s", "n_total", "n_ok", "n_failed"])
    assert st.n_total.tolist() == [n, n] and st.n_failed.tolist() == [1, 0] and st.n_ok.tolist() == [n - 1, n]
    ok = summary[(summary.status == "ok") & np.isclose(summary.velocity_m_s, 0.2)]
    assert st.peak_force_mean_N[0] == pytest.approx(ok.peak_force_N.mean(), rel=1e-12)
    for name in study.PLOT_FILES.values():
        assert (res / "plots" / name).read_bytes()[:4] == b"\x89PNG"
    assert "realisation 1: diverged" in (res / "logs" / "aggregate.log").read_text()
