"""Pre-flight: estimate a run's steps, memory and time before anything big is allocated.

:func:`estimate_run` reads only the config (and, when it exists, the sheet: its
exact node and element counts and spacing); with no sheet the counts come from
:func:`lattice_counts`, the exact counts of the regular lattice
:func:`icelattice.geometry.triangular_lattice` would build (the perturbation
moves nodes, never adds or removes any), computed in O(1) without building it.
So a 10 km x 10 km sheet or a velocity of 1e-9 m/s is judged in microseconds.

:func:`check` refuses (raises :class:`PreflightError`, a
:class:`~icelattice.config.ConfigError`: one line, exit status 2 on the command
line) a run that needs more than ``solver.max_steps`` time steps or more
memory than the machine has available (:func:`available_memory_bytes`), and a run whose
pushed edge would be driven into the structure (:func:`check_push_reach`: its travel, v x
the end time, at least ``sheet.length_m + loading.gap_m``; :func:`icelattice.simulate.simulate`
checks the exact room of the sampled sheet, :func:`icelattice.scene.refuse_push_into_structure`),
and a run whose push (``loading.displacement_m``) ends before the ice loads the structure
(:func:`check_push_loads_structure`: at 5 m/s the default 2.5 m push ends at 0.5 s, before
the compression wave has crossed the paper's 70 m sheet, 0.67 s).

The model (calibration in the constants below, each with its source):

- steps: ``ceil(end_time / dt)`` as :func:`icelattice.simulate.simulate` counts
  them, ``dt = solver.dt_factor * h sqrt(rho / E)``, ``end_time =
  loading.end_time_s`` or ``loading.displacement_m / v``;
- memory (bytes): the process baseline (Python, numpy, scipy, pandas, numba
  and its compiled kernels) + per node and per element arrays of the sheet and
  the run + the history (``n_steps / record_every + 2`` rows of
  ``len(HISTORY_COLUMNS)`` float64, held as the array, the DataFrame and the
  Parquet write's Arrow copy) + the snapshots (``n_snapshots + 2`` copies of
  the positions, then their table);
- CPU time (s): ``n_steps * (c0 + n_nodes * c * (n_nodes / N_ref)^(p - 1))``
  with the per-node-step cost ``c`` of the integrator measured on the paper's
  run, its fixed per-step cost ``c0`` and the scaling exponent ``p`` of
  ``benchmarks/bench_scaling.py`` (see :data:`NS_PER_NODE_STEP`), plus the
  start-up.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

from .config import ConfigError

#: CPU time per time step = fixed cost + ns per node x nodes x (nodes / N_REF_NODES)^(p - 1).
#: Measured with the compiled time loops by ``benchmarks/bench_preflight.py --repeats 3``
#: (2026-12-16 18:02, quiet machine, thread CPU time, min of 3 interleaved; commit b9c4bb1's
#: code): the paper run at 0.1 m/s on the paper sheet (3,321 nodes, 26,065 steps) HHT
#: 534.0 us/step, explicit 116.0 us/step; the fixed cost from 36- and ~300-node sheets
#: (HHT 8.4 and 54.0 us/step, explicit 2.9 and 12.9) -> intercepts 2.2 and 1.6 us; per node
#: HHT 160 ns, explicit 34.5 ns. (Before the compiled loops: HHT 606 us/step = 35 us + 172
#: ns/node, explicit 185 us/step = 30 us + 47 ns/node.) hht-newton, in the compiled HHT loop
#: since issue 9 item 1: HHT's constants times the ratios measured in one run of
#: ``bench_preflight.py --repeats 3 --integrators hht hht-newton`` (2026-12-16 19:19, load
#: 2-4, commit 1fb813d; benchmarks/measurements/2026-12-16_1919_bench_preflight_hht_newton_
#: issue9o.txt): the paper run hht-newton 1,158.5 against HHT 584.8 us/step, per node 347.9
#: against 175.3 ns (x 1.985), fixed 3.27 against 2.69 us (x 1.22); so 317.6 ns and 2.7 us,
#: 1,057 us/step on the paper run. (The Python loop before it: 3 x HHT, 480 ns + 6.6 us.)
NS_PER_NODE_STEP = {"hht": 160.0, "explicit": 34.5, "hht-newton": 317.6}
US_PER_STEP = {"hht": 2.2, "explicit": 1.6, "hht-newton": 2.7}
#: Node count of the calibration run above.
N_REF_NODES = 3321
#: Exponent of time/step ~ N^p (benchmarks/README.md, bench_scaling, cpu, all sizes).
SCALING_EXPONENT = 1.08
#: Start-up and output writing of one run, s (bench_paper_run: process wall - runtime_s, 2.8-2.9 s).
STARTUP_S = 3.0

#: Resident memory of a process that imported the package and loaded its numba
#: kernels, bytes (measured: VmRSS 338 MiB after a first small run on the
#: development machine).
PROCESS_BASELINE_BYTES = 350 * 2**20
#: Bytes per node of the sheet and of the run's node arrays (state, forces,
#: matrix diagonal blocks, lip candidates and cell list), and per element
#: (endpoints, constants, masks, matrix values, lip pairs). Source:
#: bench_scaling's ~1.2 kB per node resident at ~3 elements per node, split
#: 300 B per node + 250 B per element; checked against a measured peak in
#: tests/test_preflight.py.
BYTES_PER_NODE = 300
BYTES_PER_ELEMENT = 250
#: Fixed memory of a run beyond its arrays (the Parquet writer's Arrow buffers, pandas
#: frames of the breaks and summary), bytes: intercept of the measured peak against the
#: history size on a 36-node sheet (24.5 MB at 7.2 MB of history, 59 MB at 47.5 MB).
RUN_OVERHEAD_BYTES = 16 * 2**20
#: Copies of the history a run holds at its peak: the float64 array, the
#: DataFrame built from it and the Arrow table of the Parquet write.
HISTORY_COPIES = 3
#: Copies of a snapshot table at its peak (the per-snapshot frames and their concatenation).
SNAPSHOT_COPIES = 2
#: len(icelattice.simulate.HISTORY_COLUMNS), float64 each (not imported: the pre-flight must
#: not load numba and the solver; tests/test_preflight.py checks the two agree).
N_HISTORY_COLUMNS = 24
#: Columns of the snapshot table (snapshot, step, time_s, is_peak, node, x_m, y_m), 8 bytes each.
SNAPSHOT_COLUMNS = 7
#: Default safety margin: a run may use at most this fraction of the available memory.
MEMORY_FRACTION = 0.8


class PreflightError(ConfigError):
    """A run refused before it starts: too many steps or too much memory (message names the keys)."""


@dataclass(frozen=True)
class Estimate:
    """What one run will need. Memory in bytes, times in s.

    source : ``"config"`` (counts of the regular lattice) or ``"sheet"`` (the sheet's own).
    memory_parts : bytes by component (baseline, overhead, nodes, elements, history, snapshots).
    """

    velocity_m_s: float
    integrator: str
    n_nodes: int
    n_elements: int
    spacing_m: float
    dt_s: float
    end_time_s: float
    n_steps: int
    n_records: int
    memory_bytes: int
    cpu_time_s: float
    source: str
    memory_parts: dict = field(default_factory=dict)

    @property
    def data_bytes(self) -> int:
        """Memory of the run's own arrays (the estimate without the process baseline)."""
        return self.memory_bytes - self.memory_parts.get("baseline", 0)

    def line(self) -> str:
        """One line for run.log and ``icelattice run --dry-run``."""
        return (f"pre-flight ({self.source}): v = {self.velocity_m_s:g} m/s, {self.n_nodes:,} nodes, "
                f"{self.n_elements:,} elements, {self.integrator}, dt {self.dt_s:.4g} s, "
                f"{self.n_steps:,} steps to t = {self.end_time_s:.4g} s, {self.n_records:,} history "
                f"rows; memory ~{format_bytes(self.memory_bytes)} (run arrays "
                f"{format_bytes(self.data_bytes)}), CPU time ~{format_seconds(self.cpu_time_s)}")


def format_bytes(n: float) -> str:
    """``1536 -> '1.5 KiB'``."""
    n = float(n)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.3g} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1024
    return f"{n:.3g} PiB"


def format_seconds(s: float) -> str:
    """A duration in s, min, h, days or years, three significant digits."""
    for unit, size in (("years", 365.25 * 86400), ("days", 86400), ("h", 3600), ("min", 60)):
        if s >= size:
            return f"{s / size:.3g} {unit}"
    return f"{s:.3g} s"


def lattice_counts(length_m: float, width_m: float, spacing_m: float,
                   orientation: str = "y") -> tuple[int, int]:
    """(nodes, elements) of :func:`icelattice.geometry.triangular_lattice`, without building it.

    ``n_stack`` lines across the stacking direction (period h sqrt(3)/2) plus
    one, ``m`` node gaps along each line: even lines carry ``m + 1`` nodes, odd
    lines ``m``; elements join successive nodes of a line and each odd-line
    node to two nodes of each neighbouring line.
    """
    stack, line = (length_m, width_m) if orientation == "y" else (width_m, length_m)
    n_stack = max(1, int(round(stack / (spacing_m * math.sqrt(3.0) / 2.0))))
    m = max(1, int(round(line / spacing_m)))
    n_even, n_odd = n_stack // 2 + 1, (n_stack + 1) // 2
    nodes = n_even * (m + 1) + n_odd * m
    along = n_even * m + n_odd * (m - 1)
    across = 2 * m * (n_odd + n_stack // 2)
    return nodes, along + across


def run_steps(config: Mapping, velocity_m_s: float, spacing_m: float | None = None) -> tuple[float, float, int]:
    """(dt_s, end_time_s, n_steps) of a run, as :func:`icelattice.scene.build_scene` and ``simulate`` set them."""
    mat, lo, so = config["material"], config["loading"], config["solver"]
    h = float(config["sheet"]["spacing_m"] if spacing_m is None else spacing_m)
    dt = so["dt_factor"] * h * math.sqrt(mat["density_kg_m3"] / mat["youngs_modulus_Pa"])
    end = float(lo["end_time_s"]) if lo["end_time_s"] is not None else lo["displacement_m"] / float(velocity_m_s)
    return dt, end, int(math.ceil(end / dt - 1e-9))


def estimate_run(config: Mapping, velocity_m_s: float, sheet=None) -> Estimate:
    """Steps, memory and CPU time of one run of ``config`` at ``velocity_m_s``.

    ``sheet`` (a :class:`~icelattice.sheet.Sheet`, optional) gives the exact
    counts and spacing; without it they come from the config (:func:`lattice_counts`).
    """
    sh, so = config["sheet"], config["solver"]
    if sheet is not None:
        n, e, h, source = int(sheet.n_nodes), int(sheet.n_elements), float(sheet.spacing_m), "sheet"
    else:
        h = float(sh["spacing_m"])
        n, e = lattice_counts(sh["length_m"], sh["width_m"], h, sh["orientation"])
        source = "config"
    dt, end, steps = run_steps(config, velocity_m_s, h)
    records = steps // int(so["record_every"]) + 2
    parts = {
        "baseline": PROCESS_BASELINE_BYTES,
        "overhead": RUN_OVERHEAD_BYTES,
        "nodes": BYTES_PER_NODE * n,
        "elements": BYTES_PER_ELEMENT * e,
        "history": HISTORY_COPIES * 8 * N_HISTORY_COLUMNS * records,
        "snapshots": SNAPSHOT_COPIES * 8 * SNAPSHOT_COLUMNS * (int(so["n_snapshots"]) + 2) * n,
    }
    integ = so["integrator"]
    ns = NS_PER_NODE_STEP[integ] * (max(n, 1) / N_REF_NODES) ** (SCALING_EXPONENT - 1.0)
    cpu = STARTUP_S + steps * (US_PER_STEP[integ] * 1e-6 + n * ns * 1e-9)
    return Estimate(velocity_m_s=float(velocity_m_s), integrator=integ, n_nodes=n, n_elements=e,
                    spacing_m=h, dt_s=dt, end_time_s=end, n_steps=steps, n_records=records,
                    memory_bytes=int(sum(parts.values())), cpu_time_s=cpu, source=source,
                    memory_parts=parts)


def available_memory_bytes() -> int | None:
    """Memory this process may still use, bytes: the smaller of MemAvailable and the cgroup's room.

    ``/proc/meminfo`` (MemAvailable), else ``os.sysconf`` (available pages),
    and the cgroup v2 limit (``memory.max - memory.current``) when one is set.
    None if nothing can be read.
    """
    found = []
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                found.append(int(line.split()[1]) * 1024)
                break
    except (OSError, ValueError, IndexError):
        pass
    if not found:
        try:
            found.append(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (ValueError, OSError, AttributeError):
            pass
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if limit != "max":
            current = int(Path("/sys/fs/cgroup/memory.current").read_text().strip())
            found.append(max(int(limit) - current, 0))
    except (OSError, ValueError):
        pass
    return min(found) if found else None


def check(estimate: Estimate, config: Mapping, *, available_bytes: int | None = None,
          memory_fraction: float = MEMORY_FRACTION) -> None:
    """Raise :class:`PreflightError` if the run needs more than ``solver.max_steps`` steps or the
    memory, or would drive the pushed edge into the structure (:func:`check_push_reach`).

    ``available_bytes`` defaults to :func:`available_memory_bytes` (no memory
    check if that is unknown); the run may use ``memory_fraction`` of it.
    """
    so = config["solver"]
    max_steps = int(so["max_steps"])
    if estimate.n_steps > max_steps:
        end_key = "loading.end_time_s" if config["loading"]["end_time_s"] is not None else \
            "loading.displacement_m / velocity"
        raise PreflightError(
            f"run refused: {estimate.n_steps:,} time steps (t = {estimate.end_time_s:.4g} s from "
            f"{end_key}, v = {estimate.velocity_m_s:g} m/s, dt = {estimate.dt_s:.4g} s from "
            f"solver.dt_factor = {so['dt_factor']:g} and sheet.spacing_m = {estimate.spacing_m:g}) "
            f"exceed solver.max_steps = {max_steps:,}")
    avail = available_memory_bytes() if available_bytes is None else int(available_bytes)
    if avail is not None and estimate.memory_bytes > memory_fraction * avail:
        parts = estimate.memory_parts
        per_node = parts["nodes"] + parts["elements"] + parts["snapshots"]
        if per_node >= parts["history"]:
            big = (f"the sheet's {estimate.n_nodes:,} nodes: sheet.length_m x sheet.width_m / "
                   f"sheet.spacing_m^2, times solver.n_snapshots + 2 snapshots")
        else:
            big = (f"the history's {estimate.n_records:,} rows: the steps (loading, solver.dt_factor) "
                   f"/ solver.record_every")
        raise PreflightError(
            f"run refused: it needs ~{format_bytes(estimate.memory_bytes)} of memory (most for "
            f"{big}), more than {memory_fraction:.0%} of the {format_bytes(avail)} available")
    # from the config: the flat faces' room, sheet.length_m + gap (the exact room of a
    # sampled sheet and its structure: icelattice.scene.refuse_push_into_structure)
    room = float(config["sheet"]["length_m"]) + float(config["loading"]["gap_m"])
    lo = config["loading"]
    source = (f"config key 'loading.end_time_s' = {lo['end_time_s']!r} at v = "
              f"{estimate.velocity_m_s:g} m/s" if lo["end_time_s"] is not None else
              f"config key 'loading.displacement_m' = {lo['displacement_m']!r}")
    check_push_reach(estimate.velocity_m_s * estimate.end_time_s, room, estimate.velocity_m_s,
                     source, "sheet.length_m + loading.gap_m, from the config")
    if lo["end_time_s"] is None:  # an end time the user set is theirs to choose
        check_push_loads_structure(estimate, config)


def structure_loaded_after_s(config: Mapping, velocity_m_s: float) -> float | None:
    """When the ice first pushes on the structure, s, estimated from the config (None if the
    estimate does not apply: an inclined wall crossing the sheet's width).

    ``loading.initial_motion: sheet``: the whole sheet drifts at v, contact at ``gap / v``.
    ``edge``: the sheet is at rest and the pushed edge starts moving; the structure feels the
    push when the compression wave has crossed the sheet, ``L / c`` with the lattice's P-wave
    speed ``c = sqrt(C11 / rho)`` (``C11 = 3 sqrt(3) k / (4 t)``; tests/test_dynamics.py
    measures the front within 1 %), and the face then closes the gap at about v: ``L / c +
    gap / v``. L is ``sheet.length_m``, for an inclined wall less its rise across the
    width, ``width tan|angle|`` (the nearest corner of the face)."""
    lo, sh, st, mat = config["loading"], config["sheet"], config["structure"], config["material"]
    v = float(velocity_m_s)
    gap = float(lo["gap_m"])
    if lo["initial_motion"] == "sheet":
        return gap / v
    length = float(sh["length_m"])
    if st["kind"] == "inclined":
        length -= float(sh["width_m"]) * math.tan(math.radians(abs(float(st["angle_deg"]))))
        if length <= 0.0:
            return None
    from .material import regular_stiffness

    t = float(sh["thickness_m"])
    k = regular_stiffness(float(mat["youngs_modulus_Pa"]), mat["calibration"], t)
    c = math.sqrt(3.0 * math.sqrt(3.0) * k / (4.0 * t) / float(mat["density_kg_m3"]))
    return length / c + gap / v


def check_push_loads_structure(estimate: Estimate, config: Mapping) -> None:
    """Raise :class:`PreflightError` if a run whose end is set by ``loading.displacement_m``
    ends before the ice loads the structure (:func:`structure_loaded_after_s`): its peak
    force would be about 0 (the lattice's dispersive precursor of the wave, under 10 % of the
    front's force before L / c) and enter a study's statistics as a result. (A run with
    ``loading.end_time_s`` set ends when the user chose.)"""
    t_load = structure_loaded_after_s(config, estimate.velocity_m_s)
    if t_load is None or estimate.end_time_s > t_load:
        return
    v = estimate.velocity_m_s
    raise PreflightError(
        f"run refused: it ends at t = {estimate.end_time_s:.4g} s (config key "
        f"'loading.displacement_m' = {config['loading']['displacement_m']!r} at v = {v:g} m/s), "
        f"before the ice loads the structure (about t = {t_load:.4g} s), so its peak force would "
        f"be about 0; allowed: loading.displacement_m > {v * t_load:.4g} m at this velocity (or set "
        f"loading.end_time_s)")


def check_push_reach(travel_m: float, clearance_m: float, velocity_m_s: float, source: str,
                     where: str) -> None:
    """Raise :class:`PreflightError` if the pushed edge, prescribed at ``velocity_m_s`` (m/s),
    would travel ``travel_m`` (m, from ``source``) while the structure is ``clearance_m``
    (m, found as ``where`` says) ahead of it, or less: it would be driven into the structure
    (the edge moves whatever the force; the contact does not act on prescribed nodes)."""
    if travel_m < clearance_m:
        return
    v = float(velocity_m_s)
    raise PreflightError(
        f"run refused: the pushed edge would move {travel_m:.4g} m ({source}), but the structure "
        f"is {clearance_m:.4g} m ahead of it ({where}), so the edge would be driven into it; "
        f"allowed < {clearance_m:.4g} m of travel (an end time < {clearance_m / v:.4g} s at "
        f"v = {v:g} m/s)")


def preflight(config: Mapping, velocity_m_s: float, sheet=None, **kw) -> Estimate:
    """:func:`estimate_run` then :func:`check`; returns the estimate of a run that may go ahead."""
    est = estimate_run(config, velocity_m_s, sheet)
    check(est, config, **kw)
    return est


def study_estimate(config: Mapping) -> dict:
    """CPU time of a whole velocity study from its config, s.

    Returns ``{"per_velocity": [Estimate, ...], "cpu_s": total for
    study.realisations per velocity, "cpu_max_s": total for
    study.max_realisations (adaptive precision; equal to cpu_s without a
    target)}``. Every velocity's run is also checked (:func:`check`), so a
    study one of whose runs cannot fit is refused before any job.
    """
    st = config["study"]
    ests = []
    for v in st["velocities_m_s"]:
        est = estimate_run(config, v)
        check(est, config)
        ests.append(est)
    n = int(st["realisations"])
    n_max = int(st.get("max_realisations") or n) if st.get("target_ci_halfwidth_N") is not None else n
    one = sum(e.cpu_time_s for e in ests)
    return {"per_velocity": ests, "cpu_s": n * one, "cpu_max_s": n_max * one}
