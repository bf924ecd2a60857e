"""Pre-flight (icelattice.preflight): runs that cannot fit are refused before anything big exists.

- the counts and steps the estimate uses are the ones the solver gets (exact);
- ``icelattice run --velocity 1e-9`` (2.6e12 steps) and a 10 km x 10 km sheet (1.2e8
  nodes) are refused with exit status 2, one line naming the keys, no traceback,
  nothing written, in well under a second of CPU and without allocating
  (tracemalloc peak of the refusal);
- ``--dry-run`` prints the estimate and writes nothing; run.log carries the estimate;
- the memory estimate is within a factor 1.5 of the measured peak resident memory of a
  run (two runs: one dominated by the history, one by the sheet's node arrays).
"""
from __future__ import annotations

import json
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import pytest

from icelattice.cli import main
from icelattice.config import ConfigError, resolve_config
from icelattice.geometry import triangular_lattice
from icelattice.preflight import (N_HISTORY_COLUMNS, PreflightError, check, estimate_run,
                                  lattice_counts, preflight, study_estimate)

TINY = ["sheet.length_m=6", "sheet.width_m=4", "loading.end_time_s=0.02"]


@pytest.mark.parametrize("L,W,h,orient", [(70, 40, 1.0, "y"), (70, 40, 1.0, "x"), (6, 4, 1.0, "y"),
                                          (13.3, 7.1, 0.7, "x"), (1.0, 1.0, 1.0, "y"), (50, 2, 0.5, "y")])
def test_lattice_counts_are_those_of_the_built_lattice(L, W, h, orient):
    lat = triangular_lattice(L, W, h, orient)
    assert lattice_counts(L, W, h, orient) == (lat.n_nodes, lat.n_elements)


def test_history_width_and_steps_are_the_solver_s(tmp_path):
    from icelattice.run import run_realisation
    from icelattice.sampling import sample_sheet
    from icelattice.simulate import HISTORY_COLUMNS

    assert N_HISTORY_COLUMNS == len(HISTORY_COLUMNS)
    cfg = resolve_config({}, TINY + ["solver.record_every=3"])
    sheet = sample_sheet(cfg, 1)
    est = estimate_run(cfg, 0.5, sheet)
    assert (est.n_nodes, est.n_elements) == (sheet.n_nodes, sheet.n_elements)
    assert estimate_run(cfg, 0.5).n_nodes == sheet.n_nodes  # the config alone gives the same count
    row = run_realisation(cfg, sheet, 0.5, tmp_path / "r")
    assert row["n_steps"] == est.n_steps
    import pandas as pd

    hist = pd.read_parquet(tmp_path / "r" / "history.parquet")
    assert len(hist) <= est.n_records  # rows allocated: n_steps // record_every + 2
    log = (tmp_path / "r" / "run.log").read_text()
    assert "pre-flight (sheet):" in log and f"{est.n_steps:,} steps" in log


def _refusal(argv, capsys, tmp_path):
    out = tmp_path / "out"
    tracemalloc.start()
    t0 = time.process_time()
    rc = main(argv + ["--out", str(out)])
    cpu = time.process_time() - t0
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    cap = capsys.readouterr()
    return rc, cap, cpu, peak, out


@pytest.mark.parametrize("argv,fragments", [
    (["run", "--velocity", "1e-9"], ["2,606,430,175,714 time steps", "solver.max_steps = 100,000,000",
                                     "loading.displacement_m / velocity", "solver.dt_factor"]),
    (["run", "--set", "sheet.length_m=10000", "--set", "sheet.width_m=10000"],
     ["115,485,774 nodes", "of memory", "sheet.length_m x sheet.width_m / sheet.spacing_m^2",
      "solver.n_snapshots", "available"]),
])
def test_impossible_runs_are_refused_at_once(argv, fragments, capsys, tmp_path):
    rc, cap, cpu, peak, out = _refusal(argv, capsys, tmp_path)
    assert rc == 2
    assert cap.out == ""
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in cap.err and "run refused" in lines[0]
    for f in fragments:
        assert f in lines[0]
    assert not out.exists()  # nothing written, no sheet built
    # Behaviour, not speed: building the 1.2e8-node sheet or a 2.6e12-row history would take
    # minutes and tens of GiB; the refusal allocates under 5 MiB (config and schema objects)
    # and needs well under a second of CPU even on a loaded machine.
    assert peak < 5 * 2**20
    assert cpu < 1.0


def test_refused_run_prints_only_its_reason(capsys, tmp_path):
    # explicit at dt = T_crit: refused by the integrator before the first step
    rc = main(["run", "--quiet", "--out", str(tmp_path / "e"), "--set", "solver.integrator=explicit",
               "--set", "solver.dt_factor=1"] + [f"--set={s}" for s in TINY])
    out = capsys.readouterr().out
    assert rc == 1
    assert "nan" not in out and "exceeds the stability limit" in out and "peak force" not in out


def test_dry_run_prints_the_estimate_and_writes_nothing(capsys, tmp_path):
    out = tmp_path / "dry"
    assert main(["run", "--dry-run", "--velocity", "0.1", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "pre-flight (config): v = 0.1 m/s, 3,321 nodes, 9,719 elements" in text
    assert "26,065 steps" in text and "CPU time" in text and "memory" in text
    assert not out.exists()
    # a dry run of a run that would be refused: the estimate, then the reason, exit 2
    assert main(["run", "--dry-run", "--velocity", "1e-9", "--out", str(out)]) == 2
    cap = capsys.readouterr()
    assert "pre-flight (config)" in cap.out and "run refused" in cap.err and not out.exists()


def test_max_steps_and_memory_checks(tmp_path):
    from icelattice.run import run_realisation
    from icelattice.sampling import sample_sheet

    cfg = resolve_config({}, TINY + ["solver.max_steps=20"])
    sheet = sample_sheet(cfg, 1)  # 0.02 s at dt 9.6e-4 s: 21 steps
    with pytest.raises(PreflightError, match=r"21 time steps .* exceed solver.max_steps = 20"):
        run_realisation(cfg, sheet, 0.5, tmp_path / "r")
    assert not (tmp_path / "r").exists()
    ok = resolve_config({}, TINY)
    est = estimate_run(ok, 0.5)
    check(est, ok, available_bytes=2 * est.memory_bytes)
    with pytest.raises(PreflightError, match="of memory"):
        check(est, ok, available_bytes=est.memory_bytes)  # more than 80 % of it
    assert preflight(ok, 0.5, available_bytes=10 * est.memory_bytes).n_steps == 21
    long = resolve_config({}, ["sheet.length_m=6", "sheet.width_m=4", "loading.end_time_s=9e4",
                               "solver.record_every=1"])  # 9.4e7 steps, a history row each
    with pytest.raises(PreflightError, match=r"history's 93,831,.* rows: .*solver.record_every"):
        check(estimate_run(long, 0.5), long, available_bytes=2**30)


def test_study_estimate_sums_the_runs():
    cfg = resolve_config({}, ["study.velocities_m_s=[0.1, 0.5]", "study.realisations=4"])
    est = study_estimate(cfg)
    one = sum(estimate_run(cfg, v).cpu_time_s for v in (0.1, 0.5))
    assert est["cpu_s"] == pytest.approx(4 * one) and est["cpu_max_s"] == est["cpu_s"]
    ada = resolve_config({}, ["study.velocities_m_s=[0.1, 0.5]", "study.realisations=4",
                              "study.target_ci_halfwidth_N=1e4", "study.max_realisations=10"])
    assert study_estimate(ada)["cpu_max_s"] == pytest.approx(10 * one)
    with pytest.raises(PreflightError):
        study_estimate(resolve_config({}, ["study.velocities_m_s=[0.1, 1e-9]"]))


def test_precision_keys_are_checked():
    with pytest.raises(ConfigError, match="'study.max_realisations' is required"):
        resolve_config({}, ["study.target_ci_halfwidth_N=1e4"])
    with pytest.raises(ConfigError, match=r"'study.max_realisations' = 5 is invalid: allowed an integer >= "
                                          r"study.realisations = 30"):
        resolve_config({}, ["study.target_ci_halfwidth_N=1e4", "study.max_realisations=5"])


_MEASURE = r'''
import json, re, sys, tempfile
def status():
    t = open("/proc/self/status").read()
    return {k: int(re.search(k + r":\s+(\d+)", t).group(1)) * 1024 for k in ("VmRSS", "VmHWM")}
from icelattice.config import resolve_config
from icelattice.preflight import estimate_run
from icelattice.run import run_realisation
from icelattice.sampling import sample_sheet
warm = resolve_config({}, ["sheet.length_m=6", "sheet.width_m=4", "loading.end_time_s=0.02"])
run_realisation(warm, sample_sheet(warm, 1), 0.5, tempfile.mkdtemp())  # kernels loaded, first-use buffers
cfg = resolve_config({}, sys.argv[1:])
sheet = sample_sheet(cfg, 1)
est = estimate_run(cfg, 0.5, sheet)
open("/proc/self/clear_refs", "w").write("5")  # reset the peak (VmHWM) to the current RSS
before = status()["VmRSS"]
run_realisation(cfg, sheet, 0.5, tempfile.mkdtemp())
print(json.dumps({"measured": status()["VmHWM"] - before, "estimated": est.data_bytes}))
'''


@pytest.mark.skipif(not Path("/proc/self/clear_refs").exists(), reason="needs Linux /proc peak-RSS reset")
@pytest.mark.parametrize("overrides", [
    # history-dominated: 36 nodes, 15,640 steps, a history row per step (~7 MB estimated);
    # the wall 2 m off, so that the 7.5 m push stays short of it (test_push_reach.py)
    ["sheet.length_m=6", "sheet.width_m=4", "solver.record_every=1", "loading.end_time_s=15",
     "loading.gap_m=2"],
    # node-dominated: 300 m x 200 m, 69k nodes, 6 steps (~145 MB estimated)
    ["sheet.length_m=300", "sheet.width_m=200", "loading.end_time_s=0.005"],
])
def test_memory_estimate_is_within_a_factor_1_5_of_the_measured_peak(overrides):
    # Peak resident memory of the run alone (VmHWM reset before it, minus VmRSS then) in a
    # fresh process, against the estimate without the process baseline. Measured on the
    # development machine: 0.81 (history) and 1.24 (nodes); 1.5 leaves room for the
    # allocator's page granularity and for arrays the solver adds, without letting a
    # missing component (the history, the snapshots: each 40-100 % of its case) pass.
    res = subprocess.run([sys.executable, "-c", _MEASURE] + overrides, capture_output=True, text=True,
                         check=True, timeout=600)
    m = json.loads(res.stdout.strip().splitlines()[-1])
    ratio = m["estimated"] / m["measured"]
    assert 1 / 1.5 <= ratio <= 1.5, m


def test_run_batch_is_refused_before_reading_its_sheets(capsys, tmp_path):
    rc = main(["run-batch", "--set", "study.velocities_m_s=[1e-9]", "--velocity-index", "0",
               "--sheets", str(tmp_path / "no-such-folder"), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == 2 and "solver.max_steps" in err and "no-such-folder" not in err
    assert not (tmp_path / "out").exists()


def test_dry_run_of_a_sheet_file_uses_its_counts(capsys, tmp_path):
    from icelattice.sampling import sample_sheet
    from icelattice.sheet_io import write_sheet

    cfg = resolve_config({}, TINY)
    write_sheet(sample_sheet(cfg, 2), tmp_path / "s.parquet", {"seed": 2})
    args = ["run", "--dry-run", "--sheet", str(tmp_path / "s.parquet"), "--out", str(tmp_path / "o")]
    assert main(args + [f"--set={s}" for s in TINY]) == 0
    assert "pre-flight (sheet): v = 0.1 m/s, 36 nodes" in capsys.readouterr().out
    assert not (tmp_path / "o").exists()
