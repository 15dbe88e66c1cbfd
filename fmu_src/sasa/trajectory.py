"""Desired attitude profiles theta_d(t) with their first two derivatives (docs/model.md section 7).

Plain numpy, no FMI: the SasaReference FMU is a thin shell over :class:`Trajectory`.

Three profiles, selected by name or by the integer code the FMU uses (``profile`` parameter):

=====  ==========  ===========================================================================
code   name        theta_d(t)
=====  ==========  ===========================================================================
0      ``sine``    ``amplitude sin(2 pi frequency (t - start_time))`` for t >= start_time, else 0
1      ``step``    0 before ``start_time``, ``amplitude`` from ``start_time`` on; derivatives 0
2      ``smooth``  rest-to-rest septic polynomial from 0 to ``amplitude`` over
                   [start_time, start_time + duration]: position, rate, acceleration and jerk are
                   zero at both ends, so theta_d_ddot is continuous everywhere
=====  ==========  ===========================================================================

Units: t, start_time, duration [s]; amplitude [rad]; frequency [Hz]; the functions return
theta_d [rad], theta_d_dot [rad/s], theta_d_ddot [rad/s^2]. Every function accepts a scalar or an
array of times and returns arrays of the same shape (floats for scalar input).

The paper's scenarios: tracking ``Trajectory("sine", amplitude=1e-3, frequency=0.02)`` for 100 s;
slewing ``Trajectory("step", amplitude=1e-3)`` for 10 s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .params import ParameterError

PROFILES = ("sine", "step", "smooth")
"""Profile names; the index is the integer code of the FMU's ``profile`` parameter."""


def _as_time(t):
    return np.asarray(t, dtype=float)


def _out(x, scalar: bool):
    return float(x) if scalar else x


def sine(t, amplitude: float = 1e-3, frequency: float = 0.02, start_time: float = 0.0):
    """Sine tracking profile: (theta_d, theta_d_dot, theta_d_ddot) at times t [s].

    theta_d = amplitude sin(omega (t - start_time)), omega = 2 pi frequency, for t >= start_time;
    all three are 0 before start_time (so theta_d_dot jumps to amplitude omega at start_time).
    amplitude [rad], frequency [Hz].
    """
    w = 2.0 * math.pi * frequency
    if np.ndim(t) == 0:  # fast scalar path (the FMU calls this once per step)
        tau = float(t) - start_time
        if tau < 0.0:
            return 0.0, 0.0, 0.0
        s, c = math.sin(w * tau), math.cos(w * tau)
        return amplitude * s, amplitude * w * c, -amplitude * w * w * s
    tt = _as_time(t)
    tau = tt - start_time
    on = tau >= 0.0
    s, c = np.sin(w * tau), np.cos(w * tau)
    th = np.where(on, amplitude * s, 0.0)
    thd = np.where(on, amplitude * w * c, 0.0)
    thdd = np.where(on, -amplitude * w * w * s, 0.0)
    scalar = tt.ndim == 0
    return _out(th, scalar), _out(thd, scalar), _out(thdd, scalar)


def step(t, amplitude: float = 1e-3, start_time: float = 0.0):
    """Step slew: theta_d = 0 before start_time, amplitude [rad] from start_time on; rates 0."""
    if np.ndim(t) == 0:
        return (float(amplitude) if float(t) >= start_time else 0.0), 0.0, 0.0
    tt = _as_time(t)
    th = np.where(tt >= start_time, float(amplitude), 0.0)
    z = np.zeros_like(th)
    scalar = tt.ndim == 0
    return _out(th, scalar), _out(z, scalar), _out(z.copy(), scalar)


def smooth(t, amplitude: float = 1e-3, start_time: float = 0.0, duration: float = 10.0):
    """Rest-to-rest slew from 0 to amplitude [rad] over [start_time, start_time + duration] [s].

    theta_d = amplitude p(s), s = (t - start_time)/duration clipped to [0, 1], with the septic
    p(s) = 35 s^4 - 84 s^5 + 70 s^6 - 20 s^7 (p, p', p'', p''' vanish at s = 0 and p', p'', p'''
    at s = 1): theta_d_dot and theta_d_ddot are continuous and zero outside the slew.
    """
    if not (duration > 0 and math.isfinite(duration)):
        raise ParameterError("duration", duration, "a finite value > 0 s")
    tt = _as_time(t)
    if tt.ndim == 0:
        s = min(max((float(t) - start_time) / duration, 0.0), 1.0)
    else:
        s = np.clip((tt - start_time) / duration, 0.0, 1.0)
    s2, s3 = s * s, s * s * s
    p = s2 * s2 * (35.0 - 84.0 * s + 70.0 * s2 - 20.0 * s3)
    dp = s3 * (140.0 - 420.0 * s + 420.0 * s2 - 140.0 * s3)  # = 140 s^3 (1 - s)^3
    ddp = s2 * (420.0 - 1680.0 * s + 2100.0 * s2 - 840.0 * s3)  # = 420 s^2 (1 - s)^2 (1 - 2 s)
    th = amplitude * p
    thd = amplitude * dp / duration
    thdd = amplitude * ddp / (duration * duration)
    scalar = tt.ndim == 0
    return _out(th, scalar), _out(thd, scalar), _out(thdd, scalar)


def profile_name(profile: int | str) -> str:
    """Normalise a profile given by name or integer code (0 sine, 1 step, 2 smooth)."""
    if isinstance(profile, str):
        if profile in PROFILES:
            return profile
    elif isinstance(profile, (int, np.integer)) and not isinstance(profile, bool):
        if 0 <= int(profile) < len(PROFILES):
            return PROFILES[int(profile)]
    raise ParameterError("profile", profile,
                         "one of " + ", ".join(f"{i} ({n})" for i, n in enumerate(PROFILES)))


@dataclass(frozen=True)
class Trajectory:
    """A desired attitude profile (validated at construction).

    Attributes:
        profile: "sine", "step" or "smooth" (or the codes 0, 1, 2)
        amplitude: [rad], finite
        frequency: [Hz] >= 0, used by "sine"
        start_time: [s], finite
        duration: [s] > 0, used by "smooth"
    """

    profile: str = "sine"
    amplitude: float = 1e-3
    frequency: float = 0.02
    start_time: float = 0.0
    duration: float = 10.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "profile", profile_name(self.profile))
        for name in ("amplitude", "start_time"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ParameterError(name, v, "a finite number")
        if not (isinstance(self.frequency, (int, float)) and math.isfinite(self.frequency)
                and self.frequency >= 0):
            raise ParameterError("frequency", self.frequency, "a finite value >= 0 Hz")
        if not (isinstance(self.duration, (int, float)) and math.isfinite(self.duration)
                and self.duration > 0):
            raise ParameterError("duration", self.duration, "a finite value > 0 s")

    @property
    def code(self) -> int:
        """Integer code of the profile (the FMU's ``profile`` parameter)."""
        return PROFILES.index(self.profile)

    def __call__(self, t):
        """(theta_d [rad], theta_d_dot [rad/s], theta_d_ddot [rad/s^2]) at time(s) t [s]."""
        if self.profile == "sine":
            return sine(t, self.amplitude, self.frequency, self.start_time)
        if self.profile == "step":
            return step(t, self.amplitude, self.start_time)
        return smooth(t, self.amplitude, self.start_time, self.duration)

    evaluate = __call__
