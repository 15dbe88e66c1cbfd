"""The results CSV format, written and read in one place: a header row of column
names, then one row per time, comma separated. ``sasa run`` writes 12 significant digits; the FMI
cross-check package and the third-party host runners 17 (an exact round trip), the cross-check
with quoted names. Files are written atomically (:class:`sasa.files.atomic_write`)."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from ..files import atomic_write

__all__ = ["write_csv", "read_csv"]


def write_csv(path: Path | str, columns: list[str], data: np.ndarray, digits: int = 12,
              quoted: bool = False) -> None:
    """CSV with a header row (names quoted if ``quoted``: the FMI cross-check style) and values
    with ``digits`` significant digits (17: an exact round trip), written atomically."""
    with atomic_write(path, "w") as f:
        f.write(",".join(f'"{c}"' if quoted else c for c in columns) + "\n")
        if len(data):
            np.savetxt(f, data, delimiter=",", fmt=f"%.{digits}g")


def read_csv(path: Path | str, columns: Sequence[str] | None = None
             ) -> tuple[list[str], np.ndarray]:
    """(column names, rows) of a results CSV. With ``columns``: only those of them the file has,
    in the file's order (the other fields are not converted: 4-5 times faster on a run of 35
    columns read for 3)."""
    path = Path(path)
    with open(path) as f:
        header = [h.strip().strip('"') for h in f.readline().strip().split(",")]
    use = None
    if columns is not None:
        use = sorted({header.index(c) for c in columns if c in header})
        header = [header[i] for i in use]
        if not use:
            return header, np.zeros((0, 0))
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2, usecols=use)
    if data.size == 0:
        data = np.zeros((0, len(header)))
    return header, data
