"""Import a module of benchmarks/ in a test (the benchmarks are scripts, not a package)."""
from __future__ import annotations

import importlib
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


def import_benchmark(name: str):
    """The module ``benchmarks/<name>.py``, imported with benchmarks/ on sys.path only for the
    import (its own imports of sibling modules resolve there)."""
    sys.path.insert(0, str(BENCH))
    try:
        return importlib.import_module(name)
    finally:
        sys.path.remove(str(BENCH))
