"""Planning of the trade-off study: the grid axes, the settings, and each run's config.

A *setting* is one point of a grid (:data:`AXES`): spacing, integrator, dt factor and
optional tolerances; :func:`plan` is the union of ``tradeoff.grids`` plus the reference
at every spacing, ordered and de-duplicated. :func:`resolve_tradeoff_config` builds the
trade-off config (the main config's physics plus the ``tradeoff`` section),
:func:`base_config` the config every sheet and run starts from, :func:`run_overrides`
the ``--set`` strings of one setting's run and :func:`sheet_seed` the seed of a sheet
(the same at every spacing).
"""
from __future__ import annotations

import copy
import itertools
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from ..config import ConfigError, apply_overrides, read_yaml, resolve_config
from ..scene import critical_time
from ..study import realisation_seed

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
    return resolve_config(apply_overrides(base_config(cfg), run_overrides(cfg, setting)))


def sheet_seed(cfg: Mapping, sheet_index: int) -> int:
    """Seed of sheet ``sheet_index`` (the same at every spacing)."""
    return realisation_seed(int(cfg["tradeoff"]["seed"]), 0, int(sheet_index))
