"""``sasa report DIR``: one markdown table of every run summary beside the paper's claims.

Reads ``DIR/*/summary.json`` (a complete run) or, where the latest run failed,
``DIR/*/summary.partial.json``. The claims (docs/model.md section 7) are judged from completed runs only,
grouped by the ``config`` and ``delta`` tags of ``[metrics.tags]``:

1. Effort within +-200 V: every peak |V| <= the limit (``v_limit``, default 200 V) and no
   saturation.
2. Tracking error shrinks as delta -> 1: within each configuration, max |e| over the last half
   strictly decreases as delta increases.
3. Slower slew settling for smaller delta: within each configuration, the 2 % settling time
   strictly decreases as delta increases (a run that never settles counts as infinitely slow).

A verdict is "holds", "fails" or "not evaluated" (too few completed runs), with the numbers.

Runs tagged ``case`` and ``plant`` ("galerkin" / "fem", scenarios/testbed) also get a table of the
truth plant against the design plant per case (:func:`model_comparison`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from ..files import atomic_write

__all__ = ["load_summaries", "claims", "model_comparison", "render_model_comparison", "render_report",
           "write_report"]


def load_summaries(directory: Path | str) -> list[dict[str, Any]]:
    out = []
    for d in sorted(Path(directory).iterdir()):
        if not d.is_dir():
            continue
        partial, complete = d / "summary.partial.json", d / "summary.json"
        p = partial if partial.is_file() else complete if complete.is_file() else None
        if p is None:
            continue
        try:
            s = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        s["_dir"] = d.name
        s["_earlier_complete"] = p is partial and complete.is_file()
        out.append(s)
    return out


def _fmt(x: Any, spec: str = ".3g") -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, (int, float)):
        return format(x, spec)
    return str(x)


def _cell(text: str) -> str:
    """Markdown table cell: a literal | must be escaped."""
    return str(text).replace("|", "\\|").replace("\n", " ")


def _tag(s: dict, key: str) -> Any:
    return (s.get("tags") or {}).get(key)


def _peak_v(s: dict) -> float | None:
    pv = (s.get("metrics") or {}).get("peak_abs_voltage") or {}
    vals = [v for v in pv.values() if v is not None]
    return max(vals) if vals else None


def _monotone(points: list[tuple[float, float]]) -> bool:
    """values strictly decrease as the key increases"""
    pts = sorted(points)
    return all(b[1] < a[1] for a, b in zip(pts, pts[1:]))


def claims(summaries: list[dict[str, Any]], v_max: float = 200.0) -> list[tuple[str, str, str]]:
    """[(claim, verdict, evidence)]"""
    done = [s for s in summaries if s.get("status") == "completed"]
    out = []

    # 1. effort
    with_v = [s for s in done if _peak_v(s) is not None]
    if not with_v:
        out.append(("Control effort well within +-200 V", "not evaluated", "no completed run records voltages"))
    else:
        worst = max(with_v, key=_peak_v)
        bad = [s["scenario"] for s in with_v
               if _peak_v(s) > v_max or (s.get("metrics") or {}).get("saturated")]
        verdict = "fails" if bad else "holds"
        ev = f"largest peak |V| = {_peak_v(worst):.3g} V ({worst['scenario']}) over {len(with_v)} runs"
        if bad:
            ev += f"; over the limit or saturated: {', '.join(bad)}"
        out.append(("Control effort well within +-200 V", verdict, ev))

    def grouped(kind: str, metric: str, claim: str, inf_if_none: bool) -> None:
        groups: dict[Any, list[tuple[float, float, str]]] = {}
        for s in done:
            if s.get("kind") != kind or _tag(s, "delta") is None:
                continue
            val = (s.get("metrics") or {}).get(metric)
            if val is None:
                if not inf_if_none:
                    continue
                val = math.inf
            groups.setdefault(_tag(s, "config"), []).append((float(_tag(s, "delta")), float(val), s["scenario"]))
        judged = {g: pts for g, pts in groups.items() if len({p[0] for p in pts}) >= 2}
        if not judged:
            out.append((claim, "not evaluated", f"fewer than two {kind} runs with different delta per config"))
            return
        ok = all(_monotone([(d, v) for d, v, _ in pts]) for pts in judged.values())
        ev = "; ".join(
            f"config {g}: " + ", ".join(f"delta={d:g}: {v:.3g}" for d, v, _ in sorted(pts))
            for g, pts in sorted(judged.items(), key=lambda kv: str(kv[0])))
        out.append((claim, "holds" if ok else "fails", ev))

    grouped("tracking", "max_abs_error_last_half", "Tracking error shrinks as delta -> 1 (max |e|, last half, rad)", False)
    grouped("slew", "settling_time_2pct", "Slewing settles more slowly for smaller delta (2 % settling time, s)", True)
    return out


def model_comparison(summaries: list[dict[str, Any]], worse: float = 1.5) -> list[dict[str, Any]]:
    """Truth plant against design plant, per ``case`` tag (scenarios/testbed).

    Pairs the runs tagged ``plant = "galerkin"`` (the controller's own 4-function model as the
    plant) and ``plant = "fem"`` (the finite-element truth model) of each ``case``. The Galerkin
    controller *degrades* on the truth plant when the truth run failed, saturated, or its max |e|
    over the last half exceeds ``worse`` times the design run's; *comparable* otherwise (or
    *better* below 1 / worse).
    """
    by_case: dict[Any, dict[str, dict]] = {}
    for s in summaries:
        case, plant = _tag(s, "case"), _tag(s, "plant")
        if case is not None and plant in ("galerkin", "fem"):
            by_case.setdefault(case, {})[plant] = s
    rows = []
    for case, pair in by_case.items():
        g, f = pair.get("galerkin"), pair.get("fem")
        row: dict[str, Any] = {"case": case, "kind": (g or f or {}).get("kind")}
        for key, s in (("galerkin", g), ("fem", f)):
            m = (s or {}).get("metrics") or {}
            row[key] = {"status": (s or {}).get("status", "missing"),
                        "max_e": m.get("max_abs_error_last_half"), "rms_e": m.get("rms_error"),
                        "final_e": m.get("final_abs_error"), "settling": m.get("settling_time_2pct"),
                        "peak_v": _peak_v(s) if s else None, "tip": m.get("max_abs_tip_deflection"),
                        "saturated": m.get("saturated")}
        ge, fe = row["galerkin"], row["fem"]
        if ge["status"] != "completed" or ge["max_e"] is None:
            verdict = "not evaluated"
        elif fe["status"] != "completed":
            verdict = "degrades (truth run failed)"
        elif fe["max_e"] is None:
            verdict = "not evaluated"
        else:
            ratio = fe["max_e"] / ge["max_e"] if ge["max_e"] > 0 else math.inf
            row["ratio"] = ratio
            if ratio > worse or (fe["saturated"] and not ge["saturated"]):
                verdict = f"degrades ({ratio:.3g} x the error)"
            elif ratio < 1 / worse:
                verdict = f"better ({ratio:.3g} x the error)"
            else:
                verdict = f"comparable ({ratio:.3g} x)"
        row["verdict"] = verdict
        rows.append(row)
    return rows


def render_model_comparison(summaries: list[dict[str, Any]]) -> str:
    """Markdown: the truth (FE) plant against the design (Galerkin) plant per case; '' if none."""
    rows = model_comparison(summaries)
    if not rows:
        return ""
    lines = ["## Truth plant (finite elements) against design plant (4 Galerkin functions)", "",
             "The same Galerkin controller on both plants (scenarios tagged `case` and `plant`). "
             "e = theta - theta_d.", "",
             "| case | kind | max abs e last half, Galerkin / FE [rad] | RMS e, Galerkin / FE [rad] "
             "| final abs e, Galerkin / FE [rad] | peak abs V, Galerkin / FE [V] "
             "| max abs tip, Galerkin / FE [m] | Galerkin controller on the truth plant |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        g, f = r["galerkin"], r["fem"]

        def pair(k, spec=".3g"):
            return f"{_fmt(g[k], spec)} / {_fmt(f[k], spec)}"
        lines.append("| " + " | ".join(_cell(c) for c in (
            r["case"], _fmt(r["kind"]), pair("max_e"), pair("rms_e"), pair("final_e"),
            pair("peak_v", ".1f"), pair("tip"), r["verdict"])) + " |")
    return "\n".join(lines) + "\n"


def render_report(summaries: list[dict[str, Any]]) -> str:
    lines = ["# sasa report", ""]
    head = ["scenario", "status", "kind", "config", "delta", "algorithm", "step [s]", "steps", "wall [s]",
            "max abs e, last half [rad]", "RMS e [rad]", "settling 2% [s]", "peak abs V [V]",
            "max abs tip [m]", "saturated"]
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "---|" * len(head))
    notes = []
    for s in summaries:
        m = s.get("metrics") or {}
        pv = m.get("peak_abs_voltage") or {}
        status = s.get("status", "?")
        if status != "completed":
            notes.append(f"- {s['scenario']}: {s.get('error')}"
                         + (" (an earlier complete result is kept in results.csv)" if s.get("_earlier_complete") else ""))
        row = [s.get("scenario", s["_dir"]), status, _fmt(s.get("kind")), _fmt(_tag(s, "config")),
               _fmt(_tag(s, "delta")), s.get("algorithm", "-"), _fmt(s.get("step")), _fmt(s.get("steps"), "d"),
               _fmt(s.get("wall_time"), ".1f"), _fmt(m.get("max_abs_error_last_half")), _fmt(m.get("rms_error")),
               _fmt(m.get("settling_time_2pct")) if s.get("kind") == "slew" else "-",
               " / ".join(_fmt(v, ".1f") for v in pv.values()) or "-",
               _fmt(m.get("max_abs_tip_deflection")), _fmt(m.get("saturated"))]
        lines.append("| " + " | ".join(_cell(c) for c in row) + " |")
    if notes:
        lines += ["", "Failed runs:", *notes]
    lines += ["", "## The paper's claims (docs/model.md section 7)", "", "| claim | verdict | evidence |", "|---|---|---|"]
    for claim, verdict, ev in claims(summaries):
        lines.append(f"| {_cell(claim)} | **{verdict}** | {_cell(ev)} |")
    comparison = render_model_comparison(summaries)
    if comparison:
        lines += ["", comparison.rstrip("\n")]
    return "\n".join(lines) + "\n"


def write_report(directory: Path | str) -> tuple[Path, str]:
    directory = Path(directory)
    text = render_report(load_summaries(directory))
    path = directory / "report.md"
    with atomic_write(path, "w") as f:
        f.write(text)
    return path, text
