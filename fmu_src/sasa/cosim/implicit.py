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

* an input X of an FMU that declares ``canInterpolateInputs`` is **ramped** the FMI way:
  X = source(t_k) and fmi2SetRealInputDerivatives(X, order 1) = (end - source(t_k)) / h, end = z
  for a tear connection (first-order hold; option ``input_rates``, default true); an FMU without
  that flag but with a rate companion input (``X_rate``: ``V[1]`` -> ``V_rate[1]``, the SasaPlant
  convention, :func:`sasa.cosim.conventions.rate_input_name`; the plant built without the status
  shim) gets the same ramp through X_rate (``implicit_stats["ramped"]`` says which);
* every other connected Real input is held at the theta-weighted value
  (1 - theta) source(t_k) + theta end (the controller integrates its states with its inputs held
  at their mean for theta = 1/2: trapezoidal on the slow part of the response).

After its doStep an instance gets its inputs at their end values before its outputs are read, so
that a direct-feedthrough output (the controller's V) is the law at t_k+1. For the SASA loop the
only unknowns are the n patch voltages.

Accuracy and stability (measured: docs/measurements/implicit-master.md)
---------------------------------------------------------------------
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

Adaptive substeps (``adaptive = true``)
---------------------------------------
The coupling error is made where the voltages bend within a step: the continuous loop's fast
transient (time constant m_s / (K_theta l), tens of microseconds) at the start, and wherever the
reference jumps. With ``adaptive = true`` each macro step (the scenario's step: the output grid)
is run as 2**level equal substeps. After every substep the interpolation error of the first-order
hold is estimated from the last three accepted tear values, e = h^2 |z''| / 8 (second divided
difference); if a macro step's largest e exceeds ``v_tol`` [units of the tear variables, V], the
whole macro step is rolled back (every instance's FMU state) and redone ceil(log4(e / v_tol))
levels finer; the next macro step runs one level coarser when e stayed below v_tol / 8. The run
starts at ``max_level`` (no curvature estimate before three values), later macro steps at
``start_level`` or wherever the control left it. Measured (docs/measurements/implicit-master.md): the 100 s
tracking run at a 10 ms macro step is within 5e-8 rad of the continuous loop with about 2 %
extra substeps, every paper scenario within 4.1e-7 rad over its whole run.

Compiled pass and macro step
----------------------------
When the master's C library (:mod:`sasa.cosim.fixedstep`) loads and every instance's calls are
FMPy's ctypes functions, a pass (inputs held or ramped, doStep, end values, outputs read, the
residual), the FMU-state get/set/free of all rolled-back instances, the end-of-step counts,
bounds, non-finite checks and peaks, and the recorded rows run in C, with the same calls and
arithmetic (-ffp-contract=off) as the Python code here, which remains the fallback
(``Cosimulation(..., compiled=False)``); the prediction and the interpolation error use Python
floats in the order of the numpy expressions they replace. With at least one tear value the whole
macro step runs in C as well (``sasa_implicit_step``: the adaptive substeps and rejections, the
prediction, the Newton iteration, the Jacobian's passes, the history); C calls back only for the
Newton update z - Jinv @ r (:meth:`Implicit.newton_update`: numpy's product, whose rounding is
BLAS's and differs from a plain sum on this machine) and a new Jacobian's inverse
(:meth:`Implicit.new_inverse`). Results, counters and failures are bit-identical either way
(tests/test_fixedstep_loop.py, tests/test_native_fmus.py).

Options (``[simulation.options]``): ``theta`` (default 0.5), ``input_rates`` (default true),
``tol`` (absolute, in the units of the tear variables, default 1e-6), ``max_iter`` (default 8), ``predictor`` (default 2),
``fd_step`` (relative finite-difference step, default 1e-6, times max(1, |z|)), ``adaptive``
(default false), ``v_tol`` (default 1e-3), ``max_level`` (default 6), ``start_level`` (default
max_level). Every instance must
step at the macro step (no multi-rate). Counters (passes, Newton iterations, Jacobians, rollbacks)
(and substeps, rejected macro steps, finest level) are left in ``cosim.implicit_stats``.
"""
from __future__ import annotations

import ctypes
import math
import time

import numpy as np

from ..errors import InternalError, InvalidValue, Problem, RunFailure
from .conventions import rate_input_name
from .algorithm import Algorithm, Option, positive


class _Plan:
    """What one instance needs per pass: its Real inputs (value reference, source values array and
    index, source snapshot name, tear index or -1, index into the ramped inputs or -1), how the
    ramps are set (``deriv``: fmi2SetRealInputDerivatives of the inputs themselves, for an FMU
    with canInterpolateInputs; else its rate inputs ``rate_vrs``), and the master's non-Real
    input plans."""

    def __init__(self, rt):
        self.rt = rt
        self.items: list[tuple] = []
        self.rate_vrs: list[int] = []
        self.deriv = False
        self.other: list = []
        self.affected = True     # its pass depends on the tear values (re-run in every pass)
        self.feedthrough = True  # an output depends on an input (end values set after doStep)
        self.vrs = None
        self.held = None
        self.end = None
        self.n = 0
        self.nr = 0

    def finish(self) -> None:
        n = self.n = len(self.items)
        nr = self.nr = len(self.rate_vrs)
        self.vrs = (ctypes.c_uint * n)(*[it[0] for it in self.items])
        self.end = (ctypes.c_double * n)()
        if not self.deriv:    # held values then rate inputs, set in one call
            self.vrs_all = (ctypes.c_uint * (n + nr))(*[it[0] for it in self.items], *self.rate_vrs)
            self.held = (ctypes.c_double * (n + nr))()
        else:                 # held values, then the ramped inputs' derivatives in one call
            self.held = (ctypes.c_double * n)()
            self.dvrs = (ctypes.c_uint * nr)(*self.rate_vrs)
            self.orders = (ctypes.c_int * nr)(*([1] * nr))
            self.dvals = (ctypes.c_double * nr)()


class _StateCalls:
    """fmi2GetFMUstate / fmi2SetFMUstate / fmi2FreeFMUstate of one slave: FMPy's ctypes functions
    called directly (as :func:`sasa.cosim.master.fast_call`, raising FMPy's FMICallException
    above fmi2Warning) when it has its function table and no FMI call logger, else its methods
    (the FMI 3 adapter)."""

    def __init__(self, slave):
        funcs = getattr(slave, "_functions", None)
        names = ("fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate")
        if (not funcs or any(n not in funcs for n in names)
                or getattr(slave, "fmiCallLogger", None) is not None):
            self.get, self.set, self.free = slave.getFMUstate, slave.setFMUstate, slave.freeFMUstate
            return
        from fmpy.fmi1 import FMICallException
        from fmpy.fmi2 import fmi2FMUstate
        g, s_, f = (funcs[n] for n in names)
        byref = ctypes.byref

        def get():
            state = fmi2FMUstate()
            res = g(slave.component, byref(state))
            if res > 1:
                raise FMICallException(function=names[0], status=res)
            return state

        def set_(state):
            res = s_(slave.component, state)
            if res > 1:
                raise FMICallException(function=names[1], status=res)

        def free(state):
            res = f(slave.component, byref(state))
            if res > 1:
                raise FMICallException(function=names[2], status=res)

        self.get, self.set, self.free = get, set_, free


def _h_key(h: float) -> float:
    """A substep size as a dictionary key: equal up to the round-off of t_k+1 - t_k."""
    k = _H_KEYS.get(h)
    if k is None:
        if len(_H_KEYS) > 4096:
            _H_KEYS.clear()
        k = _H_KEYS[h] = float(f"{h:.10g}")
    return k


_H_KEYS: dict[float, float] = {}


def _absmax(r: np.ndarray) -> float:
    """float(np.abs(r).max()) of a short array in Python floats (NaN if any element is NaN, as
    numpy's max)."""
    vals = r.tolist()
    if not vals:
        raise InvalidValue("r: a zero-size array (allowed: at least one element)")
    m = max(map(abs, vals))
    return math.nan if any(v != v for v in vals) else m


def _can_interpolate(md) -> bool:
    """Whether an FMI 2.0 FMU declares canInterpolateInputs (fmi2SetRealInputDerivatives)."""
    cs = getattr(md, "coSimulation", None) if md is not None else None
    return bool(getattr(cs, "canInterpolateInputs", False)) and getattr(md, "fmiVersion", "") == "2.0"


def _has_feedthrough(md) -> bool:
    """Whether an output of the FMU depends directly on an input (ModelStructure; True when
    the FMU does not say)."""
    outs = getattr(md, "outputs", None) if md is not None else None
    if not outs:
        return True
    for u in outs:
        deps = u.dependencies
        if deps is None or any(getattr(d, "causality", "input") == "input" for d in deps):
            return True
    return False


class Implicit(Algorithm):
    name = "implicit"
    options = {
        "theta": Option(float, 0.5, "0 <= theta <= 1", lambda v: 0.0 <= v <= 1.0),
        "tol": Option(float, 1e-6, "tol > 0 [V]", positive),
        "max_iter": Option(int, 8, "an integer >= 1", lambda v: v >= 1),
        "predictor": Option(int, 2, "0, 1 or 2", lambda v: v in (0, 1, 2)),
        "fd_step": Option(float, 1e-6, "fd_step > 0 [V]", positive),
        "input_rates": Option(bool, True, "true or false"),
        "adaptive": Option(bool, False, "true or false"),
        "v_tol": Option(float, 1e-3, "v_tol > 0 [V]", positive),
        "max_level": Option(int, 6, "0 <= max_level <= 20", lambda v: 0 <= v <= 20),
        "start_level": Option(int, None, "0 <= start_level <= max_level (default max_level)",
                              lambda v: 0 <= v <= 20),
    }

    @classmethod
    def check_relations(cls, values: dict) -> list[Problem]:
        start, top = values["start_level"], values["max_level"]
        if start is not None and start > top:
            return [Problem("simulation.options.start_level",
                            f"start_level = {start!r} is above max_level = {top!r}",
                            "0 <= start_level <= max_level")]
        return []

    @classmethod
    def check_scenario(cls, instance_mults: dict[str, int]) -> list[Problem]:
        multi = [name for name, m in instance_mults.items() if m != 1]
        if multi:
            return [Problem(f"instances.{multi[0]}.step", "the implicit algorithm steps every "
                            f"instance at the macro step (multi-rate: {', '.join(multi)})",
                            "no instance step, or one equal to simulation.step")]
        return []

    def __init__(self, cosim, **options):
        super().__init__(cosim, **options)
        o = self.option_dict
        self.theta = o["theta"]
        self.tol = o["tol"]
        self.max_iter = o["max_iter"]
        self.predictor = o["predictor"]
        self.fd_step = o["fd_step"]
        self.input_rates = o["input_rates"]
        self.adaptive = o["adaptive"]
        self.v_tol = o["v_tol"]
        self.max_level = o["max_level"]
        self.start_level = self.max_level if o["start_level"] is None else o["start_level"]
        cs = cosim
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
            plan = plans[c.dst]
            rate = dvars.get(rate_input_name(c.dst_var))
            if self.input_rates and _can_interpolate(cs.sc.instances[c.dst].model_description):
                plan.deriv = True            # the FMI way: fmi2SetRealInputDerivatives(vr, 1)
                ri = len(plan.rate_vrs)
                plan.rate_vrs.append(vr)
            elif (self.input_rates and rate is not None and rate.causality == "input"
                    and rate.value_type == "Real" and (c.dst, rate.name) not in connected):
                ri = len(plan.rate_vrs)      # the X_rate convention
                plan.rate_vrs.append(rate.vr)
            plan.items.append((vr, src.fetch_vals["Real"], j, c.src, tz, ri))
        for rt in cs.order:
            p = plans[rt.name]
            p.finish()
            p.other = [e for e in rt.input_plan if e[0] is not rt.set_real]
            p.feedthrough = _has_feedthrough(cs.sc.instances[rt.name].model_description)
        # instances whose pass depends on z: a tear input, or any input from such an instance;
        # the others (the reference trajectory) step once per macro step and are never rolled back
        affected = {name: any(it[4] >= 0 for it in p.items) for name, p in plans.items()}
        changed = True
        while changed:
            changed = False
            for c in cs.sc.connections:
                if affected[c.src] and not affected[c.dst]:
                    affected[c.dst] = changed = True
        for name, p in plans.items():
            p.affected = affected[name]
        self.plans = [plans[rt.name] for rt in cs.order]
        self.rolled = [p.rt for p in self.plans if p.affected]
        self.nz = len(self.tear)
        # each instance's Real outputs at t_k (ctypes arrays, updated in place by _snapshot)
        self.prev: dict[str, ctypes.Array] = {}
        self._prev_copy: list[tuple[ctypes.Array, ctypes.Array, int]] = []
        for rt in cs.order:
            vals = rt.fetch_vals["Real"]
            self.prev[rt.name] = dst = (ctypes.c_double * len(vals))()
            self._prev_copy.append((dst, vals, ctypes.sizeof(dst)))
        # accepted (time, z, z as a list of floats), the last three
        self.history: list[tuple[float, np.ndarray, list[float]]] = []
        self.Jinv_by_h: dict[float, np.ndarray] = {}          # interface Jacobians, per substep
        self.level = self.start_level if self.adaptive else 0   # 2**level substeps per macro step
        self.stats = {"passes": 0, "newton": 0, "jacobians": 0, "rollbacks": 0, "accepted_first": 0,
                      "max_residual": 0.0, "substeps": 0, "rejected": 0, "finest_level": self.level}
        self.stats["ramped"] = {p.rt.name: ("input derivatives" if p.deriv else "rate inputs")
                                for p in self.plans if p.nr}
        cs.implicit_stats = self.stats
        self._state_calls = {rt.name: _StateCalls(rt.slave) for rt in cs.order}
        # the pass in C (sasa.cosim.fixedstep) unless the master runs Python only or cannot
        self._cpass = self._ccheck = self._copy_prev = None
        self._batches: dict[int, object] = {}
        if getattr(cs, "compiled", None) is not False:
            from .fixedstep import compiled_checks, implicit_pass
            self._cpass = implicit_pass(self, self.prev)
            if self._cpass is not None:   # the end-of-step counts and checks in C as well
                from .fixedstep import block_copy, state_batch
                self._ccheck = compiled_checks(cs)
                for insts in (self.rolled, cs.order):    # FMU-state save/restore/free
                    b = state_batch(cs, insts)
                    if b is not None:
                        self._batches[id(insts)] = b
                self._copy_prev = block_copy(self._prev_copy)
        self.compiled = self._cpass is not None   # the master's loop_kind
        if self._ccheck is not None:
            self.row = self._ccheck.row              # the master records rows with it
        self._snapshot()
        self.history.append(self._accepted(cs.start))
        self._csteps = None                       # the whole macro step in C, when it can
        if self._cpass is not None:
            from .fixedstep import implicit_steps
            self._csteps = implicit_steps(self, self._cpass, self._ccheck,
                                          self._batches.get(id(self.rolled)),
                                          self._batches.get(id(cs.order)), self._copy_prev)

    # -- helpers ---------------------------------------------------------------------------
    def _snapshot(self) -> None:
        if self._copy_prev is not None:
            return self._copy_prev()
        for dst, src, size in self._prev_copy:
            ctypes.memmove(dst, src, size)

    def _tear_values(self) -> np.ndarray:
        return np.array([src.fetch_vals["Real"][j] for src, j in self.tear])

    def _accepted(self, t: float) -> tuple[float, np.ndarray, list[float]]:
        z = [src.fetch_vals["Real"][j] for src, j in self.tear]
        return t, np.array(z), z

    def _predict(self, t: float) -> np.ndarray:
        """Extrapolate the accepted tear values to t (polynomial of degree ``predictor``)."""
        h = self.history
        deg = min(self.predictor, len(h) - 1)
        if deg == 0:
            return h[-1][1].copy()
        pts = h[-deg - 1:]
        if not self.adaptive:        # equal steps: the classic weights
            return 2 * h[-1][1] - h[-2][1] if deg == 1 else 3 * h[-1][1] - 3 * h[-2][1] + h[-3][1]
        # Lagrange extrapolation on the actual times; element by element in Python floats, the
        # same operations in the same order as z = 0; z += w_i z_i over numpy arrays
        if deg == 2:                 # the weights below, written out (1.0 * x is x)
            (t0, _, a), (t1, _, b), (t2, _, c) = pts
            w0 = (t - t1) / (t0 - t1) * ((t - t2) / (t0 - t2))
            w1 = (t - t0) / (t1 - t0) * ((t - t2) / (t1 - t2))
            w2 = (t - t0) / (t2 - t0) * ((t - t1) / (t2 - t1))
            return np.array([0.0 + w0 * x + w1 * y + w2 * v for x, y, v in zip(a, b, c)])
        z = [0.0] * self.nz
        for i, (ti, _, zi) in enumerate(pts):
            w = 1.0
            for j, (tj, _, _) in enumerate(pts):
                if j != i:
                    w *= (t - tj) / (ti - tj)
            z = [a + w * b for a, b in zip(z, zi)]
        return np.array(z)

    def _interpolation_error(self) -> float:
        """h^2 |z''| / 8 over the last substep: how far the tear values' first-order hold can be
        from a smooth signal through the last three accepted values (second divided difference)."""
        if len(self.history) < 3:
            return 0.0
        (t0, _, z0), (t1, _, z1), (t2, _, z2) = self.history[-3:]
        # in Python floats, the numpy expression 2 ((z2 - z1) / (t2 - t1) - (z1 - z0) / (t1 - t0))
        # / (t2 - t0) element by element; max |dd| is NaN when any element is (as numpy's max)
        a, b, c = t2 - t1, t1 - t0, t2 - t0
        dd = [abs(2.0 * ((p2 - p1) / a - (p1 - p0) / b) / c)
              for p0, p1, p2 in zip(z0, z1, z2)]
        m = math.nan if any(v != v for v in dd) else max(dd)
        return m * (t2 - t1) ** 2 / 8.0

    def _pass(self, t: float, h: float, z: np.ndarray, first: bool = False) -> np.ndarray:
        """Step the instances over [t, t + h] with tear values z (``first``: also those that
        do not depend on z); returns the residual r = z - source(t + h)."""
        if self._cpass is not None:       # the same calls and arithmetic in C
            r = self._cpass(t, h, z, first)
            self.stats["passes"] += 1
            return r
        cs = self.cosim
        th = self.theta
        prev = self.prev
        for p in self.plans:
            if not (first or p.affected):
                continue
            rt = p.rt
            cs.current = rt
            t0 = time.perf_counter()
            c = rt.slave.component
            if p.n:
                held, end, n = p.held, p.end, p.n
                rates, off = (p.dvals, 0) if p.deriv else (held, n)
                for i, (_, src_vals, j, src_name, tz, ri) in enumerate(p.items):
                    cur = z[tz] if tz >= 0 else src_vals[j]
                    a = prev[src_name][j]
                    if ri >= 0:                  # first-order hold: from a to cur over the step
                        held[i] = a
                        rates[off + ri] = (cur - a) / h
                    else:
                        held[i] = a + th * (cur - a)
                    end[i] = cur
                if p.deriv:
                    rt.set_real(c, p.vrs, n, held)
                    rt.set_input_derivatives(c, p.dvrs, p.nr, p.orders, p.dvals)
                else:
                    rt.set_real(c, p.vrs_all, n + p.nr, held)
            for setter, vrs, vals, n, gather in p.other:
                for i, (src, j) in enumerate(gather):
                    vals[i] = src[j]
                setter(c, vrs, n, vals)
            rt.do_step(c, t, h, 1)
            if p.n and p.feedthrough:
                rt.set_real(c, p.vrs, p.n, p.end)
            rt.fetch()
            rt.time_spent += time.perf_counter() - t0
        cs.current = None
        self.stats["passes"] += 1
        return z - self._tear_values()

    def _save(self, instances=None):
        insts = self.rolled if instances is None else instances
        b = self._batches.get(id(insts))
        if b is not None:                   # one C call for all of them
            return b, b.save()
        sc = self._state_calls
        return [(rt, sc[rt.name].get()) for rt in insts]

    def _restore(self, states) -> None:
        if isinstance(states, tuple):
            states[0].restore(states[1])
        else:
            sc = self._state_calls
            for rt, s in states:
                self.cosim.current = rt
                sc[rt.name].set(s)
            self.cosim.current = None
        self.stats["rollbacks"] += 1

    def _free(self, states) -> None:
        if isinstance(states, tuple):
            return states[0].free(states[1])
        sc = self._state_calls
        for rt, s in states:
            sc[rt.name].free(s)

    def _jacobian(self, t: float, h: float, z: np.ndarray, r: np.ndarray, states: list) -> np.ndarray:
        nz = self.nz
        J = np.empty((nz, nz))
        for j in range(nz):
            d = self.fd_step * max(1.0, abs(z[j]))
            zz = z.copy()
            zz[j] += d
            self._restore(states)
            J[:, j] = (self._pass(t, h, zz) - r) / d
        return self.new_inverse(h, J)

    # -- what the C macro step (sasa.cosim.fixedstep.ImplicitSteps) asks back -------------------
    def new_inverse(self, h: float, J: np.ndarray) -> np.ndarray:
        """The inverse of a new interface Jacobian J for substeps of h, kept and returned."""
        Jinv = self.Jinv_by_h[_h_key(h)] = np.linalg.inv(J)
        self.stats["jacobians"] += 1
        return Jinv

    def has_jacobian(self, h: float) -> bool:
        """Whether an interface Jacobian is kept for substeps of h."""
        return _h_key(h) in self.Jinv_by_h

    def newton_update(self, h: float, z: np.ndarray, r: np.ndarray, out: np.ndarray) -> None:
        """The Newton step out = z - Jinv @ r with the Jacobian kept for h (numpy's product, as
        in :meth:`_substep`)."""
        np.subtract(z, self.Jinv_by_h[_h_key(h)] @ r, out=out)

    # -- one substep ------------------------------------------------------------------------
    def _substep(self, t: float, h: float) -> None:
        """Advance every instance over [t, t + h], the coupling equations solved to ``tol``."""
        self.stats["substeps"] += 1
        if self.nz == 0:                      # no loop: a plain Gauss-Seidel step
            self._pass(t, h, np.zeros(0), first=True)
            self._snapshot()
            return
        states = self._save()
        try:
            z = self._predict(t + h)
            r = self._pass(t, h, z, first=True)
            rn = _absmax(r)
            if rn <= self.tol:
                self.stats["accepted_first"] += 1
            else:
                Jinv = self.Jinv_by_h.get(_h_key(h))
                if Jinv is None:
                    Jinv = self._jacobian(t, h, z, r, states)
                it = 0
                while rn > self.tol:
                    if it >= self.max_iter:
                        raise RunFailure(None, t + h,
                                         f"implicit coupling did not converge in {self.max_iter} iterations "
                                         f"(max |r| = {rn:.3e} > tol = {self.tol:g})")
                    z = z - Jinv @ r
                    self._restore(states)
                    r_new = self._pass(t, h, z)
                    self.stats["newton"] += 1
                    rn_new = _absmax(r_new)
                    if rn_new > self.tol and rn_new > 0.5 * rn:
                        self._restore(states)      # poor contraction: fresh Jacobian here
                        r_new = self._pass(t, h, z)
                        Jinv = self._jacobian(t, h, z, r_new, states)
                        self._restore(states)
                        r_new = self._pass(t, h, z)
                        rn_new = _absmax(r_new)
                    r, rn = r_new, rn_new
                    it += 1
            self.stats["max_residual"] = max(self.stats["max_residual"], rn)
        finally:
            self._free(states)
        self.history.append(self._accepted(t + h))
        if len(self.history) > 3:
            del self.history[0]
        self._snapshot()

    # -- one macro step ---------------------------------------------------------------------
    def step(self, k: int) -> None:
        cs = self.cosim
        t0, t1 = cs.time(k), cs.time(k + 1)
        if self._csteps is not None:      # the macro step, counts and checks in C
            i = self._csteps(t0, t1)
        elif not self.adaptive:
            self._substep(t0, t1 - t0)
        else:
            self._adaptive_step(t0, t1)
        if self._ccheck is not None:
            if self._csteps is None:
                i = self._ccheck.count_and_check()
            if i >= 0:                      # Python says why (the same RunFailure)
                rt = cs.current = self._ccheck.instances[i]
                self._ccheck.sync()
                cs.check(rt, t1)
                raise InternalError("compiled check failed in C but not in Python")
            return
        for rt in cs.order:
            rt.n_steps += 1
            cs.current = rt
            cs.check(rt, t1)
        cs.current = None

    def finish(self) -> None:
        """Counts, time spent and peaks kept in C back into the master's objects."""
        if self._csteps is not None:
            self._csteps.sync()
        if self._ccheck is not None:
            self._ccheck.sync()
        if self._cpass is not None:
            self._cpass.sync()

    def _adaptive_step(self, t0: float, t1: float) -> None:
        """The macro step as 2**level equal substeps; redone finer while the interpolation error
        of the tear values exceeds v_tol, one level coarser next time when it is 8 times below."""
        if len(self.history) < 3:     # no curvature estimate yet (the start): begin finest
            self.level = self.max_level
        while True:
            m = 2 ** self.level
            redo = self.level < self.max_level
            start = self._save(self.cosim.order) if redo else []
            history, prev = list(self.history), [(d, bytes(d), n) for d, _, n in self._prev_copy]
            try:
                err = 0.0
                for i in range(m):
                    ts = t0 + (t1 - t0) * i / m
                    te = t1 if i == m - 1 else t0 + (t1 - t0) * (i + 1) / m
                    self._substep(ts, te - ts)
                    err = max(err, self._interpolation_error())
                    if redo and err > self.v_tol:
                        break
                if redo and err > self.v_tol:
                    self._restore(start)
                    self.history = history
                    for d, saved, n in prev:    # in place: the C pass points at these arrays
                        ctypes.memmove(d, saved, n)
                    for rt in self.cosim.order:   # the outputs at t0 again
                        rt.fetch()
                    self.stats["rejected"] += 1
                    up = max(1, math.ceil(math.log(err / self.v_tol, 4)))
                    self.level = min(self.max_level, self.level + up)
                    continue
                if err < self.v_tol / 8 and self.level > 0:
                    self.level -= 1
                self.stats["finest_level"] = max(self.stats["finest_level"], self.level)
                return
            finally:
                self._free(start)
