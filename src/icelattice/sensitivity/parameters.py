"""Explored parameters written as config keys, checked against the schema, mapped to SALib.

A ``parameters`` section (of ``sensitivity:`` or ``calibrate:``) maps dotted config keys to
lists: a list of two numbers is a continuous range ``[low, high]``, any other list a set of
choices, e.g. ``{material.weak_factor: [0.05, 0.5], sheet.orientation: [x, y]}``. Any key of
the schema's physics sections may be listed; an unknown key, a range outside the schema's
allowed values, a choice the schema refuses or an empty list is a :class:`ConfigError` naming
the key, before anything runs.

SALib sees every parameter as a continuous variable: a range as itself, a set of ``n`` choices
as ``[0, n]`` with the value ``choices[min(floor(u), n - 1)]`` (Morris levels and Sobol points
then fall on every choice). :func:`point_values` turns a SALib sample (rows of such numbers)
into parameter values and :func:`point_config` a set of values into a resolved config.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np
from jsonschema import Draft202012Validator

from ..config import ConfigError, resolve_config, schema

#: Sections whose keys may not be explored: they define the study itself, not the model.
NOT_EXPLORABLE = ("study", "tradeoff", "sensitivity", "calibrate", "settings_statistics")


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


@dataclass(frozen=True)
class Parameter:
    """One explored config key: a continuous range (``low``, ``high``) or a set of ``choices``."""

    key: str
    low: float | None = None
    high: float | None = None
    choices: tuple | None = None
    integer: bool = False

    @property
    def is_range(self) -> bool:
        return self.choices is None

    @property
    def bounds(self) -> list[float]:
        """The SALib bounds: the range, or ``[0, n]`` for ``n`` choices."""
        return [float(self.low), float(self.high)] if self.is_range else [0.0, float(len(self.choices))]

    def value(self, u: float):
        """The config value of SALib coordinate ``u`` (a range value, or the choice it falls on)."""
        if self.is_range:
            x = float(min(max(u, self.low), self.high))
            return int(round(x)) if self.integer else x
        i = min(max(int(math.floor(u)), 0), len(self.choices) - 1)
        return self.choices[i]

    def coordinate(self, value) -> float:
        """Inverse of :meth:`value`: the SALib coordinate of a config value (choice: its centre)."""
        if self.is_range:
            return float(value)
        return float(self.choices.index(value)) + 0.5


def _property_schema(key: str, where: str) -> dict:
    parts = key.split(".")
    if len(parts) != 2 or not all(parts):
        raise ConfigError(f"config key '{where}.{key}' is not a config key: allowed section.key, "
                          f"e.g. material.weak_factor")
    section, name = parts
    props = schema()["properties"]
    if section in NOT_EXPLORABLE or section not in props:
        allowed = ", ".join(s for s in props if s not in NOT_EXPLORABLE)
        raise ConfigError(f"config key '{where}.{key}': unknown or not explorable section "
                          f"{section!r}; allowed sections: {allowed}")
    sub = props[section].get("properties", {})
    if name not in sub:
        raise ConfigError(f"config key '{where}.{key}': unknown key {name!r} under {section!r}; "
                          f"allowed keys: {', '.join(sorted(sub))}")
    return sub[name]


def _allowed_text(prop: Mapping) -> str:
    if "enum" in prop:
        return "one of " + ", ".join(repr(v) for v in prop["enum"])
    lo = prop.get("minimum", prop.get("exclusiveMinimum"))
    hi = prop.get("maximum", prop.get("exclusiveMaximum"))
    left = "[" if "minimum" in prop else "("
    right = "]" if "maximum" in prop else ")"
    lo_s = "-inf" if lo is None else f"{lo:g}"
    hi_s = "inf" if hi is None else f"{hi:g}"
    t = prop.get("type", "number")
    return f"{' or '.join(t) if isinstance(t, list) else t} in {left}{lo_s}, {hi_s}{right}"


def _types(prop: Mapping) -> list[str]:
    t = prop.get("type", [])
    return t if isinstance(t, list) else [t]


def parse_parameters(parameters: Mapping | None, *, where: str,
                     base: Mapping | None = None) -> list[Parameter]:
    """Check a ``parameters`` mapping against the schema and return its :class:`Parameter` list.

    ``where`` is the section's key for the messages (e.g. ``"sensitivity.parameters"``);
    ``base`` (a raw or resolved config) is resolved with every range end and choice in turn, so
    that checks across keys (e.g. a sheet narrower than its spacing) are reported here too.
    """
    if not parameters:
        raise ConfigError(f"config key '{where}' must not be empty: allowed a mapping of config "
                          f"keys to ranges [low, high] or lists of choices")
    if not isinstance(parameters, Mapping):
        raise ConfigError(f"config key '{where}' = {parameters!r} is invalid: allowed a mapping of "
                          f"config keys to ranges or lists of choices")
    out = []
    for key, spec in parameters.items():
        prop = _property_schema(str(key), where)
        name = f"{where}.{key}"
        if not isinstance(spec, (list, tuple)) or len(spec) < 2:
            raise ConfigError(f"config key '{name}' = {spec!r} is invalid: allowed a range "
                              f"[low, high] or a list of at least 2 choices")
        check = Draft202012Validator(prop)
        bad = [v for v in spec if not check.is_valid(v) or (isinstance(v, float) and not math.isfinite(v))]
        if bad:
            raise ConfigError(f"config key '{name}' = {list(spec)!r}: {bad[0]!r} is outside the "
                              f"allowed values of {key}, {_allowed_text(prop)}")
        numeric = ("number" in _types(prop) or "integer" in _types(prop))
        if len(spec) == 2 and all(_is_number(v) for v in spec) and numeric:
            lo, hi = float(spec[0]), float(spec[1])
            if not lo < hi:
                raise ConfigError(f"config key '{name}' = {list(spec)!r} is invalid: a range needs "
                                  f"low < high")
            p = Parameter(str(key), low=lo, high=hi, integer="integer" in _types(prop)
                          and "number" not in _types(prop))
        else:
            if len(set(map(repr, spec))) != len(spec):
                raise ConfigError(f"config key '{name}' = {list(spec)!r} lists a choice twice")
            kinds = {type(v).__name__ if not _is_number(v) else "number" for v in spec}
            if len(kinds) > 1:
                raise ConfigError(f"config key '{name}' = {list(spec)!r} mixes value types "
                                  f"({', '.join(sorted(kinds))}): allowed choices of one type")
            p = Parameter(str(key), choices=tuple(spec))
        out.append(p)
    if base is not None:
        for p in out:
            for v in ((p.low, p.high) if p.is_range else p.choices):
                v = int(round(v)) if p.is_range and p.integer else v
                try:
                    point_config(base, [p], [v])
                except ConfigError as exc:
                    msg = " ".join(str(exc).split())
                    raise ConfigError(f"config key '{where}.{p.key}' = {v!r} gives an invalid "
                                      f"config: {msg.replace('invalid configuration: ', '')}") from None
    return out


def parse_fixed(fixed: Mapping | None, *, where: str) -> dict[str, Any]:
    """Check a ``fixed`` mapping (dotted config key -> value, e.g. the cheap solver setting)."""
    out = {}
    for key, value in (fixed or {}).items():
        prop = _property_schema(str(key), where)
        if not Draft202012Validator(prop).is_valid(value):
            raise ConfigError(f"config key '{where}.{key}' = {value!r} is invalid: allowed "
                              f"{_allowed_text(prop)}")
        out[str(key)] = value
    return out


def set_keys(config: Mapping, values: Mapping[str, Any]) -> dict:
    """A deep copy of ``config`` with dotted keys set (``{"material.weak_factor": 0.2}``)."""
    out = copy.deepcopy(dict(config))
    for key, value in values.items():
        section, name = key.split(".")
        out.setdefault(section, {})
        out[section] = dict(out[section])
        out[section][name] = value.item() if hasattr(value, "item") else value
    return out


def point_config(base: Mapping, parameters: Sequence[Parameter], values: Sequence) -> dict:
    """The resolved config of one design point: ``base`` with each parameter set to its value."""
    return resolve_config(set_keys(base, {p.key: v for p, v in zip(parameters, values)}))


def salib_problem(parameters: Sequence[Parameter]) -> dict:
    """The SALib problem dict (names are the config keys)."""
    return {"num_vars": len(parameters), "names": [p.key for p in parameters],
            "bounds": [p.bounds for p in parameters]}


def point_values(parameters: Sequence[Parameter], X: np.ndarray) -> list[list]:
    """Parameter values of each row of a SALib sample ``X`` (shape (n_points, n_parameters))."""
    X = np.atleast_2d(np.asarray(X, dtype=float))
    if X.shape[1] != len(parameters):
        raise ValueError(f"sample has {X.shape[1]} columns, {len(parameters)} parameters")
    return [[p.value(u) for p, u in zip(parameters, row)] for row in X]


def to_jsonable(parameters: Sequence[Parameter]) -> list[dict]:
    """Parameters as plain dicts (for file metadata)."""
    return [{"key": p.key, "low": p.low, "high": p.high, "choices": list(p.choices) if p.choices else None,
             "integer": p.integer} for p in parameters]
