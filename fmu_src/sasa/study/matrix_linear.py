"""Linear analysis beside the robustness matrix's runs: each controller row's loop on each plant.

For a row that has a linearisation, the loop L is broken at the controller's voltage (one
signal: the baseline and the paper's law drive patch 1, SasaRobustController drives u with
V_i = s_i u), negative-feedback convention, the plant discretised with zero-order hold at the
row's rate with ``latency`` samples of delay it is not told:

* ``baseline`` (SasaIntegralController): :func:`sasa.linear.integral_baseline_ss`
  (:class:`sasa.robustness.BaselineLaw`);
* ``paper-zoh-d*`` (SasaController, zero-order hold): :func:`sasa.linear.sasa_law_ss`, the
  paper's law linearised about the zero-error rest point on its own Galerkin-4 model (the
  nominal set of the plant's parameter set), fed the plant's theta, theta_dot, eta, eta_dot;
* ``robust`` (SasaRobustController): :func:`sasa.robust_design.loop_transfer` of the law that
  :func:`sasa.robust_design.design` tunes for the rate.

The sampled-data realisations of the paper's law (``paper-sh0-*``, ``paper-sh1-*``) and
controller FMUs named on the command line have no linearisation here: their figures are empty.

Figures (:func:`loop_figures`): gain margin [1], phase margin [deg] and the balanced disk margin
(:func:`sasa.linear.loop_margins`, python-control, on the grid of :data:`GRID_POINTS`), the spectral radius of the closed loop's
discrete poles [1] (< 1: stable), and the first flexible mode's damping ratio, passive and
closed loop. A closed loop that is unstable has no margins (they are left empty, disk margin 0).
"""
from __future__ import annotations

import math
from functools import lru_cache
from typing import Any, Sequence

import numpy as np

__all__ = ["LINEAR_PLANTS", "LINEAR_COLUMNS", "has_linearisation", "row_loop", "loop_figures",
           "linear_table", "write_linear", "robust_tuning"]

LINEAR_PLANTS = ("G4", "FE-8", "FE-16", "testbed")
"""The plants of the linear table (the testbed set on 8 finite-element modes)."""

GRID_POINTS = 800
"""Log-spaced points of the margins' frequency grid, besides the refinement at every lightly
damped open- and closed-loop pole (:func:`sasa.linear.frequency_grid`; its default 4000 log points
change the baseline's disk margin on FE-16 at 100 Hz, latency 1, by 4e-4 relative, at a third of
the cost)."""

LINEAR_COLUMNS = ("row", "plant", "error", "rate", "latency", "stable", "spectral_radius",
                  "gain_margin", "phase_margin", "disk_margin", "zeta_passive", "zeta_closed")


def _kind(entry: dict[str, Any]) -> str | None:
    """Which linearisation a row entry has: "baseline", "paper", "robust" or None."""
    fmu = entry.get("fmu")
    if fmu == "SasaIntegralController":
        return "baseline"
    if fmu == "SasaRobustController":
        return "robust"
    if fmu == "SasaController" and not entry.get("sampled"):
        return "paper"
    return None


def has_linearisation(entry: dict[str, Any]) -> bool:
    return _kind(entry) is not None


def _plant_key(plant: str) -> str:
    return "FE-8" if plant == "testbed" else plant


def _params(plant: str, mult: dict[str, float]):
    """The plant's SasaParams with the model error ``mult`` (the testbed's fixed mass per length
    follows rho_b, as in :func:`sasa.study.matrix.plant_parameters`)."""
    from dataclasses import replace

    from ..robustness import perturbed_params
    from .matrix_axes import base_params
    base = base_params(plant)
    p = perturbed_params(mult, base)
    if base.m_b_override is not None and "rho_b" in mult:
        p = replace(p, m_b_override=base.m_b_override * mult["rho_b"])
    return p


@lru_cache(maxsize=None)
def robust_tuning(parameter_set: str, rate: float):
    """The :class:`sasa.robust.RobustTuning` that :func:`sasa.robust_design.design` produces for
    SasaRobustController's defaults (both patches, FE-8 design model) on a parameter set
    ("table1" or "testbed") at ``rate`` [Hz] (what `sasa design --rate RATE` writes): the stored
    :data:`sasa.study.matrix_axes.ROBUST_TUNINGS`, else the design."""
    from ..robust import RobustTuning
    from ..robust_design import design
    from .matrix_axes import base_params
    from .matrix_axes import ROBUST_TUNINGS
    if (parameter_set, float(rate)) in ROBUST_TUNINGS:
        return RobustTuning(**ROBUST_TUNINGS[(parameter_set, float(rate))])
    return design(base_params("testbed" if parameter_set == "testbed" else "G4"), rate).tuning


def row_loop(entry: dict[str, Any], plant: str, mult: dict[str, float], rate: float,
             latency: int):
    """(L, P): the discrete loop of a row entry (:data:`sasa.study.matrix.ROWS`) on a plant with
    the model error ``mult`` at ``rate`` [Hz] with ``latency`` samples, and the continuous plant
    whose first flexible mode is the passive reference; None without a linearisation."""
    import control as ct

    from .. import linear as lin
    from .. import robustness as rb
    from .matrix_axes import base_params, parameter_set
    kind = _kind(entry)
    if kind is None:
        return None
    dt = 1.0 / rate
    p = _params(plant, mult)
    kw = rb.PLANTS[_plant_key(plant)]
    if kind == "baseline":
        from ..baseline import BaselineGains
        law = rb.BaselineLaw(BaselineGains(), dt)
        P = lin.common_voltage(lin.plant_ss(p, rigid_body=False, **kw), ["theta"], (1.0, 0.0))
        return rb.loop_transfer(law, P, dt, latency), P
    if kind == "paper":
        from ..galerkin import galerkin_model
        from ..params import ControlGains
        g = {k: float(v) for k, v in entry["parameters"].items()
             if k in ("lambda_theta", "K_theta", "K_xi", "delta")}
        model = galerkin_model(base_params(plant), 4)
        K = lin.sasa_law_ss(model, ControlGains(**g), drive=(True, False), dt=dt)
        meas = ["theta", "theta_dot"] + [f"eta{j}" for j in range(1, 5)] + \
            [f"eta_dot{j}" for j in range(1, 5)]
        P = lin.common_voltage(lin.plant_ss(p, rigid_body=False, **kw), meas, (1.0, 0.0))
        L = lin.feedback_loop(P, K[["V1"], meas], dt, latency)
        return L, P[["theta"], :]
    from .. import robust_design as rd
    law = rd.make_law(base_params(plant), robust_tuning(parameter_set(plant), rate))
    P = rd.plant_ss(p, **kw)
    return rd.loop_transfer(law, P, dt, latency), ct.ss(P[["theta"], list(P.input_labels)])


def loop_figures(entry: dict[str, Any], plant: str, mult: dict[str, float], rate: float,
                 latency: int) -> dict[str, Any]:
    """The linear columns of a row on a plant (module docstring); {} without a linearisation."""
    import control as ct

    from .. import linear as lin
    from ..robustness import first_mode_damping
    got = row_loop(entry, plant, mult, rate, latency)
    if got is None:
        return {}
    L, P = got
    rho = float(np.max(np.abs(ct.poles(ct.feedback(L, 1)))))
    out: dict[str, Any] = {"stable": rho < 1.0, "spectral_radius": rho}
    if rho < 1.0:
        poles = np.concatenate([ct.poles(L), ct.poles(ct.feedback(L, 1))])
        m = lin.loop_margins(L, lin.frequency_grid(1.0 / rate, n=GRID_POINTS, poles=poles))
        out.update(gain_margin=m["gain_margin"], phase_margin=m["phase_margin"],
                   disk_margin=m["disk_margin"])
    else:
        out.update(gain_margin=None, phase_margin=None, disk_margin=0.0)
    zp, zc = first_mode_damping(P, L, 1.0 / rate)
    out.update(zeta_passive=zp, zeta_closed=zc)
    return out


def linear_table(rows: dict[str, dict[str, Any]], plants: Sequence[str] = LINEAR_PLANTS,
                 rates: Sequence[float] = (100.0, 50.0), latencies: Sequence[int] = (0, 1),
                 damping_rates: Sequence[float] = (200.0, 1000.0),
                 errors: dict[str, dict[str, float]] | None = None) -> list[dict[str, Any]]:
    """:func:`loop_figures` of every row that has a linearisation, on every plant and model
    error (default nominal), at ``rates`` and, for the rows that damp the beam (SasaRobustController),
    at ``damping_rates`` too, for each latency."""
    from .matrix_axes import DAMPING_FMUS
    errors = {"nominal": {}} if errors is None else errors
    out = []
    for name, entry in rows.items():
        if not has_linearisation(entry):
            continue
        rs = list(rates) + (list(damping_rates) if entry.get("fmu") in DAMPING_FMUS else [])
        for plant in plants:
            for ename, mult in errors.items():
                for rate in rs:
                    for lat in latencies:
                        r = {"row": name, "plant": plant, "error": ename, "rate": rate,
                             "latency": lat}
                        try:
                            r.update(loop_figures(entry, plant, mult, rate, lat))
                        except Exception as e:  # noqa: BLE001 -- recorded, the table goes on
                            r["stable"] = None
                            r["note"] = f"{type(e).__name__}: {e}"
                        out.append(r)
    return out


def _fmt(v) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    if isinstance(v, bool):
        return "1" if v else "0"
    return repr(v) if isinstance(v, float) else str(v)


def write_linear(rows: list[dict[str, Any]], path) -> None:
    """``path`` (a CSV): one line per loop, :data:`LINEAR_COLUMNS`."""
    import csv
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(LINEAR_COLUMNS)
        for r in rows:
            w.writerow([_fmt(r.get(k)) for k in LINEAR_COLUMNS])
