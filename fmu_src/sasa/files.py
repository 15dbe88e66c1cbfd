"""Atomic writes: a file or a directory appears whole or not at all.

Everything sasa writes for another process to read (results, FMUs, packages, figures, caches in
``$TMPDIR``) goes through :class:`atomic_write` or :func:`atomic_directory`: the content is
written next to its destination under a temporary name and renamed over it (``os.replace``, atomic
on POSIX within one file system). A reader never sees half a file, and a write that fails leaves
the old file as it was. This module imports nothing of sasa, so the engine may use it.
"""
from __future__ import annotations

import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

__all__ = ["atomic_write", "atomic_directory"]


def _file_mode() -> int:
    """The mode open() gives a new file: 0o666 less the process's umask (mkstemp's is 0o600)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


_FILE_MODE = _file_mode()


class atomic_write:
    """``with atomic_write(path, "w") as f:`` writes to a temp file renamed over ``path`` on success;
    on an exception the temp file is removed and ``path`` is left as it was.

    The file gets ``file_mode`` if given, else the mode open() would give it (readable by others
    under the usual umask 022). Missing parent directories are made.
    """

    def __init__(self, path: Path | str, mode: str = "w", file_mode: int | None = None):
        self.path = Path(path)
        self.mode = mode
        self.file_mode = _FILE_MODE if file_mode is None else file_mode

    def __enter__(self):
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, self.tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent)
        try:
            if hasattr(os, "fchmod"):          # POSIX (Windows has it from Python 3.13)
                os.fchmod(fd, self.file_mode)
            self.f = os.fdopen(fd, self.mode)
        except BaseException:
            os.close(fd)
            os.unlink(self.tmp)
            raise
        return self.f

    def __exit__(self, exc_type, exc, tb):
        try:
            self.f.close()
            if exc_type is None:
                os.replace(self.tmp, self.path)
        finally:
            if os.path.exists(self.tmp):
                os.unlink(self.tmp)
        return False


@contextmanager
def atomic_directory(path: Path | str) -> Iterator[Path]:
    """``with atomic_directory(d) as tmp:`` fills the new directory ``tmp`` beside ``d``, renamed
    to ``d`` on success.

    If ``d`` exists by then (another process made it meanwhile), that one is kept and ``tmp``
    removed; on an exception ``tmp`` is removed. A caller that removes ``tmp`` itself keeps
    nothing.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    try:
        yield tmp
        if tmp.exists():
            try:
                os.replace(tmp, path)
            except OSError:     # made meanwhile by another process: keep that one
                pass
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
