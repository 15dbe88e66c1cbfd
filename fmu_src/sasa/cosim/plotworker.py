"""A process that draws the run plots while the master steps: ``sasa run``'s plot off the
command's critical path.

Importing matplotlib takes longer than a short run's stepping
(docs/measurements/sasa-run-startup.md). :class:`PlotWorker` starts
``python -m sasa.cosim.plotworker`` before the runs: it imports matplotlib while the FMUs step,
then draws each plot it is sent
(:func:`sasa.cosim.plots.plot_run`, the same PNG as in-process) while the command writes the
run's CSV. Requests and replies are pickles on the worker's stdin and stdout. A request holds
only the columns the plot draws, and a thread writes it, so the command does not wait on the
pipe while the worker is still importing; the worker leaves with ``os._exit`` once its stdin
closes (every plot is written and answered by then), skipping matplotlib's teardown.
"""
from __future__ import annotations

import os
import pickle
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

__all__ = ["PlotWorker"]


class PlotWorker:
    """One plot process for a command's runs: :meth:`submit` a plot, then :meth:`result` waits
    for it (None, or the error's text); :meth:`close` ends the process. A worker that cannot
    start or dies reports it as the plot's error; the data are never lost."""

    def __init__(self) -> None:
        self._proc: subprocess.Popen | None = None
        self._pending = False
        self._sender: threading.Thread | None = None
        self._send_error: str | None = None
        try:
            self._proc = subprocess.Popen([sys.executable, "-m", "sasa.cosim.plotworker"],
                                          stdin=subprocess.PIPE, stdout=subprocess.PIPE)
        except OSError:
            self._proc = None

    @property
    def alive(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def submit(self, columns: list[str], data, summary: dict[str, Any], path: Path) -> bool:
        """Send one plot; False if the worker is not there (draw it in-process instead)."""
        if not self.alive or self._pending:
            return False
        from .plots import plot_columns
        cols, part = plot_columns(list(columns), data, summary)
        request = pickle.dumps((cols, part, summary, str(path)), protocol=pickle.HIGHEST_PROTOCOL)
        self._send_error = None
        stdin = self._proc.stdin

        def send() -> None:
            try:
                stdin.write(request)
                stdin.flush()
            except (OSError, ValueError) as e:
                self._send_error = f"the plot worker ended before it took the plot ({e})"
        self._sender = threading.Thread(target=send, name="sasa-plot-request", daemon=True)
        self._sender.start()
        self._pending = True
        return True

    def result(self) -> str | None:
        """Wait for the plot sent last: None when it was written, else why not."""
        if not self._pending:
            return "no plot was sent to the plot worker"
        self._pending = False
        self._sender.join()
        if self._send_error is not None:
            return self._send_error
        try:
            return pickle.load(self._proc.stdout)
        except (EOFError, OSError, pickle.UnpicklingError):
            return f"the plot worker ended (exit status {self._proc.poll()})"

    def close(self) -> None:
        if self._proc is None:
            return
        try:
            self._proc.stdin.close()
        except OSError:
            pass
        try:
            self._proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        self._proc.stdout.close()
        self._proc = None

    def __enter__(self) -> "PlotWorker":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _serve() -> int:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot  # noqa: F401 -- the import this process is for

    from .plots import plot_run
    inp, out = sys.stdin.buffer, sys.stdout.buffer
    sys.stdout = sys.stderr          # the replies own stdout: any print goes to stderr
    while True:
        try:
            columns, data, summary, path = pickle.load(inp)
        except EOFError:
            sys.stderr.flush()
            os._exit(0)       # every reply is flushed; matplotlib's teardown is not needed
        try:
            plot_run(columns, data, summary, Path(path))
            reply = None
        except Exception as e:  # noqa: BLE001 -- reported as the plot's error
            reply = f"{type(e).__name__}: {e}"
        pickle.dump(reply, out, protocol=pickle.HIGHEST_PROTOCOL)
        out.flush()


if __name__ == "__main__":
    sys.exit(_serve())
