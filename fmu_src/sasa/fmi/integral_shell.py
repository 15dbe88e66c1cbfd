"""SasaIntegralController's shell logic (backend-free; :mod:`sasa.fmi.shell_logic`)."""
from __future__ import annotations

import math

from ..errors import InvalidValue
from .shell_logic import ShellLogic


class IntegralControllerLogic(ShellLogic):
    """SasaIntegralController: :class:`sasa.baseline.IntegralBaseline`, direct feedthrough.

    Timing, as SasaController's sampled-data realisation (:mod:`sasa.sampled`): ``doStep(t, h)``
    (h must equal ``sample_period``) takes the sample of the inputs as they are at that call,
    moves the states to the next sample and holds its voltage; an output read returns that held
    voltage while the inputs are those it was taken from, else the law at the current inputs and
    states without changing them (before the first doStep, or a host that reads after setting
    new inputs). Gauss-Seidel with the plant first is then the sampled loop without latency (the
    command reaches the prefilter one sample later), Jacobi the loop with one sample of latency.
    """

    COMPONENT = "SasaIntegralController"
    NAN_INPUTS = ("V_applied",)   # the optional voltage echo: accepted, not read, may stay NaN
    FEEDTHROUGH = True

    def _build(self) -> None:
        self.law = self.read()            # reader.integral_controller
        names = self.iface.by_name
        self._th, self._thd = names["theta"], names["theta_d"]
        self._V_sl = self.iface.group_slice("V")
        self._sat = names["saturated"]
        self._last: tuple | None = None   # (theta_d, theta, V, saturated) of the last sample
        self._ready = True
        self._refresh()

    def _evaluate(self) -> tuple[float, bool]:
        """(V [V], saturated) at the current inputs and states, the states untouched."""
        f, x = self.law.f, self.law.x
        V = self.law.step(self._values[self._thd], self._values[self._th])
        saturated = abs(V) >= self.law.gains.V_max
        self.law.f, self.law.x = f, x
        return V, saturated

    def _refresh(self) -> None:
        self._dirty = False
        if not self._ready:
            return
        v = self._values
        if not (math.isfinite(v[self._th]) and math.isfinite(v[self._thd])):
            v[self._V_sl] = [math.nan] * (self._V_sl.stop - self._V_sl.start)
            return
        last = self._last
        if last is not None and last[:2] == (v[self._thd], v[self._th]):
            V, sat = last[2], last[3]
        else:
            V, sat = self._evaluate()
        v[self._V_sl] = self.law.voltages(V).tolist()
        v[self._sat] = bool(sat)

    def _step(self, t: float, h: float) -> None:
        T = self.law.dt
        if abs(h - T) > 1e-9 * T:
            raise InvalidValue(f"communication step {h!r} s differs from sample_period = {T!r} s "
                             "(the discrete-time law runs at its sample period)")
        th_d, th = self._values[self._thd], self._values[self._th]
        V = self.law.step(th_d, th)
        self._last = (th_d, th, V, abs(V) >= self.law.gains.V_max)
        self._dirty = True

    def _hidden_get(self) -> dict:
        return {"law": self.law.get_state(), "last": None if self._last is None else
                [float(x) for x in self._last]}

    def _hidden_set(self, hidden: dict) -> None:
        self.law.set_state(hidden["law"])
        last = hidden.get("last")
        self._last = None if last is None else (last[0], last[1], last[2], bool(last[3]))
