"""numba's on-disk cache: what a process loaded and what it compiled, and a warm-up.

Every kernel is ``@njit(cache=True)``: the first process that calls a kernel
with a given signature compiles it and writes the machine code to the cache
folder of the current kernel sources (:mod:`icelattice._cache_location`); later
processes load it. A study job that compiles
instead of loading spends seconds of a job lasting tens of seconds, so the
workflow warms the cache once (``icelattice warm-cache``, rule ``warm_cache``)
before the jobs that run realisations, and every ``run-batch`` job reports
:func:`cache_report` in its log.
"""
from __future__ import annotations

import sys

from numba.core.dispatcher import Dispatcher


def _dispatchers():
    """The numba dispatchers of every icelattice module imported so far."""
    seen = {}
    for name, mod in list(sys.modules.items()):
        if mod is None or not (name == "icelattice" or name.startswith("icelattice.")):
            continue
        for obj in vars(mod).values():
            if isinstance(obj, Dispatcher):
                seen[id(obj)] = obj
    return list(seen.values())


def cache_stats() -> dict:
    """Signatures loaded from the cache and compiled in this process, over icelattice's kernels.

    Returns ``{"loaded": int, "compiled": int, "compiled_kernels": [names]}``;
    a kernel whose cache could not be written or read counts as compiled.
    """
    loaded = compiled = 0
    names = []
    for d in _dispatchers():
        hits = sum(d.stats.cache_hits.values())
        misses = sum(d.stats.cache_misses.values())
        loaded += hits
        compiled += misses
        if misses:
            names.append(d.py_func.__qualname__)
    return {"loaded": loaded, "compiled": compiled, "compiled_kernels": sorted(names)}


def cache_report() -> str:
    """One log line: ``numba cache: N kernel signatures loaded, M compiled (names)``."""
    s = cache_stats()
    line = f"numba cache: {s['loaded']} kernel signatures loaded, {s['compiled']} compiled"
    if s["compiled_kernels"]:
        line += " (" + ", ".join(s["compiled_kernels"]) + ")"
    return line


def warm_up(cfg: dict) -> dict:
    """Compile (or load) every kernel a run of ``cfg`` calls, on a tiny sheet of the same physics.

    The sheet is cut to 6 m x 4 m and pushed at 1 m/s for 0.4 s, long enough to
    break elements next to the structure, so the failure, crack-lip search and
    lip-contact kernels are called as well as the stepping and structure
    contact. The sheet goes through a sheet file as the study's sheets do (the
    arrays :func:`icelattice.sheet_io.read_sheet` returns are writable copies, so a
    sampled and a read sheet call the same signatures). Numbers are not kept.
    Returns :func:`cache_stats` after the run.
    """
    import copy
    import tempfile
    from pathlib import Path

    from .config import resolve_config
    from .sampling import sample_sheet
    from .scene import build_scene
    from .sheet_io import read_sheet, write_sheet
    from .simulate import simulate

    tiny = copy.deepcopy(cfg)
    tiny["sheet"].update(length_m=6.0, width_m=4.0, spacing_m=1.0)
    tiny["loading"].update(end_time_s=0.4, gap_m=0.0)
    tiny["structure"].update(kind="wall", width_m=None, center_y_m=None, angle_deg=0.0)
    tiny["material"]["weak_cluster_radius_m"] = 0.0
    tiny = resolve_config(tiny)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "sheet.parquet"
        write_sheet(sample_sheet(tiny, 1), path)
        sheet = read_sheet(path)
    simulate(build_scene(tiny, sheet, 1.0), raise_on_divergence=False)
    return cache_stats()
