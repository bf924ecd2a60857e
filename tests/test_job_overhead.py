"""Study jobs: every job loads numba's cache instead of compiling, and the slow batches start first.

- After ``icelattice warm-cache`` (the workflow's warm_cache rule), a ``run-batch``
  job on sheets read from their Parquet files, as the study runs them, needs no kernel
  signature the warm-up did not dispatch. Both run in one fresh process and the test
  compares what each dispatched, not numba's cache counts, so a cache the rest of the
  suite filled cannot hide a signature the warm-up misses (an empty cache of its own
  made this test compile every kernel a second time: 91 s of the suite). That the jobs
  of a workflow then load, not compile, is test_workflow_smoke's: every simulate log
  of the smoke study says ``0 compiled``.
- The default study is 2 jobs of 15 realisations per velocity, and each job's
  scheduling priority is twice its simulated time, so the ready jobs start longest
  first; the batch holding realisation 0 has one more, so that of a velocity's equal
  batches it starts first and the crack-pattern gallery (which needs only those
  batches) runs beside the study's last jobs.
- Every job starts an ``icelattice`` command, which builds the whole parser: building it
  loads no solver, no scipy.signal and no scikit-learn (a sample job needs none of them).
"""
from __future__ import annotations

import ast
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from icelattice.config import load_config
from icelattice.scene import end_time

REPO = Path(__file__).resolve().parents[1]
SMOKE = REPO / "config" / "smoke.yaml"


def _cli(*args, env):
    exe = shutil.which("icelattice", path=env["PATH"])
    assert exe is not None, "the icelattice console script is not installed"
    proc = subprocess.run([exe, *args], capture_output=True, text=True, env=env, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc.stdout


#: a fresh process: the warm-up, then a run-batch job; prints the kernel signatures each
#: part had dispatched (loaded or compiled) as one JSON line
_WARM_UP_THEN_JOB = """
import json, sys
from icelattice.cli import main
from icelattice.numba_cache import _dispatchers

def signatures():
    return {f"{d.py_func.__module__}.{d.py_func.__qualname__}": sorted(map(str, d.signatures))
            for d in _dispatchers()}

cfg, sheets, out = sys.argv[1:]
assert main(["warm-cache", "--config", cfg]) == 0
warm_up = signatures()
assert main(["run-batch", "--config", cfg, "--velocity-index", "1", "--sheets", sheets,
             "--out", out]) == 0
print("SIGNATURES " + json.dumps({"warm_up": warm_up, "job": signatures()}))
"""


@pytest.mark.slow
def test_a_job_after_the_warm_up_needs_no_other_kernel_signature(tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg")
    env["PATH"] = os.path.dirname(sys.executable) + os.pathsep + env.get("PATH", "")
    _cli("sample", "--config", str(SMOKE), "--velocity-index", "1", "--first", "0", "--count", "2",
         "--out", str(tmp_path / "sheets"), env=env)
    proc = subprocess.run([sys.executable, "-c", _WARM_UP_THEN_JOB, str(SMOKE), str(tmp_path / "sheets"),
                           str(tmp_path / "runs")], capture_output=True, text=True, env=env, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("SIGNATURES ")]
    assert len(line) == 1, proc.stdout
    got = json.loads(line[0].removeprefix("SIGNATURES "))
    warm_up, job = got["warm_up"], got["job"]
    assert sum(map(len, warm_up.values())) >= 10, warm_up  # the stepping, contact, lips, solver
    added = {k: sorted(set(v) - set(warm_up.get(k, []))) for k, v in job.items()}
    assert not {k: v for k, v in added.items() if v}, added


def test_default_study_jobs_and_their_priorities(tmp_path):
    from _workflow import copy_workflow

    repo = copy_workflow(tmp_path / "wf")
    env = dict(os.environ)
    env["PATH"] = os.path.dirname(sys.executable) + os.pathsep + env.get("PATH", "")
    proc = subprocess.run([sys.executable, "-m", "snakemake", "-n", "-j2", "--snakefile",
                           str(repo / "Snakefile"), "--directory", str(tmp_path / "work")],
                          capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    text = proc.stdout + proc.stderr
    cfg = load_config(REPO / "config" / "config.yaml")
    n_v = len(cfg["study"]["velocities_m_s"])
    n_b = -(-cfg["study"]["realisations"] // cfg["study"]["batch_size"])
    assert cfg["study"]["batch_size"] == 15 and n_b == 2
    assert re.search(rf"^simulate\s+{n_v * n_b}$", text, re.M), text
    assert re.search(r"^warm_cache\s+1$", text, re.M), text
    # each simulate job's priority is twice its simulated time (batch count x end time, s),
    # plus one for batch 0 (realisation 0, the gallery's)
    jobs = re.findall(r"rule simulate:.*?wildcards: vi=(\d+), b=(\d+).*?priority: (\d+)", text, re.S)
    assert len(jobs) == n_v * n_b
    for vi, b, prio in jobs:
        v = cfg["study"]["velocities_m_s"][int(vi)]
        assert int(prio) == 2 * round(15 * end_time(cfg, v)) + (int(b) == 0), (vi, b, prio)
    # the gallery waits only for batch 0 of every velocity, not for the aggregate
    gallery = re.search(r"rule crack_gallery:\s*input: ([^\n]*)", text)
    assert gallery, text
    ins = gallery.group(1).split(", ")
    assert sorted(p for p in ins if p.startswith("results/runs/")) == sorted(
        f"results/runs/v{vi}_b0/summary.parquet" for vi in range(n_v)), ins
    assert not any("summary.parquet" == Path(p).name and "runs" not in p for p in ins), ins
    # the warm-up gates every simulate job: it outranks them all, so it starts first
    warm = re.search(r"rule warm_cache:.*?priority: (\d+)", text, re.S)
    assert warm and int(warm.group(1)) > max(int(p) for _, _, p in jobs), text


def _heavy_modules_loaded(imports: str, heavy: tuple[str, ...]) -> list[str]:
    """The modules starting with one of ``heavy`` that a fresh Python has loaded after
    building the command line's parser and running ``imports`` (Python statements)."""
    code = (f"import sys; from icelattice.cli import build_parser; build_parser(); {imports}; "
            f"print(sorted(m for m in sys.modules if m.startswith({heavy!r})))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    return ast.literal_eval(proc.stdout.strip())


def test_building_the_parser_loads_no_solver():
    # every workflow job builds the whole parser; a subcommand's module that imports the
    # solver (or scipy.signal, scikit-learn) at import time costs every job that start-up
    heavy = ("icelattice.simulate", "icelattice.run", "icelattice.integrators", "scipy.signal",
             "sklearn", "matplotlib", "seaborn", "numba")
    assert _heavy_modules_loaded("pass", heavy) == []


def test_a_sample_job_loads_neither_scipy_stats_nor_the_solver():
    # `icelattice sample` imports these modules and nothing else of the package; scipy.stats
    # (0.3 s, for study.mean_ci95 only) and the solver would cost each of the study's
    # sample jobs that much again
    heavy = ("scipy.stats", "scipy.signal", "numba", "icelattice.simulate",
             "icelattice.integrators")
    assert _heavy_modules_loaded("import icelattice.sampling, icelattice.sheet_io, "
                                 "icelattice.study", heavy) == []


def test_an_aggregate_job_loads_neither_scipy_stats_nor_the_solver():
    # `icelattice aggregate` labels its tables with the code fingerprint
    # (icelattice.provenance, not icelattice.run: that would load the solver, numba and
    # scipy.signal, 0.7 s) and takes the t quantile from scipy.special (scipy.stats: 0.8 s)
    heavy = ("scipy.stats", "scipy.signal", "numba", "icelattice.run", "icelattice.simulate",
             "icelattice.integrators")
    code = ("import numpy as np; from icelattice import study, provenance; "
            "study.mean_ci95(np.arange(5.0)); provenance.code_fingerprint()")
    assert _heavy_modules_loaded(code, heavy) == []


def _workflow_imports() -> str:
    """The package imports of the Snakefile and its rule files, one statement each."""
    root = Path(__file__).resolve().parents[1]
    lines = []
    for f in [root / "Snakefile", *sorted((root / "workflow" / "rules").glob("*.smk"))]:
        lines += [ln.strip() for ln in f.read_text().splitlines()
                  if re.match(r"(from icelattice[\w.]* import |import icelattice)", ln)]
    assert len(lines) >= 5, lines
    return (f"sys.path.insert(0, {str(root / 'workflow')!r}); " + "; ".join(lines))


def test_the_workflow_parses_without_the_solver_or_scipy_signal():
    # Snakemake parses the Snakefile before it starts any job, on one core: the modules
    # the rule files and the workflow's helpers import are that serial start-up
    # (numba: icelattice.scene imports contact.structure's kernels where a scene is built)
    heavy = ("scipy.signal", "scipy.stats", "scipy.spatial", "icelattice.run",
             "icelattice.simulate", "icelattice.integrators", "matplotlib", "seaborn", "sklearn",
             "numba")
    assert _heavy_modules_loaded(_workflow_imports(), heavy) == []


def _icelattice_jobs():
    sys.path.insert(0, str(REPO / "workflow"))
    try:
        import icelattice_jobs
    finally:
        sys.path.remove(str(REPO / "workflow"))
    return icelattice_jobs


def test_a_product_job_logs_the_commands_lines_or_its_error(tmp_path):
    # the aggregate, plots, gallery and spectra rules run their command's work through
    # product_job in Snakemake's process: the config loaded, the lines logged with the time
    jobs = _icelattice_jobs()
    log = tmp_path / "job.log"
    seen = {}

    def make(cfg, where, *, flag):
        seen.update(cfg=cfg, where=where, flag=flag)
        return ["first line", "second line"]

    jobs.product_job("demo", str(log), make, str(SMOKE), "here", flag=3)
    assert seen == {"cfg": load_config(SMOKE), "where": "here", "flag": 3}
    lines = log.read_text().splitlines()
    assert lines[:2] == ["first line", "second line"]
    assert re.fullmatch(r"demo: \d+\.\d\d s in Snakemake's process", lines[2]), lines[2]

    def broken(cfg):
        raise ValueError("nothing to plot")

    with pytest.raises(ValueError, match="nothing to plot"):
        jobs.product_job("demo", str(log), broken, str(SMOKE))
    assert log.read_text() == "demo: failed: ValueError: nothing to plot\n"
    with pytest.raises(Exception):  # a config that does not load fails the job the same way
        jobs.product_job("demo", str(log), make, str(tmp_path / "missing.yaml"), "x", flag=0)
    assert log.read_text().startswith("demo: failed: ")


def test_drawing_product_jobs_take_turns(tmp_path):
    # pyplot's figure state is global: two drawing jobs in threads of one process draw one
    # after the other, and the second says how long it waited
    import threading
    import time

    jobs = _icelattice_jobs()
    inside, overlaps = [], []

    def draw(cfg, *, drawing):
        with drawing:
            inside.append(1)
            overlaps.append(len(inside))
            time.sleep(0.2)
            inside.pop()
        return []

    logs = [tmp_path / f"j{k}.log" for k in range(2)]
    threads = [threading.Thread(target=jobs.product_job, args=(f"j{k}", str(logs[k]), draw,
                                                                str(SMOKE)),
                                kwargs={"figures": True}) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert overlaps == [1, 1]
    waits = [re.search(r"(\d+\.\d\d) s of it waiting", p.read_text()) for p in logs]
    assert sum(w is not None for w in waits) == 1  # the one that came second
    assert float(next(w for w in waits if w).group(1)) >= 0.1


def test_idle_timers_are_cancelled_at_the_end_of_a_run():
    # Snakemake's scheduler leaves a non-daemon 1 s threading.Timer that Python waits for
    # at exit; onsuccess cancels it (and the function it would have called never runs)
    import threading
    import time

    jobs = _icelattice_jobs()
    fired = []
    timer = threading.Timer(30.0, lambda: fired.append(1))
    timer.start()
    t0 = time.perf_counter()
    assert jobs.cancel_idle_timers() >= 1
    timer.join(5.0)
    assert not timer.is_alive() and time.perf_counter() - t0 < 5.0 and fired == []


def test_a_workflow_sample_job_writes_what_icelattice_sample_writes(tmp_path):
    # the sample rule calls icelattice_jobs.sample_job in Snakemake's own process (no new
    # Python); its sheets must be the command line's, file for file, data and metadata
    import pyarrow.parquet as pq

    sys.path.insert(0, str(REPO / "workflow"))
    try:
        import icelattice_jobs
    finally:
        sys.path.remove(str(REPO / "workflow"))
    from icelattice.cli import main

    assert main(["sample", "--config", str(SMOKE), "--velocity-index", "1", "--first", "1",
                 "--count", "2", "--out", str(tmp_path / "cli")]) == 0
    log = tmp_path / "logs" / "v1_b0.log"
    log.parent.mkdir()
    icelattice_jobs.sample_job(str(SMOKE), "1", 1, 2, str(tmp_path / "job" / "v1_b0"), str(log),
                               "key")
    names = sorted(p.name for p in (tmp_path / "cli").iterdir())
    assert names == ["r00001.parquet", "r00002.parquet"]
    assert sorted(p.name for p in (tmp_path / "job" / "v1_b0").iterdir()) == names
    for name in names:
        a = pq.read_table(tmp_path / "cli" / name)
        b = pq.read_table(tmp_path / "job" / "v1_b0" / name)
        assert a.equals(b) and a.schema.metadata == b.schema.metadata, name
    assert log.read_text().splitlines() == ["sample v1_b0: realisations 1+2, physics key key",
                                            f"2 sheets -> {tmp_path / 'job' / 'v1_b0'}"]
    # an error fails the job with the reason in its log, and leaves no folder
    with pytest.raises(ValueError):
        icelattice_jobs.sample_job(str(SMOKE), "1", -1, 2, str(tmp_path / "bad"), str(log), "key")
    assert "failed: ValueError" in log.read_text() and not (tmp_path / "bad").exists()
