"""Atomic writers for every file kind the package writes: text, PNG figures, PNG metadata.

The one rule: a file appears under its final name only when it is complete. Every
writer here (and :func:`icelattice.parquet_io.write_parquet_atomic`, built on the same
:func:`atomic_path`) writes a temporary file ``.NAME.<random>.tmp`` in the destination
folder (created if needed) and moves it into place with :func:`os.replace`; on any
error, an interruption included, the temporary file is removed and the destination is
left as it was. A writer killed with SIGKILL can leave a ``.NAME.*.tmp`` behind, never
a half-written ``NAME``; :func:`icelattice.run.remove_stale_temp_files` clears those.
The file gets the mode a plain ``open(NAME, "w")`` gives a new file (``0o666`` less the
process's umask; ``tempfile.mkstemp`` alone would make it ``0o600``, readable by its
owner only): results on a shared file system stay readable by whom the umask allows.

- :func:`atomic_path`: the context manager all of them use (yields the temporary path);
- :func:`write_text_atomic`: a text file (logs, YAML configs, Markdown tables);
- :func:`save_figure_atomic`: a matplotlib figure (PNG, or any format matplotlib knows
  from the file's suffix), the figure closed afterwards;
- :func:`stamp_png`: text chunks (version, config hash, seed, ...) added to a PNG.

Config files go through :func:`icelattice.config.write_config_atomic` (YAML, this module's
text writer), Parquet tables through :func:`icelattice.parquet_io.write_parquet_atomic`.
"""
from __future__ import annotations

import json
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator, Mapping


def process_umask() -> int:
    """The process's umask (e.g. ``0o022``), read without changing it where the OS says it
    (Linux: ``/proc/self/status``); elsewhere set and restored at once."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o077)
    os.umask(mask)
    return mask


def default_mode(directory: bool = False) -> int:
    """The mode ``open``/``mkdir`` give a new file (``0o666``) or folder (``0o777``) under
    the process's umask; for files and folders made by ``tempfile``, which uses 0o600/0o700."""
    return (0o777 if directory else 0o666) & ~process_umask()


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success rename it onto ``path``.

    The caller writes the complete file to the yielded path (by name or through a handle
    it opens and closes inside the block; the file exists, empty). On any exception,
    ``KeyboardInterrupt`` included, the temporary file is deleted and the exception
    propagates; ``path`` is untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    tmp = Path(tmp)
    try:
        try:
            os.fchmod(fd, default_mode())  # mkstemp's 0o600 -> what the umask allows
        finally:
            os.close(fd)
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text_atomic(text: str, path: str | os.PathLike) -> Path:
    """Write ``text`` to ``path`` atomically. Returns the path."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return path


def save_figure_atomic(fig, path: str | os.PathLike, **savefig_kwargs) -> Path:
    """Save a matplotlib figure to ``path`` atomically and close it. Returns the path.

    The format is taken from the suffix of ``path`` (the temporary file's own suffix
    is ``.tmp``); ``savefig_kwargs`` go to ``Figure.savefig`` (``dpi``, ``bbox_inches``).
    The figure is closed whether or not saving succeeded.
    """
    import matplotlib.pyplot as plt

    path = Path(path)
    fmt = path.suffix.lstrip(".").lower() or "png"
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=fmt, **savefig_kwargs)
    finally:
        plt.close(fig)
    return path


def stamp_png(path: str | os.PathLike, metadata: Mapping) -> None:
    """Add ``metadata`` (version, config hash, seed, ...) as text chunks to a PNG, atomically.

    Values that are not strings are stored as JSON; chunks the file already has under
    other keys are kept. A file that is not ``.png``, or empty ``metadata``: nothing done.
    """
    from PIL import Image, PngImagePlugin

    path = Path(path)
    if path.suffix.lower() != ".png" or not metadata:
        return
    with Image.open(path) as im:
        im.load()
        info = PngImagePlugin.PngInfo()
        for k, v in (getattr(im, "text", None) or {}).items():
            if k not in metadata:
                info.add_text(k, v)
        for k, v in metadata.items():
            info.add_text(k, v if isinstance(v, str) else json.dumps(v, sort_keys=True))
        with atomic_path(path) as tmp:
            im.save(tmp, format="PNG", pnginfo=info)
