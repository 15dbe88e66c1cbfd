"""The paper's three-panel plot: attitude against desired, tracking error, voltages (Agg backend)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..files import atomic_write

__all__ = ["plot_run", "plot_columns", "envelope"]


def plot_columns(columns: list[str], data: np.ndarray,
                 summary: dict[str, Any]) -> tuple[list[str], np.ndarray]:
    """The columns :func:`plot_run` draws (time, attitude, desired, voltages; every column when
    the run has no attitude signal), so that a plot process is sent only those."""
    sig = summary.get("signals") or {}
    if sig.get("attitude") not in columns:
        return list(columns), data
    want = [sig.get("attitude"), sig.get("desired"), *(sig.get("voltages") or [])]
    keep = [0] + sorted({columns.index(c) for c in want if c in columns[1:]})
    return [columns[i] for i in keep], data[:, keep]


ENVELOPE_BUCKETS = 2048
"""A line of more samples than twice this is drawn through each bucket's extremes (:func:`envelope`)."""


def envelope(t: np.ndarray, y: np.ndarray, buckets: int = ENVELOPE_BUCKETS
             ) -> tuple[np.ndarray, np.ndarray]:
    """The samples of y(t) a plot line needs: the first and the last, and the smallest and the
    largest of each of ``buckets`` runs of consecutive samples, in time order (all of them when
    there are at most 2 ``buckets``). At 2048 buckets over a plot less than 2048 pixels wide,
    each pixel column holds the extremes of every run in it, so the line covers the same pixels
    (the plot's 825-pixel axes: 2.5 runs a column); the legend's placement and the drawing cost
    that many vertices instead of every sample."""
    n = len(y)
    if n <= 2 * buckets:
        return t, y
    k = -(-n // buckets)                      # samples per run
    m = n // k                                # whole runs
    runs = y[:m * k].reshape(m, k)
    base = np.arange(m) * k
    keep = np.concatenate([[0, n - 1], base + runs.argmin(axis=1), base + runs.argmax(axis=1),
                           np.arange(m * k, n)])
    keep = np.unique(keep)
    return t[keep], y[keep]


def plot_run(columns: list[str], data: np.ndarray, summary: dict[str, Any], path: Path | str) -> Path:
    """Write ``path`` (PNG). Signals from ``summary["signals"]``; without an attitude signal every
    recorded column gets its own line in one panel."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    sig = summary.get("signals") or {}
    t = data[:, 0]
    col = {c: i for i, c in enumerate(columns)}
    title = summary.get("scenario", "")
    if summary.get("status") == "failed":
        title += "  (FAILED, partial result)"
    att, des = sig.get("attitude"), sig.get("desired")
    volts = [v for v in sig.get("voltages") or [] if v in col]
    if att in col:
        fig, axes = plt.subplots(3, 1, sharex=True, figsize=(7.5, 8))
        ax = axes[0]
        ax.plot(*envelope(t, 1e3 * data[:, col[att]]), label=att)
        if des in col:
            ax.plot(*envelope(t, 1e3 * data[:, col[des]]), "--", label=des)
        ax.set_ylabel("attitude [mrad]")
        ax.legend(loc="best", fontsize=8)
        ax = axes[1]
        if des in col:
            ax.plot(*envelope(t, data[:, col[att]] - data[:, col[des]]))
        ax.set_ylabel("error θ - θ_d [rad]")
        ax = axes[2]
        for v in volts:
            ax.plot(*envelope(t, data[:, col[v]]), label=v)
        if volts:
            ax.legend(loc="best", fontsize=8)
        ax.set_ylabel("voltage [V]")
        ax.set_xlabel("time [s]")
    else:
        fig, ax = plt.subplots(1, 1, figsize=(7.5, 4))
        for c in columns[1:]:
            ax.plot(*envelope(t, data[:, col[c]]), label=c)
        ax.legend(loc="best", fontsize=7)
        ax.set_xlabel("time [s]")
        axes = [ax]
    for ax in np.atleast_1d(axes):
        ax.grid(True, alpha=0.3)
        # short tick labels (a power of ten above the axis), so that fixed margins hold them
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 4))
    fig.suptitle(title, fontsize=10)
    # fixed margins: a tight layout renders the figure once more to measure it (0.1 s of the
    # 0.27 s this plot took with it, 10,001 samples)
    fig.subplots_adjust(left=0.12, right=0.97, top=0.93 if att in col else 0.88,
                        bottom=0.07 if att in col else 0.13, hspace=0.12)
    return save_figure(fig, path, dpi=110, compress_level=1)


def save_figure(fig, path: Path, dpi: int, compress_level: int = 6) -> Path:
    """Write a matplotlib figure as PNG atomically (temp file renamed over ``path``) and close
    it. ``compress_level``: zlib's, 0-9 (1 encodes a 10,000-sample plot in about half the time
    of the default 6, for a file about 15 % larger)."""
    import matplotlib.pyplot as plt

    try:
        with atomic_write(path, "wb") as f:
            fig.savefig(f, dpi=dpi, format="png", pil_kwargs={"compress_level": compress_level})
    finally:
        plt.close(fig)
    return path
