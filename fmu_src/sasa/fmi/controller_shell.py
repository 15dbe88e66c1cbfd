"""SasaController's shell logic (backend-free; :mod:`sasa.fmi.shell_logic`).

The realisation follows ``sample_period``: 0 the continuous law; > 0 the sampled-data
realisation at that period; < 0 (the default) the sampled-data realisation at each doStep's
communication step, built at the first doStep (and again if the step changes, the states
carried over), the continuous law's output before it. ``sample_delay = 2`` (the default) reads
the loop's delay from the ``V_applied`` inputs, the plant's echo of the voltage it held over its
last step: at doStep k the echo equals the controller's last output V when the host applies V at
once (Gauss-Seidel, either order), and the output before it when the host applies it one step
late (Jacobi). While the echo equals both, or neither, the last reading stands (initially none);
while it is NaN (unconnected) the delay is none, as with ``sample_delay = 0``.
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import InvalidValue
from . import reader
from .interface import ECHO_DELAY
from .shell_logic import ShellLogic


class ControllerLogic(ShellLogic):
    """SasaController: :class:`sasa.control.SasaController`, direct feedthrough, lazy evaluation."""

    COMPONENT = "SasaController"
    FEEDTHROUGH = True
    NAN_INPUTS = ("V_applied",)

    def _build(self) -> None:
        # design model (Galerkin or FE modes, N coordinates) and metric: sasa.fmi.reader
        self.controller = self.read()     # reader.controller
        self.sampled = None
        period = self.value("sample_period")
        code = int(self.value("sample_delay"))
        self._echo = code == ECHO_DELAY
        self._delay = 0 if self._echo else code      # the delay of the next sample
        self._step_period = period < 0                # the period follows the communication step
        self._hold = reader.sample_hold(self.named_values())
        self._realisations: dict = {}                 # step mode: period -> SampledController
        self._V_before: np.ndarray | None = None      # the output before the last one (echo)
        if period > 0:
            self.sampled = self._realisation(period)
        iface = self.iface
        self._echo_sl = iface.group_slice("V_applied")
        self._in = {k: iface.by_name[k] for k in
                    ("theta", "theta_dot", "theta_d", "theta_d_dot", "theta_d_ddot")}
        self._eta_sl, self._eta_dot_sl = iface.group_slice("eta"), iface.group_slice("eta_dot")
        self._V_sl, self._tau_sl = iface.group_slice("V"), iface.group_slice("tau")
        self._scal = {k: iface.by_name[k] for k in ("theta_r_dot", "s_theta", "lyapunov")}
        self._sat = iface.by_name["saturated"]
        self._held_current = False   # the controller holds exactly the current input values
        self._ready = True  # _refresh needs it; exit_initialization_mode sets it anyway
        self._refresh()

    def _realisation(self, period: float):
        """The sampled-data realisation at ``period`` [s] (built once per period)."""
        r = self._realisations.get(period)
        if r is None:
            from ..sampled import SampledController
            r = SampledController(self.controller, period, 0 if self._echo else self._delay,
                                  hold=self._hold)
            self._realisations[period] = r
        return r

    def _read_delay(self) -> None:
        """Echo mode: the delay of this sample from V_applied (see the module docstring)."""
        echo = self._values[self._echo_sl]
        last = self.sampled.V_held if self.sampled is not None else None
        if last is None or self._V_before is None or not all(map(math.isfinite, echo)):
            if not all(map(math.isfinite, echo)):
                self._delay = 0
            return
        at_once = all(a == b for a, b in zip(echo, last))
        late = all(a == b for a, b in zip(echo, self._V_before))
        if at_once != late:
            self._delay = 0 if at_once else 1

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
        return all(math.isfinite(v[i]) for i in self._checked_input_vrs)

    def _refresh(self) -> None:
        """Evaluate the law at the current inputs and states (direct feedthrough)."""
        self._dirty = False
        if not self._ready:
            return
        v = self._values
        if not self._held_current and not self._inputs_finite():
            bad = [self.iface.variables[i].name for i in self._checked_input_vrs
                   if not math.isfinite(v[i])]
            self._error(f"non-finite inputs {', '.join(bad)}: outputs set to NaN")
            v[self._V_sl] = [math.nan] * (self._V_sl.stop - self._V_sl.start)
            v[self._tau_sl] = [math.nan] * (self._tau_sl.stop - self._tau_sl.start)
            for vr in self._scal.values():
                v[vr] = math.nan
            return
        if not self._held_current:
            self._hold_current_inputs()
        out = self._output_now()
        v[self._V_sl] = out.V.tolist()
        v[self._tau_sl] = out.tau.tolist()
        v[self._scal["theta_r_dot"]] = float(out.theta_r_dot)
        v[self._scal["s_theta"]] = float(out.s_theta)
        v[self._scal["lyapunov"]] = float(out.lyapunov)
        v[self._sat] = bool(out.saturated)

    def _output_now(self):
        """The outputs for the held inputs: the last sample, or a fresh prediction for new
        inputs (sampled-data realisation); the continuous law (sample_period = 0, and before the
        first doStep of the step mode)."""
        ctl = self.controller
        if self.sampled is not None:
            return self.sampled.output(ctl.held_inputs, self._delay)
        return ctl.law(ctl.held_inputs, ctl.eta_r_dot)

    def _step(self, t: float, h: float) -> None:
        if self._step_period and (self.sampled is None
                                  or abs(h - self.sampled.period) > 1e-9 * self.sampled.period):
            if not self._held_current:
                self._hold_current_inputs()
            new = self._realisation(h)
            if self.sampled is None:    # the first doStep: from the continuous law's states,
                new.reset()             # the plant holding its output meanwhile
                new.eta_r = self.controller.eta_r.copy()
                new.eta_r_dot = self.controller.eta_r_dot.copy()
                new.V_held = np.array(self._output_now().V, dtype=float)
            else:
                new.carry_state_from(self.sampled)
            self.sampled = new
        if self.sampled is not None:
            T = self.sampled.period
            if abs(h - T) > 1e-9 * T:
                raise InvalidValue(f"communication step {h!r} s differs from sample_period = {T!r} s "
                                   "(the sampled-data realisation predicts over exactly one period)")
            # the sample of the period, from the inputs as they are now (sasa.sampled: timing)
            if not self._held_current:
                self._hold_current_inputs()
            if self._echo:
                if self.sampled.V_held is None:   # the first sample: the output the host read
                    self._V_before = np.array(self._output_now().V, dtype=float)
                else:
                    self._read_delay()
                    self._V_before = self.sampled.V_held.copy()
            self.sampled.sample(self.controller.held_inputs, self._delay)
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
            h["period"] = self.sampled.period
        h["delay"] = self._delay
        h["V_before"] = None if self._V_before is None else self._V_before.tolist()
        return h

    def _hidden_set(self, hidden: dict) -> None:
        self.controller.set_state(np.asarray(hidden["controller"], dtype=float))
        if self._step_period:
            period = hidden.get("period")
            self.sampled = None if period is None else self._realisation(float(period))
        if self.sampled is not None:
            self.sampled.set_state(np.asarray(hidden["sampled"], dtype=float))
        self._delay = int(hidden.get("delay", self._delay))
        vb = hidden.get("V_before")
        self._V_before = None if vb is None else np.asarray(vb, dtype=float)
        self._held_current = False     # hold the restored input values again when needed
