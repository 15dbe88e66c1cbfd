"""FMI 2.0 co-simulation shells (pythonfmu 0.7.0) over the physics objects.

A shell only moves values between FMI variables and a physics object (:class:`sasa.plant.Plant`,
:class:`sasa.control.SasaController`, :class:`sasa.trajectory.Trajectory`), validates the
parameters and rejects bad inputs. Its variables come from one interface description
(:mod:`sasa.fmi.interface`); the value reference of a variable is its position in that list.

The FMU scripts that :mod:`sasa.fmi.build` generates subclass these shells and fix the sizes
(class attributes ``N``, ``n``, ``M``).

The logic is backend-free (:class:`ShellLogic` and the ``*Logic`` mixins); :class:`SasaShell`
puts it on pythonfmu's ``Fmi2Slave`` (``PlantShell = PlantLogic + SasaShell``...), and
:mod:`sasa.fmi.shells3` puts the same mixins on pythonfmu3's ``Fmi3Slave`` for FMI 3.0.

Timing semantics (measured by ``tests/test_fmus.py``)
-----------------------------------------------------
* **SasaReference** -- outputs are the profile at the current time: after
  fmi2ExitInitializationMode at the experiment start time, after ``doStep(t, h)`` at ``t + h``.
  No inputs.
* **SasaPlant** -- ``doStep(t, h)`` integrates from t to t + h with the inputs ``V[i]`` held
  (zero-order hold), or ramped as V[i] + V_rate[i] (t' - t) when a master sets ``V_rate[i]``
  (first-order hold: the implicit master does), then the outputs are the state at t + h. The outputs never depend directly
  on the inputs (ModelStructure: ``dependencies=""``), so setting ``V`` does not change them.
* **SasaController** -- direct feedthrough: its outputs are a function of its *current* inputs
  and its states (eta_r, eta_r_dot). They are recomputed lazily: setting an input marks them
  stale, and the next fmi2Get* (or doStep) evaluates the control law first. ``doStep(t, h)``
  advances eta_r, eta_r_dot over [t, t + h] with the inputs held at their values at t (exact
  integration, :meth:`sasa.control.SasaController.advance`); after it, the outputs are again
  the law at the new states and the (unchanged) inputs until new inputs are set. ModelStructure
  lists, for each output, the inputs it depends on.

  So a master that, at each communication point t_k, reads the plant outputs, sets them as the
  controller inputs, reads ``V`` and sets it on the plant, then steps both FMUs over [t_k, t_k+1],
  runs an exact zero-order-hold sampled controller with no extra delay. A Gauss-Seidel master that
  steps the plant first, then sets the controller inputs to the plant outputs at t_k+1 *before*
  ``controller.doStep(t_k, h)``, gets voltages without delay too, but the controller states are
  then advanced with the inputs at the end of the interval instead of its start.

Errors (measured)
-----------------
pythonfmu 0.7.0 alone cannot return fmi2Error: its C++ layer turns any exception raised in a
shell method into **fmi2Fatal** (after delivering the queued :meth:`log` messages, followed by
"Fatal py exception encountered ... unknown error"), ignores the return values of
``exit_initialization_mode`` and of the setters, and makes a ``do_step`` returning False
**fmi2Discard**. So the FMI 2.0 FMUs' linux64 binary is the **status shim**
(:mod:`sasa.fmi.native`, ``status_shim.c``): it forwards every FMI call to pythonfmu's library
(``binaries/linux64/<modelIdentifier>_pythonfmu.so``) and returns the worse of pythonfmu's status
and the status the shell reported during the call through the shim's
``sasa_shim_report_status`` (a thread-local, reset before each call; :meth:`ShellLogic._fail`
and :meth:`ShellLogic._report_error`). The shell then logs, reports fmi2Error and returns
normally: pythonfmu's exception path is not taken, and the messages are delivered as for any
normal return. With the shim:

* an invalid parameter: fmi2ExitInitializationMode logs (status fmi2Error, category
  logStatusError) "invalid parameter <name> = <value>: allowed <range>" and returns
  **fmi2Error**; the instance is not initialised (a doStep returns fmi2Error); its variables
  stay readable; fmi2Reset and a new initialisation work, and so does fmi2FreeInstance
  (tests/test_fmus.py: 150 error/reset and error/free cycles in one process);
* a NaN or infinite input: doStep logs the input name and value and returns **fmi2Error**
  without advancing the state (outputs unchanged). As the FMI 2.0 state machine allows after
  fmi2Error: read variables, fmi2SetFMUstate a state got before, fmi2Reset or free. (The shell
  does not refuse a further step with finite inputs, but a conforming master does not rely on
  that);
* a doStep before a successful initialisation, or with a step size that is not finite and > 0:
  logged, **fmi2Error**, state unchanged;
* an exception in the physics during a step: logged, **fmi2Discard** (the step was not done:
  last successful time t), state unchanged;
* a failing fmi2GetFMUstate / fmi2SetFMUstate: logged, fmi2Error;
* setting a fixed parameter after initialisation: ignored, with an fmi2Warning message (the
  call returns fmi2OK).

Fallback, when the shell finds no shim in the call (an FMU built without a C compiler, a host
that loaded a copy of the binary from elsewhere, the FMI 3.0 shells of :mod:`sasa.fmi.shells3`):
:meth:`ShellLogic._fail` raises and the call returns **fmi2Fatal** (invalid parameter, state
errors); doStep's errors return **fmi2Discard**; the messages are the same. pythonfmu's exception
handler also releases its references to the slave class, instance and log queue without
forgetting them, so the next fmi2Reset / fmi2FreeInstance would free live objects and crash the
host (segfault after two or three errors, measured): before raising, :meth:`ShellLogic._fail`
takes one ownerless extra reference to each, which balances that release (60 error/reset/free
cycles measured clean; one abort, "corrupted double-linked list", was seen in about 20 such runs:
that was pythonfmu's exit-time fault, repaired by :func:`sasa.fmi.native.make_exit_safe`; under
valgrind these cycles show no memory error in the FMU, tests/test_host_safety.py).

pythonfmu forwards log messages only when the instance was created with ``loggingOn = true`` or
after ``fmi2SetDebugLogging(true)``; with logging off even the error messages are dropped (the
statuses are the same).
Its logger takes each message as a printf format, so '%' is escaped.

pythonfmu's loader also releases one reference to the slave script's module globals at every
fmi2Instantiate: the generated scripts keep a margin and every shell instance gives one back.

FMU state
---------
``fmi2GetFMUstate`` captures every variable value and every hidden state (plant state vector
and time, controller states and remembered inputs, stale flags) as a Python object;
``fmi2SerializeFMUstate`` writes it as JSON (floats round-trip bit-exactly through ``repr``).
Restoring a state on an instance whose parameters differ rebuilds the physics first.
"""
from __future__ import annotations

import ctypes
import json
import math
import sys
import traceback
from typing import Any, ClassVar

import numpy as np
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.fmi2slave import Fmi2Slave
from pythonfmu.variables import Boolean, Integer, Real

from ..errors import SasaError
from ..params import ParameterError, SasaParams
from . import native, reader
from .interface import INTERFACES, Interface
# Import the whole physics package now, eagerly: every FMU embeds its own copy of the package
# under the same name, pythonfmu FMUs share sys.modules, and a master may delete the directory an
# earlier FMU was extracted to (sasa.cosim.master does at teardown). A module first imported
# lazily afterwards (sasa.fem for the first fem plant, sasa.sensing for the first SasaMarkers)
# would then not be found (measured: "No module named sasa_fmu_<hash>.fem").
from .. import (control, fem, galerkin, plant, sampled, sensing, stepper_kernel,  # noqa: F401,E402
               trajectory)

# For the same reason, load the compiled plant kernel now (from this FMU's copy, which exists
# while the first FMU of this package is being instantiated): a later SasaPlant of another
# extraction finds it loaded. Measured: SasaController then SasaPlant in one process, the first
# extraction removed in between, failed with FileNotFoundError of .../stepper_kernel.c.
stepper_kernel.load()

_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
_CAUSALITY = {c.name: c for c in Fmi2Causality}
_VARIABILITY = {v.name: v for v in Fmi2Variability}
_INITIAL = {i.name: i for i in Fmi2Initial}
_INTERFACE_CACHE: dict[tuple, Interface] = {}

# SasaParams field names -> FMI variable names (for ParameterError messages)
_FIELD_TO_FMI = {"m_b_override": "m_b", "actuator": "actuator_reading", "K": "fem_modes",
                 "n_elements": "fem_elements"}


_MODULE_DICT_REFS: list = []
"""References to the FMU script modules' globals (see SasaShell.__init__)."""


class ShellError(SasaError, RuntimeError):
    """Raised (after logging) to make pythonfmu return an error status."""


def _fmi_name(field: str) -> str:
    """Translate a SasaParams field name (``patches[2]``, ``point_masses[1].mass``) to the FMI one."""
    if field.startswith("patches["):
        idx = field[len("patches["):field.index("]")]
        return f"patch_end[{idx}]" if field.endswith(".end") else f"patch_start[{idx}]"
    if field.startswith("point_masses["):
        idx = field[len("point_masses["):field.index("]")]
        return f"marker_mass[{idx}]" if field.endswith(".mass") else f"marker_position[{idx}]"
    return _FIELD_TO_FMI.get(field, field)


class ShellLogic:
    """Common machinery: variables from the interface, validation, state, logging.

    Backend-free: a concrete shell combines it with a pythonfmu base class (:class:`SasaShell`
    for FMI 2.0 here, :class:`sasa.fmi.shells3.SasaShell3` for FMI 3.0), which supplies
    ``_make_variable`` (one pythonfmu variable from a :class:`VarSpec`) and the log statuses.
    Subclasses set ``COMPONENT`` and implement ``_build`` (create the physics object from the
    parameter values, compute the initial outputs), ``_step(t, h)``, ``_hidden_get`` and
    ``_hidden_set``.
    """

    COMPONENT: ClassVar[str] = ""
    N: ClassVar[int] = 4
    n: ClassVar[int] = 2
    M: ClassVar[int] = 6
    FEEDTHROUGH: ClassVar[bool] = False

    def __init__(self, **kwargs):
        # pythonfmu 0.7.0's loader (findClass) releases one reference to the slave module's
        # globals dict that it never took, at every fmi2Instantiate: the second instance of an
        # FMU whose script defines no functions then fails ("module has no attribute ...").
        # Give that reference back here (also on fmi2Reset: a harmless extra reference).
        module = sys.modules.get(type(self).__module__)
        if module is not None:
            _MODULE_DICT_REFS.append(vars(module))
        super().__init__(**kwargs)
        # pythonfmu's library would read freed memory at process exit: repair that for this
        # FMU's binary, now that the library is loaded (sasa.fmi.native.make_exit_safe)
        native.make_exit_safe(getattr(self, "resources", None), type(self).__name__)
        iface = self.interface()
        self.iface = iface
        self.description = iface.description
        self.author = "sasa"
        self.license = "MIT"
        self._values: list = [v.start if v.start is not None else
                              (False if v.type == "Boolean" else 0 if v.type == "Integer" else 0.0)
                              for v in iface]
        self._input_vrs = iface.vrs("input")
        self._param_vrs = iface.vrs("parameter")
        self._settable_before = frozenset(self._input_vrs + self._param_vrs)
        self._settable_after = frozenset(self._input_vrs)
        self._ready = False          # physics built (after a successful exit_initialization_mode)
        self._dirty = False          # feedthrough outputs stale
        self._time = 0.0
        self._built_params: tuple | None = None
        self._register_interface()

    def _register_interface(self) -> None:
        """Register one pythonfmu variable per VarSpec (value reference = its position)."""
        values = self._values
        for vr, spec in enumerate(self.iface):
            var = self._make_variable(spec, getter=(lambda i=vr: values[i]),
                                      setter=(lambda x, i=vr: values.__setitem__(i, x)))
            self.register_variable(var, nested=False)

    # -- backend hooks (pythonfmu version) ---------------------------------------------------
    _LOG_ERROR: ClassVar[Any] = None
    _LOG_WARNING: ClassVar[Any] = None

    def _make_variable(self, spec, getter, setter):  # pragma: no cover - backend
        raise NotImplementedError

    # -- interface ---------------------------------------------------------------------------
    @classmethod
    def interface(cls) -> Interface:
        key = (cls.COMPONENT, cls.N, cls.n, cls.M)
        iface = _INTERFACE_CACHE.get(key)
        if iface is None:
            make = INTERFACES[cls.COMPONENT]
            iface = make() if cls.COMPONENT == "SasaReference" else make(cls.N, cls.n, cls.M)
            _INTERFACE_CACHE[key] = iface
        return iface

    def value(self, name: str):
        return self._values[self.iface.by_name[name]]

    def named_values(self) -> dict[str, Any]:
        """Every variable's current value by name (for :mod:`sasa.fmi.reader`)."""
        return {spec.name: self._values[vr] for vr, spec in enumerate(self.iface)}

    def group(self, name: str) -> np.ndarray:
        sl = self.iface.group_slice(name)
        return np.array(self._values[sl], dtype=float)

    # -- logging -----------------------------------------------------------------------------
    def _error(self, msg: str) -> None:
        # the FMI logger takes the message as a printf format: escape '%'
        text = f"{self.COMPONENT} '{self.instance_name}': {msg}".replace("%", "%%")
        self.log(text, self._LOG_ERROR)

    def _report_error(self) -> bool:
        """Make the FMI call in progress return fmi2Error, if the backend can (see module doc).

        True: the status is recorded (the FMI 2.0 status shim is in the call), the caller returns
        normally. False: no such channel (FMU without the shim, FMI 3.0), fall back to
        pythonfmu's statuses (raise -> fatal, do_step False -> discard).
        """
        return False

    def _fail(self, msg: str) -> None:
        """Log msg at fmi2Error and make the call fail (see module doc, "Errors").

        With the status shim the call then returns fmi2Error and _fail returns normally: the
        caller must return at once, leaving its state as it was. Without it, _fail raises
        :class:`ShellError` and pythonfmu 0.7.0 returns fmi2Fatal. Its exception handler
        (``handle_py_exception`` -> ``cleanPyObject``) releases its references to the slave
        class, the slave instance and its log queue without forgetting them; fmi2Reset or
        fmi2FreeInstance releases them a second time, which frees live objects and crashes the
        host. Before raising, take one extra (never released) reference to each, so that the
        spurious release is balanced.
        """
        self._error(msg)
        if self._report_error():
            return
        _ghost_ref(self)
        _ghost_ref(type(self))
        _ghost_ref(self.log_queue)
        raise ShellError(msg)

    # -- lifecycle ---------------------------------------------------------------------------
    def setup_experiment(self, start_time: float, stop_time=None, tolerance=None):
        self._time = float(start_time)

    def exit_initialization_mode(self):
        try:
            self._check_ranges()
            self._build()
        except ParameterError as e:
            name = _fmi_name(e.field)
            return self._fail(f"invalid parameter {name} = {e.value!r}: allowed {e.allowed}")
        except ShellError:
            raise
        except Exception as e:  # noqa: BLE001 -- report anything the physics raises
            return self._fail(f"initialisation failed: {type(e).__name__}: {e}")
        self._ready = True
        self._built_params = self._param_tuple()

    def _check_ranges(self) -> None:
        """Per-variable ranges of the interface (cross-field checks live in _build)."""
        for vr in self._param_vrs:
            spec = self.iface.variables[vr]
            v = self._values[vr]
            if spec.type == "Real" and not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ParameterError(spec.name, v, spec.range.text(spec.unit) if spec.range
                                     else "a finite number")
            if spec.range is not None and not spec.range.contains(v):
                raise ParameterError(spec.name, v, spec.range.text(spec.unit))

    def _param_tuple(self) -> tuple:
        v = self._values
        return tuple(v[i] for i in self._param_vrs)

    def do_step(self, current_time: float, step_size: float) -> bool:
        # an error of the caller (no valid initialisation, bad step, non-finite input): fmi2Error
        # with the status shim, else fmi2Discard; the state is left unchanged
        if not self._ready:
            self._error("doStep before a successful initialisation: call fmi2Reset and "
                        "initialise with valid parameters")
            self._report_error()
            return False
        if not (step_size > 0 and math.isfinite(step_size)):
            self._error(f"communication step size {step_size!r}: allowed a finite value > 0 s")
            self._report_error()
            return False
        values = self._values
        for vr in self._input_vrs:
            x = values[vr]
            if not math.isfinite(x):
                self._error(f"non-finite input {self.iface.variables[vr].name} = {x!r} at "
                            f"t = {current_time!r} s: step rejected, state unchanged")
                self._report_error()
                return False
        try:
            self._step(current_time, step_size)
        except Exception as e:  # noqa: BLE001
            self._error(f"doStep(t = {current_time!r}, h = {step_size!r}) failed: "
                        f"{type(e).__name__}: {e}; state unchanged\n{traceback.format_exc(limit=3)}")
            return False
        self._time = current_time + step_size
        return True

    # -- fast getters/setters (value reference = index) --------------------------------------
    def _refresh(self) -> None:
        """Recompute stale feedthrough outputs (controller)."""

    def _safe_refresh(self) -> None:
        try:
            self._refresh()
        except Exception as e:  # noqa: BLE001 -- never raise from a getter (see _fail)
            self._dirty = False
            self._error(f"evaluating the outputs failed: {type(e).__name__}: {e}")

    def get_real(self, vrs):
        if self._dirty:
            self._safe_refresh()
        v = self._values
        return [v[i] for i in vrs]

    def get_integer(self, vrs):
        v = self._values
        return [int(v[i]) for i in vrs]

    def get_boolean(self, vrs):
        if self._dirty:
            self._safe_refresh()
        v = self._values
        return [bool(v[i]) for i in vrs]

    def _set(self, vrs, values, kind):
        allowed = self._settable_after if self._ready else self._settable_before
        store = self._values
        for i, x in zip(vrs, values):
            if i in allowed:
                store[i] = kind(x)
            else:
                spec = self.iface.variables[i]
                self.log(f"{self.COMPONENT} '{self.instance_name}': {spec.name} ({spec.causality}) "
                         "cannot be set now; value ignored".replace("%", "%%"), self._LOG_WARNING)
        if self.FEEDTHROUGH:
            self._dirty = True

    def set_real(self, vrs, values):
        self._set(vrs, values, float)

    def set_integer(self, vrs, values):
        self._set(vrs, values, int)

    def set_boolean(self, vrs, values):
        self._set(vrs, values, bool)

    # -- FMU state -----------------------------------------------------------------------------
    def _get_fmu_state(self) -> dict[str, Any]:
        try:
            return {"component": self.COMPONENT, "values": list(self._values), "ready": self._ready,
                    "dirty": self._dirty, "time": self._time, "params": self._built_params,
                    "hidden": self._hidden_get() if self._ready else None}
        except Exception as e:  # noqa: BLE001
            self._fail(f"fmi2GetFMUstate failed: {type(e).__name__}: {e}")
            return {"error": f"fmi2GetFMUstate failed: {type(e).__name__}: {e}"}

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        try:
            if not isinstance(state, dict) or "error" in state:
                raise ValueError(state.get("error") if isinstance(state, dict) else "not a state")
            if state.get("component") != self.COMPONENT or len(state["values"]) != len(self._values):
                raise ValueError(f"the state belongs to {state.get('component')!r} with "
                                 f"{len(state['values'])} variables")
            self._restore(state)
        except ShellError:
            raise
        except Exception as e:  # noqa: BLE001
            self._fail(f"fmi2SetFMUstate failed: {type(e).__name__}: {e}")

    def _restore(self, state: dict[str, Any]) -> None:
        self._values[:] = list(state["values"])
        ready = bool(state["ready"])
        # the physics needs rebuilding only if the state's parameters differ from those it was
        # built with; a state this instance saved carries that very tuple (checked by identity)
        params = state.get("params")
        if params is None:              # a state without them: the restored parameter values
            params = self._param_tuple()
        if ready and (not self._ready or (params is not self._built_params
                                          and tuple(params) != self._built_params)):
            self._build()
            self._built_params = self._param_tuple()
        self._ready = ready
        self._time = float(state["time"])
        if ready:
            self._hidden_set(state["hidden"])
        self._dirty = bool(state["dirty"])

    @staticmethod
    def _fmu_state_to_bytes(state: dict[str, Any]) -> bytes:
        return json.dumps(state, default=_encode_array, allow_nan=True).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(data: bytes) -> dict[str, Any]:
        # never raise here (no instance to report with): a bad state fails in _set_fmu_state
        try:
            return json.loads(data.decode("utf-8"), object_hook=_decode_array)
        except Exception as e:  # noqa: BLE001
            return {"error": f"cannot deserialise the FMU state: {type(e).__name__}: {e}"}

    # -- to implement ----------------------------------------------------------------------
    def _build(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _step(self, t: float, h: float) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _hidden_get(self) -> dict:
        return {}

    def _hidden_set(self, hidden: dict) -> None:
        pass

class SasaShell(ShellLogic, Fmi2Slave):
    """FMI 2.0 (pythonfmu) backend of :class:`ShellLogic`."""

    _LOG_ERROR = Fmi2Status.error
    _LOG_WARNING = Fmi2Status.warning

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        # the status shim the host loaded for this FMU (None: built without it, or not loaded
        # from this FMU's directory): see sasa.fmi.native
        self._status_reporter = native.status_reporter(self.resources, type(self).__name__)

    def _report_error(self) -> bool:
        report = self._status_reporter
        return report is not None and report(native.ERROR)

    def _make_variable(self, spec, getter, setter):
        return _TYPES[spec.type](
            spec.name,
            causality=_CAUSALITY[spec.causality],
            variability=_VARIABILITY[spec.variability],
            initial=_INITIAL[spec.initial] if spec.initial else None,
            description=spec.description,
            getter=getter,
            setter=setter,
        )


def _ghost_ref(obj) -> None:
    """Increment obj's reference count without an owner (see SasaShell._fail)."""
    ctypes.pythonapi.Py_IncRef(ctypes.py_object(obj))


def _encode_array(obj):
    if isinstance(obj, np.ndarray):
        return {"__ndarray__": obj.tolist(), "dtype": str(obj.dtype), "shape": list(obj.shape)}
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    raise TypeError(f"cannot serialise {type(obj).__name__} in an FMU state")


def _decode_array(d):
    if "__ndarray__" in d:
        return np.array(d["__ndarray__"], dtype=d["dtype"]).reshape(d["shape"])
    return d


# ============================================================================================
class ReferenceLogic(ShellLogic):
    """SasaReference: theta_d, theta_d_dot, theta_d_ddot of a :class:`sasa.trajectory.Trajectory`."""

    COMPONENT = "SasaReference"

    def _build(self) -> None:
        self.trajectory = reader.trajectory(self.named_values())
        self._evaluate(self._time)

    def _evaluate(self, t: float) -> None:
        th, thd, thdd = self.trajectory(t)
        v, names = self._values, self.iface.by_name
        v[names["theta_d"]], v[names["theta_d_dot"]], v[names["theta_d_ddot"]] = th, thd, thdd

    def _step(self, t: float, h: float) -> None:
        self._evaluate(t + h)


# ============================================================================================
def model_params_from(shell: ShellLogic) -> tuple[SasaParams, np.ndarray]:
    """SasaParams from the model-parameter variables of a shell, and the marker positions [m]
    (:func:`sasa.fmi.reader.model_params`)."""
    return reader.model_params(shell.named_values())


class PlantLogic(ShellLogic):
    """SasaPlant: :class:`sasa.plant.Plant` stepped with V held (or ramped) over each communication step."""

    COMPONENT = "SasaPlant"

    def _build(self) -> None:
        from ..plant import Plant
        values = self.named_values()
        params, pos = reader.model_params(values)
        o = reader.plant_options(values)
        self.plant = Plant(params, N=self.N, discretisation=o["discretisation"],
                           fem_modes=o["fem_modes"], fem_elements=o["fem_elements"],
                           marker_positions=pos, clamped=o["clamped"])
        self.plant.reset(o["theta_0"], o["theta_dot_0"], o["eta_0"], o["eta_dot_0"])
        iface = self.iface
        self._V_slice = iface.group_slice("V")
        self._rate_slice = iface.group_slice("V_rate")
        # the outputs, in Plant.output_vector's order, as value references
        vrs: list[int] = []
        for k in (*self.plant.OUTPUT_ORDER, "angular_momentum"):
            vr = iface.by_name.get(k)
            sl = iface.group_slice(k) if vr is None else slice(vr, vr + 1)
            vrs.extend(range(sl.start, sl.stop))
        contiguous = vrs == list(range(vrs[0], vrs[0] + len(vrs)))
        self._out_block = slice(vrs[0], vrs[0] + len(vrs)) if contiguous else None
        self._out_vrs = vrs
        self._publish()

    def _publish(self) -> None:
        out = self.plant.output_vector().tolist()
        if self._out_block is not None:
            self._values[self._out_block] = out
        else:
            v = self._values
            for vr, x in zip(self._out_vrs, out):
                v[vr] = x

    def _step(self, t: float, h: float) -> None:
        v = self._values
        rate = v[self._rate_slice]
        self.plant.do_step(v[self._V_slice], h, rate if any(rate) else None)
        self._publish()

    def _hidden_get(self) -> dict:
        return {"plant": self.plant.get_state()}

    def _hidden_set(self, hidden: dict) -> None:
        self.plant.set_state(np.asarray(hidden["plant"], dtype=float))


class ControllerLogic(ShellLogic):
    """SasaController: :class:`sasa.control.SasaController`, direct feedthrough, lazy evaluation."""

    COMPONENT = "SasaController"
    FEEDTHROUGH = True

    def _build(self) -> None:
        from ..control import SasaController
        from ..galerkin import galerkin_model
        values = self.named_values()
        params, _ = reader.model_params(values)
        gains = reader.control_gains(values)
        drive = reader.drive_mask(values)
        model = galerkin_model(params, self.N)
        self.controller = SasaController(model, gains, drive, params.V_max)
        self.sampled = None
        if self.value("sample_period") > 0:
            from ..sampled import SampledController
            self.sampled = SampledController(self.controller, self.value("sample_period"),
                                             int(self.value("sample_delay")))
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
                raise ValueError(f"communication step {h!r} s differs from sample_period = {T!r} s "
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


# ============================================================================================
class MarkersLogic(ShellLogic):
    """SasaMarkers: :class:`sasa.sensing.MarkerEstimator`, sampled at start + n T_s.

    Timing: ``doStep(t, h)`` takes one sample, from the inputs as set at the call, at every
    sample instant in (t, t + h] (with the plant stepped before the markers in a Gauss-Seidel
    master, those inputs are the plant's outputs at t + h: the sample at t + h is exact for a
    communication step of T_s). Outputs are the published estimate, held between samples; they do
    not depend directly on the inputs while stepping. The start sample (instant 0) is taken at
    fmi2ExitInitializationMode and retaken from the current inputs whenever an output is read
    before the first doStep (initial outputs depend on the inputs), so a master's initial
    propagation gives the start sample of the plant's initial outputs.
    """

    COMPONENT = "SasaMarkers"
    FEEDTHROUGH = True   # only to mark outputs stale before the first doStep (see _refresh)

    def _build(self) -> None:
        from ..sensing import MarkerEstimator
        self.estimator = MarkerEstimator(
            self.group("marker_position"), self.N, self.value("l"),
            sample_period=self.value("sample_period"), noise_std=self.value("noise_std"),
            theta_noise_std=self.value("theta_noise_std"), seed=int(self.value("seed")),
            latency=int(self.value("latency")), cutoff=self.value("cutoff"))
        iface = self.iface
        self._th_in = iface.by_name["theta_true"]
        self._xi_sl = iface.group_slice("marker_deflection")
        self._out = {k: iface.by_name[k] for k in ("theta", "theta_dot")}
        self._out_sl = {k: iface.group_slice(k) for k in ("eta", "eta_dot")}
        self._t0 = self._time
        self._stepped = False
        self._start_sample()

    def _start_sample(self) -> None:
        self.estimator.reset()
        self._sample()
        self._dirty = False

    def _sample(self) -> None:
        v = self._values
        est = self.estimator.sample(v[self._th_in], np.array(v[self._xi_sl], dtype=float))
        v[self._out["theta"]], v[self._out["theta_dot"]] = est.theta, est.theta_dot
        v[self._out_sl["eta"]] = est.eta.tolist()
        v[self._out_sl["eta_dot"]] = est.eta_dot.tolist()

    def _refresh(self) -> None:
        self._dirty = False
        if self._ready and not self._stepped:
            v = self._values
            if all(math.isfinite(v[i]) for i in self._input_vrs):
                self._start_sample()

    def _step(self, t: float, h: float) -> None:
        self._dirty = False
        self._stepped = True
        Ts = self.estimator.sample_period
        end = t + h
        while self._t0 + self.estimator.n_samples * Ts <= end + 1e-9 * Ts:
            self._sample()

    def _hidden_get(self) -> dict:
        return {"estimator": self.estimator.get_state(), "t0": self._t0, "stepped": self._stepped}

    def _hidden_set(self, hidden: dict) -> None:
        self.estimator.set_state(hidden["estimator"])
        self._t0 = float(hidden["t0"])
        self._stepped = bool(hidden["stepped"])


class VoltageLogic(ShellLogic):
    """SasaVoltage: open-loop patch voltages; outputs are the profile at the current time."""

    COMPONENT = "SasaVoltage"

    def _build(self) -> None:
        self._amp = self.group("amplitude")
        self._profile = int(self.value("profile"))
        self._f, self._t0 = self.value("frequency"), self.value("start_time")
        self._sl = self.iface.group_slice("V")
        self._evaluate(self._time)

    def _evaluate(self, t: float) -> None:
        if t < self._t0:
            V = np.zeros_like(self._amp)
        elif self._profile == 0:
            V = self._amp
        else:
            V = self._amp * math.sin(2.0 * math.pi * self._f * (t - self._t0))
        self._values[self._sl] = [float(x) for x in V]

    def _step(self, t: float, h: float) -> None:
        self._evaluate(t + h)


# ============================================================================================
# FMI 2.0 shells: the logic above on the pythonfmu Fmi2Slave backend
class ReferenceShell(ReferenceLogic, SasaShell):
    """FMI 2.0 SasaReference (see :class:`ReferenceLogic`)."""


class PlantShell(PlantLogic, SasaShell):
    """FMI 2.0 SasaPlant (see :class:`PlantLogic`)."""


class ControllerShell(ControllerLogic, SasaShell):
    """FMI 2.0 SasaController (see :class:`ControllerLogic`)."""


class MarkersShell(MarkersLogic, SasaShell):
    """FMI 2.0 SasaMarkers (see :class:`MarkersLogic`)."""


class VoltageShell(VoltageLogic, SasaShell):
    """FMI 2.0 SasaVoltage (see :class:`VoltageLogic`)."""
