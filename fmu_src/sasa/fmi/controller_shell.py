"""SasaController's shell logic (backend-free; :mod:`sasa.fmi.shell_logic`)."""
from __future__ import annotations

import math

import numpy as np

from ..errors import InvalidValue
from . import reader
from .shell_logic import ShellLogic


class ControllerLogic(ShellLogic):
    """SasaController: :class:`sasa.control.SasaController`, direct feedthrough, lazy evaluation."""

    COMPONENT = "SasaController"
    FEEDTHROUGH = True

    def _build(self) -> None:
        # design model (Galerkin or FE modes, N coordinates) and metric: sasa.fmi.reader
        self.controller = self.read()     # reader.controller
        self.sampled = None
        if self.value("sample_period") > 0:
            from ..sampled import SampledController
            self.sampled = SampledController(self.controller, self.value("sample_period"),
                                             int(self.value("sample_delay")),
                                             hold=reader.sample_hold(self.named_values()))
        iface = self.iface
        self._in = {k: iface.by_name[k] for k in
                    ("theta", "theta_dot", "theta_d", "theta_d_dot", "theta_d_ddot")}
        self._eta_sl, self._eta_dot_sl = iface.group_slice("eta"), iface.group_slice("eta_dot")
        self._V_sl, self._tau_sl = iface.group_slice("V"), iface.group_slice("tau")
        self._scal = {k: iface.by_name[k] for k in ("theta_r_dot", "s_theta", "lyapunov")}
        self._sat = iface.by_name["saturated"]
        self._held_current = False   # the controller holds exactly the current input values
        self._ready = True  # _refresh needs it; exit_initialization_mode sets it anyway
        self._refresh()

    def _set(self, vrs, values, kind):
        super()._set(vrs, values, kind)
        self._held_current = False

    def _hold_current_inputs(self) -> None:
        """Give the controller the current input values (held by advance, used by the law)."""
        v, i = self._values, self._in
        self.controller.hold_inputs(v[i["theta"]], v[i["theta_dot"]], np.array(v[self._eta_sl]),
                                    np.array(v[self._eta_dot_sl]), v[i["theta_d"]],
                                    v[i["theta_d_dot"]], v[i["theta_d_ddot"]])
        self._held_current = True

    def _inputs_finite(self) -> bool:
        v = self._values
        return all(math.isfinite(v[i]) for i in self._input_vrs)

    def _refresh(self) -> None:
        """Evaluate the law at the current inputs and states (direct feedthrough)."""
        self._dirty = False
        if not self._ready:
            return
        v = self._values
        if not self._held_current and not self._inputs_finite():
            bad = [self.iface.variables[i].name for i in self._input_vrs if not math.isfinite(v[i])]
            self._error(f"non-finite inputs {', '.join(bad)}: outputs set to NaN")
            v[self._V_sl] = [math.nan] * (self._V_sl.stop - self._V_sl.start)
            v[self._tau_sl] = [math.nan] * (self._tau_sl.stop - self._tau_sl.start)
            for vr in self._scal.values():
                v[vr] = math.nan
            return
        if not self._held_current:
            self._hold_current_inputs()
        ctl = self.controller
        if self.sampled is not None:      # the last sample, or a fresh one for new inputs
            out = self.sampled.output(ctl.held_inputs)
        else:
            out = ctl.law(ctl.held_inputs, ctl.eta_r_dot)
        v[self._V_sl] = out.V.tolist()
        v[self._tau_sl] = out.tau.tolist()
        v[self._scal["theta_r_dot"]] = float(out.theta_r_dot)
        v[self._scal["s_theta"]] = float(out.s_theta)
        v[self._scal["lyapunov"]] = float(out.lyapunov)
        v[self._sat] = bool(out.saturated)

    def _step(self, t: float, h: float) -> None:
        if self.sampled is not None:
            T = self.sampled.period
            if abs(h - T) > 1e-9 * T:
                raise InvalidValue(f"communication step {h!r} s differs from sample_period = {T!r} s "
                                   "(the sampled-data realisation predicts over exactly one period)")
            # the sample of the period, from the inputs as they are now (sasa.sampled: timing)
            if not self._held_current:
                self._hold_current_inputs()
            self.sampled.sample(self.controller.held_inputs)
            self._dirty = True
            return
        if not self._held_current:     # inputs set since they were last held: advance() holds these
            self._hold_current_inputs()
        self.controller.advance(h)
        self._dirty = True     # states moved: outputs are recomputed at the next get

    def _hidden_get(self) -> dict:
        h = {"controller": self.controller.get_state()}
        if self.sampled is not None:
            h["sampled"] = self.sampled.get_state()
        return h

    def _hidden_set(self, hidden: dict) -> None:
        self.controller.set_state(np.asarray(hidden["controller"], dtype=float))
        if self.sampled is not None:
            self.sampled.set_state(np.asarray(hidden["sampled"], dtype=float))
        self._held_current = False     # hold the restored input values again when needed
