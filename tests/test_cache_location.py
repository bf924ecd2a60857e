"""numba's cache is kept per version of the kernel sources (icelattice._cache_location).

numba validates a cached kernel against its own file only, so a kernel that calls a kernel
of another module keeps the callee's old machine code after the callee's file is edited.
The first test builds that situation on a two-module package in a temporary folder and
checks that, with the package's cache location, a new process runs the edited code.
"""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

from icelattice import _cache_location as cl

CALLEE = "from numba import njit\n\n@njit(cache=True)\ndef callee(x):\n    return x + {c}\n"
CALLER = ("from numba import njit\nfrom .a import callee\n\n"
          "@njit(cache=True)\ndef caller(x):\n    return 2.0 * callee(x)\n")
# what a job does: configure the cache for the package's sources, then import the kernels
RUN = ("import sys; sys.path.insert(0, sys.argv[1]); from icelattice import _cache_location as cl; "
       "from pathlib import Path; cl.configure(Path(sys.argv[1]) / 'pkgx'); "
       "from pkgx.b import caller; print(caller(1.0))")


def _package(root: Path, c: float) -> Path:
    pkg = root / "pkgx"
    pkg.mkdir(exist_ok=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text(CALLEE.format(c=repr(c)))
    (pkg / "b.py").write_text(CALLER)
    return pkg


def _run(root: Path, env) -> float:
    out = subprocess.run([sys.executable, "-c", RUN, str(root)], env=env, check=True,
                         capture_output=True, text=True).stdout
    return float(out.strip().splitlines()[-1])


def test_an_edited_callee_is_not_run_from_a_stale_cache(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in (cl.BASE_ENV, cl.FINGERPRINT_ENV)}
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "cache")
    _package(tmp_path, 1.0)
    assert _run(tmp_path, env) == 4.0  # 2 (1 + 1), compiled and cached
    assert _run(tmp_path, env) == 4.0  # loaded from the cache
    _package(tmp_path, 100.0)  # edit the callee's module only
    # numba alone would load the caller's entry and print 4.0 again
    assert _run(tmp_path, env) == 202.0
    folders = sorted(p.name for p in (tmp_path / "cache").iterdir())
    assert len(folders) == 2 and all(len(f) == 16 for f in folders)


def test_the_fingerprint_follows_kernel_modules_only(tmp_path):
    pkg = _package(tmp_path, 1.0)
    (pkg / "plots.py").write_text("def plot():\n    return 1\n")
    fp = cl.fingerprint(pkg)
    assert [p.name for p in cl.kernel_sources(pkg)] == ["a.py", "b.py"]
    (pkg / "plots.py").write_text("def plot():\n    return 2\n")
    assert cl.fingerprint(pkg) == fp  # no numba in it: the cache stays
    (pkg / "b.py").write_text(CALLER + "\n# a comment\n")
    assert cl.fingerprint(pkg) != fp


def test_modules_a_kernel_module_imports_count_and_comments_do_not(tmp_path):
    pkg = _package(tmp_path, 1.0)
    (pkg / "codes.py").write_text("FIXED = 2  # a global numba freezes into the kernel\n")
    (pkg / "c.py").write_text("from numba import njit\nfrom .codes import (\n    FIXED,\n)\n\n"
                              "@njit(cache=True)\ndef fixed():\n    return FIXED\n")
    (pkg / "cli.py").write_text("def main():\n    from .b import caller  # runs in Python\n")
    assert [p.name for p in cl.kernel_sources(pkg)] == ["a.py", "b.py", "c.py", "codes.py"]
    fp = cl.fingerprint(pkg)
    (pkg / "codes.py").write_text("FIXED = 3\n")
    assert cl.fingerprint(pkg) != fp


def test_child_processes_arrive_at_the_same_folder(tmp_path):
    pkg = _package(tmp_path, 1.0)
    parent = {"NUMBA_CACHE_DIR": str(tmp_path / "base")}
    folder = cl.configure(pkg, env=parent)
    assert folder == tmp_path / "base" / cl.fingerprint(pkg)
    child = dict(parent)  # what a subprocess inherits
    assert cl.configure(pkg, env=child) == folder  # not base/fp/fp
    assert child["NUMBA_CACHE_DIR"] == str(folder)
    # the kernels change between the parent's import and the child's: the child's folder
    (pkg / "a.py").write_text(CALLEE.format(c="2.0"))
    assert cl.configure(pkg, env=dict(parent)) == tmp_path / "base" / cl.fingerprint(pkg) != folder


def test_without_a_user_setting_the_cache_sits_beside_the_package(tmp_path):
    pkg = _package(tmp_path, 1.0)
    env = {}
    folder = cl.configure(pkg, env=env)
    assert folder == pkg / "__pycache__" / "numba" / cl.fingerprint(pkg)
    assert env[cl.BASE_ENV] == str(pkg / "__pycache__" / "numba")


def test_old_fingerprint_folders_are_pruned(tmp_path):
    pkg = _package(tmp_path, 1.0)
    base = tmp_path / "base"
    old = time.time() - 2 * cl.MAX_AGE_S
    names = [f"{i:016x}" for i in range(7)]
    for i, name in enumerate(names):
        (base / name).mkdir(parents=True)
        # names[0..4] a day old or more (newest first), names[5..6] recent
        t = time.time() - 10.0 if i >= 5 else old - i
        os.utime(base / name, (t, t))
    (base / "not-a-fingerprint").mkdir()
    cl.configure(pkg, env={"NUMBA_CACHE_DIR": str(base)})
    left = sorted(p.name for p in base.iterdir())
    # the four newest others kept (the two recent and the two newest old ones), and
    # anything that is not a fingerprint folder
    assert left == sorted(names[5:] + names[:2] + ["not-a-fingerprint"])
