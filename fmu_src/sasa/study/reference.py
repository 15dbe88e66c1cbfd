"""The physics core's monolithic reference for a scenario of the standard sasa FMUs.

A verification tool, not part of the master: it reads the plant, controller and reference
parameters of a loaded scenario through the FMUs' one parameter reader (:mod:`sasa.fmi.reader`:
the interface defaults, overridden by the scenario's values) and runs
:func:`sasa.simulate.simulate_closed_loop` with the continuous controller, so co-simulation
results can be compared with it (tests, benchmarks).
"""
from __future__ import annotations

import warnings

import numpy as np

from ..control import SasaController
from ..dynamics import EquationsOfMotion
from ..errors import InvalidValue
from ..fmi import reader, registry
from ..galerkin import galerkin_model
from ..simulate import simulate_closed_loop


def scenario_values(sc, name: str, component: str) -> dict:
    """Every parameter of instance ``name`` (a ``component`` FMU): defaults and the scenario's."""
    inst = sc.instances[name]
    return registry.component_values(component, inst.parameters, **reader.sizes_of(inst.variables))


def monolithic_reference(sc, t_eval: np.ndarray, controller: str = "controller",
                         reference: str = "reference", plant: str = "plant", rtol: float = 1e-10,
                         method: str | None = None, jacobian: str = "analytic",
                         atol: float = 1e-13):
    """Continuous-controller closed loop of scenario ``sc`` at times ``t_eval`` [s] (the
    solve_ivp ``method`` at relative tolerance ``rtol``, absolute ``atol``; ``method`` and
    ``jacobian`` as :func:`sasa.simulate.simulate_closed_loop`'s: "analytic", the closed loop's
    exact Jacobian (:mod:`sasa.closedloop`), or "numerical", the law composed call by call with
    scipy's finite differences). The default, LSODA with the analytic Jacobian, agrees with the
    former reference (Radau, "numerical") within 1e-9 rad on every paper scenario
    (tests/test_reference.py) at 1.2-10 times less CPU, and the right-hand side in C where
    the kernel is compiled (:meth:`sasa.closedloop.ClosedLoopODE.compiled_rhs`) halves that
    again (docs/measurements/monolithic-reference.md). ``atol`` 1e-13 rad: at 1e-14, round-off
    of the right-hand side's size made LSODA's error test fail step after step on the
    delta = 0 tracking run (5 to 35 times the evaluations, depending on the last bits).

    The plant must be a Galerkin plant starting at rest and free (SasaPlant's
    ``discretisation = 0``, zero initial state, ``clamped = false``); anything else is refused.
    Returns a :class:`sasa.simulate.ClosedLoopResult`.
    """
    pv = scenario_values(sc, plant, "SasaPlant")
    cv = scenario_values(sc, controller, "SasaController")
    rv = scenario_values(sc, reference, "SasaReference")
    o = reader.plant_options(pv)
    at_rest = (o["theta_0"] == 0 and o["theta_dot_0"] == 0 and not o["eta_0"].any()
               and not o["eta_dot_0"].any())
    if o["discretisation"] != "galerkin" or o["clamped"] or not at_rest or o["friction"].active:
        raise InvalidValue(f"monolithic_reference models a free Galerkin plant starting at rest "
                           f"without Coulomb bearing friction; "
                           f"instance {plant!r} has discretisation {o['discretisation']!r}, "
                           f"clamped {o['clamped']}, initial state at rest: {at_rest}, "
                           f"bearing_coulomb / bearing_breakaway "
                           f"{o['friction'].coulomb} / {o['friction'].breakaway} N m")
    N = reader.sizes_of(sc.instances[plant].variables)["N"]
    if reader.design_kind(cv) != "galerkin":
        raise InvalidValue(f"monolithic_reference feeds the plant's Galerkin state to the controller; "
                           f"instance {controller!r} has design_model "
                           f"{reader.design_kind(cv)!r} (its eta are other "
                           f"coordinates; studies/converged/study.py models that loop)")
    plant_params, _ = reader.model_params(pv)
    ctl: SasaController = reader.controller(cv, N)     # Galerkin-N, the scenario's metric
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # the integrators' step-size warnings
        return simulate_closed_loop(EquationsOfMotion(galerkin_model(plant_params, N)), ctl,
                                    reader.trajectory(rv), float(t_eval[-1]), t_eval=t_eval,
                                    rtol=rtol, atol=atol, method=method, jacobian=jacobian)
