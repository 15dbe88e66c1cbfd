"""FMI 3.0 co-simulation FMUs in the sasa master: an adapter over FMPy's ``FMU3Slave``.

The master (:mod:`sasa.cosim.master`, :mod:`sasa.cosim.implicit`) talks to an FMU through the
calls of FMPy's ``FMU2Slave``: the raw ``fmi2GetReal/Integer/Boolean``, ``fmi2SetReal/...`` and
``fmi2DoStep`` on ctypes arrays in the hot path, the high-level ``setReal``/``setupExperiment``/
``enterInitializationMode``/``getFMUstate``... elsewhere. :class:`FMU3Adapter` exposes exactly
those names over an ``FMU3Slave``:

* Real -> Float64, Integer -> Int32 (the same C ``int``), Boolean -> FMI 3 ``bool`` (one byte:
  converted through a scratch array, the master's Boolean buffers stay C ``int``);
* ``fmi2DoStep(c, t, h, noSetPrior)`` -> ``fmi3DoStep`` with its four out-arguments; an
  ``earlyReturn`` or ``terminateSimulation`` from the FMU is reported as a failure (the master
  has no event handling);
* ``setupExperiment(startTime, stopTime)`` is remembered and passed to
  ``fmi3EnterInitializationMode``;
* ``getFMUstate``/``setFMUstate``/``freeFMUstate`` -> the FMI 3 ``...FMUState`` calls;
* the FMI 3 log callback (no instance name) appends warnings and worse to the instance's log.

* FMI 3.0 arrays (``eta`` with <Dimension start="4"/>): the master sees a scalarised model
  description, :func:`scalar_variables` (also what the scenario layer validates against): each
  element is a pseudo scalar ``eta[1]``..``eta[4]`` (row-major, 1-based; ``a[i,j]`` for more
  dimensions) with a synthetic value reference above every real one. The adapter translates
  a call on such references into one call on the arrays' value references (FMI 3.0 transfers
  all elements of an array, row-major) and scatters/gathers the elements; a set that covers
  only some elements of an array reads the array first (read-modify-write). A translation plan
  is cached per value-reference tuple; calls without synthetic references go straight through.

FMI calls that return an error status raise FMPy's ``FMICallException`` as for FMI 2.0, so the
master's failure handling is unchanged.
"""
from __future__ import annotations

import collections
import ctypes
import itertools
import math
from ctypes import byref
from dataclasses import dataclass
from typing import Any

__all__ = ["FMU3Adapter", "ScalarVariable", "is_fmi3", "scalar_variables"]

_LABELS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]


def is_fmi3(fmi_version: str | None) -> bool:
    return str(fmi_version or "").startswith("3")


@dataclass(frozen=True)
class ScalarVariable:
    """One scalar of the scalarised view of an FMI 3.0 model description: a scalar variable
    as declared, or one element of an array (``array_vr``/``index``/``size`` set, ``vr``
    synthetic)."""

    name: str
    vr: int
    type: str
    causality: str | None
    variability: str | None
    start: Any
    description: str | None
    array_vr: int | None = None   # value reference of the array holding this element
    index: int = 0                # 0-based row-major position in the array
    size: int = 1                 # number of elements of that array


def _shape(v, by_vr) -> tuple[int, ...]:
    shape = getattr(v, "shape", None)
    if shape is not None:
        return tuple(int(x) for x in shape)
    return tuple(int(d.start) if d.start is not None else int(by_vr[d.valueReference].start)
                 for d in v.dimensions)


def scalar_variables(md) -> list[ScalarVariable]:
    """The scalarised variable list of a model description (fmpy.read_model_description):
    FMI 3.0 arrays (``ModelVariable.dimensions``) expand into their elements ``name[i]``
    (``name[i,j]``...) in row-major order, with synthetic value references numbered from one
    above the largest real value reference; every other variable is kept as it is."""
    mvs = list(md.modelVariables)
    by_vr = {v.valueReference: v for v in mvs}
    nxt = max((int(v.valueReference) for v in mvs), default=-1) + 1
    out: list[ScalarVariable] = []
    for v in mvs:
        dims = getattr(v, "dimensions", None) or []
        if not dims:
            out.append(ScalarVariable(v.name, int(v.valueReference), v.type, v.causality,
                                      v.variability, v.start, v.description))
            continue
        shape = _shape(v, by_vr)
        size = math.prod(shape)
        starts = v.start.split() if isinstance(v.start, str) else (
            list(v.start) if isinstance(v.start, (list, tuple)) else None)
        if starts is not None and len(starts) != size:
            starts = starts * size if len(starts) == 1 else None
        for k, idx in enumerate(itertools.product(*(range(1, n + 1) for n in shape))):
            out.append(ScalarVariable(f"{v.name}[{','.join(map(str, idx))}]", nxt, v.type,
                                      v.causality, v.variability,
                                      starts[k] if starts is not None else None, v.description,
                                      int(v.valueReference), k, size))
            nxt += 1
    return out


class _Plan:
    """One translated value-reference tuple: the real value references, a flat buffer of all
    their elements, and where each requested scalar sits in it."""

    __slots__ = ("vrs", "nvr", "buf", "total", "where", "full")

    def __init__(self, refs, elems, ctype):
        real: list[int] = []
        size: dict[int, int] = {}
        for r in refs:
            e = elems.get(r)
            rv, n = (e.array_vr, e.size) if e is not None else (r, 1)
            if rv not in size:
                real.append(rv)
                size[rv] = n
        offset, off = 0, {}
        for rv in real:
            off[rv] = offset
            offset += size[rv]
        self.where = []
        for r in refs:
            e = elems.get(r)
            self.where.append(off[e.array_vr] + e.index if e is not None else off[r])
        self.vrs = (ctypes.c_uint32 * len(real))(*real)
        self.nvr = len(real)
        self.total = offset
        self.buf = (ctype * offset)()
        self.full = len(set(self.where)) == offset   # every element of every array is set


class FMU3Adapter:
    """An ``FMU3Slave`` behind the ``FMU2Slave`` calls the sasa master uses, addressed by the
    value references of :func:`scalar_variables` (``model_description``; without it, by the
    FMU's own value references)."""

    def __init__(self, slave, logs: collections.deque, model_description=None):
        from fmpy.fmi3 import fmi3Boolean, fmi3Float64

        self.slave = slave
        self.logs = logs
        self._start, self._stop, self._tol = 0.0, None, None
        self._bool, self._f64 = fmi3Boolean, fmi3Float64
        self._flags = (fmi3Boolean(), fmi3Boolean(), fmi3Boolean(), fmi3Float64())
        self._flag_refs = tuple(byref(x) for x in self._flags)
        self._bool_buf: dict[int, ctypes.Array] = {}
        s = slave
        # hot-path functions with the FMI 2 argument lists (instance, vrs, n, values)
        self._get_f64, self._set_f64 = s.fmi3GetFloat64, s.fmi3SetFloat64
        self._get_i32, self._set_i32 = s.fmi3GetInt32, s.fmi3SetInt32
        self._get_b, self._set_b = s.fmi3GetBoolean, s.fmi3SetBoolean
        self._do_step = s.fmi3DoStep
        self._elems = {} if model_description is None else {
            v.vr: v for v in scalar_variables(model_description) if v.array_vr is not None}
        self._plans: dict[tuple, dict[tuple, _Plan | None]] = {"f": {}, "i": {}, "b": {}}
        # Enumeration variables (scalar parameters): FMI 3.0 reads and writes them as Int64, the
        # master as Integer
        self._enums = frozenset() if model_description is None else frozenset(
            int(v.valueReference) for v in model_description.modelVariables if v.type == "Enumeration")

    def _plan(self, kind, vrs, n, ctype):
        key = tuple(vrs[i] for i in range(n))
        cache = self._plans[kind]
        try:
            return cache[key]
        except KeyError:
            elems = self._elems
            plan = _Plan(key, elems, ctype) if any(r in elems for r in key) else None
            cache[key] = plan
            return plan

    def _get(self, kind, raw, ctype, c, vrs, n, vals):
        plan = self._plan(kind, vrs, n, ctype) if self._elems else None
        if plan is None:
            return raw(c, vrs, n, vals, n)
        buf = plan.buf
        status = raw(c, plan.vrs, plan.nvr, buf, plan.total)
        for i, j in enumerate(plan.where):
            vals[i] = buf[j]
        return status

    def _set(self, kind, raw, ctype, c, vrs, n, vals):
        plan = self._plan(kind, vrs, n, ctype) if self._elems else None
        if plan is None:
            return raw(c, vrs, n, vals, n)
        buf = plan.buf
        if not plan.full:   # keep the elements not set: read the arrays first
            getter = {"f": self._get_f64, "i": self._get_i32, "b": self._get_b}[kind]
            getter(c, plan.vrs, plan.nvr, buf, plan.total)
        for i, j in enumerate(plan.where):
            buf[j] = vals[i]
        return raw(c, plan.vrs, plan.nvr, buf, plan.total)

    @property
    def component(self):
        return self.slave.component

    # -- lifecycle -------------------------------------------------------------------------
    def instantiate(self, callbacks=None, loggingOn=False, visible=False):
        """FMI 2 signature; the FMI 2 ``callbacks`` are replaced by an FMI 3 log callback."""
        logs = self.logs

        def log_message(env, status, category, message):
            if status >= 1:
                text = message.decode("utf-8", "replace") if message else ""
                logs.append(f"[{_LABELS[min(status, 5)]}] {text}")

        self.slave.instantiate(visible=visible, loggingOn=loggingOn, logMessage=log_message)

    def setupExperiment(self, tolerance=None, startTime=0.0, stopTime=None):
        self._tol, self._start, self._stop = tolerance, startTime, stopTime

    def enterInitializationMode(self):
        self.slave.enterInitializationMode(tolerance=self._tol, startTime=self._start,
                                           stopTime=self._stop)

    def exitInitializationMode(self):
        self.slave.exitInitializationMode()

    def terminate(self):
        return self.slave.terminate()

    def reset(self):
        return self.slave.reset()

    def freeInstance(self):
        self.slave.freeInstance()

    def setDebugLogging(self, loggingOn, categories):
        self.slave.setDebugLogging(loggingOn, categories)

    # -- FMU state -------------------------------------------------------------------------
    def getFMUstate(self):
        return self.slave.getFMUState()

    def setFMUstate(self, state):
        self.slave.setFMUState(state)

    def freeFMUstate(self, state):
        self.slave.freeFMUState(state)

    def serializeFMUstate(self, state):
        return self.slave.serializeFMUState(state)

    def deSerializeFMUstate(self, data):
        return self.slave.deserializeFMUState(data)

    # -- high-level set/get (lists), through the translated raw calls -------------------------
    def _arrays(self, vr, values, ctype):
        n = len(vr)
        return n, (ctypes.c_uint32 * n)(*vr), (ctype * n)(*(values if values is not None else []))

    def setReal(self, vr, values):
        n, v, x = self._arrays(vr, values, ctypes.c_double)
        self.fmi2SetReal(self.component, v, n, x)

    def setInteger(self, vr, values):
        n, v, x = self._arrays(vr, values, ctypes.c_int32)
        self.fmi2SetInteger(self.component, v, n, x)

    def setBoolean(self, vr, values):
        n, v, x = self._arrays(vr, [1 if b else 0 for b in values], ctypes.c_int)
        self.fmi2SetBoolean(self.component, v, n, x)

    def setString(self, vr, values):
        self.slave.setString(vr, values)

    def getReal(self, vr):
        n, v, x = self._arrays(vr, None, ctypes.c_double)
        self.fmi2GetReal(self.component, v, n, x)
        return list(x)

    def getInteger(self, vr):
        n, v, x = self._arrays(vr, None, ctypes.c_int32)
        self.fmi2GetInteger(self.component, v, n, x)
        return list(x)

    def getBoolean(self, vr):
        n, v, x = self._arrays(vr, None, ctypes.c_int)
        self.fmi2GetBoolean(self.component, v, n, x)
        return [bool(b) for b in x]

    # -- raw calls on ctypes arrays (hot path) ---------------------------------------------
    def fmi2GetReal(self, c, vrs, n, vals):
        return self._get("f", self._get_f64, self._f64, c, vrs, n, vals)

    def fmi2SetReal(self, c, vrs, n, vals):
        return self._set("f", self._set_f64, self._f64, c, vrs, n, vals)

    def fmi2GetInteger(self, c, vrs, n, vals):
        if self._enums and any(vrs[i] in self._enums for i in range(n)):
            return self._integers_with_enums(False, c, vrs, n, vals)
        return self._get("i", self._get_i32, ctypes.c_int32, c, vrs, n, vals)

    def fmi2SetInteger(self, c, vrs, n, vals):
        if self._enums and any(vrs[i] in self._enums for i in range(n)):
            return self._integers_with_enums(True, c, vrs, n, vals)
        return self._set("i", self._set_i32, ctypes.c_int32, c, vrs, n, vals)

    def _integers_with_enums(self, setting: bool, c, vrs, n, vals) -> int:
        """An Integer get/set that includes Enumeration variables: those one by one through
        fmi3Get/SetInt64, the others through the Int32 path; the worst status."""
        status = 0
        one_vr = (ctypes.c_uint32 * 1)()
        for i in range(n):
            one_vr[0] = vrs[i]
            if vrs[i] in self._enums:
                buf = (ctypes.c_int64 * 1)(int(vals[i]) if setting else 0)
                raw = self.slave.fmi3SetInt64 if setting else self.slave.fmi3GetInt64
                st = raw(c, one_vr, 1, buf, 1)
            else:
                buf = (ctypes.c_int32 * 1)(int(vals[i]) if setting else 0)
                st = (self._set if setting else self._get)("i", self._set_i32 if setting else self._get_i32,
                                                           ctypes.c_int32, c, one_vr, 1, buf)
            if not setting:
                vals[i] = int(buf[0])
            status = max(status, int(st))
        return status

    def _bools(self, n):
        buf = self._bool_buf.get(n)
        if buf is None:
            buf = self._bool_buf[n] = (self._bool * n)()
        return buf

    def fmi2GetBoolean(self, c, vrs, n, vals):
        buf = self._bools(n)
        status = self._get("b", self._get_b, self._bool, c, vrs, n, buf)
        for i in range(n):
            vals[i] = 1 if buf[i] else 0
        return status

    def fmi2SetBoolean(self, c, vrs, n, vals):
        buf = self._bools(n)
        for i in range(n):
            buf[i] = bool(vals[i])
        return self._set("b", self._set_b, self._bool, c, vrs, n, buf)

    def fmi2DoStep(self, c, t, h, no_set_prior):
        ev, term, early, last = self._flag_refs
        status = self._do_step(c, t, h, self._bool(bool(no_set_prior)), ev, term, early, last)
        flags = self._flags
        if flags[1].value or flags[2].value:
            from fmpy.fmi1 import FMICallException

            # terminateSimulation / earlyReturn: reported like fmi2Discard
            raise FMICallException(function="fmi3DoStep", status=2)
        return status
