"""Cost of a trade-off run: an upper estimate before it runs, its memory while it runs.

:func:`estimate_seconds` (from :data:`COST_PER_NODE_STEP_S` and :func:`estimate_nodes`)
is what ``icelattice tradeoff-plan`` prints and what the workflow sizes a job's runtime
with; :func:`current_rss_MB` / :func:`peak_rss_MB` measure a run's memory, and
:func:`warm_up` loads the compiled kernels before a measured run.
"""
from __future__ import annotations

import math
import os
import sys
from typing import Mapping

from .plan import Setting, base_config, dt_s

#: Rough cost of one step per node (s), measured on one core (2-core machine, numba):
#: explicit ~0.3 us, hht ~0.3-0.5 us, hht-newton ~1 us; doubled here as an upper estimate.
COST_PER_NODE_STEP_S = {"explicit": 0.6e-6, "hht": 1.0e-6, "hht-newton": 2.5e-6}


def estimate_nodes(base: Mapping, spacing_m: float) -> int:
    """Node count of the triangular lattice of the trade-off sheet at ``spacing_m`` (about)."""
    sh = base["sheet"]
    return int((sh["length_m"] / spacing_m + 1) * (sh["width_m"] / (spacing_m * math.sqrt(3) / 2) + 1))


def estimate_seconds(cfg: Mapping, setting: Setting) -> float:
    """Upper estimate of one run's time loop (s), from :data:`COST_PER_NODE_STEP_S`."""
    base = base_config(cfg)
    steps = cfg["tradeoff"]["end_time_s"] / dt_s(base, setting)
    return steps * estimate_nodes(base, setting.spacing_m) * COST_PER_NODE_STEP_S[setting.integrator]


# --------------------------------------------------------------------------- memory

def current_rss_MB() -> float:
    """Resident set size of this process now, MB (NaN where /proc is missing)."""
    try:
        with open("/proc/self/statm") as fh:
            pages = int(fh.read().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return math.nan


def peak_rss_MB() -> float:
    """Peak resident set size of this process so far, MB."""
    try:
        import resource
    except ImportError:  # not on this platform
        return math.nan
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20 if sys.platform == "darwin" else peak / 1024.0


def warm_up(cfg: Mapping) -> None:
    """Load (or compile) every kernel signature a run of ``cfg``'s integrator calls, so that
    numba's cache loads before a measured run, not in its set-up: :func:`icelattice.numba_cache.warm_up`,
    a small sheet read back from Parquet, as the runs' sheets are, and pushed until elements
    break (failure, crack-lip search and lip contact). A 3 x 2 cell
    in-memory sheet stepped 3 times left 7-8 of them (the compiled loop among them) to the
    measured run, whose ``setup_s`` then held their loading, or their compilation (4.6 and
    7.5 s against 0.07 s in the smoke trade-off from a cold cache; the audit of issue 9).
    Never raises: a warm-up that fails (e.g. an explicit dt above the limit) is skipped."""
    from ..numba_cache import warm_up as warm_numba_cache

    try:
        warm_numba_cache(dict(cfg))
    except Exception:  # noqa: BLE001 - only a warm-up
        pass
