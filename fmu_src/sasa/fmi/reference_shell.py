"""SasaReference's shell logic (backend-free; :mod:`sasa.fmi.shell_logic`)."""
from __future__ import annotations

from .shell_logic import ShellLogic


class ReferenceLogic(ShellLogic):
    """SasaReference: theta_d, theta_d_dot, theta_d_ddot of a :class:`sasa.trajectory.Trajectory`."""

    COMPONENT = "SasaReference"

    def _build(self) -> None:
        self.trajectory = self.read()     # reader.trajectory
        self._evaluate(self._time)

    def _evaluate(self, t: float) -> None:
        th, thd, thdd = self.trajectory(t)
        v, names = self._values, self.iface.by_name
        v[names["theta_d"]], v[names["theta_d_dot"]], v[names["theta_d_ddot"]] = th, thd, thdd

    def _step(self, t: float, h: float) -> None:
        self._evaluate(t + h)
