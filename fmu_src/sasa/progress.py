"""The one progress bar of sasa: a line on stderr, redrawn in place, drawn only on a terminal.

``sasa run`` draws it over the steps of a co-simulation (:mod:`sasa.cosim.master`), ``sasa
sweep`` over the runs of a campaign (:mod:`sasa.campaign.runner`). It imports nothing of sasa, so
the engine may use it.
"""
from __future__ import annotations

import sys
import time

__all__ = ["ProgressBar"]


class ProgressBar:
    """``label [####      ] done/total  pct%  rate unit  ETA eta  note``, redrawn at most every
    ``interval`` seconds.

    ``enabled=None`` draws only when the stream is a terminal (never into a log file or a pipe);
    ``per_minute`` gives the rate per minute instead of per second (runs of a campaign).
    """

    def __init__(self, total: int, label: str, unit: str = "steps", enabled: bool | None = None,
                 stream=None, width: int = 30, interval: float = 0.5, per_minute: bool = False):
        self.stream = stream or sys.stderr
        if enabled is None:
            enabled = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.enabled = enabled
        self.total = total
        self.label = label
        self.unit = unit
        self.width = width
        self.interval = interval
        self.per_minute = per_minute
        self.t0 = time.perf_counter()
        self.last = 0.0
        self.shown = False

    def line(self, done: int, note: str = "") -> str:
        """The bar's text after ``done`` of ``total`` (no control characters)."""
        elapsed = time.perf_counter() - self.t0
        frac = done / self.total if self.total else 1.0
        scale, per = (60.0, "min") if self.per_minute else (1.0, "s")
        rate = scale * done / elapsed if elapsed > 0 else 0.0          # unit per s or per min
        left = self.total - done
        eta = f"{left / rate:.1f} {per}" if rate > 0 else "?"
        bar = "#" * int(self.width * frac)
        text = (f"{self.label} [{bar:<{self.width}}] {done}/{self.total} {100 * frac:5.1f}%  "
                f"{rate:.1f} {self.unit}/{per}  ETA {eta}")
        return f"{text}  {note}" if note else text

    def update(self, done: int, note: str = "", force: bool = False) -> None:
        """Redraw after ``done`` of ``total`` (at most once per interval unless ``force``)."""
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and now - self.last < self.interval:
            return
        self.last = now
        self.stream.write("\r\033[K" + self.line(done, note))
        self.stream.flush()
        self.shown = True

    def close(self) -> None:
        """Erase the line, if one was drawn."""
        if self.shown:
            self.stream.write("\r\033[K")
            self.stream.flush()
