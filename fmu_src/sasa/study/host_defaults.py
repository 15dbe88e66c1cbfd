"""The FMUs at their defaults in any fixed-step host scheme: the defaults table.

SasaReference + SasaPlant + SasaController with no parameter set (every start value as the
modelDescription declares it), connected as a user connects them, run at a fixed communication
step under Gauss-Seidel (plant first, controller first) and Jacobi. The default reference is the
paper's tracking profile (1 mrad, 0.02 Hz sine; Fig. 5 with the default gains, delta = 1 and
patch 1 driven). A run passes when it tracks as the paper's loop does: the voltage stays within
+-V_max unclipped (no sample saturates) and the tracking error over the second half is below
:data:`TRACKING_BOUND`.

Command line (prints the table as markdown)::

    python -m sasa.study.host_defaults --build build/native [--steps 1e-4 1e-3 1e-2 2e-2]
        [--no-echo] [--stop 10]
"""
from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..cosim.master import run_scenario
from ..cosim.scenario import load_scenario_doc

SCHEMES: dict[str, tuple[str, list[str] | None]] = {
    "GS, plant first": ("gauss-seidel", ["reference", "plant", "controller"]),
    "GS, controller first": ("gauss-seidel", ["controller", "plant", "reference"]),
    "Jacobi": ("jacobi", None),
}
"""Host schemes: label -> (algorithm, order)."""

STEPS = (1e-4, 1e-3, 1e-2, 2e-2)
"""Communication steps of the defaults test [s]."""

TRACKING_BOUND = 1e-6
"""Largest tracking error |theta - theta_d| over the second half of the run that passes [rad]:
0.1 % of the default reference's 1 mrad amplitude. The paper's loop (the continuous law, Fig. 5)
tracks to 5.3e-9 rad, the sampled-data realisation at 20 ms to 3.8e-8 rad (sasa.sampled)."""

CONTROLLERS: dict[str, tuple[float, bool]] = {
    "SasaController": (TRACKING_BOUND, True),
    "SasaRobustController": (1e-5, False),
}
"""Controller FMU -> (its tracking bound [rad], whether it reads the plant's voltage echo).
SasaRobustController is held to its own tracking figure of the robustness matrix (1e-5 rad:
an integral loop with a static-inverse feedforward lags the 0.02 Hz sine by a few urad) and runs
with a plant that carries no time stamp: it has no ``V_applied`` input."""

CONNECTIONS = [
    "reference.theta_d -> controller.theta_d",
    "reference.theta_d_dot -> controller.theta_d_dot",
    "reference.theta_d_ddot -> controller.theta_d_ddot",
    "plant.theta -> controller.theta",
    "plant.theta_dot -> controller.theta_dot",
    "plant.eta -> controller.eta",
    "plant.eta_dot -> controller.eta_dot",
    "controller.V -> plant.V",
]
ECHO = "plant.V_applied -> controller.V_applied"
"""The plant's echo of the voltage it held over its last step (connected unless ``echo=False``)."""


def scenario_doc(step: float, scheme: str, stop: float = 10.0, echo: bool = True,
                 controller: str = "SasaController") -> dict[str, Any]:
    """A scenario of the three FMUs with no parameter set (``controller``: a key of
    :data:`CONTROLLERS`; the echo is connected only to a controller that reads it)."""
    echo = echo and CONTROLLERS[controller][1]
    algorithm, order = SCHEMES[scheme]
    sim: dict[str, Any] = {"start": 0.0, "stop": stop, "step": step, "algorithm": algorithm}
    if order is not None:
        sim["order"] = order
    every = max(1, int(round(1e-2 / step)))
    return {
        "description": f"defaults, {scheme}, step {step:g} s",
        "connections": CONNECTIONS + ([ECHO] if echo else []),
        "simulation": sim,
        "output": {"record": ["plant.theta", "reference.theta_d", "controller.V"], "every": every},
        "instances": {"reference": {"fmu": "SasaReference"}, "plant": {"fmu": "SasaPlant"},
                      "controller": {"fmu": controller}},
    }


def run(build: Path, step: float, scheme: str, stop: float = 10.0, echo: bool = True,
        controller: str = "SasaController") -> dict[str, Any]:
    """One run: status, max |e| over the second half [rad], peak |V| [V] (every step), wall [s];
    ``ok`` against the controller's bound (:data:`CONTROLLERS`)."""
    doc = scenario_doc(step, scheme, stop, echo, controller)
    sc = load_scenario_doc(doc, Path(build) / "defaults.toml", build_dir=Path(build))
    t0 = time.perf_counter()
    r = run_scenario(sc, progress=False)
    wall = time.perf_counter() - t0
    out: dict[str, Any] = {"scheme": scheme, "step": step, "status": r.status, "wall": wall,
                           "error": r.error}
    if r.data.size:
        t = r.column("time")
        e = r.column("plant.theta") - r.column("reference.theta_d")
        half = t >= t[-1] / 2
        out["max_e_second_half"] = float(np.max(np.abs(e[half]))) if half.any() else math.nan
        out["peak_V"] = float(np.max(np.abs(r.column("controller.V[1]"))))
    ok = (r.ok and out.get("max_e_second_half", math.inf) <= CONTROLLERS[controller][0]
          and out.get("peak_V", math.inf) < 200.0)
    out["ok"] = bool(ok)
    return out


def table(rows: list[dict[str, Any]], steps=STEPS) -> str:
    """Markdown: one row per scheme, one column per step; max |e| of the second half, peak |V|."""
    by = {(r["scheme"], r["step"]): r for r in rows}
    lines = ["| scheme | " + " | ".join(f"{s * 1e3:g} ms" for s in steps) + " |",
             "|---" * (len(steps) + 1) + "|"]
    for scheme in SCHEMES:
        cells = []
        for s in steps:
            r = by.get((scheme, s))
            if r is None:
                cells.append("")
            elif r["status"] != "completed":
                cells.append(f"fails ({r['status']})")
            else:
                cells.append(f"{'ok' if r['ok'] else 'fails'}: {r['max_e_second_half']:.2g} rad, "
                             f"{r['peak_V']:.3g} V")
        lines.append(f"| {scheme} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build", type=Path, default=Path("build/native"))
    ap.add_argument("--steps", type=float, nargs="+", default=list(STEPS))
    ap.add_argument("--stop", type=float, default=10.0)
    ap.add_argument("--no-echo", action="store_true", help="leave the plant's V_applied echo unconnected")
    ap.add_argument("--controller", choices=list(CONTROLLERS), default="SasaController")
    a = ap.parse_args(argv)
    rows = []
    for scheme in SCHEMES:
        for s in a.steps:
            r = run(a.build, s, scheme, a.stop, echo=not a.no_echo, controller=a.controller)
            rows.append(r)
            print(f"{scheme:22s} {s:g} s: {r['status']} ok={r['ok']} "
                  f"max|e|={r.get('max_e_second_half', math.nan):.3g} "
                  f"peak|V|={r.get('peak_V', math.nan):.3g} wall={r['wall']:.1f} s", flush=True)
    print(table(rows, a.steps))
    return 0 if all(r["ok"] for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
