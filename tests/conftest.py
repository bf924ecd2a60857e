"""Fixtures shared by the workflow tests."""
from __future__ import annotations

from pathlib import Path

import pytest
from _workflow import copy_workflow


@pytest.fixture(scope="module")
def repo(tmp_path_factory) -> Path:
    """A private copy of the workflow (Snakefile, workflow/, config/, profiles/) per test module."""
    return copy_workflow(tmp_path_factory.mktemp("repo"))
