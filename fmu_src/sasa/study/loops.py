"""The standard closed loops of the sasa FMUs, as scenario connection lists.

A scenario names its instances ``reference`` (SasaReference), ``plant`` (SasaPlant),
``controller`` (SasaController) and, with the marker chain, ``markers`` (SasaMarkers). The
scenario generators (``scenarios/*/generate.py``), the tests and the campaigns take their
connections from here, so the loop is written once:

* :data:`REFERENCE` -- the desired attitude and its rates into the controller;
* :data:`STATE_FEEDBACK` -- the plant's own state into the controller;
* :data:`MARKER_FEEDBACK` -- the plant through SasaMarkers (Eqs. 70-71) into the controller;
* :data:`ACTUATION` -- the controller's voltages into the plant.

Vector names (``plant.eta``) stand for all their indexed members (:mod:`sasa.cosim.scenario`).
"""
from __future__ import annotations

from ..errors import InvalidValue

__all__ = ["REFERENCE", "STATE_FEEDBACK", "MARKER_FEEDBACK", "ACTUATION", "ECHO", "closed_loop",
           "toml_lines", "toml_array"]

REFERENCE = ("reference.theta_d -> controller.theta_d",
             "reference.theta_d_dot -> controller.theta_d_dot",
             "reference.theta_d_ddot -> controller.theta_d_ddot")
STATE_FEEDBACK = ("plant.theta -> controller.theta",
                  "plant.theta_dot -> controller.theta_dot",
                  "plant.eta -> controller.eta",
                  "plant.eta_dot -> controller.eta_dot")
MARKER_FEEDBACK = ("plant.theta -> markers.theta_true",
                   "plant.marker_deflection -> markers.marker_deflection",
                   "markers.theta -> controller.theta",
                   "markers.theta_dot -> controller.theta_dot",
                   "markers.eta -> controller.eta",
                   "markers.eta_dot -> controller.eta_dot")
ACTUATION = ("controller.V -> plant.V",)
ECHO = ("plant.V_applied -> controller.V_applied",)
"""The plant's echo of the voltage it held, which SasaController's sample_delay = 2 reads."""


def closed_loop(feedback: str = "state", echo: bool = False) -> list[str]:
    """The reference -> controller -> plant loop, the controller fed by the plant's state
    (``"state"``) or by the marker chain (``"markers"``); ``echo``: and the plant's held voltage
    (:data:`ECHO`)."""
    fb = {"state": STATE_FEEDBACK, "markers": MARKER_FEEDBACK}.get(feedback)
    if fb is None:
        raise InvalidValue(f"feedback = {feedback!r}: allowed 'state' or 'markers'")
    return [*REFERENCE, *fb, *ACTUATION, *(ECHO if echo else ())]


def toml_lines(connections, indent: str = "    ") -> str:
    """The connections as the lines of a TOML array (each quoted, with a trailing comma)."""
    return "\n".join(f'{indent}"{c}",' for c in connections)


def toml_array(connections) -> str:
    """``connections = [...]``, one connection per line."""
    return "connections = [\n" + toml_lines(connections) + "\n]"
