"""Which code computed a result: the package's source fingerprint.

Kept apart from :mod:`icelattice.run` so that the jobs which only label their
outputs (aggregate, plots, spectra, the workflow's own Snakefile) do not import
the solver, numba and scipy.signal to do it (~0.7 s a process).
"""
from __future__ import annotations

import hashlib
import os
from functools import lru_cache
from pathlib import Path


@lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """Short SHA-256 of the package's source and data files: which code computed a result.

    The package version does not change with every edit; this does. A resumed
    batch reuses a finished realisation only when it was computed by the same code.
    """
    root = Path(__file__).resolve().parent
    files = []
    for folder, subfolders, names in os.walk(root):
        # not into __pycache__: numba's cache there holds thousands of files (~70 ms to list)
        subfolders[:] = [d for d in subfolders if d != "__pycache__"]
        files += [Path(folder) / n for n in names if Path(n).suffix in (".py", ".yaml")]
    h = hashlib.sha256()
    for p in sorted(files):
        if p.is_file():
            h.update(p.relative_to(root).as_posix().encode() + b"\0")
            h.update(p.read_bytes() + b"\0")
    return h.hexdigest()[:16]
