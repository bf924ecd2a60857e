"""Configuration: defaults, validation against the JSON schema, overrides, hash.

The schema (``data/config.schema.yaml``, also linked from
``workflow/schemas/``) is the single source of truth for keys, types, ranges
and defaults. Every entry point (command line, Snakemake workflow, Python API)
goes through :func:`resolve_config`, so a bad key or value is reported the
same way everywhere, before anything runs.
"""
from __future__ import annotations

import copy
import hashlib
import json
import math
import re
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any, Iterable, Mapping

import yaml
from jsonschema import Draft202012Validator


class ConfigError(ValueError):
    """A configuration key has a bad value; the message names key, value and range."""


class _Loader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
    """SafeLoader that reads ``1e7`` and ``1.0e7`` as floats (YAML 1.2), as users write them.

    libyaml's parser where PyYAML has it (every wheel does): the same documents, 9x
    faster; every command reads the 27 kB schema (0.049 -> 0.0055 s a read).
    """


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+][0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."),
)


def read_yaml(text: str):
    """Parse YAML text with floats read as YAML 1.2 does."""
    return yaml.load(text, Loader=_Loader)


def _coerce_numbers(node_schema: Mapping, value: Any) -> Any:
    """Turn numeric strings (``"1e7"`` from a YAML 1.1 reader, ``"5"`` from Snakemake's ``--config``) into numbers where the schema wants one."""
    if isinstance(value, dict):
        props = node_schema.get("properties", {})
        return {k: _coerce_numbers(props.get(k, {}), v) for k, v in value.items()}
    if isinstance(value, list):
        return [_coerce_numbers(node_schema.get("items", {}), v) for v in value]
    types = node_schema.get("type")
    types = types if isinstance(types, list) else [types]
    if "integer" in types and isinstance(value, float) and value.is_integer():
        return int(value)  # 3.0 -> 3: one value, one config hash
    if isinstance(value, str):
        text = value.strip()
        if "integer" in types and re.fullmatch(r"[-+]?\d+", text):
            return int(text)
        if "number" in types:
            try:
                return float(text)
            except ValueError:
                return value
        if "boolean" in types and text.lower() in ("true", "false"):
            return text.lower() == "true"
    return value


@lru_cache(maxsize=1)
def schema() -> dict:
    """The configuration JSON schema as a dict."""
    text = resources.files("icelattice").joinpath("data/config.schema.yaml").read_text()
    return read_yaml(text)


def _fill_defaults(node_schema: Mapping, value: Any) -> Any:
    if node_schema.get("type") == "object" or "properties" in node_schema:
        if value is None:
            value = copy.deepcopy(node_schema.get("default", {}))
        if not isinstance(value, dict):
            return value  # the validator reports the type error
        out = dict(value)
        for key, sub in node_schema.get("properties", {}).items():
            if key in out:
                out[key] = _fill_defaults(sub, out[key])
            elif "default" in sub:
                out[key] = _fill_defaults(sub, copy.deepcopy(sub["default"]))
        return out
    return value


def defaults() -> dict:
    """The complete default configuration (the paper's velocity study)."""
    return _fill_defaults(schema(), {})


def _allowed(err) -> str:
    s = err.schema
    if err.validator == "minItems":
        return f"a list of at least {s['minItems']} item(s)"
    if "enum" in s:
        return "one of " + ", ".join(repr(v) for v in s["enum"])
    lo = s.get("minimum", s.get("exclusiveMinimum"))
    hi = s.get("maximum", s.get("exclusiveMaximum"))
    if lo is not None or hi is not None:
        left = "[" if "minimum" in s else "("
        right = "]" if "maximum" in s else ")"
        lo_s = "-inf" if lo is None else f"{lo:g}"
        hi_s = "inf" if hi is None else f"{hi:g}"
        kind = s.get("type", "number")
        kind = " or ".join(kind) if isinstance(kind, list) else kind  # ['number', 'null']
        return f"{'an' if str(kind)[0] in 'aeiou' else 'a'} {kind} in {left}{lo_s}, {hi_s}{right}"
    if "type" in s:
        t = s["type"]
        return "of type " + (" or ".join(t) if isinstance(t, list) else t)
    if "minItems" in s:
        return f"a list of at least {s['minItems']} item(s)"
    return "as the schema says"


def _format_error(err) -> str:
    key = ".".join(str(p) for p in err.absolute_path) or "<top level>"
    if err.validator == "additionalProperties":
        known = sorted(err.schema.get("properties", {}))
        extra = sorted(set(err.instance) - set(known))
        where = f"under '{key}'" if err.absolute_path else "at the top level"
        return (f"unknown config key(s) {', '.join(repr(e) for e in extra)} {where}; "
                f"allowed keys: {', '.join(known)}")
    if err.validator == "minItems":
        return f"config key '{key}' = {err.instance!r} must not be empty: allowed {_allowed(err)}"
    return f"config key '{key}' = {err.instance!r} is invalid: allowed {_allowed(err)}"


def validate(config: Mapping) -> None:
    """Raise :class:`ConfigError` listing every schema violation, key by key."""
    validator = Draft202012Validator(schema())
    errors = sorted(validator.iter_errors(config), key=lambda e: list(map(str, e.absolute_path)))
    # one line per distinct message (a value can break two rules, e.g. type and maximum,
    # that word the same line)
    messages = list(dict.fromkeys(_format_error(e) for e in errors))
    bad_keys = {".".join(str(p) for p in e.absolute_path) for e in errors}
    messages += [m for key, m in _non_finite(config) if key not in bad_keys]
    if messages:
        raise ConfigError("invalid configuration:\n  " + "\n  ".join(messages))
    _check_consistency(config)


def _non_finite(value, path=()) -> list[tuple[str, str]]:
    """(key, message) of every NaN or infinity: they pass JSON-schema ranges (NaN compares false)."""
    if isinstance(value, dict):
        return [m for k, v in value.items() for m in _non_finite(v, path + (str(k),))]
    if isinstance(value, list):
        return [m for i, v in enumerate(value) for m in _non_finite(v, path + (str(i),))]
    if isinstance(value, float) and not math.isfinite(value):
        key = ".".join(path)
        return [(key, f"config key '{key}' = {value!r} is invalid: allowed a finite number")]
    return []


def _check_consistency(cfg: Mapping) -> None:
    """Checks across keys that a JSON schema cannot express."""
    sh, st, lo = cfg["sheet"], cfg["structure"], cfg["loading"]
    for key in ("length_m", "width_m"):
        if sh[key] < sh["spacing_m"]:
            raise ConfigError(f"config key 'sheet.{key}' = {sh[key]!r} must be at least "
                              f"sheet.spacing_m = {sh['spacing_m']!r} (one lattice cell)")
    kind = st["kind"]
    if kind == "indenter":
        if st["width_m"] is None:
            raise ConfigError("config key 'structure.width_m' is required for structure.kind 'indenter'")
    elif st["width_m"] is not None:
        raise ConfigError(f"config key 'structure.width_m' = {st['width_m']!r} applies to "
                          f"structure.kind 'indenter' only (structure.kind is {kind!r}): allowed null")
    if kind != "inclined" and st["angle_deg"] != 0:
        raise ConfigError(f"config key 'structure.angle_deg' = {st['angle_deg']!r} applies to "
                          f"structure.kind 'inclined' only (structure.kind is {kind!r}): allowed 0")
    if st["center_y_m"] is not None and not (0.0 <= st["center_y_m"] <= sh["width_m"]):
        raise ConfigError(f"config key 'structure.center_y_m' = {st['center_y_m']!r}: the structure "
                          f"must face the sheet, allowed [0, {sh['width_m']:g}] (sheet.width_m)")
    if kind == "indenter" and st["width_m"] > 10 * sh["width_m"]:
        raise ConfigError(f"config key 'structure.width_m' = {st['width_m']!r} is allowed up to "
                          f"10 x sheet.width_m = {10 * sh['width_m']:g}")
    _check_mount(st, cfg["solver"])
    if lo["end_time_s"] is not None and not math.isfinite(lo["end_time_s"]):
        raise ConfigError("config key 'loading.end_time_s' must be finite")
    if lo["end_time_s"] is None and lo["gap_m"] >= lo["displacement_m"]:
        raise ConfigError(f"config key 'loading.gap_m' = {lo['gap_m']!r}: the pushed edge moves only "
                          f"loading.displacement_m = {lo['displacement_m']!r} m, so the ice never "
                          f"reaches the structure; allowed [0, {lo['displacement_m']:g})")
    study = cfg["study"]
    vs = [float(v) for v in study["velocities_m_s"]]
    repeated = sorted({v for v in vs if vs.count(v) > 1})
    if repeated:  # the study's tables are per velocity: two indices of one velocity collide
        raise ConfigError(f"config key 'study.velocities_m_s' = {study['velocities_m_s']!r} repeats "
                          f"{', '.join(f'{v:g}' for v in repeated)} m/s: allowed distinct velocities")
    n_max = study["max_realisations"]
    if study["target_ci_halfwidth_N"] is not None and n_max is None:
        raise ConfigError(f"config key 'study.max_realisations' is required with "
                          f"study.target_ci_halfwidth_N = {study['target_ci_halfwidth_N']!r}: allowed an "
                          f"integer >= study.realisations = {study['realisations']}")
    if n_max is not None and n_max < study["realisations"]:
        raise ConfigError(f"config key 'study.max_realisations' = {n_max!r} is invalid: allowed an "
                          f"integer >= study.realisations = {study['realisations']}")


MOUNT_KEYS = ("mass_kg", "stiffness_N_m", "damping_ratio")
_MOUNT_RANGES = {"mass_kg": "a number in (0, 1e+15]", "stiffness_N_m": "a number in (0, 1e+18]",
                 "damping_ratio": "a number in [0, 1)"}


def _check_mount(st: Mapping, solver: Mapping) -> None:
    """structure.mount 'spring' needs its three keys; 'rigid' takes none of them."""
    if st["mount"] == "spring":
        for key in MOUNT_KEYS:
            if st.get(key) is None:
                raise ConfigError(f"config key 'structure.{key}' is required for structure.mount "
                                  f"'spring': allowed {_MOUNT_RANGES[key]}")
        if solver["integrator"] == "hht-newton":
            raise ConfigError("config key 'solver.integrator' = 'hht-newton' is not available with "
                              "structure.mount 'spring': allowed one of 'hht', 'explicit'")
        return
    for key in MOUNT_KEYS:
        if st.get(key) is not None:
            raise ConfigError(f"config key 'structure.{key}' = {st[key]!r} applies to "
                              f"structure.mount 'spring' only (structure.mount is "
                              f"{st['mount']!r}): allowed absent")


def parse_override(text: str) -> tuple[list[str], Any]:
    """Parse ``section.key=value`` (value read as YAML) into (path, value)."""
    if "=" not in text:
        raise ConfigError(f"override {text!r} must look like section.key=value, e.g. solver.alpha=0")
    key, raw = text.split("=", 1)
    path = [p for p in key.strip().split(".") if p]
    if not path:
        raise ConfigError(f"override {text!r} has an empty key")
    try:
        value = read_yaml(raw) if raw.strip() else None
    except yaml.YAMLError as exc:
        raise ConfigError(f"override {text!r}: value is not valid YAML ({exc.problem})") from None
    return path, value


def apply_overrides(config: dict, overrides: Iterable[str]) -> dict:
    """Return a copy of ``config`` with ``--set`` style overrides applied."""
    out = copy.deepcopy(config)
    for text in overrides or ():
        path, value = parse_override(text)
        node = out
        for p in path[:-1]:
            if not isinstance(node.get(p), dict):
                node[p] = {} if p not in node else node[p]
                if not isinstance(node[p], dict):
                    raise ConfigError(f"override {text!r}: '{p}' is not a section")
            node = node[p]
        node[path[-1]] = value
    return out


def resolve_config(config: Mapping | None = None, overrides: Iterable[str] = ()) -> dict:
    """Merge ``config`` and overrides over the defaults and validate the result."""
    raw = apply_overrides(dict(config or {}), overrides)
    if not isinstance(raw, dict):
        raise ConfigError("the configuration must be a mapping of sections")
    filled = _fill_defaults(schema(), _coerce_numbers(schema(), raw))
    validate(filled)
    return filled


def load_config(path: str | Path | None = None, overrides: Iterable[str] = ()) -> dict:
    """Read a YAML config file (or none: defaults) and resolve it."""
    raw: dict = {}
    if path is not None:
        p = Path(path)
        if not p.is_file():
            raise ConfigError(f"config file {str(p)!r} does not exist")
        try:
            raw = read_yaml(p.read_text()) or {}
        except yaml.YAMLError as exc:
            raise ConfigError(f"config file {str(p)!r} is not valid YAML: {exc}") from None
        if not isinstance(raw, dict):
            raise ConfigError(f"config file {str(p)!r} must hold a mapping of sections")
    return resolve_config(raw, overrides)


#: Sections that only analyse finished runs (no key changes a realisation's numbers).
ANALYSIS_SECTIONS = ("vibration",)


def physics_config(config: Mapping) -> dict:
    """The part of a config that determines a realisation's numbers."""
    return {k: v for k, v in config.items() if k != "study" and k not in ANALYSIS_SECTIONS} | {
        "study": {"seed": config["study"]["seed"]}}


def run_numbers_config(config: Mapping) -> dict:
    """:func:`physics_config` plus ``study.psd_segment_s``: everything that determines a
    run's numbers and its summary row (the Welch segment of its dominant frequencies,
    ``force_frequency_Hz`` and ``structure_frequency_Hz``). The workflow's run config adds
    the study's velocities to it; ``icelattice aggregate`` refuses batch summaries whose
    config differs from the study's in it."""
    part = physics_config(config)
    part["study"]["psd_segment_s"] = config["study"].get("psd_segment_s")
    return part


def config_hash(config: Mapping) -> str:
    """Short SHA-256 of the canonical JSON of a resolved config."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"), default=float)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def one_line_error(exc: BaseException) -> str:
    """An error message (a multi-line :class:`ConfigError` too) as one line.

    Lines are stripped and joined by ``"; "`` (a heading ending in ``:`` keeps its
    colon: ``"invalid configuration: 'a' = 1 ...; 'b' = 2 ..."``). The one formatter of
    the command line and the workflow, so both report bad input the same way.
    """
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    return "; ".join(lines).replace(":;", ":")


def write_config_atomic(config: Mapping, path: str | Path, *,
                        what: str = "resolved (defaults filled in)") -> Path:
    """Write a config as YAML (keys in the given order), atomically. Returns the path.

    The file starts with two comment lines: ``what`` the config is, and the package
    version, config hash (:func:`config_hash`) and study seed, so that a config file
    found on its own says where it came from. :func:`load_config` reads it back to
    the same config (the same hash).
    """
    from icelattice import __version__
    from icelattice.atomic_io import write_text_atomic

    seed = (config.get("study") or {}).get("seed")
    text = (f"# icelattice configuration, {what}\n"
            f"# icelattice {__version__}, config hash {config_hash(config)}, study seed {seed}\n"
            + yaml.safe_dump(dict(config), sort_keys=False, default_flow_style=None))
    return write_text_atomic(text, path)
