"""Shared by the workflow tests: a private copy of the workflow, the environment its jobs
need, and one way to call Snakemake on it."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def copy_workflow(dst: Path) -> Path:
    """Copy Snakefile, workflow/, config/ and profiles/ into ``dst`` (created if needed);
    returns ``dst``."""
    dst.mkdir(parents=True, exist_ok=True)
    shutil.copy2(REPO / "Snakefile", dst / "Snakefile")
    for d in ("workflow", "config", "profiles"):
        shutil.copytree(REPO / d, dst / d, ignore=shutil.ignore_patterns("__pycache__", ".snakemake"))
    return dst


def workflow_env(*, always_prepend: bool = False, drop=(), **extra) -> dict:
    """The environment for Snakemake and its jobs: this Python's folder on PATH (where the
    ``icelattice`` console script is) when ``icelattice`` is not found there already, or
    always with ``always_prepend``; MPLBACKEND=Agg unless set; ``drop`` removed; ``extra`` set."""
    env = dict(os.environ)
    if always_prepend or shutil.which("icelattice", path=env.get("PATH")) is None:
        env["PATH"] = os.path.dirname(sys.executable) + os.pathsep + env.get("PATH", "")
    env.setdefault("MPLBACKEND", "Agg")
    for key in drop:
        env.pop(key, None)
    env.update(extra)
    return env


def run_snakemake(repo: Path, workdir: Path, *args: str, check: bool = True, timeout: float = 900,
                  log_glob: str = "results/logs/**/*.log") -> subprocess.CompletedProcess:
    """``python -m snakemake --snakefile REPO/Snakefile --directory WORKDIR ARGS``; with
    ``check``, a failure raises an AssertionError carrying its output and the job logs."""
    cmd = [sys.executable, "-m", "snakemake", "--snakefile", str(repo / "Snakefile"),
           "--directory", str(workdir), *args]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=workflow_env(), timeout=timeout)
    if check and proc.returncode != 0:
        logs = "\n".join(f"== {p}\n{p.read_text()}" for p in sorted(workdir.glob(log_glob)))
        raise AssertionError(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stdout}\n"
                             f"{proc.stderr}\n{logs}")
    return proc


def job_counts(stdout: str) -> dict:
    """The 'Job stats' table of a Snakemake dry run: rule -> count (and 'total')."""
    table = stdout.split("Job stats:")[1].split("\n\n")[0]
    out = {}
    for line in table.splitlines():
        parts = line.split()
        if len(parts) == 2 and parts[1].isdigit():
            out[parts[0]] = int(parts[1])
    return out


def run_target(repo: Path, workdir: Path, target: str, configfile: str):
    """``snakemake -j2 TARGET --configfile REPO/config/CONFIGFILE`` in ``workdir``:
    ``(workdir, process, seconds)``."""
    import time

    t0 = time.perf_counter()
    proc = run_snakemake(repo, workdir, "-j2", target, "--configfile", str(repo / "config" / configfile))
    return workdir, proc, time.perf_counter() - t0
