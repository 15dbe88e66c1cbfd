"""Writing run results: CSV, summary.json, plot.png; atomic writes; partial results.

Layout of ``sasa run SCENARIO --out DIR`` for a scenario file ``<stem>.toml``::

    DIR/<stem>/results.csv     time, then one column per recorded "instance.variable"
    DIR/<stem>/summary.json    metrics and run figures (sasa.cosim.metrics), "status": "completed"
    DIR/<stem>/plot.png        attitude vs desired, error, voltages

A failed run writes ``results.partial.csv``, ``summary.partial.json`` ("status": "failed",
"error": ...) and ``plot.partial.png`` instead and leaves an earlier complete result untouched. A
completed run removes stale partial files. Every file is written to a temporary file in the same
directory and renamed into place, so a reader never sees a half-written file.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..files import atomic_write
from .csvfile import read_csv, write_csv
from .master import RunResult
from .metrics import summarize

__all__ = ["write_csv", "read_csv", "write_json", "write_run", "result_paths"]

COMPLETE = {"csv": "results.csv", "summary": "summary.json", "plot": "plot.png"}
PARTIAL = {"csv": "results.partial.csv", "summary": "summary.partial.json", "plot": "plot.partial.png"}


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        x = float(x)
        return x if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def write_json(path: Path | str, obj: Any) -> None:
    with atomic_write(path, "w") as f:
        json.dump(_jsonable(obj), f, indent=2)
        f.write("\n")


def result_paths(run_dir: Path, complete: bool) -> dict[str, Path]:
    names = COMPLETE if complete else PARTIAL
    return {k: run_dir / v for k, v in names.items()}


def write_run(result: RunResult, out_dir: Path | str, plot: bool = True,
              plotter=None) -> dict[str, Path]:
    """Write a run's files under ``out_dir/<stem>/``; return their paths. ``plotter``: a
    :class:`sasa.cosim.plotworker.PlotWorker` that draws the plot while the CSV is written
    (else it is drawn here); summary.json is written last, with any plot error in it."""
    run_dir = Path(out_dir) / result.scenario.stem
    paths = result_paths(run_dir, result.ok)
    summary = summarize(result)
    plotting = bool(plot and len(result.data))
    sent = plotting and plotter is not None and plotter.submit(
        result.columns, result.data, summary, paths["plot"])
    write_csv(paths["csv"], result.columns, result.data)
    if sent:
        err = plotter.result()
        if err is not None:          # a plot must never lose the data
            summary["plot_error"] = err
            paths.pop("plot")
    elif plotting:
        from .plots import plot_run

        try:
            plot_run(result.columns, result.data, summary, paths["plot"])
        except Exception as e:  # a plot must never lose the data
            summary["plot_error"] = str(e)
            paths.pop("plot")
    else:
        paths.pop("plot")
    write_json(paths["summary"], summary)
    if result.ok:
        for p in PARTIAL.values():
            try:
                (run_dir / p).unlink()
            except FileNotFoundError:
                pass
    return paths
