"""Parquet files written atomically, with provenance metadata, and read with clear errors.

Every table the package writes (sheets, histories, summaries, statistics) goes
through :func:`write_parquet_atomic`: the file is written to a temporary file in
the destination folder and moved into place with :func:`os.replace`
(:func:`icelattice.atomic_io.atomic_path`, the writer every file kind uses), so an
interrupted job never leaves a half-written file under the final name. The
provenance (package version, config hash, ...) travels in the Parquet file's
key-value metadata, each value JSON-encoded; :func:`read_parquet_metadata`
decodes it again.

:func:`read_parquet_checked` is the reading side: a missing, truncated or
corrupt file, or one that lacks a required column, raises a ``ValueError`` that
names the file, instead of a pyarrow traceback. Every data page is written with
a CRC checksum that is verified when read, so damaged bytes inside a file are an
error too, never silently wrong numbers.
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Iterable, Mapping

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

# the one atomic writer of the package (write_text_atomic re-exported for the callers of this module)
from icelattice.atomic_io import atomic_path, write_text_atomic  # noqa: F401

#: Metadata keys written by pandas/pyarrow themselves; never decoded as ours.
_RESERVED = {"pandas", "ARROW:schema"}


def _version() -> str:
    from icelattice import __version__

    return __version__


def _encode(metadata: Mapping[str, Any]) -> dict[bytes, bytes]:
    out = {}
    for key, value in metadata.items():
        key = str(key)
        if key in _RESERVED:
            raise ValueError(f"metadata key {key!r} is reserved by pandas/pyarrow")
        out[key.encode()] = json.dumps(value, sort_keys=True, default=_json_default).encode()
    return out


def _json_default(value):
    # numpy scalars and arrays, paths: whatever has an obvious JSON form
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"metadata value of type {type(value).__name__} is not JSON serialisable")


def write_parquet_atomic(df: pd.DataFrame, path: str | os.PathLike,
                         metadata: Mapping[str, Any] | None = None) -> Path:
    """Write ``df`` to ``path`` atomically, with JSON-encoded key-value metadata.

    ``metadata`` maps keys (e.g. ``"config_hash"``, ``"config"``) to
    JSON-serialisable values; ``"icelattice_version"`` is added when absent.
    The table is written to a temporary file in the same folder (created if
    needed) and renamed over ``path``; on any error the temporary file is
    removed and ``path`` is left as it was. The DataFrame's index is not
    stored. Returns the path.
    """
    path = Path(path)
    meta = {"icelattice_version": _version()}
    meta.update(metadata or {})
    table = pa.Table.from_pandas(df, preserve_index=False)
    merged = dict(table.schema.metadata or {})
    merged.update(_encode(meta))
    table = table.replace_schema_metadata(merged)

    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        pq.write_table(table, fh, write_page_checksum=True)
        fh.flush()
        os.fsync(fh.fileno())  # on disk before the rename: a table survives a power loss
    return path


def _open(path: Path) -> pq.ParquetFile:
    if not path.exists():
        raise ValueError(f"Parquet file {str(path)!r} does not exist")
    if path.is_dir():
        raise ValueError(f"Parquet file {str(path)!r} is a directory, not a file")
    try:
        return pq.ParquetFile(path, page_checksum_verification=True)
    except (pa.ArrowException, OSError, ValueError) as exc:  # ValueError: e.g. undecodable bytes
        raise ValueError(f"Parquet file {str(path)!r} is truncated or corrupt: {exc}") from None


def read_parquet_metadata(path: str | os.PathLike) -> dict[str, Any]:
    """The key-value metadata of a Parquet file written by :func:`write_parquet_atomic`, decoded.

    Keys written by pandas/pyarrow themselves are left out; values that are not
    JSON are returned as strings.
    """
    path = Path(path)
    raw = _open(path).schema_arrow.metadata or {}
    out = {}
    for k, v in raw.items():
        key = k.decode()
        if key in _RESERVED:
            continue
        try:
            out[key] = json.loads(v)
        except ValueError:
            out[key] = v.decode(errors="replace")
    return out


def read_parquet_checked(path: str | os.PathLike,
                         required_columns: Iterable[str] = ()) -> pd.DataFrame:
    """Read a Parquet file into a DataFrame, with a clear error when it is not usable.

    Raises ``ValueError`` naming the file when it is missing, truncated or
    corrupt (any pyarrow error while opening or reading it), or lacks one of
    ``required_columns`` (the message lists the missing and the present ones).
    """
    path = Path(path)
    pf = _open(path)
    present = list(pf.schema_arrow.names)
    missing = [c for c in required_columns if c not in present]
    if missing:
        raise ValueError(f"Parquet file {str(path)!r} lacks required column(s) "
                         f"{', '.join(missing)}; it has: {', '.join(present) or '(none)'}")
    try:
        return pf.read().to_pandas()
    except (pa.ArrowException, OSError, ValueError) as exc:  # ValueError: e.g. undecodable bytes
        raise ValueError(f"Parquet file {str(path)!r} is truncated or corrupt: {exc}") from None
