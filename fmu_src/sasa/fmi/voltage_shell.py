"""SasaVoltage's shell logic (backend-free; :mod:`sasa.fmi.shell_logic`)."""
from __future__ import annotations

import math

import numpy as np

from .shell_logic import ShellLogic


class VoltageLogic(ShellLogic):
    """SasaVoltage: open-loop patch voltages; outputs are the profile at the current time."""

    COMPONENT = "SasaVoltage"

    def _build(self) -> None:
        self._amp = self.group("amplitude")
        self._profile = int(self.value("profile"))
        self._f, self._t0 = self.value("frequency"), self.value("start_time")
        self._sl = self.iface.group_slice("V")
        self._evaluate(self._time)

    def _evaluate(self, t: float) -> None:
        if t < self._t0:
            V = np.zeros_like(self._amp)
        elif self._profile == 0:
            V = self._amp
        else:
            V = self._amp * math.sin(2.0 * math.pi * self._f * (t - self._t0))
        self._values[self._sl] = [float(x) for x in V]

    def _step(self, t: float, h: float) -> None:
        self._evaluate(t + h)
