"""A killed smoke workflow, resumed with the same command, ends with exactly the numbers of an
uninterrupted run, and nothing half-written is ever under a final name.

The workflow (config/smoke.yaml, `snakemake -j2`, in a temporary copy) is interrupted twice:
SIGINT to Snakemake and its jobs (Ctrl-C) once the first realisation has finished, then,
in the resumed run, SIGKILL of the whole process group once another realisation has
finished (stale locks and incomplete marks are left behind). The third call, the same
command, completes. Its study tables are compared with an uninterrupted pipeline: the
commands the workflow runs (sample, run-batch, aggregate), called in this process on the
same resolved config files.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from _workflow import copy_workflow, workflow_env

from icelattice import study
from icelattice.cli import main
from icelattice.config import load_config
from icelattice.parquet_io import read_parquet_checked
from icelattice.run import code_fingerprint

REPO = Path(__file__).resolve().parents[1]
SMOKE = REPO / "config" / "smoke.yaml"
TIMING = {"runtime_s", "time_per_step_s", "setup_s"}  # wall-clock columns: differ between any two runs


def _env():
    return workflow_env(always_prepend=True, drop=("ICELATTICE_FAULT_INJECTION",))


def _default_sigint():
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _finished(res: Path) -> set[Path]:
    return set(res.glob("runs/*/r*/summary.parquet"))


def _wait_for(pred, proc, timeout=300.0):
    t0 = time.monotonic()
    while not pred():
        if proc.poll() is not None:
            raise AssertionError(f"snakemake ended ({proc.returncode}) before it could be interrupted")
        if time.monotonic() - t0 > timeout:
            raise AssertionError("timed out waiting for the workflow")
        time.sleep(0.02)


def _nothing_half_written(res: Path):
    """Every Parquet file under its final name reads back (temporary files have other names)."""
    for p in res.rglob("*.parquet"):
        if not p.name.startswith("."):
            read_parquet_checked(p)


def _reference(work: Path, ref: Path):
    """The uninterrupted pipeline: the workflow's commands on its resolved config files."""
    run_cfg = next((work / "results" / "config").glob("run_*.yaml"))
    cfg = load_config(work / "results" / "config.yaml")
    batches = study.batches(cfg["study"]["realisations"], cfg["study"]["batch_size"])
    dirs = []
    for vi in range(len(cfg["study"]["velocities_m_s"])):
        for b, (first, count) in enumerate(batches):
            bid = study.batch_id(vi, b)
            sheets, out = ref / "sheets" / bid, ref / "runs" / bid
            assert main(["sample", "--config", str(run_cfg), "--velocity-index", str(vi),
                         "--first", str(first), "--count", str(count), "--out", str(sheets)]) == 0
            assert main(["run-batch", "--config", str(run_cfg), "--velocity-index", str(vi),
                         "--sheets", str(sheets), "--out", str(out), "--no-reuse"]) == 0
            dirs.append(str(out / "summary.parquet"))
    assert main(["aggregate", "--config", str(work / "results" / "config.yaml"), "--out-dir", str(ref), *dirs]) == 0


def test_killed_workflow_resumes_to_the_same_summary(tmp_path):
    fingerprint = code_fingerprint.__wrapped__()
    repo, work = tmp_path / "repo", tmp_path / "work"
    copy_workflow(repo)
    work.mkdir()
    cmd = [sys.executable, "-m", "snakemake", "--snakefile", str(repo / "Snakefile"), "--directory", str(work),
           "--configfile", str(SMOKE), "-j2"]
    res = work / "results"
    timings = {}

    def start(name):
        timings[name] = time.monotonic()
        log = open(tmp_path / f"{name}.log", "w")
        # SIGINT as a terminal's Ctrl-C delivers it, even when this test itself runs where
        # SIGINT is ignored (a background job of a non-interactive shell: Python then
        # leaves it ignored, and the children inherit that)
        return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=_env(),
                                start_new_session=True, preexec_fn=_default_sigint)

    # 1. Ctrl-C once the first realisation is done
    proc = start("sigint")
    _wait_for(lambda: _finished(res), proc)
    os.killpg(proc.pid, signal.SIGINT)
    try:
        proc.wait(timeout=120)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert proc.returncode != 0
    first = _finished(res)
    _nothing_half_written(res)

    # 2. the same command, SIGKILLed with its jobs once one more realisation is done
    proc = start("sigkill")
    _wait_for(lambda: len(_finished(res)) > len(first), proc)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert list((work / ".snakemake" / "locks").glob("*.lock"))  # what a SIGKILL leaves behind
    _nothing_half_written(res)
    assert not (res / "summary.parquet").exists()

    # 3. the same command again: it finishes
    timings["resume"] = time.monotonic()
    done = subprocess.run(cmd, capture_output=True, text=True, env=_env(), timeout=600)
    timings["end"] = time.monotonic()
    assert done.returncode == 0, done.stderr[-4000:]
    assert "icelattice workflow: the previous run (pid" in done.stderr and "did not finish" in done.stderr
    assert not [p for p in res.rglob("*") if p.name.endswith(".tmp") or ".tmp-" in p.name]
    _nothing_half_written(res)
    again = subprocess.run(cmd + ["-n"], capture_output=True, text=True, env=_env(), timeout=300)
    assert "Nothing to be done" in again.stdout + again.stderr

    # finished realisations were kept and reused (unless the package's code changed meanwhile)
    logs = "".join(p.read_text() for p in (res / "logs" / "simulate").glob("*.log"))
    if code_fingerprint.__wrapped__() == fingerprint:
        assert "(finished earlier, reused)" in logs

    # the same numbers as an uninterrupted run
    ref = tmp_path / "ref" / "results"
    _reference(work, ref)
    a = read_parquet_checked(res / "summary.parquet")
    b = read_parquet_checked(ref / "summary.parquet")
    n = load_config(SMOKE)["study"]["realisations"] * 2
    assert len(a) == n and set(a.status) == {"ok"}
    cols = [c for c in a.columns if c not in TIMING]
    assert list(a.columns) == list(b.columns)
    assert a[cols].equals(b[cols])
    for name in ("statistics", "history_bands"):
        assert read_parquet_checked(res / f"{name}.parquet").equals(read_parquet_checked(ref / f"{name}.parquet"))
    print("reused:", logs.count("(finished earlier, reused)"), "phases (s):", {k: round(timings[k2] - timings[k], 1) for k, k2 in
                          (("sigint", "sigkill"), ("sigkill", "resume"), ("resume", "end"))})
