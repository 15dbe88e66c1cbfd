"""The campaign's result table: ``runs.csv``, one row per run, appended as runs finish.

Columns: ``run`` (id), one column per varied parameter (the value set), ``status``
(``completed`` | ``failed`` | ``crashed``: the worker process died), ``passed``,
``failed_criteria`` (``;``-separated labels), the metric columns, ``wall_time`` (s, whole run on
the worker, instantiation included), ``sim_time`` (s, the stepping loop), ``init_time``,
``steps``, ``worker`` (host:pid), ``rss_mb`` (the worker's resident memory after the run, MiB),
``instantiations`` / ``extractions`` (FMU instances created / FMUs unzipped for this run: 0 when
the worker reused them), ``error`` (the message of a failed or crashed run).

Numbers are written with ``repr`` (round-trip exact, so a resumed campaign can check that a
recorded run had the planned inputs), Booleans as ``true``/``false``, missing values empty. Each row
is flushed and fsync'ed when written; a torn last line (the writer killed mid-row) is ignored on
reading and completed before the next append. Several rows for one run (a retried failure): the
last one counts.
"""
from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path
from typing import Any, Iterable

__all__ = ["RunTable", "FIXED_HEAD", "FIXED_TAIL", "format_value"]

FIXED_HEAD = ("status", "passed", "failed_criteria")
FIXED_TAIL = ("wall_time", "sim_time", "init_time", "steps", "worker", "rss_mb", "instantiations",
              "extractions", "error")
_BOOL_COLUMNS = {"passed", "saturated"}
_INT_COLUMNS = {"run", "steps", "instantiations", "extractions"}
_TEXT_COLUMNS = {"status", "failed_criteria", "worker", "error"}


def format_value(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""
    return str(v)


def _parse(col: str, s: str) -> Any:
    if col in _TEXT_COLUMNS:
        return s
    if s == "":
        return None
    if col in _BOOL_COLUMNS:
        return s == "true"
    if col in _INT_COLUMNS:
        return int(s)
    return float(s)


class RunTable:
    """Append-only CSV of run rows with a fixed header."""

    def __init__(self, path: Path | str, columns: list[str]):
        self.path = Path(path)
        self.columns = list(columns)

    def header_on_disk(self) -> list[str] | None:
        if not self.path.is_file() or self.path.stat().st_size == 0:
            return None
        with open(self.path, newline="") as f:
            return next(csv.reader(f), None)

    def read(self) -> list[dict[str, Any]]:
        """Every complete row on disk, typed (empty list if there is no table)."""
        if not self.path.is_file():
            return []
        text = self.path.read_text()
        lines_ok = text.endswith("\n")
        rows = list(csv.reader(io.StringIO(text)))
        if not rows:
            return []
        header, body = rows[0], rows[1:]
        if body and not lines_ok:
            body = body[:-1]  # torn last line
        out = []
        for r in body:
            if len(r) != len(header):
                continue
            try:
                out.append({c: _parse(c, v) for c, v in zip(header, r)})
            except ValueError:
                continue
        return out

    def start(self) -> None:
        """Create the file with its header, or make sure an existing one can be appended to."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.header_on_disk() is None:
            with open(self.path, "w", newline="") as f:
                csv.writer(f).writerow(self.columns)
                f.flush()
                os.fsync(f.fileno())
            return
        with open(self.path, "rb+") as f:  # complete or drop a torn last line
            data = f.read()
            if data and not data.endswith(b"\n"):
                cut = data.rfind(b"\n") + 1
                f.seek(cut)
                f.truncate()

    def append(self, rows: Iterable[dict[str, Any]], sync: bool = True) -> None:
        """Append rows (written through to the OS at once: a process that dies keeps them);
        ``sync``: also fsync (a machine that goes down keeps them), about 5 ms a call."""
        with open(self.path, "a", newline="") as f:
            w = csv.writer(f)
            for row in rows:
                w.writerow([format_value(row.get(c)) for c in self.columns])
            f.flush()
            if sync:
                os.fsync(f.fileno())

    def latest(self) -> dict[int, dict[str, Any]]:
        """run id -> its last recorded row."""
        return {r["run"]: r for r in self.read() if r.get("run") is not None}
