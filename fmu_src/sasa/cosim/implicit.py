"""``algorithm = "implicit"``: iterated (implicit) coupling with interface Jacobians and rollback.

Why
---
The SASA loop is stiff: the continuous closed loop has a pole near -K_theta l / m_s (about -2.6e4
1/s with the paper's gains), so an explicit fixed-step coupling (Gauss-Seidel, Jacobi) is stable
only for communication steps of tens of microseconds (:mod:`sasa.stability`). Explicit couplings
use the controller's output from the *start* of a step (or earlier); an implicit coupling makes the
values exchanged over a step depend on the subsystems' states at its *end*, which is what keeps
stiff coupled problems stable at large steps. This is the implicit co-simulation scheme of
Kübler & Schiehlen ("Two methods of simulator coupling", Mathematical and Computer Modelling of
Dynamical Systems 6(2), 2000: the coupling equations solved by Newton's method with the
subsystems' interface Jacobians obtained by finite differences and repeated macro steps), analysed
for stability and convergence by Schweizer, Li & Lu ("Explicit and implicit cosimulation
methods: stability and convergence analysis for different solver coupling approaches", J. Comput.
Nonlinear Dynam. 10(5), 2015). Repeating a macro step needs rollback: fmi2GetFMUstate /
fmi2SetFMUstate (canGetAndSetFMUstate, which the sasa FMUs provide with every hidden state).

What is made implicit
---------------------
Instances step in the Gauss-Seidel order; a connection whose source steps later (a "tear"
connection: controller.V -> plant.V when the plant goes first) has an unknown end value z =
source(t_k+1). The coupling equation is r(z) = z - source(t_k+1; z) = 0. Over [t_k, t_k+1]:

* an input X that has a rate companion input (``X_rate``: ``V[1]`` -> ``V_rate[1]``, the
  SasaPlant convention, :func:`sasa.cosim.scenario.rate_input_name`) is **ramped**: X = source(t_k)
  and X_rate = (end - source(t_k)) / h, end = z for a tear connection (first-order hold; option
  ``input_rates``, default true);
* every other connected Real input is held at the theta-weighted value
  (1 - theta) source(t_k) + theta end (the controller integrates its states with its inputs held
  at their mean for theta = 1/2: trapezoidal on the slow part of the response).

After its doStep an instance gets its inputs at their end values before its outputs are read, so
that a direct-feedthrough output (the controller's V) is the law at t_k+1. For the SASA loop the
only unknowns are the n patch voltages.

Accuracy and stability (measured: README "Stiff-loop master")
-------------------------------------------------------------
The continuous controller's V(t) varies within a millisecond (beam modes at 27, 100, 230 Hz,
the cancellation terms 2 delta E eta). Holding the mean of V(t_k) and V(t_k+1) cannot follow
that: the exact linear analysis (``sasa.stability``, scheme "implicit-hold") finds that coupling
stable only up to about 2 ms, unstable in bands beyond; the ramp (scheme "implicit") is stable at
every period checked up to 50 ms, and on tracking about ten times more accurate (max |theta -
theta_ref| over 10 s at 2 ms: 9.6e-7 rad against 1.1e-5). What is left is second order in the
step and largest in the first few steps, where the continuous loop has its fast transient
(time constant m_s / (K_theta l), tens of microseconds) and a step reference jumps.

Algorithm per macro step k
--------------------------
1. Save every instance's FMU state. Predict z by polynomial extrapolation of the accepted values
   (``predictor`` = 0, 1, 2: constant, linear, quadratic).
2. One pass: step every instance in order with the held inputs as above; r = z - source(t_k+1).
3. If max |r| <= ``tol``: accept. Else a Newton step z <- z - J^-1 r with the interface Jacobian
   J = dr/dz, restore the saved states and pass again, up to ``max_iter`` times. J is computed by
   finite differences (one extra pass per unknown, from the saved states) at the first step and
   reused across steps while Newton contracts (|r| at least halves per iteration); otherwise it is
   recomputed at the current step.
4. Bounds, non-finite values and peaks are checked on the accepted values only.

Options (``[simulation.options]``): ``theta`` (default 0.5), ``input_rates`` (default true),
``tol`` (absolute, in the units of the tear variables, default 1e-6), ``max_iter`` (default 8), ``predictor`` (default 2),
``fd_step`` (relative finite-difference step, default 1e-6, times max(1, |z|)). Every instance must
step at the macro step (no multi-rate). Counters (passes, Newton iterations, Jacobians, rollbacks)
are left in ``cosim.implicit_stats``.
"""
from __future__ import annotations

import ctypes
import math
import time

import numpy as np

from .master import Algorithm, RunFailure, register_algorithm
from .scenario import rate_input_name


class _Plan:
    """What one instance needs per pass: its Real inputs (value reference, source values array and
    index, source snapshot name, tear index or -1, index into the rate inputs or -1), the value
    references of those rate inputs, and the master's non-Real input plans."""

    def __init__(self, rt):
        self.rt = rt
        self.items: list[tuple] = []
        self.rate_vrs: list[int] = []
        self.other: list = []
        self.vrs = None
        self.held = None
        self.end = None
        self.n = 0
        self.nr = 0

    def finish(self) -> None:
        n = self.n = len(self.items)
        self.vrs = (ctypes.c_uint * n)(*[it[0] for it in self.items])
        self.held = (ctypes.c_double * n)()
        self.end = (ctypes.c_double * n)()
        nr = self.nr = len(self.rate_vrs)
        self.rvrs = (ctypes.c_uint * nr)(*self.rate_vrs)
        self.rates = (ctypes.c_double * nr)()
        self.zero_rates = (ctypes.c_double * nr)()


@register_algorithm
class Implicit(Algorithm):
    name = "implicit"
    option_types = {"theta": float, "tol": float, "max_iter": int, "predictor": int, "fd_step": float,
                    "input_rates": bool}

    def __init__(self, cosim, **options):
        super().__init__(cosim, **options)
        self.theta = float(options.get("theta", 0.5))
        self.tol = float(options.get("tol", 1e-6))
        self.max_iter = int(options.get("max_iter", 8))
        self.predictor = int(options.get("predictor", 2))
        self.fd_step = float(options.get("fd_step", 1e-6))
        self.input_rates = bool(options.get("input_rates", True))
        cs = cosim
        if not 0.0 <= self.theta <= 1.0:
            raise RunFailure(None, cs.start, f"implicit: option theta = {self.theta!r}: allowed 0 <= theta <= 1")
        if self.predictor not in (0, 1, 2):
            raise RunFailure(None, cs.start, f"implicit: option predictor = {self.predictor!r}: allowed 0, 1 or 2")
        if self.max_iter < 1 or not self.tol > 0:
            raise RunFailure(None, cs.start, "implicit: options max_iter >= 1 and tol > 0 required")
        multi = [rt.name for rt in cs.instances if rt.mult != 1]
        if multi:
            raise RunFailure(None, cs.start, f"implicit: multi-rate instances are not supported ({', '.join(multi)})")
        pos = {rt.name: i for i, rt in enumerate(cs.order)}
        by = cs.by_name
        self.tear: list[tuple] = []       # (source rt, index in its Real fetch array)
        tear_index: dict[tuple[str, int], int] = {}
        plans = {rt.name: _Plan(rt) for rt in cs.order}
        connected = {(c.dst, c.dst_var) for c in cs.sc.connections}
        for c in cs.sc.connections:
            src, dst = by[c.src], by[c.dst]
            if c.type != "Real":
                continue
            _, j = src.fetch_index[c.src_var]
            tz = -1
            if pos[c.src] >= pos[c.dst]:
                key = (c.src, j)
                if key not in tear_index:
                    tear_index[key] = len(self.tear)
                    self.tear.append((src, j))
                tz = tear_index[key]
            dvars = cs.sc.instances[c.dst].variables
            vr = dvars[c.dst_var].vr
            ri = -1
            rate = dvars.get(rate_input_name(c.dst_var))
            if (self.input_rates and rate is not None and rate.causality == "input"
                    and rate.type == "Real" and (c.dst, rate.name) not in connected):
                ri = len(plans[c.dst].rate_vrs)
                plans[c.dst].rate_vrs.append(rate.vr)
            plans[c.dst].items.append((vr, src.fetch_vals["Real"], j, c.src, tz, ri))
        for rt in cs.order:
            p = plans[rt.name]
            p.finish()
            p.other = [e for e in rt.input_plan if e[0] is not rt.set_real]
        self.plans = [plans[rt.name] for rt in cs.order]
        self.nz = len(self.tear)
        self.prev: dict[str, list[float]] = {}
        self.history: list[np.ndarray] = []
        self.J: np.ndarray | None = None
        self.Jinv: np.ndarray | None = None
        self.stats = {"passes": 0, "newton": 0, "jacobians": 0, "rollbacks": 0, "accepted_first": 0,
                      "max_residual": 0.0}
        cs.implicit_stats = self.stats
        self._snapshot()
        self.history.append(self._tear_values())

    # -- helpers ---------------------------------------------------------------------------
    def _snapshot(self) -> None:
        for rt in self.cosim.order:
            vals = rt.fetch_vals["Real"]
            self.prev[rt.name] = list(vals) if vals is not None else []

    def _tear_values(self) -> np.ndarray:
        return np.array([src.fetch_vals["Real"][j] for src, j in self.tear])

    def _predict(self) -> np.ndarray:
        h = self.history
        if self.predictor == 0 or len(h) == 1:
            return h[-1].copy()
        if self.predictor == 1 or len(h) == 2:
            return 2 * h[-1] - h[-2]
        return 3 * h[-1] - 3 * h[-2] + h[-3]

    def _pass(self, k: int, z: np.ndarray) -> np.ndarray:
        cs = self.cosim
        t = cs.time(k)
        h = cs.time(k + 1) - t
        th = self.theta
        prev = self.prev
        for p in self.plans:
            rt = p.rt
            cs.current = rt
            t0 = time.perf_counter()
            c = rt.slave.component
            if p.n:
                held, end, rates = p.held, p.end, p.rates
                for i, (_, src_vals, j, src_name, tz, ri) in enumerate(p.items):
                    cur = z[tz] if tz >= 0 else src_vals[j]
                    a = prev[src_name][j]
                    if ri >= 0:                  # first-order hold: from a to cur over the step
                        held[i] = a
                        rates[ri] = (cur - a) / h
                    else:
                        held[i] = a + th * (cur - a)
                    end[i] = cur
                rt.set_real(c, p.vrs, p.n, held)
                if p.nr:
                    rt.set_real(c, p.rvrs, p.nr, rates)
            for setter, vrs, vals, n, gather in p.other:
                for i, (src, j) in enumerate(gather):
                    vals[i] = src[j]
                setter(c, vrs, n, vals)
            rt.do_step(c, t, h, 1)
            if p.n:
                rt.set_real(c, p.vrs, p.n, p.end)
            rt.fetch()
            rt.time_spent += time.perf_counter() - t0
        cs.current = None
        self.stats["passes"] += 1
        return z - self._tear_values()

    def _save(self) -> list:
        return [rt.slave.getFMUstate() for rt in self.cosim.order]

    def _restore(self, states: list) -> None:
        for rt, s in zip(self.cosim.order, states):
            self.cosim.current = rt
            rt.slave.setFMUstate(s)
        self.cosim.current = None
        self.stats["rollbacks"] += 1

    def _free(self, states: list) -> None:
        for rt, s in zip(self.cosim.order, states):
            rt.slave.freeFMUstate(s)

    def _jacobian(self, k: int, z: np.ndarray, r: np.ndarray, states: list) -> None:
        nz = self.nz
        J = np.empty((nz, nz))
        for j in range(nz):
            d = self.fd_step * max(1.0, abs(z[j]))
            zz = z.copy()
            zz[j] += d
            self._restore(states)
            J[:, j] = (self._pass(k, zz) - r) / d
        self.J = J
        self.Jinv = np.linalg.inv(J)
        self.stats["jacobians"] += 1

    # -- one macro step ---------------------------------------------------------------------
    def step(self, k: int) -> None:
        cs = self.cosim
        if self.nz == 0:                      # no loop: a plain Gauss-Seidel step
            states = None
            self._pass(k, np.zeros(0))
        else:
            states = self._save()
            try:
                z = self._predict()
                r = self._pass(k, z)
                rn = float(np.abs(r).max())
                if rn <= self.tol:
                    self.stats["accepted_first"] += 1
                else:
                    if self.Jinv is None:
                        self._jacobian(k, z, r, states)
                    it = 0
                    while rn > self.tol:
                        if it >= self.max_iter:
                            raise RunFailure(None, cs.time(k + 1),
                                             f"implicit coupling did not converge in {self.max_iter} iterations "
                                             f"(max |r| = {rn:.3e} > tol = {self.tol:g})")
                        z = z - self.Jinv @ r
                        self._restore(states)
                        r_new = self._pass(k, z)
                        self.stats["newton"] += 1
                        rn_new = float(np.abs(r_new).max())
                        if rn_new > self.tol and rn_new > 0.5 * rn:
                            self._restore(states)      # poor contraction: fresh Jacobian here
                            r_new = self._pass(k, z)
                            self._jacobian(k, z, r_new, states)
                            self._restore(states)
                            r_new = self._pass(k, z)
                            rn_new = float(np.abs(r_new).max())
                        r, rn = r_new, rn_new
                        it += 1
                self.stats["max_residual"] = max(self.stats["max_residual"], rn)
            finally:
                self._free(states)
            self.history.append(self._tear_values())
            if len(self.history) > 3:
                del self.history[0]
        t1 = cs.time(k + 1)
        for rt in cs.order:
            rt.n_steps += 1
            cs.current = rt
            cs.check(rt, t1)
        cs.current = None
        self._snapshot()
