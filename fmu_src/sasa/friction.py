"""Coulomb friction with stiction in the bus bearing: a stick/slip switching model, its
switches located to within one plant substep.

The bearing exerts a torque tau_f on the bus (first row of Eq. 58), set-valued at rest:

    slipping (theta_dot != 0):  tau_f = -tau_c sign(theta_dot)
    stuck    (theta_dot == 0):  tau_f = whatever holds the bus at rest, while |tau_f| <= tau_s

with tau_c the kinetic (Coulomb) torque and tau_s >= tau_c the breakaway torque. The plant's
exponential integrator (:mod:`sasa.stepper`) advances each substep hs in one of two modes:

* **stuck** (theta_dot = 0 at the substep's start): the substep of the held bus (the clamped
  model, the beams' linear dynamics exact: with theta_dot = 0 the nonlinear terms vanish); at its
  end the holding torque tau_h = 2 C . eta_ddot (the bus row of Eq. 56 with theta_ddot =
  theta_dot = 0) is compared with tau_s. Within it the bus stays stuck: theta_dot = 0 and theta
  unchanged, to the bit. Beyond it the bus breaks away: the substep is redone slipping.
* **slipping**: the frictionless substep plus the response r tau to the bearing torque held over
  it, r = hs phi_1(hs L) [0; M0^-1 e1] (the linear part's exact response to a constant bus
  torque), with tau solved implicitly on the rate at the substep's end, as the time-stepping
  schemes of non-smooth mechanics do (Moreau 1988; Stewart & Trinkle 1996):
  theta_dot+ = theta_dot_free + r_bus tau, tau in -tau_c Sign(theta_dot+). Its one solution: the
  bus stops (theta_dot+ = 0 exactly; it is stuck from the next substep on) if the torque that
  stops it, -theta_dot_free / r_bus, is at most tau_c in size, else it slips with
  tau = -tau_c sign(theta_dot_free) and the invariant z1 + b theta (Eq. 30) is put at its
  frictionless value plus tau hs along theta_dot, as the plant's momentum projection does.

Accuracy: no chattering; a stuck bus does not creep; while slipping z1 falls by tau_c hs per
substep to round-off, and a rigid spin-down is exact at every substep end (the rigid block of r is
(hs^2 / 2, hs) / J); the beams see the friction torque through the linear part exactly (the
eta-dependent inertia's correction to it, 2 eta^T S eta / J0, is dropped). The switches are
located to within one substep (the plant's, at most 1 ms): the stop is taken at the end of the
substep in which theta_dot would cross 0, the breakaway at the end of the first substep whose
holding torque exceeds tau_s (docs/model.md section 12 has the measured figures).
tau_c = tau_s = 0 is no friction: the plant then steps exactly as without this module.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .dynamics import bus_inertia, momentum_invariant
from .model import StructuralModel
from .params import ParameterError


@dataclass(frozen=True)
class BearingFriction:
    """Coulomb friction of the bus bearing.

    Attributes:
        coulomb: kinetic (Coulomb) torque tau_c [N m] while the bus slips (0: none)
        breakaway: torque tau_s [N m] the bearing holds a stuck bus against; 0 means tau_c
            (no stiction peak), otherwise at least tau_c
    """

    coulomb: float = 0.0
    breakaway: float = 0.0

    def __post_init__(self) -> None:
        for name in ("coulomb", "breakaway"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ParameterError(f"bearing_{name}", v, "a finite value >= 0 N m")
        if 0.0 < self.breakaway < self.coulomb:
            raise ParameterError("bearing_breakaway", self.breakaway,
                                 f"0 (= bearing_coulomb) or >= bearing_coulomb = {self.coulomb} N m")

    @property
    def active(self) -> bool:
        """True if the bearing has any Coulomb friction or stiction."""
        return self.coulomb > 0.0 or self.breakaway > 0.0

    @property
    def static(self) -> float:
        """tau_s [N m]: the torque the bearing holds a stuck bus against."""
        return self.breakaway if self.breakaway > 0.0 else self.coulomb


def slip_torque(thd_free: float, r_bus: float, coulomb: float) -> tuple[float, bool]:
    """(tau, stops): the bearing torque tau [N m] held over a slipping substep, and whether it
    stops the bus: the stopping torque -thd_free / r_bus if that is at most tau_c = ``coulomb``
    in size, else -tau_c sign(thd_free). thd_free [rad/s] is the frictionless rate at the
    substep's end, r_bus [rad/s per N m] the rate a bus torque held over the substep adds there."""
    stop = -thd_free / r_bus
    if abs(stop) <= coulomb:
        return stop, True
    return -math.copysign(coulomb, thd_free), False


def torque_response(P1: np.ndarray, Minv_t: np.ndarray) -> np.ndarray:
    """r = P1 [0; M0^-1 e1]: the state change over a substep per N m of bus torque held over it
    (P1 = hs phi_1(hs L), :class:`sasa.stepper._StepCoefficients`; Minv_t = M0^-1 e1)."""
    n1 = Minv_t.shape[0]
    return P1[:, n1:] @ Minv_t


def holding_torque(model: StructuralModel, L_held: np.ndarray, Bacc_held: np.ndarray,
                   y: np.ndarray, V: np.ndarray) -> float:
    """tau_h = 2 C . eta_ddot [N m]: the torque that holds the bus at rest in the state y
    (theta_dot = 0) under voltages V [V], from the held bus's accelerations eta_ddot = (L_held y)
    + Bacc_held V (the clamped model's linear part and voltage forcing, exact at theta_dot = 0;
    the bus row of Eq. 56 with theta_ddot = theta_dot = 0)."""
    n = model.n
    acc = L_held[n + 1:] @ y + Bacc_held @ V
    return float(2.0 * (np.asarray(model.C, dtype=float) @ acc[1:]))


def slip(model: StructuralModel, free: np.ndarray, r: np.ndarray, hs: float,
         coulomb: float) -> np.ndarray:
    """The end of a slipping substep of hs [s]: ``free`` (the frictionless substep) plus the
    response r tau to the bearing torque (:func:`slip_torque`; module docstring)."""
    n = model.n
    tau, stops = slip_torque(float(free[n + 1]), float(r[n + 1]), coulomb)
    u = free + r * tau
    if stops:
        u[n + 1] = 0.0
    else:
        target = momentum_invariant(model, free) + tau * hs
        u[n + 1] += (target - momentum_invariant(model, u)) / bus_inertia(model, u[1:n + 1])
    return u
