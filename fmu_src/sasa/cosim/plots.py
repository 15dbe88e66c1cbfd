"""The paper's three-panel plot: attitude against desired, tracking error, voltages (Agg backend)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..files import atomic_write

__all__ = ["plot_run"]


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
        ax.plot(t, 1e3 * data[:, col[att]], label=att)
        if des in col:
            ax.plot(t, 1e3 * data[:, col[des]], "--", label=des)
        ax.set_ylabel("attitude [mrad]")
        ax.legend(loc="best", fontsize=8)
        ax = axes[1]
        if des in col:
            ax.plot(t, data[:, col[att]] - data[:, col[des]])
        ax.set_ylabel("error θ - θ_d [rad]")
        ax = axes[2]
        for v in volts:
            ax.plot(t, data[:, col[v]], label=v)
        if volts:
            ax.legend(loc="best", fontsize=8)
        ax.set_ylabel("voltage [V]")
        ax.set_xlabel("time [s]")
    else:
        fig, ax = plt.subplots(1, 1, figsize=(7.5, 4))
        for c in columns[1:]:
            ax.plot(t, data[:, col[c]], label=c)
        ax.legend(loc="best", fontsize=7)
        ax.set_xlabel("time [s]")
        axes = [ax]
    for ax in np.atleast_1d(axes):
        ax.grid(True, alpha=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)


def save_figure(fig, path: Path, dpi: int) -> Path:
    """Write a matplotlib figure as PNG atomically (temp file renamed over ``path``) and close it."""
    import matplotlib.pyplot as plt

    try:
        with atomic_write(path, "wb") as f:
            fig.savefig(f, dpi=dpi, format="png")
    finally:
        plt.close(fig)
    return path
