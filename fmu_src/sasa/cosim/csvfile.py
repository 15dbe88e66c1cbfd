"""The results CSV format, written and read in one place: a header row of column
names, then one row per time, comma separated. ``sasa run`` writes 12 significant digits; the FMI
cross-check package and the third-party host runners 17 (an exact round trip), the cross-check
with quoted names. Files are written atomically (a reader never sees half a file)."""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["atomic_write", "write_csv", "read_csv"]


def _file_mode() -> int:
    """The mode open() gives a new file: 0o666 less the process's umask (mkstemp's is 0o600)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


_FILE_MODE = _file_mode()


class atomic_write:
    """``with atomic_write(path, "w") as f:`` writes to a temp file renamed over ``path`` on success;
    the file gets the mode open() would give it (readable by others under the usual umask 022)."""

    def __init__(self, path: Path | str, mode: str = "w"):
        self.path = Path(path)
        self.mode = mode

    def __enter__(self):
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, self.tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent)
        if hasattr(os, "fchmod"):          # POSIX (Windows has it from Python 3.13)
            os.fchmod(fd, _FILE_MODE)
        self.f = os.fdopen(fd, self.mode)
        return self.f

    def __exit__(self, exc_type, exc, tb):
        self.f.close()
        if exc_type is None:
            os.replace(self.tmp, self.path)
        else:
            try:
                os.unlink(self.tmp)
            except OSError:
                pass
        return False


def write_csv(path: Path | str, columns: list[str], data: np.ndarray, digits: int = 12,
              quoted: bool = False) -> None:
    """CSV with a header row (names quoted if ``quoted``: the FMI cross-check style) and values
    with ``digits`` significant digits (17: an exact round trip), written atomically."""
    with atomic_write(path, "w") as f:
        f.write(",".join(f'"{c}"' if quoted else c for c in columns) + "\n")
        if len(data):
            np.savetxt(f, data, delimiter=",", fmt=f"%.{digits}g")


def read_csv(path: Path | str) -> tuple[list[str], np.ndarray]:
    path = Path(path)
    with open(path) as f:
        header = [h.strip().strip('"') for h in f.readline().strip().split(",")]
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if data.size == 0:
        data = np.zeros((0, len(header)))
    return header, data
