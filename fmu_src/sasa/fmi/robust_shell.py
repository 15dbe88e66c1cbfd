"""SasaRobustController's shell logic (backend-free; :mod:`sasa.fmi.shell_logic`)."""
from __future__ import annotations

import math

import numpy as np

from .shell_logic import ShellLogic


class RobustControllerLogic(ShellLogic):
    """SasaRobustController: :class:`sasa.robust.RobustLaw`, direct feedthrough, lazy evaluation.

    The outputs are the law at its states and the current inputs: V_k = C z_k + D y_k, with y_k
    the sample the host has set. ``doStep(t, h)`` discretises the law at the step h (kept while
    h is unchanged: the sample period follows the host's step) and advances its states over
    one period with the sample held since the previous doStep, z_{k+1} = A z_k + B y_k (the
    first doStep, with nothing held, with the inputs as they are then: what a host sets in or
    after initialisation does not matter); then it holds the inputs as they are now.

    That is the law :mod:`sasa.robust_design` analyses, in every host order: Gauss-Seidel with
    the plant first sets y_{k+1} before the controller's doStep k and reads V_{k+1} after it
    (no latency); Jacobi sets y_k before doStep k and applies what it reads after it one step
    later (one sample of latency). Advancing with the inputs present at the call instead would
    run z_{k+1} = A z_k + B y_{k+1} under Gauss-Seidel: one sample of lead on the law's dynamic
    part, which the design does not model.
    """

    COMPONENT = "SasaRobustController"
    FEEDTHROUGH = True

    def _build(self) -> None:
        self.law = self.read()          # reader.robust_controller
        iface = self.iface
        self._theta = iface.by_name["theta"]
        self._ref = [iface.by_name[k] for k in ("theta_d", "theta_d_dot", "theta_d_ddot")]
        self._eta_sl = iface.group_slice("eta")
        self._V_sl = iface.group_slice("V")
        self._sat, self._u, self._r = (iface.by_name[k] for k in ("saturated", "u", "theta_ref"))
        self._held = None
        self._ready = True
        self._refresh()

    def _sample(self) -> tuple:
        """(theta, eta, theta_d, theta_d_dot, theta_d_ddot) as the inputs are now."""
        theta, eta = self._inputs()
        v = self._values
        return (theta, eta, *(float(v[i]) for i in self._ref))

    def _inputs(self) -> tuple[float, np.ndarray]:
        v = self._values
        return v[self._theta], np.array(v[self._eta_sl], dtype=float)

    def _refresh(self) -> None:
        """Evaluate the law at the current inputs and states (direct feedthrough)."""
        self._dirty = False
        if not self._ready:
            return
        v = self._values
        bad = [self.iface.variables[i].name for i in self._input_vrs if not math.isfinite(v[i])]
        if bad:
            self._error(f"non-finite inputs {', '.join(bad)}: outputs set to NaN")
            v[self._V_sl] = [math.nan] * (self._V_sl.stop - self._V_sl.start)
            v[self._u] = math.nan
            return
        law = self.law
        v[self._r] = float(law.z[0])
        if law.period is None:          # before the first step (first_period)
            law.at_period(float(self.value("first_period")))
        out = law.output(*self._inputs())
        v[self._V_sl] = out.V.tolist()
        v[self._u] = float(out.u)
        v[self._sat] = bool(out.saturated)

    def _step(self, t: float, h: float) -> None:
        law = self.law
        law.at_period(h)
        now = self._sample()
        law.advance(*(now if self._held is None else self._held))
        self._held = now
        self._dirty = True

    def _hidden_get(self) -> dict:
        held = None
        if self._held is not None:
            theta, eta, *ref = self._held
            held = np.concatenate([[theta], eta, ref])
        return {"law": self.law.get_state(), "period": self.law.period, "held": held}

    def _hidden_set(self, hidden: dict) -> None:
        self.law.set_state(np.asarray(hidden["law"], dtype=float))
        if hidden.get("period") is not None:
            self.law.at_period(float(hidden["period"]))
        if hidden.get("held") is None:
            self._held = None
            return
        held = np.asarray(hidden["held"], dtype=float)
        n = held.size - 4
        self._held = (float(held[0]), held[1:1 + n].copy(), *(float(x) for x in held[1 + n:]))
