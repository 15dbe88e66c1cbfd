"""The integral baseline attitude law: a model-free integral loop on theta, sampled.

At every sample k (period dt [s]), from the command theta_d_k [rad] and the measured attitude
theta_k [rad]:

    f_{k+1} = p f_k + (1 - p) theta_d_k,      p = exp(-a dt)   (first-order prefilter, a [rad/s])
    u_k     = x_k + ki dt (f_k - theta_k)                     (integrator with the current error)
    V_k     = polarity clip(u_k, -V_max, V_max) + V_ff_k      (on every driven patch)
    x_{k+1} = clip(u_k, -V_max, V_max)                        (anti-windup: the integrator never
                                                               holds more than the actuator gives)

``polarity`` (+-1) is the sign of the plant's static attitude per volt
(:func:`sasa.linear.voltage_to_theta_gain`): -1 for the Table 1 set, where a positive voltage on
both patches turns the bus negative. The optional feedforward V_ff_k = ff_gain theta_d_k [V] is
the inverse of a model's static gain (``ff_gain`` = 1 / gain [V/rad]); the total is clipped to
+-V_max again, and the integrator state is then back-calculated so that the voltage actually
applied is what the integrator plus feedforward give (no windup when the feedforward saturates).
Without saturation the law is exactly :func:`sasa.linear.integral_baseline_ss` at ``dt`` (plus the
feedforward).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .params import ParameterError


@dataclass(frozen=True)
class BaselineGains:
    """ki [V/(rad s)] integral gain on the attitude error; prefilter [rad/s] command bandwidth;
    polarity +-1; V_max [V] saturation; ff_gain [V/rad] static feedforward (0: none)."""

    ki: float = 1e5
    prefilter: float = 40.0
    polarity: float = -1.0
    V_max: float = 200.0
    ff_gain: float = 0.0

    def __post_init__(self) -> None:
        for name in ("ki", "prefilter", "V_max"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ParameterError(name, v, "a finite value > 0")
        if self.polarity not in (-1.0, 1.0):
            raise ParameterError("polarity", self.polarity, "+1 or -1")
        if not math.isfinite(self.ff_gain):
            raise ParameterError("ff_gain", self.ff_gain, "a finite number [V/rad]")


class IntegralBaseline:
    """The sampled integral law above: :meth:`step` takes one sample and returns the voltage.

    State: prefilter output f [rad] and integrator x [V] (before polarity), both 0 at reset.
    """

    def __init__(self, gains: BaselineGains, dt: float, drive: Sequence[bool] = (True, False)):
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ParameterError("dt", dt, "a finite sample period > 0 s")
        mask = np.asarray(drive, dtype=bool)
        if mask.ndim != 1 or not mask.any():
            raise ParameterError("drive", list(drive), "one boolean per patch, at least one true")
        self.gains, self.dt, self.drive = gains, float(dt), mask
        self.p = math.exp(-gains.prefilter * self.dt)
        self.k = gains.ki * self.dt
        self.reset()

    def reset(self, f0: float = 0.0) -> None:
        """Prefilter at ``f0`` [rad], integrator empty."""
        self.f = float(f0)
        self.x = 0.0

    def step(self, theta_d: float, theta: float) -> float:
        """One sample: the voltage V_k [V] for every patch from theta_d_k and measured theta_k."""
        g = self.gains
        u = self.x + self.k * (self.f - theta)
        ff = g.ff_gain * theta_d
        V = g.polarity * u + ff
        Vc = min(max(V, -g.V_max), g.V_max)
        # back-calculation: the integrator holds the part of the applied voltage it is
        # responsible for (clip(u) without feedforward; less when the sum saturates)
        self.x = g.polarity * (Vc - ff) if Vc != V else u
        self.x = min(max(self.x, -g.V_max), g.V_max)
        self.f = self.p * self.f + (1.0 - self.p) * theta_d
        return Vc

    def voltages(self, V: float) -> np.ndarray:
        """The per-patch voltages [V]: V on the driven patches, 0 on the others."""
        return np.where(self.drive, V, 0.0)

    def get_state(self) -> np.ndarray:
        """[f, x] (for an FMU's state)."""
        return np.array([self.f, self.x])

    def set_state(self, s: np.ndarray) -> None:
        self.f, self.x = float(s[0]), float(s[1])
