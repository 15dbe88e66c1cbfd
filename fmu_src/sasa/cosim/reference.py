"""The physics core's monolithic reference for a scenario of the standard sasa FMUs.

A verification tool, not part of the master: it reads the controller and reference parameters of
a loaded scenario and runs :func:`sasa.simulate.simulate_closed_loop` with the continuous
controller, so co-simulation results can be compared with it (tests, benchmarks).
"""
from __future__ import annotations

import warnings

import numpy as np


def monolithic_reference(sc, t_eval: np.ndarray, controller: str = "controller",
                         reference: str = "reference", plant: str = "plant", rtol: float = 1e-10):
    """Continuous-controller closed loop of scenario ``sc`` at times ``t_eval`` [s] (Radau at
    relative tolerance ``rtol``).

    The plant must be the Table 1 Galerkin plant (no plant parameters set): anything else is refused.
    Returns a :class:`sasa.simulate.ClosedLoopResult`.
    """
    from ..control import SasaController
    from ..dynamics import EquationsOfMotion
    from ..galerkin import galerkin_model
    from ..params import ControlGains, table1
    from ..simulate import simulate_closed_loop
    from ..trajectory import Trajectory

    if sc.instances[plant].parameters:
        raise ValueError(f"monolithic_reference models the Table 1 plant; instance {plant!r} sets "
                         f"{sorted(sc.instances[plant].parameters)}")
    c = sc.instances[controller].parameters
    r = sc.instances[reference].parameters
    model = galerkin_model(table1(), 4)
    gains = ControlGains(lambda_theta=c["lambda_theta"], K_theta=c["K_theta"], K_xi=c["K_xi"],
                         delta=c["delta"])
    drive = [bool(c.get("drive[1]", True)), bool(c.get("drive[2]", False))]
    ctl = SasaController(model, gains, drive, c.get("V_max", 200.0))
    traj = Trajectory(profile=r.get("profile", 0), amplitude=r.get("amplitude", 1e-3),
                      frequency=r.get("frequency", 0.02), start_time=r.get("start_time", 0.0),
                      duration=r.get("duration", 10.0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # Radau's finite-difference Jacobian
        return simulate_closed_loop(EquationsOfMotion(model), ctl, traj, float(t_eval[-1]),
                                    t_eval=t_eval, rtol=rtol)
