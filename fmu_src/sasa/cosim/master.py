"""Fixed-step co-simulation master over FMPy's FMI 2.0 ``FMU2Slave`` API.

The master knows FMUs only through FMI: any FMI 2.0 co-simulation FMU can take a component's place.
FMI 3.0 co-simulation FMUs (``fmiVersion="3.0"`` in the model description) run through
:class:`sasa.cosim.fmi3.FMU3Adapter`, an ``FMU3Slave`` behind the same calls (Float64/Int32/
Boolean for Real/Integer/Boolean); instance pools (campaigns) are FMI 2.0 only.

Time grid
    Macro step ``h = simulation.step``; communication points ``t_k = start + k h``, k = 0..K
    (computed by multiplication, no accumulated drift). An instance with step ``m h`` steps only at
    macro points ``k`` with ``k % m == 0`` (``doStep(t_k, m h)``; the last step is shortened to end
    at ``stop``); between its steps its inputs and outputs are held (zero-order hold).

Initialisation
    For each instance: extract (once per FMU file), instantiate, setupExperiment(start, stop),
    set parameters, enterInitializationMode, set the ``[inputs]`` values, then outputs are
    propagated through the connections in Gauss-Seidel order (inputs set from the sources' current
    outputs), exitInitializationMode, and the propagation is repeated (FMUs may compute outputs on
    exit). The first row of the results holds these values at ``t = start``. With a ``pool``
    (``Cosimulation(scenario, pool=...)``) the instances come from the pool, already instantiated
    (or fmi2Reset), and go back to it at the end instead of being freed (campaigns).

Algorithms (:data:`sasa.cosim.algorithms.ALGORITHMS`, selected by ``simulation.algorithm``;
:mod:`sasa.cosim.algorithm` and :mod:`sasa.cosim.implicit`)
    ``gauss-seidel``: instances step one after the other in the Gauss-Seidel order; before its
        doStep an instance's inputs are set from the freshest outputs (those of instances already
        stepped in this macro step are already at ``t_{k+1}``). Outputs are read right after each
        doStep, so a slower instance's new outputs are visible at once (they belong to the end of
        its longer step).
    ``jacobi``: every due instance sets its inputs from the values exchanged at ``t_k``, then all
        step; outputs of an instance are read and exchanged when its own step ends (as libcosim's
        fixed-step algorithm does).

Gauss-Seidel order
    ``simulation.order`` if given; else a topological order of the instance graph (an edge a -> b
    for each connection a.x -> b.y): repeatedly take the first instance, in the order the scenario
    lists them, whose sources are all placed; when a cycle leaves none, take the first listed
    remaining instance (its inputs from the rest of the cycle then lag one step). Self-connections
    are ignored for ordering.

Failure
    An FMI call that returns fmi2Discard, fmi2Error or fmi2Fatal (FMPy raises FMICallException), a
    non-finite Real value read from an instance, or a ``[bounds]`` violation stops the run. The
    result then has ``status = "failed"`` and an error naming the instance, the time and the cause
    (with the FMU's last log messages); the rows recorded so far are kept, plus for a non-finite
    value or a bound violation the row at the failing time (holding the offending value).

Compiled loop
    Gauss-Seidel and Jacobi run their macro steps in C (:mod:`sasa.cosim.fixedstep`, a block of
    up to 1024 steps per call) when the C loop can be built and every instance's hot-path calls
    are FMPy's ctypes functions (:func:`fast_call`): the same FMI calls with the same arguments,
    the same checks, bit-identical results and the same failures. Otherwise (no C compiler,
    ``SASA_NO_LOOP=1``, FMI 3 adapters, an FMI call logger, another algorithm) the Python loop
    runs; ``Cosimulation(..., compiled=False)`` forces it. ``Cosimulation.loop_kind`` says which ran.

Another algorithm (as :class:`sasa.cosim.implicit.Implicit`) plugs in by subclassing
:class:`sasa.cosim.algorithm.Algorithm` (its options declared there, checked at validation) and
registering it (:func:`sasa.cosim.algorithms.register_algorithm`); it gets the runtime
instances, whose ``slave`` attribute is the FMPy ``FMU2Slave`` (for getFMUstate/setFMUstate),
and the helpers below.
"""

from __future__ import annotations

import collections
import ctypes
import math
import shutil
import tempfile
import time
from ctypes import byref
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..errors import InternalError, RunFailure
from ..progress import ProgressBar
from .algorithm import Algorithm, GaussSeidel, Jacobi
from .algorithms import ALGORITHMS, register_algorithm
from .fixedstep import FAIL_CHECK, FAIL_FMI, compiled_plan
from .fmi3 import FMU3Adapter, is_fmi3
from .scenario import Instance, Scenario

__all__ = [
    "Algorithm",
    "GaussSeidel",
    "Jacobi",
    "ALGORITHMS",
    "register_algorithm",
    "gauss_seidel_order",
    "RunResult",
    "Cosimulation",
    "run_scenario",
]

_CTYPES = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Boolean": ctypes.c_int}
_TYPES = ("Real", "Integer", "Boolean")


FMI_STATUS_NAMES = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]


def logging_callbacks(logs: dict) -> tuple:
    """FMI 2.0 callbacks whose logger appends warnings and worse to ``logs[instance name]``
    (a deque of the last 20 messages). Returns (callbacks, logger); keep both alive while any
    instance made with them lives (ctypes callbacks)."""
    from fmpy.fmi1 import calloc, free
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

    def logger(env, instance_name, status, category, message):
        if status >= 1:  # warning and worse
            name = instance_name.decode("utf-8", "replace") if instance_name else "?"
            text = message.decode("utf-8", "replace") if message else ""
            logs.setdefault(name, collections.deque(maxlen=20)).append(
                f"[{FMI_STATUS_NAMES[min(status, 5)]}] {text}")

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(logger)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    try:
        from fmpy.logging import addLoggerProxy

        addLoggerProxy(byref(cb))
    except Exception:  # pragma: no cover - FMPy without the proxy: messages unformatted
        pass
    return cb, logger


# ----------------------------------------------------------------------------------------------
# ordering


def gauss_seidel_order(names: list[str], edges: list[tuple[str, str]]) -> list[str]:
    """Topological order of instances (edges src -> dst); cycles broken by listing order."""
    preds = {n: set() for n in names}
    for s, d in edges:
        if s != d:
            preds[d].add(s)
    placed: list[str] = []
    remaining = list(names)
    while remaining:
        ready = [n for n in remaining if preds[n] <= set(placed)]
        pick = ready[0] if ready else remaining[0]
        placed.append(pick)
        remaining.remove(pick)
    return placed


# ----------------------------------------------------------------------------------------------
# runtime instance


def fast_call(slave, name: str) -> Callable:
    """FMI function ``name`` of an FMPy slave without FMPy's per-call Python wrapper.

    Calls the ctypes function directly and raises FMPy's ``FMICallException`` for a status above
    fmi2Warning, as FMPy does, for about 1.5 us less per call (the master makes several per
    instance and step). Slaves without FMPy's function table (the FMI 3 adapter) and slaves with
    an FMI call logger keep FMPy's method (None if they have none).
    """
    funcs = getattr(slave, "_functions", None)
    if not funcs or name not in funcs or getattr(slave, "fmiCallLogger", None) is not None:
        return getattr(slave, name, None)
    from fmpy.fmi1 import FMICallException
    f = funcs[name]

    def call(*args):
        res = f(*args)
        if res > 1:
            raise FMICallException(function=name, status=res)
        return res

    call.__name__ = name
    call._cfunc = f  # the ctypes function itself, for the compiled loop (sasa.cosim.fixedstep)
    return call


class RuntimeInstance:
    """One instantiated FMU: vectorised get/set over prepared value-reference arrays.

    ``do_step``, ``set_real``... are the FMI functions of the hot path (:func:`fast_call`).
    """

    def __init__(self, spec: Instance, slave, logs: collections.deque):
        self.spec = spec
        self.name = spec.name
        self.slave = slave
        self.do_step = fast_call(slave, "fmi2DoStep")
        self.set_real = fast_call(slave, "fmi2SetReal")
        self.set_input_derivatives = fast_call(slave, "fmi2SetRealInputDerivatives")
        self.mult = spec.mult
        self.logs = logs
        self.time_spent = 0.0  # s inside this FMU's set/doStep/get calls
        self.n_steps = 0
        # fetch groups: type -> [names], filled by Cosimulation.prepare()
        self.fetch_names: dict[str, list[str]] = {t: [] for t in _TYPES}
        self.fetch_index: dict[str, tuple[str, int]] = {}
        self.fetch_vrs: dict[str, Any] = {}
        self.fetch_vals: dict[str, Any] = {}
        self.fetch_plan: list[tuple[Callable, Any, Any, int]] = []
        self.input_plan: list[tuple[Callable, Any, Any, int, list[tuple[Any, int]]]] = []
        self.bounds: list[tuple[Any, int, float, float, str]] = []
        self.peaks: list[tuple[Any, int, str]] = []
        self.real_vals = None
        self.broken = False  # the FMU returned fmi2Error or fmi2Fatal: do not call fmi2Terminate

    def add_fetch(self, var_name: str) -> tuple[str, int]:
        if var_name in self.fetch_index:
            return self.fetch_index[var_name]
        t = self.spec.variables[var_name].value_type
        self.fetch_names[t].append(var_name)
        self.fetch_index[var_name] = (t, len(self.fetch_names[t]) - 1)
        return self.fetch_index[var_name]

    def finish_fetch(self) -> None:
        getters = {t: fast_call(self.slave, f"fmi2Get{t}") for t in ("Real", "Integer", "Boolean")}
        for t in _TYPES:
            names = self.fetch_names[t]
            n = len(names)
            vrs = (ctypes.c_uint * n)(*[self.spec.variables[v].vr for v in names])
            vals = (_CTYPES[t] * n)()
            self.fetch_vrs[t], self.fetch_vals[t] = vrs, vals
            if n:
                self.fetch_plan.append((getters[t], vrs, vals, n))
        self.real_vals = self.fetch_vals["Real"] if self.fetch_names["Real"] else None

    def set_values(self, values: dict[str, Any]) -> None:
        """Set variables by name (parameters, start values), one call per type."""
        by_type: dict[str, list[tuple[int, Any]]] = {t: [] for t in ("Real", "Integer", "Boolean", "String")}
        for name, v in values.items():
            var = self.spec.variables[name]
            by_type[var.value_type].append((var.vr, v))
        s = self.slave
        for t, setter in (("Real", s.setReal), ("Integer", s.setInteger), ("Boolean", s.setBoolean),
                          ("String", s.setString)):
            if by_type[t]:
                vrs, vals = zip(*by_type[t])
                setter(list(vrs), list(vals))

    # hot path --------------------------------------------------------------------------------

    def set_inputs(self) -> None:
        c = self.slave.component
        for setter, vrs, vals, n, gather in self.input_plan:
            for i, (src, j) in enumerate(gather):
                vals[i] = src[j]
            setter(c, vrs, n, vals)

    def fetch(self) -> None:
        c = self.slave.component
        for getter, vrs, vals, n in self.fetch_plan:
            getter(c, vrs, n, vals)


# ----------------------------------------------------------------------------------------------
# result


@dataclass
class RunResult:
    scenario: Scenario
    columns: list[str]  # "time", then "instance.variable"
    data: np.ndarray  # rows x columns
    status: str  # "completed" | "failed"
    error: str | None = None
    failed_instance: str | None = None
    failed_time: float | None = None
    steps: int = 0  # macro steps completed
    instance_steps: dict[str, int] = field(default_factory=dict)
    wall_time: float = 0.0  # s, the stepping loop (initialisation excluded)
    init_time: float = 0.0  # s, extraction, instantiation and initialisation
    fmu_time: dict[str, float] = field(default_factory=dict)  # s inside each instance's FMI calls
    peaks: dict[str, float] = field(default_factory=dict)  # max |value| over every step

    @property
    def ok(self) -> bool:
        return self.status == "completed"

    def column(self, name: str) -> np.ndarray:
        return self.data[:, self.columns.index(name)]

    @property
    def master_time(self) -> float:
        return max(self.wall_time - sum(self.fmu_time.values()), 0.0)


# ----------------------------------------------------------------------------------------------
# the co-simulation


class Cosimulation:
    """Instantiate a validated scenario's FMUs and run one fixed-step co-simulation."""

    def __init__(self, scenario: Scenario, progress: bool | None = None, pool=None,
                 compiled: bool | None = None):
        self.sc = scenario
        # compiled: None = the C loop of sasa.cosim.fixedstep when it can run the scenario (else
        # the Python loop), False = the Python loop, True = the C loop or a failed run
        self.compiled = compiled
        self.loop_kind: str | None = None  # "compiled" | "python", set by run()
        self.progress_enabled = progress
        # pool: optional provider of instantiated slaves reused across runs (see _acquire_from_pool)
        self.pool = pool
        self.h = scenario.step
        self.start = scenario.start
        self.stop = scenario.stop
        self.n_steps = scenario.n_steps
        self.instances: list[RuntimeInstance] = []
        self.by_name: dict[str, RuntimeInstance] = {}
        self.order: list[RuntimeInstance] = []
        self.current: RuntimeInstance | None = None
        self._tmpdirs: list[str] = []
        self._logs: dict[str, collections.deque] = {}
        self._callbacks = None
        self._record_plan: list[tuple[Any, int]] = []
        self._peak_values: dict[str, float] = {}
        self._inf = float("inf")

    # time grid -------------------------------------------------------------------------------

    def time(self, k: int) -> float:
        return self.start + k * self.h if k < self.n_steps else self.stop

    def step_size(self, rt: RuntimeInstance, k: int) -> float:
        return self.time(min(k + rt.mult, self.n_steps)) - self.time(k)

    # checks ----------------------------------------------------------------------------------

    def check(self, rt: RuntimeInstance, t: float) -> None:
        """Non-finite values, bounds, peaks of the values just read from ``rt``."""
        vals = rt.real_vals
        if vals is not None:
            s = sum(vals)
            if s - s != 0.0:  # NaN or inf somewhere (or an overflow of the sum: look closer)
                for name, v in zip(rt.fetch_names["Real"], vals):
                    if not math.isfinite(v):
                        raise RunFailure(rt.name, t, f"non-finite value {rt.name}.{name} = {v}", add_row=True)
        for arr, j, lo, hi, label in rt.bounds:
            v = arr[j]
            if v < lo or v > hi:
                raise RunFailure(rt.name, t, f"bound exceeded: {label} = {v:.9g} outside [{lo:.9g}, {hi:.9g}]",
                                 add_row=True)
        pv = self._peak_values
        for arr, j, label in rt.peaks:
            v = abs(arr[j])
            if v > pv[label]:
                pv[label] = v

    # setup -----------------------------------------------------------------------------------

    def _make_callbacks(self):
        self._callbacks, self._logger = logging_callbacks(self._logs)
        return self._callbacks

    def _instantiate(self) -> None:
        from fmpy import extract
        from fmpy.fmi2 import FMU2Slave

        if self.pool is not None:
            return self._acquire_from_pool()
        cb = self._make_callbacks()
        unzipped: dict[Path, str] = {}
        for spec in self.sc.instances.values():
            self.current = None
            if spec.fmu not in unzipped:
                d = tempfile.mkdtemp(prefix=f"sasa-{spec.fmu.stem}-")
                self._tmpdirs.append(d)
                unzipped[spec.fmu] = str(extract(str(spec.fmu), d))
            self._logs.setdefault(spec.name, collections.deque(maxlen=20))
            if is_fmi3(spec.fmi_version):  # FMI 3.0: FMU3Slave behind the FMU2Slave calls
                from fmpy.fmi3 import FMU3Slave

                slave = FMU3Adapter(FMU3Slave(guid=spec.guid, unzipDirectory=unzipped[spec.fmu],
                                              modelIdentifier=spec.model_identifier,
                                              instanceName=spec.name), self._logs[spec.name],
                                    spec.model_description)
            else:
                slave = FMU2Slave(guid=spec.guid, unzipDirectory=unzipped[spec.fmu],
                                  modelIdentifier=spec.model_identifier, instanceName=spec.name)
            rt = RuntimeInstance(spec, slave, self._logs[spec.name])
            self.current = rt
            try:
                slave.instantiate(callbacks=cb, loggingOn=True)
            except Exception as e:
                raise RunFailure(spec.name, self.start, f"fmi2Instantiate failed: {e}")
            self.instances.append(rt)
            self.by_name[spec.name] = rt
            self._quiet_logging(spec, slave)
        self.current = None

    @staticmethod
    def _quiet_logging(spec: Instance, slave) -> None:
        cats = [c.name for c in (getattr(spec.model_description, "logCategories", None) or [])]
        quiet = [c for c in cats if any(w in c for w in ("Warning", "Discard", "Error", "Fatal"))]
        if quiet:  # only warnings and errors: keeps chatty FMUs cheap
            try:
                slave.setDebugLogging(True, quiet)
            except Exception:
                pass

    def _acquire_from_pool(self) -> None:
        """Take instantiated slaves from ``self.pool`` (InstancePool protocol) instead of extracting
        and instantiating: ``pool.acquire(spec)`` returns ``(slave, logs)``, a freshly instantiated
        or fmi2Reset instance of ``spec.fmu`` named ``spec.name`` whose logger appends to the deque
        ``logs``; ``pool.release(spec, slave, broken)`` takes it back at teardown (the pool
        terminates and resets it, or sets it aside when ``broken``)."""
        for spec in self.sc.instances.values():
            self.current = None
            try:
                slave, logs = self.pool.acquire(spec)
            except Exception as e:
                raise RunFailure(spec.name, self.start, f"fmi2Instantiate failed: {e}")
            self._logs[spec.name] = logs
            rt = RuntimeInstance(spec, slave, logs)
            self.instances.append(rt)
            self.by_name[spec.name] = rt
            self._quiet_logging(spec, slave)
        self.current = None

    def _prepare(self) -> None:
        sc = self.sc
        names = list(sc.instances)
        edges = [(c.src, c.dst) for c in sc.connections]
        order = list(sc.order) if sc.order else gauss_seidel_order(names, edges)
        self.order = [self.by_name[n] for n in order]
        # what each instance must read every time it steps
        for c in sc.connections:
            self.by_name[c.src].add_fetch(c.src_var)
        for q in sc.record:
            i, v = q.split(".", 1)
            self.by_name[i].add_fetch(v)
        for q in sc.bounds:
            i, v = q.split(".", 1)
            self.by_name[i].add_fetch(v)
        peak_signals = list(sc.metrics.voltages) + [s for s in (sc.metrics.tip, sc.metrics.saturated) if s]
        for q in peak_signals:
            i, v = q.split(".", 1)
            self.by_name[i].add_fetch(v)
        for rt in self.instances:
            rt.finish_fetch()
        # inputs: per target instance and type, one set call gathering from the sources' arrays
        per_target: dict[str, dict[str, list]] = {n: {t: [] for t in _TYPES} for n in names}
        for c in sc.connections:
            src = self.by_name[c.src]
            t, j = src.fetch_index[c.src_var]
            per_target[c.dst][c.type].append((sc.instances[c.dst].variables[c.dst_var].vr, src.fetch_vals[t], j))
        for rt in self.instances:
            setters = {"Real": rt.set_real, "Integer": fast_call(rt.slave, "fmi2SetInteger"),
                       "Boolean": fast_call(rt.slave, "fmi2SetBoolean")}
            for t in _TYPES:
                items = per_target[rt.name][t]
                if items:
                    n = len(items)
                    vrs = (ctypes.c_uint * n)(*[vr for vr, _, _ in items])
                    vals = (_CTYPES[t] * n)()
                    rt.input_plan.append((setters[t], vrs, vals, n, [(a, j) for _, a, j in items]))
        for q, (lo, hi) in sc.bounds.items():
            i, v = q.split(".", 1)
            rt = self.by_name[i]
            t, j = rt.fetch_index[v]
            rt.bounds.append((rt.fetch_vals[t], j, lo, hi, q))
        for q in peak_signals:
            i, v = q.split(".", 1)
            rt = self.by_name[i]
            t, j = rt.fetch_index[v]
            rt.peaks.append((rt.fetch_vals[t], j, q))
            self._peak_values[q] = 0.0
        self._record_plan = []
        for q in sc.record:
            i, v = q.split(".", 1)
            rt = self.by_name[i]
            t, j = rt.fetch_index[v]
            self._record_plan.append((rt.fetch_vals[t], j))

    def _propagate(self, t: float) -> None:
        for rt in self.instances:
            self.current = rt
            rt.fetch()
        for rt in self.order:
            self.current = rt
            rt.set_inputs()
            rt.fetch()
        for rt in self.instances:
            self.check(rt, t)
        self.current = None

    def _initialize(self) -> None:
        sc = self.sc
        for rt in self.instances:
            self.current = rt
            rt.slave.setupExperiment(startTime=sc.start, stopTime=sc.stop)
            rt.set_values(rt.spec.parameters)
        for rt in self.instances:
            self.current = rt
            rt.slave.enterInitializationMode()
            rt.set_values({v: val for (i, v), val in sc.inputs.items() if i == rt.name})
        self._propagate(sc.start)
        for rt in self.instances:
            self.current = rt
            rt.slave.exitInitializationMode()
        self._propagate(sc.start)

    def _teardown(self) -> None:
        if self.pool is not None:
            for rt in self.instances:
                self.pool.release(rt.spec, rt.slave, rt.broken)
            self.instances = []
            return
        for rt in self.instances:
            if not rt.broken:
                try:
                    rt.slave.terminate()
                except Exception:
                    pass
            try:
                rt.slave.freeInstance()
            except Exception:
                pass
        self.instances = []
        for d in self._tmpdirs:
            shutil.rmtree(d, ignore_errors=True)
        self._tmpdirs = []

    def _row(self, t: float) -> list[float]:
        return [t] + [arr[j] for arr, j in self._record_plan]

    def _fmi_failure(self, e: Exception, t: float, phase: str = "") -> RunFailure:
        rt = self.current
        name = rt.name if rt else None
        if rt is not None and getattr(e, "status", 0) >= 3:
            rt.broken = True  # after fmi2Error/fmi2Fatal only fmi2FreeInstance is allowed
        log = list(self._logs.get(name, ())) if name else []
        cause = f"{phase}{str(e).rstrip('.')}"
        if log:
            cause += "; FMU log: " + " | ".join(log[-5:])
        return RunFailure(name, t, cause)

    # run -------------------------------------------------------------------------------------

    def run(self) -> RunResult:
        from fmpy.fmi1 import FMICallException

        sc = self.sc
        columns = ["time"] + list(sc.record)
        rows: list[list[float]] = []
        status, error, failure = "completed", None, None
        k = 0
        t_init0 = time.perf_counter()
        wall0 = None
        progress = ProgressBar(self.n_steps, sc.stem, "steps", self.progress_enabled)
        alg = None
        try:
            try:
                self._instantiate()
                self._prepare()
                self._initialize()
            except FMICallException as e:
                raise self._fmi_failure(e, sc.start, "during initialisation: ")
            rows.append(self._row(sc.start))
            init_time = time.perf_counter() - t_init0
            alg = ALGORITHMS[sc.algorithm](self, **sc.options)
            step = alg.step
            every = sc.record_every
            n = self.n_steps
            row = getattr(alg, "row", None) or self._row   # an algorithm may record in C
            plan = compiled_plan(self, alg) if self.compiled is not False else None
            in_c = plan is not None or getattr(alg, "compiled", False)   # (the implicit pass)
            if self.compiled and not in_c:
                raise RunFailure(None, sc.start, "the compiled loop cannot run this scenario")
            self.loop_kind = "compiled" if in_c else "python"
            wall0 = time.perf_counter()
            try:
                if plan is not None:  # the same steps in C, a block of 1024 at a time
                    k = 0
                    while k < n:
                        kind, k, i, fname, fmi_status = plan.run_block(k, min(n, (k | 1023) + 1), rows)
                        if kind == FAIL_FMI:
                            self.current = plan.instances[i]
                            raise FMICallException(function=fname, status=fmi_status)
                        if kind == FAIL_CHECK:
                            self.check(plan.instances[i], self.time(k + 1))
                            raise InternalError("compiled loop: a check failed in C but not in Python")
                        if k & 1023 == 0:
                            progress.update(k)
                else:
                    for k in range(n):
                        step(k)
                        k1 = k + 1
                        if k1 % every == 0 or k1 == n:
                            rows.append(row(self.time(k1)))
                        if k1 & 1023 == 0:
                            progress.update(k1)
                k = n
            except FMICallException as e:
                raise self._fmi_failure(e, self.time(k))
            except KeyboardInterrupt:
                raise RunFailure(self.current.name if self.current else None, self.time(k), "interrupted by the user")
        except RunFailure as f:
            failure = f
            status, error = "failed", str(f)
            if f.add_row:
                rows.append(self._row(f.t))
        finally:
            if alg is not None:
                alg.finish()
            wall = time.perf_counter() - wall0 if wall0 is not None else 0.0
            if wall0 is None:
                init_time = time.perf_counter() - t_init0
            progress.close()
            result = RunResult(
                scenario=sc, columns=columns,
                data=np.array(rows, dtype=float).reshape(len(rows), len(columns)),
                status=status, error=error,
                failed_instance=failure.instance if failure else None,
                failed_time=failure.t if failure else None,
                steps=k, instance_steps={rt.name: rt.n_steps for rt in self.instances},
                wall_time=wall, init_time=init_time,
                fmu_time={rt.name: rt.time_spent for rt in self.instances},
                peaks=dict(self._peak_values),
            )
            self._teardown()
        return result


def run_scenario(scenario: Scenario, progress: bool | None = None, pool=None) -> RunResult:
    """Run a validated scenario; never raises for a failing FMU (see RunResult.status).

    ``pool``: reuse instances across runs (e.g. :class:`sasa.campaign.pool.InstancePool`)."""
    return Cosimulation(scenario, progress=progress, pool=pool).run()
