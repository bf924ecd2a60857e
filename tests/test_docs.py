"""The documentation's references resolve: every `module.name` in docs/*.md and README.md is a
module, function, class or attribute of the package, a config key of the schema, or a file name.

What this catches: a function renamed or moved (e.g. by a rewrite of the engine) while the
docs still point at its old place. It does not judge the prose."""
from __future__ import annotations

import importlib
import pkgutil
import re
from pathlib import Path

import icelattice
from icelattice.config import schema

REPO = Path(__file__).resolve().parents[1]
DOCS = sorted((REPO / "docs").glob("*.md")) + [REPO / "README.md"]
FILE_SUFFIXES = (".parquet", ".log", ".png", ".yaml", ".md", ".smk", ".py", ".json", ".rst", ".tsv")
MODULES = {m.name.split(".", 1)[1] for m in pkgutil.walk_packages(icelattice.__path__, "icelattice.")}


def _is_config_key(parts: list[str]) -> bool:
    """A key of the config schema (``section.key``, nested: ``tradeoff.reference.dt_factor``)."""
    node = schema()
    for p in parts:
        props = node.get("properties") if isinstance(node, dict) else None
        if not props or p not in props:
            return False
        node = props[p]
    return True


def _resolves(parts: list[str]) -> bool:
    for n in range(len(parts), 0, -1):
        if ".".join(parts[:n]) in MODULES:
            obj = importlib.import_module("icelattice." + ".".join(parts[:n]))
            for a in parts[n:]:
                if not hasattr(obj, a):
                    return False
                obj = getattr(obj, a)
            return True
    return False


def test_every_code_reference_in_the_docs_resolves():
    assert len(DOCS) >= 5
    unresolved, checked = [], 0
    for md in DOCS:
        for tok in re.findall(r"`([A-Za-z_][\w]*(?:\.[\w]+)+)`", md.read_text()):
            parts = tok.split(".")
            if parts[0] not in MODULES and parts[0] not in schema()["properties"]:
                continue  # not ours (e.g. scipy.sparse, os.replace)
            if tok.endswith(FILE_SUFFIXES):
                continue
            checked += 1
            if not (_resolves(parts) or _is_config_key(parts)):
                unresolved.append(f"{md.name}: {tok}")
    assert checked > 100, checked  # the docs do name the code
    assert not unresolved, "references to nothing: " + ", ".join(unresolved)


def test_every_package_module_is_in_the_architecture_and_the_readme_layout():
    arch = (REPO / "docs" / "architecture.md").read_text()
    readme = (REPO / "README.md").read_text()
    layout = readme[readme.index("## Layout"):]
    top = sorted({m.split(".")[0] for m in MODULES} - {"_numba", "data"})
    assert [m for m in top if f"**`{m}`**" not in arch and f"**`{m}/`**" not in arch] == []
    assert [m for m in top if not re.search(rf"\b{re.escape(m)}\b", layout)] == []
