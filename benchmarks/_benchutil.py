"""Shared helpers of the benchmarks (import this module *before* numpy).

- pins the numeric libraries to one thread (``OMP/OPENBLAS/MKL/NUMBA`` = 1) so
  that every figure is a single-core figure, also for the numpy/scipy baselines;
- interleaved repetitions and robust statistics (median, quartile spread);
- plain-text tables, machine description, resident-set-size readers.

Nothing here asserts on wall-clock time: the benchmarks print, they do not judge.
"""
from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
             "NUMBA_NUM_THREADS", "VECLIB_MAXIMUM_THREADS"):
    os.environ.setdefault(_var, "1")

import datetime  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from typing import Callable, Sequence  # noqa: E402

NOISE_NOTE = ("machine: 2 cores, shared with other processes (noisy). Every figure is the "
              "median of interleaved repetitions; 'spread' = inter-quartile range / median; "
              "'cpu' columns are this thread's CPU time (leaves out time given to other "
              "processes), 'wall' columns wall-clock time")


def machine_line() -> str:
    """One line: date, CPU, core count, load, Python and library versions."""
    import numba
    import numpy
    import scipy
    cpu = platform.processor() or "?"
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        load = "load %.2f %.2f %.2f" % os.getloadavg()
    except OSError:
        load = "load ?"
    return (f"{datetime.datetime.now().isoformat(timespec='seconds')} | {cpu} | "
            f"{os.cpu_count()} cores | {load} | Python {platform.python_version()} | "
            f"numpy {numpy.__version__} scipy {scipy.__version__} numba {numba.__version__}")


def source_line() -> str:
    """The git commit of the working tree and whether src/ has uncommitted changes."""
    import subprocess
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root,
                              capture_output=True, text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "src"], cwd=root,
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "source: unknown (no git)"
    return f"source: commit {head or '?'}" + (" + uncommitted changes in src/" if dirty else "")


def header(title: str) -> None:
    print("=" * 78)
    print(title)
    print(machine_line())
    print(source_line())
    print(NOISE_NOTE)
    print("=" * 78, flush=True)


def median(xs: Sequence[float]) -> float:
    return float(statistics.median(xs))


def spread(xs: Sequence[float]) -> float:
    """Inter-quartile range over median (0 for fewer than 4 samples' worth of spread)."""
    xs = sorted(xs)
    if len(xs) < 2:
        return 0.0
    q = statistics.quantiles(xs, n=4, method="inclusive")
    m = statistics.median(xs)
    return float((q[2] - q[0]) / m) if m else 0.0


def interleave(tasks: dict[str, Callable[[], object]], repeats: int, *, warmup: int = 1,
               verbose: bool = False) -> dict[str, list]:
    """Run every task ``repeats`` times, round-robin (order rotated each round).

    Each task returns what it measured (a number, or a tuple such as
    ``(wall_s, cpu_s)``); the result maps task name -> list of those values.
    ``warmup`` rounds are run first and discarded (numba cache loads, page
    faults, CPU frequency ramp).
    """
    names = list(tasks)
    out: dict[str, list] = {n: [] for n in names}
    for _ in range(warmup):
        for n in names:
            tasks[n]()
    for r in range(repeats):
        order = names[r % len(names):] + names[: r % len(names)]
        for n in order:
            out[n].append(tasks[n]())
        if verbose:
            print(f"  round {r + 1}/{repeats} done", file=sys.stderr, flush=True)
    return out


def col(values: Sequence, k: int) -> list[float]:
    """Component ``k`` of a list of tuples."""
    return [float(v[k]) for v in values]


class Stopwatch:
    """Wall-clock and this thread's CPU time of a block: ``with Stopwatch() as sw: ...``.

    On a shared machine the CPU time leaves out the time the scheduler gave to
    other processes, so it is the steadier figure (cache and memory-bandwidth
    contention still show in it).
    """

    def __enter__(self):
        self.w0 = time.perf_counter()
        self.c0 = time.thread_time()
        return self

    def __exit__(self, *exc):
        self.wall = time.perf_counter() - self.w0
        self.cpu = time.thread_time() - self.c0
        return False


class _RecordingClock:
    """Stands in for the ``time`` module inside :mod:`icelattice.simulate`: its
    ``perf_counter`` also records this thread's CPU time at every call."""

    def __init__(self):
        self.marks: list[tuple[float, float]] = []

    def perf_counter(self):
        w = time.perf_counter()
        self.marks.append((w, time.thread_time()))
        return w

    def __getattr__(self, name):
        return getattr(time, name)


def run_simulation(scene, **kwargs):
    """``simulate.simulate(scene, **kwargs)`` plus the CPU time of its stepping loop.

    Returns ``(result, cpu_runtime_s)``: ``result.summary["runtime_s"]`` is the
    wall-clock time of the stepping loop (start-up excluded), ``cpu_runtime_s``
    the thread CPU time of the same interval (simulate reads its clock at
    set-up start, loop start and loop end; the progress bar is off).
    """
    from icelattice import simulate as sim
    clock = _RecordingClock()
    saved = sim.time
    sim.time = clock
    try:
        result = sim.simulate(scene, progress=False, **kwargs)
    finally:
        sim.time = saved
    (_, c_loop), (_, c_end) = clock.marks[1], clock.marks[-1]
    return result, c_end - c_loop


def table(rows: list[Sequence], headers: Sequence[str]) -> str:
    """Right-aligned plain-text table (first column left-aligned)."""
    cells = [[str(h) for h in headers]] + [[_fmt(c) for c in r] for r in rows]
    widths = [max(len(r[k]) for r in cells) for k in range(len(headers))]
    lines = []
    for n, r in enumerate(cells):
        parts = [r[0].ljust(widths[0])] + [c.rjust(w) for c, w in zip(r[1:], widths[1:])]
        lines.append("  ".join(parts))
        if n == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _fmt(c) -> str:
    if isinstance(c, float):
        if c != c:
            return "-"
        a = abs(c)
        if a == 0:
            return "0"
        if a >= 1e5 or a < 1e-3:
            return f"{c:.3e}"
        if a >= 100:
            return f"{c:.1f}"
        if a >= 1:
            return f"{c:.3f}"
        return f"{c:.4f}"
    return str(c)


def proc_status_kb(field: str) -> int:
    """A ``/proc/self/status`` field in kB (VmRSS, VmHWM, ...), or -1 if unavailable."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return int(line.split()[1])
    except OSError:
        pass
    return -1


def reset_peak_rss() -> bool:
    """Reset VmHWM to the current RSS (Linux >= 4.0: write 5 to clear_refs)."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def paper_sheet(seed: int = 1):
    """The paper's 70 m x 40 m, h = 1 m sheet (3,321 nodes, 9,719 elements) and the defaults."""
    from icelattice import config, sampling
    cfg = config.defaults()
    return cfg, sampling.sample_sheet(cfg, seed)


def scene_for(cfg: dict, sheet, velocity: float, *, integrator: str = "hht",
              contact: bool = True, overrides: Sequence[str] = ()):
    """A scene of ``sheet`` at ``velocity`` with the integrator and contact switches set."""
    from icelattice import config, scene
    c = config.resolve_config(cfg, [f"solver.integrator={integrator}", *overrides])
    sc = scene.build_scene(c, sheet, velocity)
    sc.contact_enabled = contact
    sc.lips_enabled = contact
    return sc


# ------------------------------------------------------------------------------------------
# where a run's time goes: exclusive thread-CPU time of the solver's main code paths
# ------------------------------------------------------------------------------------------
#: (module, class or None, attribute, label). Missing ones are skipped, so the breakdown
#: keeps working while the solver's internals change.
PROFILE_POINTS = (
    ("icelattice.integrators.hht", "HHT", "step", "integrator step (own)"),
    ("icelattice.integrators.explicit", "Explicit", "step", "integrator step (own)"),
    ("icelattice.integrators.explicit_loop", "ExplicitLoop", "advance",
     "compiled explicit loop (whole steps)"),
    ("icelattice.integrators.hht_loop", "HhtLoop", "advance", "compiled HHT loop (whole steps)"),
    ("icelattice.integrators.hht", "HHT", "_solve", "PCG solve"),
    ("icelattice.forcefield", "Bonds", "linearise", "re-linearise after breaks"),
    ("icelattice.forcefield", "Bonds", "forces", "element pass + break books"),
    ("icelattice.contact.lips", "LipContacts", "forces", "lip forces + skin check"),
    ("icelattice.contact.lips", "LipContacts", "forces_implicit", "lip forces + skin check"),
    ("icelattice.integrators.hht", "HHT", "_lips_at_predictor", "HHT lip blocks + order (own)"),
    ("icelattice.integrators.hht", "HHT", "_lip_friction_applied", "HHT lip friction applied"),
    ("icelattice.contact.lips", "LipContacts", "_rebuild", "lip list rebuild"),
    ("icelattice.contact.lips", "LipContacts", "add_broken", "lip candidates update"),
    ("icelattice.contact.constraints", "ConstraintSet", "refresh_candidates", "structure contact"),
    ("icelattice.contact.constraints", "ConstraintSet", "apply", "structure contact"),
    ("icelattice.forcefield", "StructureFriction", "update", "structure contact"),
    ("icelattice.contact.constraints", "ConstraintSet", "update", "structure contact"),
)


def profile_run(scene, n_steps, *, on_call=None, **kwargs):
    """One ``simulate`` run with thread-CPU-time wrappers around :data:`PROFILE_POINTS`.

    Returns ``(parts, result)``: ``parts`` maps label -> *exclusive* CPU seconds
    per step (time in the wrapped function minus time in wrapped functions it
    called), plus ``"simulate loop (own)"`` for the rest of the loop and
    ``"step"`` for the whole per-step CPU time; calls during set-up are left
    out. ``on_call(attribute, self)`` is called before every wrapped call (for
    counters). Each wrapper costs about 1 us per call.
    """
    import importlib
    excl: dict[str, float] = {}
    stack: list[list] = []
    timing = [False]
    saved = []

    def make(fn, label, attr, is_method):
        def w(*a, **kw):
            if not timing[0]:
                return fn(*a, **kw)
            if on_call is not None:
                on_call(attr, a[0] if is_method and a else None)
            frame = [0.0]
            stack.append(frame)
            t0 = time.thread_time()
            try:
                return fn(*a, **kw)
            finally:
                incl = time.thread_time() - t0
                stack.pop()
                excl[label] = excl.get(label, 0.0) + incl - frame[0]
                if stack:
                    stack[-1][0] += incl
        return w

    for modname, clsname, attr, label in PROFILE_POINTS:
        try:
            mod = importlib.import_module(modname)
        except ImportError:
            continue
        owner = getattr(mod, clsname, None) if clsname else mod
        if owner is None or attr not in vars(owner):
            continue
        fn = vars(owner)[attr]
        saved.append((owner, attr, fn))
        setattr(owner, attr, make(fn, label, attr, clsname is not None))

    from icelattice import simulate as sim
    clock = _RecordingClock()
    real_perf = clock.perf_counter

    def perf_counter():
        # simulate reads the clock at set-up start, loop start and loop end
        w = real_perf()
        timing[0] = len(clock.marks) == 2
        return w
    clock.perf_counter = perf_counter
    saved_time = sim.time
    sim.time = clock
    try:
        result = sim.simulate(scene, progress=False, n_steps=n_steps, **kwargs)
    finally:
        sim.time = saved_time
        for owner, attr, fn in saved:
            setattr(owner, attr, fn)
    ns = max(result.summary["n_steps"], 1)
    cpu = clock.marks[-1][1] - clock.marks[1][1]
    parts = {k: v / ns for k, v in excl.items()}
    parts["simulate loop (own)"] = cpu / ns - sum(parts.values())
    parts["step"] = cpu / ns
    return parts, result


def breakdown_table(runs: dict[str, list[dict]]) -> str:
    """Table of median per-step CPU us by component; ``runs`` maps a column name to the
    ``parts`` dicts of repeated :func:`profile_run` calls."""
    labels = []
    for lst in runs.values():
        for parts in lst:
            for k in parts:
                if k not in labels and k != "step":
                    labels.append(k)
    order = [p[3] for p in PROFILE_POINTS] + ["simulate loop (own)"]
    labels.sort(key=lambda k: order.index(k) if k in order else len(order))
    rows = []
    for lab in labels + ["step"]:
        row = [lab if lab != "step" else "whole step"]
        for lst in runs.values():
            row.append(1e6 * median([p.get(lab, 0.0) for p in lst]))
            tot = median([p["step"] for p in lst])
            row.append(f"{100 * median([p.get(lab, 0.0) for p in lst]) / tot:.0f} %")
        rows.append(row)
    heads = ["cpu us/step (exclusive)"]
    for name in runs:
        heads += [name, "share"]
    return table(rows, heads)
