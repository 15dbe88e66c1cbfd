"""Figures of the main-job report (Agg backend, PNG).

:func:`paper_figure` draws a closed-loop run in the layout of the paper's Figs. 5-14: (a) attitude
against desired, (b) attitude error, (c) patch voltages, plus (d) the beam tip deflection, which
the paper's figures do not show. :func:`stability_chart` draws the spectral radius of the sampled
loop against the communication period for several couplings.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..cosim.plots import save_figure
from ..errors import InvalidValue

__all__ = ["paper_figure", "stability_chart"]


def paper_figure(columns: list[str], data: np.ndarray, summary: dict[str, Any], path: Path | str,
                 title: str, undriven: Sequence[str] = ()) -> Path:
    """Four panels against time [s]: theta and theta_d [mrad], theta - theta_d [rad], the patch
    voltages [V] (those in ``undriven`` labelled so), the tip deflection [mm]. Signals from
    ``summary["signals"]``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sig = summary.get("signals") or {}
    col = {c: i for i, c in enumerate(columns)}
    t = data[:, 0]
    att, des, tip = sig.get("attitude"), sig.get("desired"), sig.get("tip")
    if att not in col or des not in col:
        raise InvalidValue(f"{summary.get('scenario')}: metrics.attitude = {att!r}, metrics.desired = "
                           f"{des!r}: not recorded (allowed: recorded columns)")
    fig, axes = plt.subplots(2, 2, sharex=True, figsize=(10, 6.4))
    a, b, c, d = axes.ravel()
    a.plot(t, 1e3 * data[:, col[att]], label="θ (bus)")
    a.plot(t, 1e3 * data[:, col[des]], "--", label="θ_d (desired)")
    a.set_ylabel("attitude [mrad]")
    a.set_title("(a) attitude against desired", fontsize=9)
    a.legend(fontsize=8, loc="best")
    b.plot(t, data[:, col[att]] - data[:, col[des]])
    b.set_ylabel("θ - θ_d [rad]")
    b.set_title("(b) attitude error", fontsize=9)
    for v in sig.get("voltages") or []:
        if v in col:
            c.plot(t, data[:, col[v]], label=v.split(".")[-1] + (" (not driven)" if v in undriven else ""))
    c.set_ylabel("patch voltage [V]")
    c.set_title("(c) control effort", fontsize=9)
    c.legend(fontsize=8, loc="best")
    if tip in col:
        d.plot(t, 1e3 * data[:, col[tip]])
    d.set_ylabel("tip deflection [mm]")
    d.set_title("(d) beam tip deflection", fontsize=9)
    for ax in (c, d):
        ax.set_xlabel("time [s]")
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 4))   # short tick labels
    fig.suptitle(title, fontsize=10)
    # fixed margins (a tight layout renders the figure once more to measure it)
    fig.subplots_adjust(left=0.075, right=0.985, top=0.9, bottom=0.09, wspace=0.2, hspace=0.3)
    return save_figure(fig, Path(path), dpi=90, compress_level=1)


def stability_chart(periods: np.ndarray, curves: dict[str, np.ndarray], path: Path | str,
                    title: str, mark: Sequence[float] = ()) -> Path:
    """Spectral radius [1] against the period T [s] (log-log), one line per coupling in
    ``curves``; the stability limit rho = 1 and the periods in ``mark`` as reference lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.6))
    for name, rho in curves.items():
        ax.plot(periods, rho, label=name)
    ax.axhline(1.0, color="k", lw=0.9, label="ρ = 1 (stability limit)")
    for T in mark:
        ax.axvline(T, color="tab:gray", ls=":", lw=1.0)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("communication period T [s]")
    ax.set_ylabel("spectral radius ρ [1] (invariants removed)")
    ax.set_title(title, fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    return save_figure(fig, Path(path), dpi=90)
