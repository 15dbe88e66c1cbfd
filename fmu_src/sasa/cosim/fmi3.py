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

FMI calls that return an error status raise FMPy's ``FMICallException`` as for FMI 2.0, so the
master's failure handling is unchanged.
"""
from __future__ import annotations

import collections
import ctypes
from ctypes import byref

__all__ = ["FMU3Adapter", "is_fmi3"]

_LABELS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]


def is_fmi3(fmi_version: str | None) -> bool:
    return str(fmi_version or "").startswith("3")


class FMU3Adapter:
    """An ``FMU3Slave`` behind the ``FMU2Slave`` calls the sasa master uses."""

    def __init__(self, slave, logs: collections.deque):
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

    # -- high-level set/get (lists) ----------------------------------------------------------
    def setReal(self, vr, values):
        self.slave.setFloat64(vr, values)

    def setInteger(self, vr, values):
        self.slave.setInt32(vr, values)

    def setBoolean(self, vr, values):
        self.slave.setBoolean(vr, values)

    def setString(self, vr, values):
        self.slave.setString(vr, values)

    def getReal(self, vr):
        return self.slave.getFloat64(vr)

    def getInteger(self, vr):
        return self.slave.getInt32(vr)

    def getBoolean(self, vr):
        return self.slave.getBoolean(vr)

    # -- raw calls on ctypes arrays (hot path) ---------------------------------------------
    def fmi2GetReal(self, c, vrs, n, vals):
        return self._get_f64(c, vrs, n, vals, n)

    def fmi2SetReal(self, c, vrs, n, vals):
        return self._set_f64(c, vrs, n, vals, n)

    def fmi2GetInteger(self, c, vrs, n, vals):
        return self._get_i32(c, vrs, n, vals, n)

    def fmi2SetInteger(self, c, vrs, n, vals):
        return self._set_i32(c, vrs, n, vals, n)

    def _bools(self, n):
        buf = self._bool_buf.get(n)
        if buf is None:
            buf = self._bool_buf[n] = (self._bool * n)()
        return buf

    def fmi2GetBoolean(self, c, vrs, n, vals):
        buf = self._bools(n)
        status = self._get_b(c, vrs, n, buf, n)
        for i in range(n):
            vals[i] = 1 if buf[i] else 0
        return status

    def fmi2SetBoolean(self, c, vrs, n, vals):
        buf = self._bools(n)
        for i in range(n):
            buf[i] = bool(vals[i])
        return self._set_b(c, vrs, n, buf, n)

    def fmi2DoStep(self, c, t, h, no_set_prior):
        ev, term, early, last = self._flag_refs
        status = self._do_step(c, t, h, self._bool(bool(no_set_prior)), ev, term, early, last)
        flags = self._flags
        if flags[1].value or flags[2].value:
            from fmpy.fmi1 import FMICallException

            # terminateSimulation / earlyReturn: reported like fmi2Discard
            raise FMICallException(function="fmi3DoStep", status=2)
        return status
