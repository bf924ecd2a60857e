"""A sheet as one Parquet file, readable by any code.

The file holds two tables in long form, told apart by the column ``table``:

- ``table == "node"``: ``index``, ``x_m``, ``y_m``, ``mass_kg``, ``role``
  (``free``, ``pushed`` or ``face``);
- ``table == "element"``: ``index``, ``i``, ``j`` (node indices), ``k_N_m``,
  ``c_N_s_m``, ``l0_m``, ``dl_lim_m``, ``weak``.

Columns that do not apply to a row's table are null. The file's metadata
carries the sheet's extent, spacing and thickness and its provenance (seed,
config hash, package version). In pandas::

    df = pd.read_parquet("sheet.parquet")
    nodes = df[df.table == "node"].dropna(axis=1)
    elements = df[df.table == "element"].dropna(axis=1)

or :func:`read_sheet_tables`.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd

from .parquet_io import read_parquet_checked, read_parquet_metadata, write_parquet_atomic
from .sheet import ROLE_NAMES, Sheet

NODE_COLUMNS = ("index", "x_m", "y_m", "mass_kg", "role")
ELEMENT_COLUMNS = ("index", "i", "j", "k_N_m", "c_N_s_m", "l0_m", "dl_lim_m", "weak")


def sheet_frame(sheet: Sheet) -> pd.DataFrame:
    """The sheet's long-form table (see the module docstring)."""
    n, e = sheet.n_nodes, sheet.n_elements
    nodes = pd.DataFrame({
        "table": "node", "index": np.arange(n, dtype=np.int64),
        "x_m": sheet.positions_m[:, 0], "y_m": sheet.positions_m[:, 1],
        "mass_kg": sheet.mass_kg,
        "role": pd.Categorical.from_codes(sheet.role, ROLE_NAMES).astype(str)})
    elems = pd.DataFrame({
        "table": "element", "index": np.arange(e, dtype=np.int64),
        "i": pd.array(sheet.elements[:, 0], dtype="Int64"),
        "j": pd.array(sheet.elements[:, 1], dtype="Int64"),
        "k_N_m": sheet.k_N_m, "c_N_s_m": sheet.c_N_s_m, "l0_m": sheet.l0_m,
        "dl_lim_m": sheet.dl_lim_m, "weak": pd.array(sheet.weak, dtype="boolean")})
    return pd.concat([nodes, elems], ignore_index=True)


def write_sheet(sheet: Sheet, path: str | os.PathLike, metadata: dict | None = None) -> Path:
    """Write ``sheet`` atomically to one Parquet file."""
    meta = {"kind": "icelattice-sheet", "length_m": sheet.length_m, "width_m": sheet.width_m,
            "spacing_m": sheet.spacing_m, "thickness_m": sheet.thickness_m,
            "sheet_meta": sheet.meta}
    meta.update(metadata or {})
    return write_parquet_atomic(sheet_frame(sheet), path, meta)


def read_sheet_tables(path: str | os.PathLike) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(nodes, elements) DataFrames of a sheet file, each with only its own columns."""
    df = read_parquet_checked(path, ("table",) + NODE_COLUMNS + ELEMENT_COLUMNS[1:])
    nodes = df.loc[df["table"] == "node", list(NODE_COLUMNS)].reset_index(drop=True)
    elems = df.loc[df["table"] == "element", list(ELEMENT_COLUMNS)].reset_index(drop=True)
    return nodes, elems


def read_sheet(path: str | os.PathLike) -> Sheet:
    """Read a sheet file written by :func:`write_sheet` (or by another code, same layout).

    The arrays are writable copies, as a sampled sheet's are: pandas hands out read-only
    views of a Parquet file's columns, and numba compiles a kernel that receives a
    read-only array as a signature of its own (a second compile of each time loop).
    """
    path = Path(path)
    nodes, elems = read_sheet_tables(path)
    meta = read_parquet_metadata(path)
    if nodes.empty or elems.empty:
        raise ValueError(f"sheet file {str(path)!r} has no nodes or no elements")
    if not np.array_equal(nodes["index"].to_numpy(), np.arange(len(nodes))):
        raise ValueError(f"sheet file {str(path)!r}: node indices must be 0..N-1 in order")
    role = pd.Index(ROLE_NAMES).get_indexer(nodes["role"])  # -1: not a role name
    if np.any(role < 0):
        unknown = sorted(map(str, set(nodes["role"][role < 0])))
        raise ValueError(f"sheet file {str(path)!r}: unknown node role(s) {unknown}; "
                         f"allowed {list(ROLE_NAMES)}")
    try:
        ij = elems[["i", "j"]].to_numpy(dtype=np.int64)
        values = {c: elems[c].to_numpy(dtype=np.float64, copy=True)
                  for c in ("k_N_m", "c_N_s_m", "l0_m", "dl_lim_m")}
        weak = elems["weak"].to_numpy(dtype=bool, copy=True)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"sheet file {str(path)!r}: element table has missing or "
                         f"non-numeric values ({exc})") from None
    n = len(nodes)
    if ij.min() < 0 or ij.max() >= n or np.any(ij[:, 0] == ij[:, 1]):
        raise ValueError(f"sheet file {str(path)!r}: element node indices must be distinct "
                         f"and in [0, {n - 1}]")
    if not np.array_equal(elems["index"].to_numpy(), np.arange(len(elems))):
        raise ValueError(f"sheet file {str(path)!r}: element indices must be 0..E-1 in order")
    pairs = np.sort(ij, axis=1)
    n_pairs = np.unique(pairs[:, 0] * np.int64(n) + pairs[:, 1]).size  # one key per node pair
    if n_pairs < len(pairs):  # a second spring between two nodes: the model has one at most
        raise ValueError(f"sheet file {str(path)!r}: {len(pairs) - n_pairs} element(s) join a pair "
                         f"of nodes another element joins already")
    pos = nodes[["x_m", "y_m"]].to_numpy(dtype=np.float64, copy=True)
    mass = nodes["mass_kg"].to_numpy(dtype=np.float64, copy=True)
    for name, arr in (("x_m/y_m", pos), ("mass_kg", mass), *values.items()):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"sheet file {str(path)!r}: column {name} has non-finite values")
    if np.any(mass <= 0) or np.any(values["k_N_m"] < 0) or np.any(values["c_N_s_m"] < 0) \
            or np.any(values["l0_m"] <= 0) or np.any(values["dl_lim_m"] <= 0):
        raise ValueError(f"sheet file {str(path)!r}: masses, rest lengths and limits must be "
                         f"positive, stiffness and damping non-negative")
    ext = {}
    for key in ("length_m", "width_m", "spacing_m"):
        if key in meta:
            ext[key] = float(meta[key])
    if "length_m" not in ext:
        ext["length_m"] = float(pos[:, 0].max() - pos[:, 0].min())
    if "width_m" not in ext:
        ext["width_m"] = float(pos[:, 1].max() - pos[:, 1].min())
    if "spacing_m" not in ext:
        ext["spacing_m"] = float(np.mean(values["l0_m"]))
    return Sheet(positions_m=pos, mass_kg=mass, role=role.astype(np.int8),
                 elements=ij.astype(np.int32),
                 weak=weak, thickness_m=float(meta.get("thickness_m", 1.0)),
                 meta={k: v for k, v in meta.items() if k not in ext}, **values, **ext)
