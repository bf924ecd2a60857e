"""Where numba's on-disk cache of the package's kernels lives: a folder per version of the
kernels' sources, so a cached kernel never runs code that has changed.

numba checks a cached kernel against the time stamp and size of the file that defines it,
and of that file only. A kernel that calls or inlines kernels of other modules (the
compiled time loops call the force, contact and solver kernels of six modules) carries
their machine code in its cache entry: after an edit of, say, ``forces.py`` alone, numba
would load the old loop, with the old forces, without a word (numba 0.58-0.60; the test
``tests/test_numba_cache.py`` shows it on a two-module package). So the cache is keyed by
the sources of every module of the package that defines kernels, and of the package modules
those import (:func:`kernel_sources`): :func:`configure` points
``NUMBA_CACHE_DIR`` at ``<base>/<fingerprint>`` before numba is imported, ``base`` being
the user's ``NUMBA_CACHE_DIR`` if set, else ``__pycache__/numba`` next to the package (as
numba's own default, beside the sources), else ``~/.cache/icelattice/numba`` where the
package folder is read-only. Processes started from this one (Snakemake jobs, tests'
subprocesses) inherit the setting and arrive at the same folder.

Editing a module that no kernel module imports (the command line, the workflow helpers,
plots, the pre-flight) keeps the cache. Editing a kernel module recompiles every kernel once, in the first process that
calls it. Folders of other fingerprints are removed after a day unused, keeping the last
four.
"""
from __future__ import annotations

import hashlib
import os
import re
import shutil
import sys
import time
from pathlib import Path

#: Environment variables this module sets for child processes: the base folder the
#: fingerprint folders live in, and the fingerprint in use.
BASE_ENV = "ICELATTICE_NUMBA_CACHE_BASE"
FINGERPRINT_ENV = "ICELATTICE_NUMBA_FINGERPRINT"
#: Fingerprint folders kept besides the current one, and the age (s) beyond which the
#: others are removed.
KEEP_OTHERS = 4
MAX_AGE_S = 86400.0


#: A module that defines kernels.
_KERNEL = re.compile(rb"^\s*@(?:numba\.)?(?:njit|jit|vectorize|guvectorize)\b", re.M)
#: A module-level relative import: ``from .x.y import a, b`` (dots, module, names).
_IMPORT = re.compile(rb"^from (\.+)([\w.]*) import \(?([\w, ]*)", re.M)


def _package_imports(path: Path, text: bytes) -> set[Path]:
    """The package's module files that the module at ``path`` imports at module level."""
    out = set()
    for dots, module, names in _IMPORT.findall(text):
        base = path.parent
        for _ in range(len(dots) - 1):
            base = base.parent
        target = base.joinpath(*module.decode().split(".")) if module else base
        cands = [target.with_suffix(".py"), target / "__init__.py"]
        # "from . import x" / "from .pkg import x": x may be a module
        cands += [target / f"{n.split()[0]}.py" for n in names.decode().split(",") if n.strip()]
        out.update(c for c in cands if c.is_file())
    return out


def kernel_sources(package_dir: Path) -> list[Path]:
    """The package's modules whose code can end up in a compiled kernel, sorted: those that
    define kernels (``@njit`` ...) and the package modules they import at module level,
    transitively (numba inlines the kernels a kernel calls and freezes the globals it reads,
    such as the constraint codes of ``constants`` or the ``FASTMATH`` flags, into its
    machine code). Imports inside functions are not followed: those modules' code runs in
    Python."""
    package_dir = package_dir.resolve()
    texts = {}
    for p in package_dir.rglob("*.py"):
        if "__pycache__" not in p.parts:
            try:
                texts[p] = p.read_bytes()
            except OSError:
                continue
    todo = [p for p, t in texts.items() if _KERNEL.search(t)]
    seen = set(todo)
    while todo:
        p = todo.pop()
        for q in _package_imports(p, texts[p]):
            if q not in seen and q in texts:
                seen.add(q)
                todo.append(q)
    return sorted(seen)


def fingerprint(package_dir: Path) -> str:
    """16 hex digits of the SHA-256 over the relative paths and contents of
    :func:`kernel_sources`."""
    package_dir = package_dir.resolve()
    h = hashlib.sha256()
    for p in kernel_sources(package_dir):
        h.update(p.relative_to(package_dir).as_posix().encode())
        h.update(b"\0")
        h.update(p.read_bytes())
        h.update(b"\0")
    return h.hexdigest()[:16]


def _writable(d: Path) -> bool:
    try:
        d.mkdir(parents=True, exist_ok=True)
        probe = d / f".probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
        return True
    except OSError:
        return False


def _base(package_dir: Path, env) -> Path:
    inherited = env.get(BASE_ENV)
    current = env.get("NUMBA_CACHE_DIR")
    if inherited and current and Path(current).parent == Path(inherited):
        return Path(inherited)  # set by this module in a parent process
    if current:
        return Path(current)
    local = package_dir / "__pycache__" / "numba"
    if _writable(local):
        return local
    return Path(os.path.expanduser("~")) / ".cache" / "icelattice" / "numba"


def _prune(base: Path, keep: str) -> None:
    """Remove fingerprint folders other than ``keep`` unused for a day, beyond the newest four."""
    try:
        others = [d for d in base.iterdir() if d.is_dir() and d.name != keep
                  and len(d.name) == 16 and all(c in "0123456789abcdef" for c in d.name)]
    except OSError:
        return
    others.sort(key=lambda d: d.stat().st_mtime, reverse=True)
    now = time.time()
    for d in others[KEEP_OTHERS:]:
        try:
            if now - d.stat().st_mtime > MAX_AGE_S:
                shutil.rmtree(d, ignore_errors=True)
        except OSError:
            continue


def configure(package_dir: Path | None = None, env=None) -> Path:
    """Point numba's cache at the folder of the current kernel sources; returns it.

    Sets ``NUMBA_CACHE_DIR`` (and, when numba is already imported, ``numba.config.CACHE_DIR``)
    in ``env`` (default ``os.environ``), plus :data:`BASE_ENV` and :data:`FINGERPRINT_ENV`
    for child processes.
    """
    package_dir = Path(package_dir or Path(__file__).resolve().parent)
    env = os.environ if env is None else env
    base = _base(package_dir, env)
    fp = fingerprint(package_dir)
    folder = base / fp
    if folder.is_dir():
        try:
            os.utime(folder)  # in use: the pruning goes by this time stamp
        except OSError:
            pass
    env["NUMBA_CACHE_DIR"] = str(folder)
    env[BASE_ENV] = str(base)
    env[FINGERPRINT_ENV] = fp
    numba = sys.modules.get("numba")
    if numba is not None and env is os.environ:
        numba.config.CACHE_DIR = str(folder)
    _prune(base, fp)
    return folder
