"""icelattice.provenance.code_fingerprint: which files it covers.

The fingerprint is the SHA-256 of every ``.py`` and ``.yaml`` file of the package,
by relative path in sorted order, outside ``__pycache__`` (numba's cache lives
there and must not change it). The reference below is that definition written the
plain way (a walk of every file, filtered afterwards); the package's walk skips the
cache folders while it walks and must give the same digest.
"""
from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import icelattice
from icelattice import provenance


def _reference(root: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.is_file() and p.suffix in (".py", ".yaml") and "__pycache__" not in p.parts:
            h.update(p.relative_to(root).as_posix().encode() + b"\0")
            h.update(p.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def test_fingerprint_is_the_digest_of_the_package_sources():
    root = Path(icelattice.__file__).resolve().parent
    assert provenance.code_fingerprint.__wrapped__() == _reference(root)


def test_fingerprint_follows_sources_and_ignores_caches(tmp_path, monkeypatch):
    pkg = tmp_path / "pkg"
    (pkg / "sub" / "__pycache__").mkdir(parents=True)
    (pkg / "__pycache__" / "numba").mkdir(parents=True)
    shutil.copy(provenance.__file__, pkg / "provenance.py")
    (pkg / "a.py").write_text("x = 1\n")
    (pkg / "sub" / "b.yaml").write_text("k: 2\n")
    (pkg / "notes.txt").write_text("not a source\n")
    (pkg / "__pycache__" / "numba" / "k.py").write_text("cached\n")
    monkeypatch.setattr(provenance, "__file__", str(pkg / "provenance.py"))

    def fingerprint():
        return provenance.code_fingerprint.__wrapped__()

    first = fingerprint()
    assert first == _reference(pkg)
    (pkg / "notes.txt").write_text("edited\n")
    (pkg / "sub" / "__pycache__" / "c.py").write_text("cached\n")
    assert fingerprint() == first  # neither a non-source file nor a cache counts
    (pkg / "sub" / "b.yaml").write_text("k: 3\n")
    assert fingerprint() != first and fingerprint() == _reference(pkg)
