"""Speed-versus-accuracy trade-off study: which integrator, time step, spacing and tolerance.

A fixed set of seeded sheets (``tradeoff.sheets`` per lattice spacing) is pushed at one
velocity for ``tradeoff.end_time_s`` over the union of named grids
(``tradeoff.grids``); each grid is the cross product of its axes (:data:`AXES`:
spacing, integrator, dt factor and optionally alpha, CG/Newton tolerances, crack-lip
stiffness, Verlet skin). The *reference* (``tradeoff.reference``, by default the
explicit scheme at T_crit/80) is run at every spacing; each run is compared with the
reference on the *same sheet*:

- ``peak_force_rel_error`` ``|F - F_ref| / F_ref`` and ``time_of_peak_rel_error``;
- ``force_l2_rel_error``: relative L2 error of the normal force history on a uniform
  grid of ``tradeoff.record_interval_s``, and ``force_l2_smooth_rel_error`` of its
  moving average over ``tradeoff.smoothing_s`` (the raw history is a train of
  break-by-break spikes whose timing no two settings share);
- ``energy_balance_error`` ``|residual| / (initial energy + work)`` at the end, and the
  largest residual (``energy_residual_max_rel``) and energy gain
  (``energy_gain_max_rel``) over the history;
- ``wall_time_s`` (simulate's set-up, including the explicit stability estimate, plus
  the time loop), ``cpu_time_s`` (the run's process CPU time over the same plus writing
  its files: the robust measure when other jobs share the cores; ``cost_s`` is the one
  ``tradeoff.time_measure`` picks for the plots and the table), ``peak_memory_MB`` (the
  run process's peak resident set) and ``run_memory_MB`` (the part of it the run added).

A finer lattice is a different model, not only a more accurate one (another sheet,
other elements and other strength scaling), so the spacing is not folded into these
errors: :func:`spacing_table` compares the spacings by their statistics over the sheets
(and ``peak_force_rel_diff_vs_finest`` in the trade-off table is each run's peak
against the finest spacing's mean reference peak).

Functions here are plain; the workflow (``workflow/rules/tradeoff.smk``) and the
command line (:mod:`icelattice.cli_tradeoff`) call them.
"""
from __future__ import annotations

import copy
import itertools
import math
import os
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from .config import ConfigError, config_hash, read_yaml, resolve_config
from .parquet_io import read_parquet_checked, write_parquet_atomic
from .scene import critical_time
from .study import realisation_seed

#: Grid axis -> (config section, key, abbreviation in the setting id).
AXES: dict[str, tuple[str, str, str]] = {
    "spacing_m": ("sheet", "spacing_m", "h"),
    "integrator": ("solver", "integrator", ""),
    "dt_factor": ("solver", "dt_factor", "dt"),
    "alpha": ("solver", "alpha", "a"),
    "cg_tol": ("solver", "cg_tol", "cg"),
    "newton_tol": ("solver", "newton_tol", "nt"),
    "newton_max_iter": ("solver", "newton_max_iter", "ni"),
    "lip_stiffness_factor": ("contact", "lip_stiffness_factor", "lk"),
    "search_skin_factor": ("contact", "search_skin_factor", "sk"),
}
REQUIRED_AXES = ("spacing_m", "integrator", "dt_factor")
#: The optional axes, in the order they appear in a setting id.
TOLERANCE_AXES = tuple(a for a in AXES if a not in REQUIRED_AXES)
INTEGRATORS = ("hht", "hht-newton", "explicit")
#: Axes an integrator does not use (dropped from its settings, so no run is repeated).
UNUSED_AXES = {
    "explicit": {"alpha", "cg_tol", "newton_tol", "newton_max_iter"},
    "hht": {"newton_tol", "newton_max_iter"},
    "hht-newton": set(),
}
REFERENCE_GRID = "reference"
_GRID_NAME = re.compile(r"^[a-z][a-z0-9_]*$")

#: The files of the trade-off study, relative to the results folder.
TRADEOFF_TABLE = "tradeoff.parquet"
SPACING_TABLE = "tradeoff_spacing.parquet"
RECOMMENDATION_TABLE = "tradeoff_table.md"
PLOT_FILES = {"pareto": "tradeoff_pareto.png", "convergence": "tradeoff_convergence.png",
              "spacing": "tradeoff_spacing.png"}
#: ``tradeoff.time_measure`` -> the table column that is a run's cost, and its axis label.
COST_COLUMNS = {"wall": "wall_time_s", "cpu": "cpu_time_s"}
COST_LABELS = {"wall": "wall time of a run (s, set-up + time loop)",
               "cpu": "CPU time of a run (s, set-up + time loop + its files)"}
COST_NOTES = {"wall": "simulate's set-up (with the explicit stability estimate) and time loop",
              "cpu": "the run process's CPU time for set-up, time loop and its files"}
#: The extra row a trade-off run writes next to its summary.parquet.
RUN_ROW_FILE = "tradeoff_run.parquet"

#: Rough cost of one step per node (s), measured on one core (2-core machine, numba):
#: explicit ~0.3 us, hht ~0.3-0.5 us, hht-newton ~1 us; doubled here as an upper estimate.
COST_PER_NODE_STEP_S = {"explicit": 0.6e-6, "hht": 1.0e-6, "hht-newton": 2.5e-6}


# --------------------------------------------------------------------------- settings

def _num(x) -> str:
    if isinstance(x, (int, np.integer)) and not isinstance(x, bool):
        return str(int(x))
    return f"{float(x):g}"


@dataclass(frozen=True)
class Setting:
    """One point of the grids: spacing, integrator, dt factor and the tolerances that
    differ from the base config (``(axis, value)`` in :data:`TOLERANCE_AXES` order)."""

    spacing_m: float
    integrator: str
    dt_factor: float
    tolerances: tuple = ()

    @property
    def id(self) -> str:
        """``h1_hht_dt0.1`` or, with tolerances, ``h1_hht_dt0.1_cg1e-06``: a folder name."""
        parts = [f"h{_num(self.spacing_m)}", self.integrator, f"dt{_num(self.dt_factor)}"]
        parts += [f"{AXES[a][2]}{_num(v)}" for a, v in self.tolerances]
        return "_".join(parts)

    def axis_values(self) -> dict:
        out = {"spacing_m": self.spacing_m, "integrator": self.integrator,
               "dt_factor": self.dt_factor}
        out.update(dict(self.tolerances))
        return out

    def overrides(self) -> dict[str, object]:
        """``{"section.key": value}`` of this setting (base config keys it changes)."""
        return {f"{AXES[a][0]}.{AXES[a][1]}": v for a, v in self.axis_values().items()}


@dataclass
class PlannedSetting:
    setting: Setting
    grids: list[str] = field(default_factory=list)
    is_reference: bool = False

    @property
    def id(self) -> str:
        return self.setting.id


def make_setting(base: Mapping, values: Mapping) -> Setting:
    """The :class:`Setting` of grid point ``values`` (axis -> value) over ``base``:
    tolerance axes equal to the base value, or unused by the integrator, are dropped."""
    integ = str(values["integrator"])
    tol = []
    for a in TOLERANCE_AXES:
        if a not in values or a in UNUSED_AXES[integ]:
            continue
        sec, key, _ = AXES[a]
        v = values[a]
        v = int(v) if a == "newton_max_iter" else float(v)
        if v != base[sec][key]:
            tol.append((a, v))
    return Setting(float(values["spacing_m"]), integ, float(values["dt_factor"]), tuple(tol))


def reference_setting(cfg: Mapping, spacing_m: float) -> Setting:
    ref = cfg["tradeoff"]["reference"]
    return Setting(float(spacing_m), ref["integrator"], float(ref["dt_factor"]), ())


def check_grids(section: Mapping) -> None:
    """Checks the schema cannot word clearly: grid names and the required axes."""
    grids = section.get("grids") or {}
    for name, grid in grids.items():
        if not _GRID_NAME.match(str(name)):
            raise ConfigError(f"config key 'tradeoff.grids.{name}': a grid name must be lower "
                              f"case letters, digits and _, starting with a letter")
        if name == REFERENCE_GRID:
            raise ConfigError(f"config key 'tradeoff.grids.{name}': the name '{REFERENCE_GRID}' "
                              f"is reserved for the reference runs (tradeoff.reference)")
        if not isinstance(grid, Mapping):
            raise ConfigError(f"config key 'tradeoff.grids.{name}' must be a mapping of axes "
                              f"to lists of values")
        missing = [a for a in REQUIRED_AXES if a not in grid]
        if missing:
            raise ConfigError(f"config key 'tradeoff.grids.{name}' lacks the axis/axes "
                              f"{', '.join(missing)} (required: {', '.join(REQUIRED_AXES)})")


def plan(cfg: Mapping) -> list[PlannedSetting]:
    """Every setting of the study (the union of the grids plus the reference at each spacing).

    Ordered by spacing (as first listed), integrator (:data:`INTEGRATORS`), dt factor
    (largest first) and tolerances. Raises :class:`ConfigError` if two different grid
    points would get the same id.
    """
    t = cfg["tradeoff"]
    check_grids(t)
    base = base_config(cfg)
    found: dict[str, PlannedSetting] = {}
    spacings: list[float] = []

    def add(setting: Setting, grid: str, reference=False):
        ps = found.get(setting.id)
        if ps is None:
            ps = found[setting.id] = PlannedSetting(setting)
        elif ps.setting != setting:
            raise ConfigError(f"tradeoff.grids: settings {ps.setting} and {setting} would share "
                              f"the id {setting.id!r}; give the values fewer digits")
        if grid not in ps.grids:
            ps.grids.append(grid)
        ps.is_reference |= reference

    for name, grid in t["grids"].items():
        axes = [a for a in AXES if a in grid]
        for combo in itertools.product(*(grid[a] for a in axes)):
            s = make_setting(base, dict(zip(axes, combo)))
            if s.spacing_m not in spacings:
                spacings.append(s.spacing_m)
            add(s, name)
    for h in spacings:
        add(reference_setting(cfg, h), REFERENCE_GRID, reference=True)
    order = {h: k for k, h in enumerate(spacings)}
    return sorted(found.values(), key=lambda p: (
        order[p.setting.spacing_m], INTEGRATORS.index(p.setting.integrator),
        -p.setting.dt_factor, p.setting.tolerances))


def spacings(cfg: Mapping) -> list[float]:
    out: list[float] = []
    for p in plan(cfg):
        if p.setting.spacing_m not in out:
            out.append(p.setting.spacing_m)
    return out


def spacing_id(spacing_m: float) -> str:
    return f"h{_num(spacing_m)}"


# --------------------------------------------------------------------------- configs

def read_tradeoff_file(path: str | os.PathLike) -> dict:
    """The ``tradeoff`` section of a trade-off config file (which holds nothing else)."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"trade-off config file {str(p)!r} does not exist")
    raw = read_yaml(p.read_text()) or {}
    if not isinstance(raw, dict):
        raise ConfigError(f"trade-off config file {str(p)!r} must hold a mapping")
    other = sorted(set(raw) - {"tradeoff"})
    if other:
        raise ConfigError(f"trade-off config file {str(p)!r} may hold only a 'tradeoff' section, "
                          f"it has {', '.join(repr(o) for o in other)}: the physics of the "
                          f"trade-off runs is the main config (config/config.yaml, --configfile, "
                          f"--config)")
    section = raw.get("tradeoff") or {}
    if not isinstance(section, dict):
        raise ConfigError(f"trade-off config file {str(p)!r}: 'tradeoff' must be a mapping")
    return section


def resolve_tradeoff_config(config: Mapping, tradeoff_file: str | os.PathLike | None = None) -> dict:
    """The resolved config of a trade-off study.

    ``config`` is the base (the physics, e.g. Snakemake's config: config/config.yaml plus
    --configfile/--config); the ``tradeoff`` section is ``tradeoff_file``'s, with the keys
    of ``config["tradeoff"]`` (if any) laid over it one by one (a key given replaces the
    file's value whole: a ``grids`` given replaces all the file's grids).
    """
    raw = copy.deepcopy(dict(config))
    section: dict = {}
    if tradeoff_file is not None:
        section.update(read_tradeoff_file(tradeoff_file))
    given = raw.get("tradeoff") or {}
    if not isinstance(given, Mapping):
        raise ConfigError("config key 'tradeoff' must be a mapping")
    section.update(copy.deepcopy(dict(given)))
    check_grids(section)
    raw["tradeoff"] = section
    return resolve_config(raw)


def base_config(cfg: Mapping) -> dict:
    """The config every trade-off run starts from (no ``tradeoff`` section): the
    physics of ``cfg`` on the trade-off's sheet, velocity and end time, solver set to
    the reference (every run overrides it)."""
    t = cfg["tradeoff"]
    out = {k: copy.deepcopy(v) for k, v in cfg.items() if k not in ("tradeoff", "study")}
    out["study"] = {"seed": int(t["seed"]), "velocities_m_s": [float(t["velocity_m_s"])]}
    out["sheet"]["length_m"] = float(t["length_m"])
    out["sheet"]["width_m"] = float(t["width_m"])
    out["loading"]["end_time_s"] = float(t["end_time_s"])
    out["solver"]["integrator"] = t["reference"]["integrator"]
    out["solver"]["dt_factor"] = float(t["reference"]["dt_factor"])
    return resolve_config(out)


def dt_s(base: Mapping, setting: Setting) -> float:
    mat = base["material"]
    return setting.dt_factor * critical_time(setting.spacing_m, mat["density_kg_m3"],
                                             mat["youngs_modulus_Pa"])


def record_every(base: Mapping, setting: Setting, interval_s: float) -> int:
    """History rows about every ``interval_s``: ``max(1, round(interval_s / dt))`` steps."""
    return max(1, int(round(interval_s / dt_s(base, setting))))


def run_overrides(cfg: Mapping, setting: Setting) -> list[str]:
    """The ``--set key=value`` strings that turn the base config into this setting's run."""
    base = base_config(cfg)
    sets = [f"{k}={_yaml_value(v)}" for k, v in setting.overrides().items()]
    sets.append(f"solver.record_every={record_every(base, setting, cfg['tradeoff']['record_interval_s'])}")
    return sets


def _yaml_value(v) -> str:
    if isinstance(v, str):
        return v
    return _num(v) if isinstance(v, (int, np.integer)) else repr(float(v))


def run_config(cfg: Mapping, setting: Setting) -> dict:
    """The resolved config of one run of ``setting``."""
    from .config import apply_overrides

    return resolve_config(apply_overrides(base_config(cfg), run_overrides(cfg, setting)))


def sheet_seed(cfg: Mapping, sheet_index: int) -> int:
    """Seed of sheet ``sheet_index`` (the same at every spacing)."""
    return realisation_seed(int(cfg["tradeoff"]["seed"]), 0, int(sheet_index))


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
    from .config import apply_overrides
    from .sampling import sample_sheet
    from .scene import build_scene
    from .simulate import simulate

    h = cfg["sheet"]["spacing_m"]
    try:
        small = resolve_config(apply_overrides(dict(cfg), [
            f"sheet.length_m={3 * h!r}", f"sheet.width_m={2 * h!r}", "solver.n_snapshots=0",
            "solver.record_every=1"]))
        scene = build_scene(small, sample_sheet(small, 0), float(cfg["study"]["velocities_m_s"][0]))
        simulate(scene, n_steps=3, raise_on_divergence=False)
    except Exception:  # noqa: BLE001 - only a warm-up
        pass


# --------------------------------------------------------------------------- metrics

#: Columns of a run's one-row summary the table needs.
_RUN_COLUMNS = ("status", "reason", "peak_force_N", "time_of_peak_s", "n_broken", "n_nodes",
                "n_elements", "n_steps", "runtime_s", "setup_s", "dt_s", "spacing_m",
                "integrator", "energy_residual_J", "energy_residual_rel",
                "solver_iterations_per_step")
_HISTORY_COLUMNS = ("time_s", "force_normal_N", "energy_residual_J", "external_work_J",
                    "initial_energy_J", "fracture_energy_J")

TABLE_COLUMNS = [
    "setting", "grids", "is_reference", "sheet", "seed", "spacing_m", "integrator", "dt_factor",
    "dt_s", *TOLERANCE_AXES, "velocity_m_s", "end_time_s", "n_nodes", "n_elements", "n_steps",
    "status", "reason", "peak_force_N", "time_of_peak_s", "n_broken", "fracture_energy_J",
    "reference_setting", "reference_status", "peak_force_rel_error", "time_of_peak_rel_error",
    "force_l2_rel_error", "force_l2_smooth_rel_error", "energy_balance_error",
    "energy_residual_rel", "energy_residual_max_rel", "energy_gain_max_rel", "wall_time_s",
    "runtime_s", "setup_s", "cpu_time_s", "cost_s", "time_per_step_s",
    "solver_iterations_per_step", "peak_memory_MB",
    "run_memory_MB", "peak_force_rel_diff_vs_finest", "time_of_peak_rel_diff_vs_finest",
    "run_dir",
]


def _uniform_grid(t_end: float, step: float) -> np.ndarray:
    n = int(math.floor(t_end / step + 1e-9))
    return np.arange(n + 1) * step


def _moving_average(f: np.ndarray, window: int) -> np.ndarray:
    if window <= 1:
        return f
    c = np.concatenate([[0.0], np.cumsum(f)])
    half = window // 2
    idx = np.arange(f.size)
    lo = np.clip(idx - half, 0, f.size)
    hi = np.clip(idx + half + 1, 0, f.size)
    return (c[hi] - c[lo]) / (hi - lo)


def force_errors(history: pd.DataFrame, reference: pd.DataFrame, step_s: float,
                 smoothing_s: float = 0.0) -> tuple[float, float]:
    """(L2, smoothed L2) relative error of ``history``'s normal force against ``reference``'s.

    Both are interpolated linearly onto ``0, step_s, 2 step_s, ...`` up to the earlier
    of their ends; the error is ``||F - F_ref|| / ||F_ref||``; the smoothed one compares
    moving averages over ``smoothing_s`` (NaN when ``smoothing_s`` is 0). NaN if the
    reference force is zero throughout.
    """
    t1, f1 = history["time_s"].to_numpy(float), history["force_normal_N"].to_numpy(float)
    t0, f0 = reference["time_s"].to_numpy(float), reference["force_normal_N"].to_numpy(float)
    k1, k0 = np.isfinite(t1) & np.isfinite(f1), np.isfinite(t0) & np.isfinite(f0)
    t1, f1, t0, f0 = t1[k1], f1[k1], t0[k0], f0[k0]
    if t1.size < 2 or t0.size < 2:
        return math.nan, math.nan
    grid = _uniform_grid(min(t1[-1], t0[-1]), step_s)
    a, b = np.interp(grid, t1, f1), np.interp(grid, t0, f0)
    norm = float(np.sqrt(np.sum(b * b)))
    if norm == 0.0:
        return math.nan, math.nan
    l2 = float(np.sqrt(np.sum((a - b) ** 2)) / norm)
    if smoothing_s <= 0:
        return l2, math.nan
    w = max(1, int(round(smoothing_s / step_s)))
    sa, sb = _moving_average(a, w), _moving_average(b, w)
    ns = float(np.sqrt(np.sum(sb * sb)))
    return l2, (float(np.sqrt(np.sum((sa - sb) ** 2)) / ns) if ns > 0 else math.nan)


def _text(value) -> str:
    return "" if value is None or (isinstance(value, float) and math.isnan(value)) else str(value)


def _energy_columns(history: pd.DataFrame | None) -> dict:
    if history is None or history.empty:
        return {"energy_residual_max_rel": math.nan, "energy_gain_max_rel": math.nan,
                "fracture_energy_J": math.nan}
    res = history["energy_residual_J"].to_numpy(float)
    put_in = (history["external_work_J"] + history["initial_energy_J"]).to_numpy(float)
    scale = float(np.nanmax(np.abs(put_in))) if np.isfinite(put_in).any() else math.nan
    if not scale > 0:
        return {"energy_residual_max_rel": math.nan, "energy_gain_max_rel": math.nan,
                "fracture_energy_J": float(history["fracture_energy_J"].iloc[-1])}
    return {"energy_residual_max_rel": float(np.nanmax(np.abs(res)) / scale),
            "energy_gain_max_rel": float(max(np.nanmax(res), 0.0) / scale),
            "fracture_energy_J": float(history["fracture_energy_J"].iloc[-1])}


def read_run(run_dir: str | os.PathLike) -> tuple[dict, pd.DataFrame | None]:
    """One trade-off run folder: (its summary merged with its tradeoff_run row, its history or None)."""
    d = Path(run_dir)
    summary = read_parquet_checked(d / "summary.parquet", _RUN_COLUMNS).iloc[0].to_dict()
    extra = read_parquet_checked(d / RUN_ROW_FILE, ("setting", "sheet")).iloc[0].to_dict()
    row = {**summary, **extra, "run_dir": str(d)}
    hist_path = d / "history.parquet"
    history = read_parquet_checked(hist_path, _HISTORY_COLUMNS) if hist_path.exists() else None
    return row, history


def tradeoff_table(cfg: Mapping, run_dirs: Iterable[str | os.PathLike]) -> pd.DataFrame:
    """The trade-off table: one row per (setting, sheet) of :func:`plan`, with the metrics.

    Raises ``ValueError`` if a planned run is missing, or a folder holds a run the plan
    does not have (a stale folder of another config).
    """
    t = cfg["tradeoff"]
    base = base_config(cfg)
    planned = {p.id: p for p in plan(cfg)}
    rows, hists = {}, {}
    for d in run_dirs:
        row, hist = read_run(d)
        key = (str(row["setting"]), int(row["sheet"]))
        if key[0] not in planned or not (0 <= key[1] < t["sheets"]):
            raise ValueError(f"run folder {str(d)!r} holds setting {key[0]!r}, sheet {key[1]}, "
                             f"which this trade-off config does not plan")
        if key in rows:
            raise ValueError(f"setting {key[0]!r}, sheet {key[1]} appears twice ({rows[key]['run_dir']!r}, "
                             f"{str(d)!r})")
        rows[key], hists[key] = row, hist
    missing = [(s, k) for s in planned for k in range(t["sheets"]) if (s, k) not in rows]
    if missing:
        listed = ", ".join(f"{s} sheet {k}" for s, k in missing[:8])
        raise ValueError(f"{len(missing)} planned trade-off run(s) missing: {listed}"
                         + (" ..." if len(missing) > 8 else ""))
    out = []
    for (sid, k), row in rows.items():
        p = planned[sid]
        s = p.setting
        ref = reference_setting(cfg, s.spacing_m)
        ref_row, ref_hist = rows[(ref.id, k)], hists[(ref.id, k)]
        hist = hists[(sid, k)]
        ok = row["status"] == "ok"
        ref_ok = ref_row["status"] == "ok"
        values = {a: base[AXES[a][0]][AXES[a][1]] for a in TOLERANCE_AXES}
        values.update(dict(s.tolerances))
        r = {"setting": sid, "grids": ",".join(p.grids), "is_reference": p.is_reference,
             "sheet": k, "seed": int(row.get("seed", sheet_seed(cfg, k))),
             "spacing_m": s.spacing_m, "integrator": s.integrator, "dt_factor": s.dt_factor,
             "dt_s": dt_s(base, s), **values,
             "velocity_m_s": float(t["velocity_m_s"]), "end_time_s": float(t["end_time_s"]),
             "status": str(row["status"]), "reason": _text(row.get("reason")),
             "reference_setting": ref.id, "reference_status": str(ref_row["status"]),
             "run_dir": row["run_dir"]}
        for c in ("n_nodes", "n_elements", "n_steps", "n_broken", "runtime_s", "setup_s",
                  "cpu_time_s", "solver_iterations_per_step", "peak_memory_MB", "run_memory_MB",
                  "energy_residual_rel"):
            r[c] = float(row.get(c, math.nan)) if row.get(c) is not None else math.nan
        r["peak_force_N"] = float(row["peak_force_N"]) if ok else math.nan
        r["time_of_peak_s"] = float(row["time_of_peak_s"]) if ok else math.nan
        r["wall_time_s"] = r["runtime_s"] + r["setup_s"]
        steps = r["n_steps"]
        r["time_per_step_s"] = r["runtime_s"] / steps if steps and steps > 0 else math.nan
        r.update(_energy_columns(hist))
        r["energy_balance_error"] = abs(r["energy_residual_rel"])
        errs = dict(peak_force_rel_error=math.nan, time_of_peak_rel_error=math.nan,
                    force_l2_rel_error=math.nan, force_l2_smooth_rel_error=math.nan)
        if ok and ref_ok:
            f0, t0 = float(ref_row["peak_force_N"]), float(ref_row["time_of_peak_s"])
            if f0 > 0:
                errs["peak_force_rel_error"] = abs(r["peak_force_N"] - f0) / f0
            if t0 > 0:
                errs["time_of_peak_rel_error"] = abs(r["time_of_peak_s"] - t0) / t0
            if hist is not None and ref_hist is not None:
                l2, l2s = force_errors(hist, ref_hist, t["record_interval_s"], t["smoothing_s"])
                errs.update(force_l2_rel_error=l2, force_l2_smooth_rel_error=l2s)
        r.update(errs)
        out.append(r)
    table = pd.DataFrame(out)
    table["cost_s"] = table[COST_COLUMNS[t["time_measure"]]]
    # the spacing as a model change: each run against the finest spacing's mean reference
    finest = min(spacings(cfg))
    ref_f = table[(table.setting == reference_setting(cfg, finest).id) & (table.status == "ok")]
    mf, mt = ref_f["peak_force_N"].mean(), ref_f["time_of_peak_s"].mean()
    table["peak_force_rel_diff_vs_finest"] = table["peak_force_N"] / mf - 1.0 if mf > 0 else math.nan
    table["time_of_peak_rel_diff_vs_finest"] = table["time_of_peak_s"] / mt - 1.0 if mt > 0 else math.nan
    order = {sid: n for n, sid in enumerate(planned)}
    table["_o"] = table["setting"].map(order)
    table = table.sort_values(["_o", "sheet"], kind="stable").drop(columns="_o").reset_index(drop=True)
    for c in ("sheet", "seed"):
        table[c] = table[c].astype("int64")
    for c in ("n_nodes", "n_elements", "n_steps", "n_broken"):
        table[c] = table[c].astype("Int64") if table[c].isna().any() else table[c].astype("int64")
    table["is_reference"] = table["is_reference"].astype(bool)
    return table[TABLE_COLUMNS]


def setting_summary(table: pd.DataFrame) -> pd.DataFrame:
    """One row per setting: mean/max errors and mean cost over the sheets, and how many ran ok."""
    g = table.groupby("setting", sort=False)
    first = g.first()
    out = pd.DataFrame({
        "spacing_m": first["spacing_m"], "integrator": first["integrator"],
        "dt_factor": first["dt_factor"], "grids": first["grids"],
        "is_reference": first["is_reference"],
        "tolerances": [_tolerance_label(s) for s in first.index],
        "n_sheets": g.size(), "n_ok": g["status"].apply(lambda s: int((s == "ok").sum())),
        "peak_force_error_mean": g["peak_force_rel_error"].mean(),
        "peak_force_error_max": g["peak_force_rel_error"].max(),
        "time_of_peak_error_mean": g["time_of_peak_rel_error"].mean(),
        "force_l2_error_mean": g["force_l2_rel_error"].mean(),
        "force_l2_smooth_error_mean": g["force_l2_smooth_rel_error"].mean(),
        "energy_balance_error_max": g["energy_balance_error"].max(),
        "energy_gain_max": g["energy_gain_max_rel"].max(),
        "wall_time_mean_s": g["wall_time_s"].mean(),
        "cpu_time_mean_s": g["cpu_time_s"].mean(),
        "cost_mean_s": g["cost_s"].mean(),
        "peak_memory_max_MB": g["peak_memory_MB"].max(),
        "status": g["status"].apply(lambda s: ",".join(sorted(set(s)))),
        "reason": g["reason"].apply(lambda s: next((x for x in s if x), "")),
    })
    out.index.name = "setting"
    return out.reset_index()


def _tolerance_label(setting_id: str) -> str:
    parts = setting_id.split("_")[3:]
    return " ".join(parts)


def spacing_table(table: pd.DataFrame) -> pd.DataFrame:
    """The spacing as a model change: per (spacing, setting) run at every spacing, statistics over the sheets.

    Settings are those with the same (integrator, dt factor, tolerances) at every spacing
    of the table (the reference among them). ``*_rel_diff_vs_finest`` compare the mean
    with the same setting's mean at the finest spacing.
    """
    t = table.copy()
    t["key"] = [s.split("_", 1)[1] for s in t["setting"]]
    hs = sorted(t["spacing_m"].unique())
    common = [k for k, g in t.groupby("key", sort=False) if set(g["spacing_m"]) == set(hs)]
    rows = []
    for key in common:
        g = t[t["key"] == key]
        fin = g[(g.spacing_m == hs[0]) & (g.status == "ok")]
        for h in sorted(hs, reverse=True):
            gh = g[g.spacing_m == h]
            ok = gh[gh.status == "ok"]
            frac = ok["n_broken"].astype(float) / ok["n_elements"].astype(float)
            row = {"spacing_m": float(h), "setting_key": key, "setting": gh["setting"].iloc[0],
                   "is_reference": bool(gh["is_reference"].iloc[0]),
                   "integrator": gh["integrator"].iloc[0], "dt_factor": float(gh["dt_factor"].iloc[0]),
                   "n_sheets": len(gh), "n_ok": len(ok),
                   "n_nodes": float(gh["n_nodes"].astype(float).mean()),
                   "n_elements": float(gh["n_elements"].astype(float).mean()),
                   "peak_force_mean_N": ok["peak_force_N"].mean(),
                   "peak_force_std_N": ok["peak_force_N"].std(ddof=1) if len(ok) > 1 else math.nan,
                   "peak_force_min_N": ok["peak_force_N"].min(),
                   "peak_force_max_N": ok["peak_force_N"].max(),
                   "time_of_peak_mean_s": ok["time_of_peak_s"].mean(),
                   "time_of_peak_std_s": ok["time_of_peak_s"].std(ddof=1) if len(ok) > 1 else math.nan,
                   "broken_fraction_mean": frac.mean(),
                   "fracture_energy_mean_J": ok["fracture_energy_J"].mean(),
                   "wall_time_mean_s": gh["wall_time_s"].mean(),
                   "cpu_time_mean_s": gh["cpu_time_s"].mean(),
                   "peak_memory_mean_MB": gh["peak_memory_MB"].mean()}
            for q, col in (("peak_force", "peak_force_N"), ("time_of_peak", "time_of_peak_s"),
                           ("fracture_energy", "fracture_energy_J")):
                m0 = fin[col].mean()
                row[f"{q}_rel_diff_vs_finest"] = ok[col].mean() / m0 - 1.0 if m0 > 0 else math.nan
            rows.append(row)
    return pd.DataFrame(rows)


def recommend(table: pd.DataFrame, targets: Sequence[float],
              max_energy_gain: float = math.inf) -> pd.DataFrame:
    """The cheapest setting per spacing whose worst peak-force error over the sheets is within each target.

    Candidates: the settings that ran ``ok`` on every sheet without creating more than
    ``max_energy_gain`` (fraction of the energy put in, worst over the history and the
    sheets), the reference among them (error 0 by definition; it is picked when nothing
    cheaper meets the target).
    Columns: spacing_m, target, setting (empty when none qualifies), integrator,
    dt_factor, tolerances, peak_force_error_max, force_l2_smooth_error_mean,
    cost_mean_s (mean ``cost_s``: wall or CPU time, ``tradeoff.time_measure``), speedup
    (reference cost / this one).
    """
    st = setting_summary(table)
    rows = []
    for h in sorted(st["spacing_m"].unique(), reverse=True):
        g = st[st.spacing_m == h]
        ref = g[g.is_reference]
        ref_wall = float(ref["cost_mean_s"].iloc[0]) if len(ref) else math.nan
        cand = g[(g.n_ok == g.n_sheets) & (g.energy_gain_max <= max_energy_gain)]
        for e in targets:
            ok = cand[cand["peak_force_error_max"] <= e].sort_values("cost_mean_s", kind="stable")
            row = {"spacing_m": float(h), "target": float(e), "reference_cost_s": ref_wall}
            if len(ok):
                b = ok.iloc[0]
                row.update(setting=b["setting"], is_reference=bool(b["is_reference"]),
                       integrator=b["integrator"],
                           dt_factor=float(b["dt_factor"]), tolerances=b["tolerances"],
                           peak_force_error_max=float(b["peak_force_error_max"]),
                           force_l2_smooth_error_mean=float(b["force_l2_smooth_error_mean"]),
                           cost_mean_s=float(b["cost_mean_s"]),
                           speedup=ref_wall / float(b["cost_mean_s"]))
            else:
                row.update(setting="", is_reference=False, integrator="", dt_factor=math.nan,
                           tolerances="",
                           peak_force_error_max=math.nan, force_l2_smooth_error_mean=math.nan,
                           cost_mean_s=math.nan, speedup=math.nan)
            rows.append(row)
    return pd.DataFrame(rows)


def _dt_label(f: float) -> str:
    if f >= 1:
        return f"{f:g} T_crit"
    inv = 1.0 / f
    return f"T_crit/{inv:.0f}" if abs(inv - round(inv)) < 1e-6 else f"{f:g} T_crit"


def recommendation_markdown(cfg: Mapping, table: pd.DataFrame) -> str:
    """The README table: setting per spacing and peak-force error target, plus the errors by dt."""
    t = cfg["tradeoff"]
    gain_tol = float(t["max_energy_gain"])
    rec = recommend(table, t["targets"], gain_tol)
    st = setting_summary(table)
    ref = t["reference"]
    measure_key = t["time_measure"]
    measure = {"wall": "wall", "cpu": "CPU"}[measure_key]
    lines = [
        f"Trade-off study: {t['sheets']} seeded sheet(s) of {t['length_m']:g} m x {t['width_m']:g} m "
        f"per spacing, v = {t['velocity_m_s']:g} m/s, {t['end_time_s']:g} s; errors against the "
        f"reference ({ref['integrator']} at {_dt_label(ref['dt_factor'])}) on the same sheet, "
        f"worst over the sheets; {measure} time: mean over the sheets, {COST_NOTES[measure_key]} "
        f"(one core). Candidates ran on every sheet and created at most {100 * gain_tol:g} % of "
        f"the energy put in (tradeoff.max_energy_gain).",
        "",
        f"| spacing h | peak-force error | setting | dt | worst error | {measure} time "
        f"| speed-up vs reference |",
        "|---|---|---|---|---|---|---|",
    ]
    for _, r in rec.iterrows():
        if r["setting"]:
            tol = f" ({r['tolerances']})" if r["tolerances"] else ""
            tol += " (the reference)" if r["is_reference"] else ""
            lines.append(f"| {r['spacing_m']:g} m | <= {100 * r['target']:g} % | {r['integrator']}{tol} | "
                         f"{_dt_label(r['dt_factor'])} | {100 * r['peak_force_error_max']:.2f} % | "
                         f"{r['cost_mean_s']:.1f} s | {r['speedup']:.1f}x |")
        else:
            lines.append(f"| {r['spacing_m']:g} m | <= {100 * r['target']:g} % | none (the reference "
                         f"failed) | | | | |")
    lines += ["", "Mean peak-force error (%) by time step, base tolerances (failed/diverged: the "
              f"run's status on some sheet; E+n: created n % of the energy put in, above "
              f"{100 * gain_tol:g} %):", ""]
    base_rows = st[st.tolerances == ""]
    dts = sorted(base_rows["dt_factor"].unique(), reverse=True)
    lines.append("| h | integrator | " + " | ".join(_dt_label(d) for d in dts) + " |")
    lines.append("|---|---|" + "---|" * len(dts))
    base_rows = base_rows.assign(_h=-base_rows["spacing_m"],
                                 _i=base_rows["integrator"].map(INTEGRATORS.index))
    for (_, _, h, integ), g in base_rows.groupby(["_h", "_i", "spacing_m", "integrator"]):
        cells = []
        for d in dts:
            c = g[g.dt_factor == d]
            if not len(c):
                cells.append("")
            elif c["n_ok"].iloc[0] < c["n_sheets"].iloc[0]:
                cells.append(c["status"].iloc[0].replace("ok,", "").replace(",ok", ""))
            elif c["is_reference"].iloc[0]:
                cells.append("ref")
            else:
                cell = f"{100 * c['peak_force_error_mean'].iloc[0]:.2g}"
                gain = float(c["energy_gain_max"].iloc[0])
                cells.append(cell + (f" (E+{100 * gain:.0f})" if gain > gain_tol else ""))
        lines.append(f"| {h:g} m | {integ} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_tables(cfg: Mapping, run_dirs: Iterable[str | os.PathLike], table_path, spacing_path,
                 relative_to=None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Compute and write the trade-off table and the spacing table (atomic Parquet, with provenance)."""
    from . import __version__

    table = tradeoff_table(cfg, run_dirs)
    if relative_to is not None:
        table["run_dir"] = [os.path.relpath(d, relative_to) for d in table["run_dir"]]
    spacing = spacing_table(table)
    meta = {"icelattice_version": __version__, "config_hash": config_hash(cfg), "config": cfg}
    write_parquet_atomic(table, table_path, meta | {"table": "tradeoff"})
    write_parquet_atomic(spacing, spacing_path, meta | {"table": "tradeoff_spacing"})
    return table, spacing


# --------------------------------------------------------------------------- plots

_MARKERS = ["o", "s", "^", "D", "v", "P", "X"]


def _colours():
    import seaborn as sns

    pal = sns.color_palette("colorblind", 3)
    return dict(zip(INTEGRATORS, pal))


def _save(fig, path) -> Path:
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.png")
    try:
        fig.savefig(tmp, dpi=150, bbox_inches="tight")
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        if tmp.exists():
            tmp.unlink()
    return path


def _pareto_front(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Indices of the non-dominated points (smaller x and y are better), by increasing x."""
    order = np.argsort(x, kind="stable")
    front, best = [], np.inf
    for i in order:
        if y[i] < best:
            front.append(i)
            best = y[i]
    return np.array(front, dtype=int)


def plot_pareto(table: pd.DataFrame, path, measure: str = "wall") -> Path:
    """Error against the cost of a run (log-log; ``measure``: "wall" or "cpu" time, as the
    table's ``cost_s``), one colour per integrator, one marker per spacing."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import seaborn as sns
    from matplotlib.lines import Line2D
    from matplotlib.ticker import NullFormatter

    sns.set_theme(style="whitegrid", context="notebook")
    st = setting_summary(table)
    col = _colours()
    hs = sorted(st["spacing_m"].unique(), reverse=True)
    mk = {h: _MARKERS[k % len(_MARKERS)] for k, h in enumerate(hs)}
    panels = [("peak_force_error_mean", "peak_force_rel_error", "relative error of the peak force"),
              ("force_l2_smooth_error_mean", "force_l2_smooth_rel_error",
               "relative L2 error of the force history\n(moving average)"),
              ("force_l2_error_mean", "force_l2_rel_error", "relative L2 error of the force history (raw)")]
    fig, axes = plt.subplots(1, 3, figsize=(17, 5.4), layout="constrained")
    plotted = st[(~st.is_reference) & (st.n_ok > 0)]
    n_failed = int((st.n_ok < st.n_sheets).sum())
    for ax, (mean_col, run_col, label) in zip(axes, panels):
        ok = table[(table.status == "ok") & (~table.is_reference)]
        floor = 1e-6
        for h in hs:
            s = plotted[(plotted.spacing_m == h) & np.isfinite(plotted[mean_col])]
            for integ in INTEGRATORS:
                si = s[s.integrator == integ]
                if len(si):
                    ax.scatter(si["cost_mean_s"], np.maximum(si[mean_col], floor), s=46,
                               marker=mk[h], color=col[integ], edgecolor="black", linewidth=0.5,
                               zorder=4)
                runs = ok[(ok.spacing_m == h) & (ok.integrator == integ)]
                ax.scatter(runs["cost_s"], np.maximum(runs[run_col], floor), s=10,
                           marker=mk[h], color=col[integ], alpha=0.3, linewidth=0, zorder=3)
            if len(s):
                fr = _pareto_front(s["cost_mean_s"].to_numpy(float), s[mean_col].to_numpy(float))
                xs = s["cost_mean_s"].to_numpy(float)[fr]
                ys = np.maximum(s[mean_col].to_numpy(float)[fr], floor)
                ax.step(xs, ys, where="post", color="0.35", lw=1.0, ls="--", zorder=2)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(COST_LABELS[measure])
        ax.set_ylabel(label)
    handles = [Line2D([], [], ls="", marker="o", color=col[i], markeredgecolor="black",
                      label=i) for i in INTEGRATORS if i in set(st.integrator)]
    handles += [Line2D([], [], ls="", marker=mk[h], color="0.6", markeredgecolor="black",
                       label=f"h = {h:g} m") for h in hs]
    handles += [Line2D([], [], ls="--", color="0.35", label="Pareto front per spacing"),
                Line2D([], [], ls="", marker="o", color="0.5", alpha=0.35, markersize=4,
                       label="single sheets (large: mean)")]
    axes[-1].legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9)
    ref = table[table.is_reference]["setting"].iloc[0] if table.is_reference.any() else "?"
    ref_label = ref.split("_", 1)[1].replace("_dt", " at dt/T_crit = ")
    fig.suptitle("Speed against accuracy: every setting vs the reference on the same sheet "
                 f"({ref_label}, at each spacing)"
                 + (f"; {n_failed} setting(s) failed or diverged on some sheet (left out)"
                    if n_failed else ""),
                 fontsize=11)
    return _save(fig, path)


def plot_convergence(table: pd.DataFrame, path) -> Path:
    """Errors against dt / T_crit per integrator (base tolerances), one column per spacing."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import seaborn as sns
    from matplotlib.lines import Line2D

    sns.set_theme(style="whitegrid", context="notebook")
    col = _colours()
    st = setting_summary(table)
    st = st[st.tolerances == ""]
    hs = sorted(st["spacing_m"].unique(), reverse=True)
    metrics = [("peak_force_error_mean", "peak force\nrel. error"),
               ("time_of_peak_error_mean", "time of peak\nrel. error"),
               ("force_l2_smooth_error_mean", "force history\nL2 error (smoothed)"),
               ("energy_balance_error_max", "|energy residual|\n/ work (worst sheet)")]
    fig, axes = plt.subplots(len(metrics), len(hs), figsize=(4.3 * len(hs), 2.5 * len(metrics)),
                             sharex=True, sharey="row", squeeze=False, layout="constrained")
    floor = 1e-6
    for j, h in enumerate(hs):
        sh = st[st.spacing_m == h]
        for i, (c, label) in enumerate(metrics):
            ax = axes[i, j]
            for integ in INTEGRATORS:
                si = sh[sh.integrator == integ].sort_values("dt_factor")
                if not len(si):
                    continue
                good = si[(si.n_ok == si.n_sheets) & ~si.is_reference]
                ax.plot(good["dt_factor"], np.maximum(good[c].to_numpy(float), floor), "-o",
                        color=col[integ], ms=4, lw=1.3)
                bad = si[si.n_ok < si.n_sheets]
                if len(bad):
                    ax.scatter(bad["dt_factor"], np.full(len(bad), 1.0), marker="x", s=40,
                               color=col[integ], zorder=5, clip_on=False)
            ax.set_xscale("log")
            ax.set_yscale("log")
            if j == 0:
                ax.set_ylabel(label)
            if i == 0:
                ax.set_title(f"h = {h:g} m")
            if i == len(metrics) - 1:
                ax.set_xlabel("dt / T_crit")
    handles = [Line2D([], [], color=col[i], marker="o", label=i) for i in INTEGRATORS
               if i in set(st.integrator)]
    handles.append(Line2D([], [], ls="", marker="x", color="0.3",
                          label="failed/diverged on a sheet (drawn at 1)"))
    axes[0, -1].legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=9)
    fig.suptitle("Time-step convergence at each spacing: mean over the sheets, against the "
                 "reference on the same sheet", fontsize=11)
    return _save(fig, path)


def plot_spacing(table: pd.DataFrame, spacing: pd.DataFrame, path, results_dir=None) -> Path:
    """The spacing as a model change: peak force, time of peak, broken fraction against h, and
    the reference force histories of sheet 0 at each spacing."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import seaborn as sns
    from matplotlib.ticker import FuncFormatter, NullFormatter

    sns.set_theme(style="whitegrid", context="notebook")
    col = _colours()
    fig = plt.figure(figsize=(15, 8.5), layout="constrained")
    gs = fig.add_gridspec(2, 3)
    panels = [("peak_force_N", 1e6, "peak force (MN)"), ("time_of_peak_s", 1.0, "time of peak (s)"),
              ("broken_fraction", 1.0, "broken fraction of the elements")]
    t = table.copy()
    t["broken_fraction"] = t["n_broken"].astype(float) / t["n_elements"].astype(float)
    keys = list(dict.fromkeys(spacing["setting_key"])) if len(spacing) else []
    # the reference first, then the paper's setting and two more run at every spacing
    ref_keys = [k for k in keys if spacing[spacing.setting_key == k]["is_reference"].any()]
    preferred = [k for k in ("hht_dt0.1", "explicit_dt0.1", "hht-newton_dt0.1") if k in keys]
    others = [k for k in preferred + keys if k not in ref_keys]
    show = ref_keys + list(dict.fromkeys(others))[:3]
    styles = ["-", "--", ":", "-."]
    for p, (c, scale, label) in enumerate(panels):
        ax = fig.add_subplot(gs[0, p])
        for n, key in enumerate(show):
            sids = spacing[spacing.setting_key == key]["setting"]
            rows = t[t.setting.isin(sids) & (t.status == "ok")]
            if not len(rows):
                continue
            integ = rows["integrator"].iloc[0]
            ax.scatter(rows["spacing_m"], rows[c] / scale, color=col[integ], s=16, alpha=0.5)
            m = rows.groupby("spacing_m")[c].mean() / scale
            ax.plot(m.index, m.values, styles[n % 4], marker="o", color=col[integ], lw=1.5,
                    label=key.replace("_", " ") + (" (reference)" if key in ref_keys else ""))
        ax.set_xscale("log")
        ax.set_xticks(sorted(t["spacing_m"].unique()))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("lattice spacing h (m)")
        ax.set_ylabel(label)
        if p == 0:
            ax.legend(fontsize=8)
    ax = fig.add_subplot(gs[1, :])
    refs = t[t.is_reference & (t.sheet == 0)].sort_values("spacing_m", ascending=False)
    pal = sns.color_palette("viridis", max(len(refs), 1))
    for n, (_, r) in enumerate(refs.iterrows()):
        d = Path(r["run_dir"])
        if results_dir is not None and not d.is_absolute():
            d = Path(results_dir) / d
        hp = d / "history.parquet"
        if not hp.exists():
            continue
        h = read_parquet_checked(hp, ("time_s", "force_normal_N"))
        ax.plot(h["time_s"], h["force_normal_N"] / 1e6, color=pal[n], lw=0.9,
                label=f"h = {r['spacing_m']:g} m ({int(r['n_nodes'])} nodes), {r['status']}")
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("normal force (MN)")
    ax.set_title("reference force history of sheet 0 at each spacing (a different lattice, not a "
                 "refined one)", fontsize=10)
    ax.legend(fontsize=8, loc="upper left")
    fig.suptitle("Lattice spacing changes the model: statistics over the sheets at each spacing",
                 fontsize=11)
    return _save(fig, path)


def make_plots(cfg: Mapping, table: pd.DataFrame, spacing: pd.DataFrame, out_dir,
               results_dir=None) -> list[Path]:
    out = Path(out_dir)
    return [plot_pareto(table, out / PLOT_FILES["pareto"], cfg["tradeoff"]["time_measure"]),
            plot_convergence(table, out / PLOT_FILES["convergence"]),
            plot_spacing(table, spacing, out / PLOT_FILES["spacing"], results_dir=results_dir)]


# --------------------------------------------------------------------------- workflow helpers

def one_line(exc: BaseException) -> str:
    """A (multi-line) ConfigError as one line, as the workflow prints it."""
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    return "; ".join(lines).replace(":;", ":")


def write_config_file(config_json: str, path, log_path, expected_hash: str | None = None) -> None:
    """Write a config (JSON text) as YAML, atomically, and a one-line log; with
    ``expected_hash``, refuse a config whose hash is not the one in the file name."""
    import json

    from . import __version__
    from .study import write_config_atomic

    cfg = json.loads(config_json)
    if expected_hash is not None and expected_hash != config_hash(cfg):
        raise ValueError(f"{path} is not the trade-off base config of the current configuration "
                         f"(whose hash is {config_hash(cfg)}); request the tradeoff target instead")
    write_config_atomic(cfg, path)
    with open(log_path, "w") as fh:
        print(f"icelattice {__version__}, config hash {config_hash(cfg)} -> {path}", file=fh)


class TradeoffJobs:
    """What ``workflow/rules/tradeoff.smk`` needs of a trade-off config: paths, and the
    input/params/resources functions of its rules (methods taking Snakemake's wildcards).

    Kept here, not in the Snakefile, so that the rules file holds rules only; nothing
    here imports Snakemake (a bad wildcard raises ``ValueError``).
    """

    def __init__(self, cfg: Mapping, results: str = "results"):
        import json

        self.cfg = cfg
        self.section = cfg["tradeoff"]
        self.plan = plan(cfg)
        self.settings = {p.id: p.setting for p in self.plan}
        self.sheets = list(range(self.section["sheets"]))
        self.spacings = spacings(cfg)
        self.base = base_config(cfg)
        self.config_json = json.dumps(dict(cfg), sort_keys=True)
        self.base_json = json.dumps(self.base, sort_keys=True)
        self.base_hash = config_hash(self.base)
        self.results = results
        self.dir = f"{results}/tradeoff"
        self.config_file = f"{self.dir}/config.yaml"
        self.base_file = f"{self.dir}/base_{self.base_hash}.yaml"
        self.recommendation = f"{results}/{RECOMMENDATION_TABLE}"

    @classmethod
    def from_config(cls, config: Mapping, tradeoff_file, results: str = "results") -> "TradeoffJobs":
        """From Snakemake's (raw) config and config/tradeoff.yaml; ConfigError on bad input."""
        return cls(resolve_tradeoff_config(config, tradeoff_file), results)

    # -- wildcards
    def setting(self, wildcards) -> Setting:
        s = self.settings.get(wildcards.setting)
        if s is None or int(wildcards.k) not in self.sheets:
            raise ValueError(f"trade-off run {wildcards.setting}/s{wildcards.k} is not in the plan of "
                             f"this config ({len(self.settings)} settings, {len(self.sheets)} sheets; "
                             f"see `icelattice tradeoff-plan`)")
        return s

    def spacing_m(self, wildcards) -> float:
        for h in self.spacings:
            if spacing_id(h) == wildcards.spacing:
                return h
        raise ValueError(f"spacing {wildcards.spacing} is not one of the trade-off grids' spacings")

    def sheet_seed(self, wildcards) -> int:
        return sheet_seed(self.cfg, int(wildcards.k))

    def sheet_of(self, wildcards) -> str:
        h = self.setting(wildcards).spacing_m
        return f"{self.dir}/sheets/{spacing_id(h)}/s{wildcards.k}.parquet"

    def set_args(self, wildcards) -> str:
        import shlex

        sets = run_overrides(self.cfg, self.setting(wildcards))
        return " ".join(f"--set {shlex.quote(s)}" for s in sets)

    def runtime_min(self, wildcards) -> int:
        """Minutes: start-up plus 1.5 x :func:`estimate_seconds` (itself an upper estimate)."""
        return int(5 + math.ceil(1.5 * estimate_seconds(self.cfg, self.setting(wildcards)) / 60))

    def mem_mb(self, wildcards) -> int:
        """Interpreter and libraries (~300 MB measured) plus ~30 kB a node, with a margin."""
        return int(1000 + 0.03 * estimate_nodes(self.base, self.setting(wildcards).spacing_m))

    # -- paths
    def run_dir(self, setting_id: str, k: int) -> str:
        return f"{self.dir}/runs/{setting_id}/s{k}"

    def all_run_dirs(self, wildcards=None) -> list[str]:
        return [self.run_dir(p.id, k) for p in self.plan for k in self.sheets]

    def reference_run_dirs(self, wildcards=None) -> list[str]:
        """Sheet 0's reference run at every spacing (force histories of the spacing plot)."""
        return [self.run_dir(p.id, 0) for p in self.plan if p.is_reference]

    def tables(self) -> dict[str, str]:
        return {"table": f"{self.results}/{TRADEOFF_TABLE}",
                "spacing": f"{self.results}/{SPACING_TABLE}"}

    def plots(self) -> dict[str, str]:
        return {k: f"{self.results}/plots/{v}" for k, v in PLOT_FILES.items()}

    def targets(self) -> list[str]:
        return list(self.tables().values()) + list(self.plots().values()) + [self.recommendation]
