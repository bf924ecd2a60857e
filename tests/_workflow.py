"""Shared by the workflow tests: a private copy of the files the workflow needs."""
from __future__ import annotations

import shutil
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def copy_workflow(dst: Path) -> Path:
    """Copy Snakefile, workflow/, config/ and profiles/ (the default profile Snakemake applies
    on its own: rerun-incomplete, keep-going) into ``dst`` (created if needed); returns ``dst``."""
    dst.mkdir(parents=True, exist_ok=True)
    shutil.copy2(REPO / "Snakefile", dst / "Snakefile")
    for d in ("workflow", "config", "profiles"):
        shutil.copytree(REPO / d, dst / d, ignore=shutil.ignore_patterns("__pycache__", ".snakemake"))
    return dst
