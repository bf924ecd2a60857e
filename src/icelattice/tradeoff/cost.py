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

from ..config import apply_overrides, resolve_config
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
    """Step a 3 x 2 cell sheet of ``cfg``'s integrator a few times, so that loading the
    compiled kernels (numba's cache) happens before a measured run, not in its set-up.
    Never raises: a warm-up that fails (e.g. an explicit dt above the limit) is skipped."""
    from ..sampling import sample_sheet
    from ..scene import build_scene
    from ..simulate import simulate

    h = cfg["sheet"]["spacing_m"]
    try:
        small = resolve_config(apply_overrides(dict(cfg), [
            f"sheet.length_m={3 * h!r}", f"sheet.width_m={2 * h!r}", "solver.n_snapshots=0",
            "solver.record_every=1"]))
        scene = build_scene(small, sample_sheet(small, 0), float(cfg["study"]["velocities_m_s"][0]))
        simulate(scene, n_steps=3, raise_on_divergence=False)
    except Exception:  # noqa: BLE001 - only a warm-up
        pass
