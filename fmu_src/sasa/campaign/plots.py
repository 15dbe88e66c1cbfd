"""Campaign plots (matplotlib, Agg): metric distributions and pass/fail over the varied parameters.

* ``plots/metrics.png``: one histogram per numeric metric over the completed runs, passed and not
  passed stacked in two colours (log-spaced bins for metrics spanning more than two decades).
* ``plots/passfail.png``: every run as a point in the plane of each pair of varied parameters
  (one parameter: against the run number), marked passed / completed but failed a criterion /
  failed / crashed. For a two-parameter grid this is the map of the passing region.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

__all__ = ["plot_campaign"]

STYLE = {
    "passed": dict(color="tab:green", marker="o", label="passed"),
    "criteria": dict(color="tab:orange", marker="s", label="completed, failed a criterion"),
    "failed": dict(color="tab:red", marker="x", label="failed"),
    "crashed": dict(color="black", marker="X", label="crashed (worker died)"),
}


def _outcome(r: dict[str, Any]) -> str:
    if r.get("status") == "crashed":
        return "crashed"
    if r.get("status") != "completed":
        return "failed"
    return "passed" if r.get("passed") else "criteria"


def _log_axis(vals: list[float]) -> bool:
    pos = [v for v in vals if v is not None and v > 0]
    return len(pos) == len(vals) and len(pos) > 1 and max(pos) / min(pos) > 100


def plot_campaign(campaign, rows: list[dict[str, Any]], out_dir: Path | str) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    made = []

    # metric distributions
    metrics = [m for m in campaign.metric_columns() if m != "saturated" and ":" not in m]
    completed = [r for r in rows if r.get("status") == "completed"]
    have = [m for m in metrics if any(r.get(m) is not None for r in completed)]
    if have:
        ncol = min(3, len(have))
        nrow = math.ceil(len(have) / ncol)
        fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.2 * nrow), squeeze=False)
        for ax, m in zip(axes.flat, have):
            ok = [float(r[m]) for r in completed if r.get(m) is not None and r.get("passed")]
            bad = [float(r[m]) for r in completed if r.get(m) is not None and not r.get("passed")]
            vals = ok + bad
            if _log_axis(vals):
                bins = np.geomspace(min(vals), max(vals), 25)
                ax.set_xscale("log")
            else:
                bins = 25
            ax.hist([ok, bad], bins=bins, stacked=True, color=["tab:green", "tab:orange"],
                    label=["passed", "not passed"])
            for c in campaign.criteria:
                if c.metric == m:
                    for b in (c.max, c.min):
                        if b is not None:
                            ax.axvline(b, color="k", ls="--", lw=1)
            ax.set_xlabel(m)
            ax.set_ylabel("runs")
        for ax in list(axes.flat)[len(have):]:
            ax.axis("off")
        axes.flat[0].legend(fontsize=8)
        fig.suptitle(f"{campaign.name}: metric distributions ({len(completed)} completed runs of {len(rows)})")
        fig.tight_layout()
        p = out / "metrics.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        made.append(p)

    # pass / fail over the varied parameters
    params = [p for p in campaign.parameters]
    pairs = [(a, b) for i, a in enumerate(params) for b in params[i + 1:]] if len(params) > 1 else [(None, params[0])]
    pairs = pairs[:6]
    ncol = min(3, len(pairs))
    nrow = math.ceil(len(pairs) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(max(4.6 * ncol, 6.0), 3.8 * nrow + 0.5), squeeze=False)
    for ax, (px, py) in zip(axes.flat, pairs):
        for kind, st in STYLE.items():
            sel = [r for r in rows if _outcome(r) == kind]
            if not sel:
                continue
            xs = [r["run"] for r in sel] if px is None else [r[px.name] for r in sel]
            ys = [r[py.name] for r in sel]
            ax.scatter(xs, ys, s=28, marker=st["marker"], color=st["color"], label=f"{st['label']} ({len(sel)})")
        ax.set_xlabel("run" if px is None else px.name)
        ax.set_ylabel(py.name)
        for p_, setter in ((px, ax.set_xscale), (py, ax.set_yscale)):
            if p_ is not None and (p_.log or _log_axis([r[p_.name] for r in rows])):
                setter("log")
    for ax in list(axes.flat)[len(pairs):]:
        ax.axis("off")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=7, loc="lower center", ncol=min(4, len(labels)) or 1)
    crit = "; ".join(c.label() for c in campaign.criteria) or "completed"
    fig.suptitle(f"{campaign.name}: pass = {crit}", fontsize=9)
    fig.tight_layout(rect=(0, 0.07 if nrow == 1 else 0.04, 1, 1))
    p = out / "passfail.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    made.append(p)
    return made
