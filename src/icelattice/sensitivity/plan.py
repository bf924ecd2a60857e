"""A study section (``sensitivity:``, ``calibrate:``) resolved into what its jobs need.

The physics is the main config (``config/config.yaml`` plus ``--configfile``/``--config``); the
section comes from the config when it has one, else from the target's default file
(``config/sensitivity.yaml``, ``config/calibrate.yaml``). :func:`resolve_plan` validates the
whole (schema, then the explored keys and their ranges against the schema, the fixed keys), so
that bad input stops before any job with one line naming the key.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import pandas as pd

from ..config import ConfigError, read_yaml, resolve_config
from .parameters import NOT_EXPLORABLE, Parameter, parse_fixed, parse_parameters, set_keys


@dataclass
class Plan:
    """``config``: the whole resolved config; ``section``: its resolved study section;
    ``base``: the physics every design point starts from (the fixed keys applied, no study
    sections); ``parameters``: the explored keys."""

    name: str
    config: dict
    section: dict
    base: dict
    parameters: list[Parameter]
    #: with ``strict=False``: the error of a check that depends on the main config (the fixed
    #: keys or a range end making it inconsistent), reported when the target is requested
    deferred_error: str | None = None


def section_from(raw: Mapping, name: str, default_file: str | Path | None) -> dict:
    """The raw ``name`` section: the config's own, else the default file's (or empty)."""
    if raw.get(name) is not None:
        return dict(raw[name])
    if default_file is not None and Path(default_file).is_file():
        data = read_yaml(Path(default_file).read_text()) or {}
        return dict(data.get(name) or {})
    return {}


def base_config(config: Mapping, fixed: Mapping, *, where: str) -> dict:
    """Physics of the design points: ``config`` without the study sections, ``fixed`` applied."""
    base = {k: v for k, v in config.items() if k == "study" or k not in NOT_EXPLORABLE}
    try:
        return resolve_config(set_keys(base, parse_fixed(fixed, where=where)))
    except ConfigError as exc:
        msg = " ".join(str(exc).split()).replace("invalid configuration: ", "")
        raise ConfigError(f"config key '{where}' gives an invalid config: {msg}") from None


def resolve_plan(raw: Mapping, name: str, default_file: str | Path | None = None,
                 fixed_key: str = "fixed", *, strict: bool = True) -> Plan:
    """Resolve and check section ``name`` of the raw config (see the module docstring).

    ``strict=False`` (the workflow at parse time, when the target may not be requested): the
    section's own errors still raise, those that depend on the main config are kept in
    :attr:`Plan.deferred_error` (the workflow reports them when the target is requested).
    """
    sec = section_from(raw, name, default_file)
    full = dict(raw) | {name: sec}
    cfg = resolve_config(full)
    section = cfg[name]
    where = f"{name}.{fixed_key}"
    parse_fixed(section.get(fixed_key) or {}, where=where)  # the section's own check
    params = parse_parameters(section.get("parameters"), where=f"{name}.parameters")
    deferred = None
    try:
        base = base_config(cfg, section.get(fixed_key) or {}, where=where)
        parse_parameters(section.get("parameters"), where=f"{name}.parameters", base=base)
    except ConfigError as exc:
        if strict:
            raise
        deferred = " ".join(str(exc).split())
        base = base_config(cfg, {}, where=where)
    return Plan(name=name, config=cfg, section=section, base=base, parameters=params,
                deferred_error=deferred)


def design_parameters(plan: Plan, design: pd.DataFrame) -> list[Parameter]:
    """The plan's parameters that ``design`` explores (a Sobol stage explores a subset)."""
    return [p for p in plan.parameters if p.key in design.columns]
