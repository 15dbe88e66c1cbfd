"""A process that draws the run plots while the master steps: ``sasa run``'s plot off the
command's critical path.

Importing matplotlib takes longer than a short run's stepping
(docs/measurements/sasa-run-startup.md). :class:`PlotWorker` starts the plot process before the
runs: a fork of the command (which has imported numpy and sasa by then, so the process only
imports matplotlib) when the command runs one thread and the system has ``fork``, else
``python -m sasa.cosim.plotworker``. It imports matplotlib while the FMUs step, then draws each
plot it is sent (:func:`sasa.cosim.plots.plot_run`, the same PNG as in-process) while the
command writes the run's CSV. Requests and replies are pickles on two pipes. A request holds
only the columns the plot draws, and a thread writes it, so the command does not wait on the
pipe while the worker is still importing; the worker leaves with ``os._exit`` once its input
closes (every plot is written and answered by then), skipping matplotlib's teardown.
"""
from __future__ import annotations

import os
import pickle
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

__all__ = ["PlotWorker"]


class PlotWorker:
    """One plot process for a command's runs: :meth:`submit` a plot, then :meth:`result` waits
    for it (None, or the error's text); :meth:`close` ends the process. A worker that cannot
    start or dies reports it as the plot's error; the data are never lost."""

    def __init__(self) -> None:
        self._proc: subprocess.Popen | _ForkedWorker | None = None
        self._pending = False
        self._sender: threading.Thread | None = None
        self._send_error: str | None = None
        self.kind = None
        """How the process started: "fork", "spawn" (a new interpreter), None (it did not)."""
        try:
            if hasattr(os, "fork") and threading.active_count() == 1:
                self._proc, self.kind = _ForkedWorker(), "fork"
            else:
                self._proc = subprocess.Popen([sys.executable, "-m", "sasa.cosim.plotworker"],
                                              stdin=subprocess.PIPE, stdout=subprocess.PIPE)
                self.kind = "spawn"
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


class _ForkedWorker:
    """The plot process as a fork of this one, with the part of :class:`subprocess.Popen`
    that :class:`PlotWorker` uses (stdin, stdout, poll, wait, kill). Called while the process
    runs one thread, so the fork holds no other thread's lock."""

    def __init__(self) -> None:
        import numpy  # noqa: F401 -- the command needs it anyway; the fork then has it
        from . import plots  # noqa: F401

        req_r, req_w = os.pipe()
        rep_r, rep_w = os.pipe()
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:                  # the plot process: never returns
            try:
                os.close(req_w)
                os.close(rep_r)
                _serve(os.fdopen(req_r, "rb"), os.fdopen(rep_w, "wb"))
            finally:
                os._exit(1)
        os.close(req_r)
        os.close(rep_w)
        self.pid, self.returncode = pid, None
        self.stdin, self.stdout = os.fdopen(req_w, "wb"), os.fdopen(rep_r, "rb")

    def poll(self) -> int | None:
        if self.returncode is None:
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid:
                self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        if timeout is None:
            if self.returncode is None:
                self.returncode = os.waitstatus_to_exitcode(os.waitpid(self.pid, 0)[1])
            return self.returncode
        end = time.monotonic() + timeout
        while self.poll() is None:
            if time.monotonic() > end:
                raise subprocess.TimeoutExpired("sasa plot worker", timeout)
            time.sleep(0.002)
        return self.returncode

    def kill(self) -> None:
        if self.returncode is None:
            try:
                os.kill(self.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


def _serve(inp=None, out=None) -> int:
    """Draw each plot read from ``inp`` (default stdin), reply on ``out`` (default stdout)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot  # noqa: F401 -- the import this process is for

    from .plots import plot_run
    inp = sys.stdin.buffer if inp is None else inp
    out = sys.stdout.buffer if out is None else out
    sys.stdout = sys.stderr          # the replies own the output: any print goes to stderr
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
