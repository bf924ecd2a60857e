"""The workflow layer's Python: what the rules need that is not a rule.

Imported by ``workflow/rules/common.smk`` (which puts this folder on ``sys.path``) and
by the tests. Everything here knows about Snakemake (wildcards, resources, job paths,
``.snakemake/``); the package :mod:`icelattice` knows nothing of it.

- :func:`resolve_or_exit`: a config resolved by a package function, or the workflow
  stopped with one line naming the key (no traceback);
- :func:`write_config_job`: what the config jobs do (a config as YAML, atomically,
  and a one-line log), refusing a config whose hash is not the one in the file name;
- :func:`sample_job`: what a sample job does (a batch's sheets, in a thread of Snakemake's
  own process: no new Python, no imports, ~1.3 s a job less than the command line);
- :func:`product_job`: what the aggregate, plots, crack-gallery and spectra jobs do (the
  commands' work, in a thread of Snakemake's process: their imports are paid once);
- :func:`recover_stale_locks`, :func:`record_run`, :func:`forget_run`: removing the lock
  files a killed (SIGKILL) Snakemake left behind, the one case Snakemake's own options
  do not cover;
- :class:`TradeoffJobs`: the paths of the trade-off study's jobs and the input, params
  and resources functions of ``workflow/rules/tradeoff.smk``.
"""
from __future__ import annotations

import json
import math
import os
import shlex
import socket
import sys
import threading
from typing import Callable, Mapping

from snakemake.exceptions import WorkflowError

from icelattice import __version__
from icelattice import tradeoff as to
from icelattice.atomic_io import write_text_atomic
from icelattice.config import ConfigError, config_hash, one_line_error, write_config_atomic

# ---------------------------------------------------------------- configs


def resolve_or_exit(resolve: Callable, *args):
    """``resolve(*args)``, or exit with ``icelattice workflow: <one line>`` on a ConfigError."""
    try:
        return resolve(*args)
    except ConfigError as exc:
        sys.exit("icelattice workflow: " + one_line_error(exc))


def write_config_job(config_json: str, path: str, log_path: str, expected_hash: str | None = None,
                     *, current: str | None = None) -> None:
    """A config job: the config (JSON text) as YAML at ``path``, atomically, and a log line.

    With ``expected_hash`` (the hash in the file's name), a config with another hash
    is refused: the file asked for is not the one of the current configuration
    (``current``, named in the message).
    """
    cfg = json.loads(config_json)
    h = config_hash(cfg)
    if expected_hash is not None and expected_hash != h:
        raise WorkflowError(f"{path} is not a config file of the current configuration (that is "
                            f"{current or f'hash {h}'}); request the study targets instead")
    write_config_atomic(cfg, path, what="resolved (defaults filled in); written by the workflow")
    write_text_atomic(f"icelattice {__version__}, config hash {h} -> {path}\n", log_path)


# ---------------------------------------------------------------- sample jobs

def sample_job(config_path: str, velocity_index: int, first: int, count: int, out: str,
               log_path: str, physics_key: str) -> None:
    """Sample the sheets of one (velocity, batch) job into ``out``
    (:func:`icelattice.sampling.sample_batch`, what ``icelattice sample --velocity-index``
    does), logging what it did to ``log_path``; an error is logged and raised (the job fails).

    Run by the sample rule's ``run:`` block: with the profile's ``force-use-threads`` in a
    thread of Snakemake's process, which has the package imported already. A job that only
    samples (~0.7 s of work) then does not pay a Python start and ~1.3 s of imports.
    """
    from icelattice.config import load_config
    from icelattice.sampling import sample_batch

    head = (f"sample {os.path.basename(os.path.normpath(out))}: realisations {first}+{count}, "
            f"physics key {physics_key}\n")
    try:
        sample_batch(load_config(config_path), int(velocity_index), int(first), int(count), out)
    except Exception as exc:
        write_text_atomic(head + f"failed: {type(exc).__name__}: {exc}\n", log_path)
        raise
    write_text_atomic(head + f"{count} sheets -> {out}\n", log_path)


# ---------------------------------------------------------------- study products in-process
# The jobs at the end of a study (aggregate, plots, crack gallery, spectra) are seconds of
# work after ~1.5-2 s of a new Python importing pandas, matplotlib and seaborn, and the
# aggregate -> plots chain runs after the last batch, with nothing beside it. In a thread
# of Snakemake's process (the profile's force-use-threads) those imports are paid once.


_FIGURES = threading.Lock()  # pyplot's figure state is global: one job draws at a time


def product_job(what: str, log_path: str, make: Callable[..., list], config_path: str, *args,
                figures: bool = False, **kwargs) -> None:
    """Run ``make(config, *args, **kwargs)`` as the job ``what``: ``make`` is a function of
    :mod:`icelattice.cli_study` or :mod:`icelattice.cli_spectra` that writes a command's
    outputs and returns the lines the command prints, ``config`` the config file at
    ``config_path``, loaded. Those lines and the job's time go to ``log_path``; an error is
    logged and raised (the job fails). ``figures``: the job draws with matplotlib (Agg):
    ``make`` gets ``drawing=``, the figure lock, to hold while it draws.
    """
    import contextlib
    import time

    from icelattice.config import load_config

    waited = 0.0

    @contextlib.contextmanager
    def drawing():
        nonlocal waited
        t = time.perf_counter()
        with _FIGURES:
            waited += time.perf_counter() - t
            yield

    t0 = time.perf_counter()
    try:
        cfg = load_config(config_path)
        lines = make(cfg, *args, **({"drawing": drawing()} if figures else {}), **kwargs)
    except Exception as exc:
        write_text_atomic(f"{what}: failed: {type(exc).__name__}: {exc}\n", log_path)
        raise
    took = f"{what}: {time.perf_counter() - t0:.2f} s in Snakemake's process"
    lines = list(lines) + [took + (f", {waited:.2f} s of it waiting for another job's drawing"
                                   if waited >= 0.005 else "")]
    write_text_atomic("".join(f"{line}\n" for line in lines), log_path)


# ---------------------------------------------------------------- a killed Snakemake's locks
# Snakemake removes its locks when it ends, an interrupted (SIGINT/SIGTERM) run too, and
# the profile's `rerun-incomplete: true` reruns the jobs such a run left unfinished.
# A Snakemake killed with SIGKILL (or a power loss) cannot remove its locks, and the same
# command then stops with "Directory cannot be locked" until `snakemake --unlock`.
# So the main process records itself in .snakemake/icelattice_run.json when it starts
# running jobs (onstart) and removes the record when every job succeeded (onsuccess);
# a record of a process that no longer exists on this host is a killed run, whose lock
# files are removed. A live process, another host, or no record: nothing is touched.

RUN_RECORD = os.path.join(".snakemake", "icelattice_run.json")
LOCKS = os.path.join(".snakemake", "locks")


def _process_start(pid: int) -> str | None:
    """Start time of a process (Linux /proc), to tell a reused pid from the recorded one."""
    try:
        with open(os.path.join(os.sep, "proc", str(int(pid)), "stat")) as fh:
            return fh.read().rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError, ValueError):
        return None


def _process_alive(pid: int, start: str | None) -> bool:
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return False
    except (PermissionError, ValueError, OverflowError):
        return True
    now = _process_start(pid)
    return start is None or now is None or now == start


def recover_stale_locks() -> int:
    """Remove the lock files of a recorded run whose process is gone; returns how many."""
    try:
        with open(RUN_RECORD) as fh:
            rec = json.load(fh)
        pid, start, host = int(rec["pid"]), rec.get("start"), rec.get("host")
    except (OSError, ValueError, KeyError, TypeError):
        return 0
    if host != socket.gethostname() or _process_alive(pid, start):
        return 0
    n = 0
    if os.path.isdir(LOCKS):
        for name in os.listdir(LOCKS):
            if name.endswith(".lock"):
                os.remove(os.path.join(LOCKS, name))
                n += 1
    os.remove(RUN_RECORD)
    if n:
        print(f"icelattice workflow: the previous run (pid {pid}) did not finish; removed its {n} "
              f"lock file(s); its unfinished jobs run again (rerun-incomplete), finished "
              f"realisations are kept", file=sys.stderr)
    return n


def record_run() -> None:
    """Record this (main) Snakemake process in :data:`RUN_RECORD` (onstart)."""
    pid = os.getpid()
    rec = {"pid": pid, "start": _process_start(pid), "host": socket.gethostname()}
    write_text_atomic(json.dumps(rec), RUN_RECORD)


def forget_run() -> None:
    """Remove :data:`RUN_RECORD` if this process wrote it (onsuccess)."""
    try:
        with open(RUN_RECORD) as fh:
            mine = int(json.load(fh)["pid"]) == os.getpid()
    except (OSError, ValueError, KeyError, TypeError):
        return
    if mine:
        os.remove(RUN_RECORD)


def cancel_idle_timers() -> int:
    """Cancel the process's pending ``threading.Timer`` threads (onsuccess); returns how many.

    While jobs run, Snakemake's scheduler starts a 1 s ``threading.Timer`` to look again
    (its ``--max-jobs-per-timespan`` limiter); a timer is not a daemon thread, so Python
    waits for the last one at exit: up to 1 s after the study is done (measured 1.0 s
    after the in-process plots job). After a successful run there is nothing for it to wake.
    """
    timers = [t for t in threading.enumerate() if isinstance(t, threading.Timer) and t.is_alive()]
    for t in timers:
        t.cancel()
    return len(timers)


# ---------------------------------------------------------------- the trade-off study's jobs


class TradeoffJobs:
    """What ``workflow/rules/tradeoff.smk`` needs of a trade-off config: the paths of its
    jobs, and the input/params/resources functions of its rules (methods taking
    Snakemake's wildcards; a wildcard outside the plan raises ``WorkflowError``)."""

    def __init__(self, cfg: Mapping, results: str = "results"):
        self.cfg = cfg
        self.section = cfg["tradeoff"]
        self.plan = to.plan(cfg)
        self.settings = {p.id: p.setting for p in self.plan}
        self.sheets = list(range(self.section["sheets"]))
        self.spacings = to.spacings(cfg)
        self.base = to.base_config(cfg)
        self.config_json = json.dumps(dict(cfg), sort_keys=True)
        self.base_json = json.dumps(self.base, sort_keys=True)
        self.base_hash = config_hash(self.base)
        self.results = results
        self.dir = f"{results}/tradeoff"
        self.config_file = f"{self.dir}/config.yaml"
        self.base_file = f"{self.dir}/base_{self.base_hash}.yaml"
        self.recommendation = f"{results}/{to.RECOMMENDATION_TABLE}"

    @classmethod
    def from_config(cls, config: Mapping, tradeoff_file, results: str = "results") -> "TradeoffJobs":
        """From Snakemake's (raw) config and config/tradeoff.yaml; ConfigError on bad input."""
        return cls(to.resolve_tradeoff_config(config, tradeoff_file), results)

    # -- wildcards
    def setting(self, wildcards) -> to.Setting:
        s = self.settings.get(wildcards.setting)
        if s is None or int(wildcards.k) not in self.sheets:
            raise WorkflowError(f"trade-off run {wildcards.setting}/s{wildcards.k} is not in the plan "
                                f"of this config ({len(self.settings)} settings, {len(self.sheets)} "
                                f"sheets; see `icelattice tradeoff-plan`)")
        return s

    def spacing_m(self, wildcards) -> float:
        for h in self.spacings:
            if to.spacing_id(h) == wildcards.spacing:
                return h
        raise WorkflowError(f"spacing {wildcards.spacing} is not one of the trade-off grids' spacings")

    def sheet_seed(self, wildcards) -> int:
        return to.sheet_seed(self.cfg, int(wildcards.k))

    def sheet_of(self, wildcards) -> str:
        h = self.setting(wildcards).spacing_m
        return f"{self.dir}/sheets/{to.spacing_id(h)}/s{wildcards.k}.parquet"

    def set_args(self, wildcards) -> str:
        sets = to.run_overrides(self.cfg, self.setting(wildcards))
        return " ".join(f"--set {shlex.quote(s)}" for s in sets)

    # -- resources
    def runtime_min(self, wildcards) -> int:
        """Minutes: start-up plus 1.5 x ``estimate_seconds`` (itself an upper estimate)."""
        return int(5 + math.ceil(1.5 * to.estimate_seconds(self.cfg, self.setting(wildcards)) / 60))

    def mem_mb(self, wildcards) -> int:
        """Interpreter and libraries (~300 MB measured) plus ~30 kB a node, with a margin."""
        return int(1000 + 0.03 * to.estimate_nodes(self.base, self.setting(wildcards).spacing_m))

    # -- paths
    def run_dir(self, setting_id: str, k: int) -> str:
        return f"{self.dir}/runs/{setting_id}/s{k}"

    def all_run_dirs(self, wildcards=None) -> list[str]:
        return [self.run_dir(p.id, k) for p in self.plan for k in self.sheets]

    def reference_run_dirs(self, wildcards=None) -> list[str]:
        """Sheet 0's reference run at every spacing (force histories of the spacing plot)."""
        return [self.run_dir(p.id, 0) for p in self.plan if p.is_reference]

    def tables(self) -> dict[str, str]:
        return {"table": f"{self.results}/{to.TRADEOFF_TABLE}",
                "spacing": f"{self.results}/{to.SPACING_TABLE}"}

    def plots(self) -> dict[str, str]:
        return {k: f"{self.results}/plots/{v}" for k, v in to.PLOT_FILES.items()}

    def targets(self) -> list[str]:
        return list(self.tables().values()) + list(self.plots().values()) + [self.recommendation]
