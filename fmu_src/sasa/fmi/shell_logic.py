"""The backend-free shell machinery shared by the FMI 2.0 and FMI 3.0 shells.

:class:`ShellLogic` moves values between FMI variables (from the interface description,
:mod:`sasa.fmi.interface`) and a physics object, validates parameters, rejects bad inputs and
captures the FMU state; the per-component logic lives in ``sasa.fmi.<component>_shell`` modules
(:mod:`~sasa.fmi.plant_shell`, :mod:`~sasa.fmi.controller_shell`,
:mod:`~sasa.fmi.reference_shell`, :mod:`~sasa.fmi.markers_shell`, :mod:`~sasa.fmi.voltage_shell`);
the backends are :mod:`sasa.fmi.shells` (pythonfmu, FMI 2.0) and :mod:`sasa.fmi.shells3`
(pythonfmu3, FMI 3.0). Semantics and errors: the module docstring of :mod:`sasa.fmi.shells`.
"""
from __future__ import annotations

import ctypes
import json
import math
import sys
import traceback
from typing import Any, ClassVar

import numpy as np

from ..errors import InvalidType, InvalidValue, SasaError
from ..params import ParameterError
from . import native
from . import registry
from . import start_values
from .interface import Interface
# Import the whole physics package now, eagerly: every FMU embeds its own copy of the package
# under the same name, pythonfmu FMUs share sys.modules, and a master may delete the directory an
# earlier FMU was extracted to (sasa.cosim.master does at teardown). A module first imported
# lazily afterwards (sasa.fem for the first fem plant, sasa.sensing for the first SasaMarkers)
# would then not be found (measured: "No module named sasa_fmu_<hash>.fem").
from .. import (baseline, control, fem, galerkin, plant, robust, sampled, sensing,  # noqa: F401,E402
               stepper_kernel, trajectory)

# For the same reason, load the compiled plant kernel now (from this FMU's copy, which exists
# while the first FMU of this package is being instantiated): a later SasaPlant of another
# extraction finds it loaded. Measured: SasaController then SasaPlant in one process, the first
# extraction removed in between, failed with FileNotFoundError of .../stepper_kernel.c.
stepper_kernel.load()

_INTERFACE_CACHE: dict[tuple, Interface] = {}

# SasaParams field names -> FMI variable names (for ParameterError messages)
_FIELD_TO_FMI = {"m_b_override": "m_b", "actuator": "actuator_reading", "K": "fem_modes",
                 "n_elements": "fem_elements"}


_MODULE_DICT_REFS: list = []
"""References to the FMU script modules' globals (see ShellLogic.__init__)."""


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
    NAN_INPUTS: ClassVar[tuple[str, ...]] = ()
    """Input groups for which NaN means "unconnected" (not checked for finite values)."""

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
        # FMU's binary (sasa.fmi.native.make_exit_safe). The slave script did so when it was
        # imported (prepare_slave); a later extraction of the same FMU loads another copy of
        # the library but finds the script imported already, so repair each instance's copy.
        native.make_exit_safe(getattr(self, "resources", None), type(self).__name__)
        iface = self.interface()
        self.iface = iface
        self.description = iface.description
        self.author = "sasa"
        self.license = "MIT"
        self._values: list = [v.start if v.start is not None else
                              (False if v.type == "Boolean" else 0 if v.type == "Integer" else 0.0)
                              for v in iface]
        # the start values the FMU's modelDescription.xml declares (a copy may declare others:
        # sasa.fmi.start_values)
        for vr, x in start_values.read_declared_starts(getattr(self, "resources", None),
                                                       iface).items():
            self._values[vr] = x
        self._input_vrs = iface.vrs("input")
        self._checked_input_vrs = [vr for vr in self._input_vrs
                                   if iface.variables[vr].group not in self.NAN_INPUTS]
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
            iface = registry.interface(cls.COMPONENT, cls.N, cls.n, cls.M)
            _INTERFACE_CACHE[key] = iface
        return iface

    def read(self):
        """The physics object of the current parameter values: the component's reader
        (:attr:`sasa.fmi.registry.Component.reader`) at the build size N."""
        return registry.component(self.COMPONENT).reader(self.named_values(), self.N)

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
        for vr in self._checked_input_vrs:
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
                raise InvalidValue(state.get("error") if isinstance(state, dict) else
                                   f"state: a {type(state).__name__} (allowed: an FMU state of "
                                   f"{self.COMPONENT})")
            if state.get("component") != self.COMPONENT or len(state["values"]) != len(self._values):
                raise InvalidValue(f"the state belongs to {state.get('component')!r} with "
                                   f"{len(state['values'])} variables (allowed: a state of "
                                   f"{self.COMPONENT!r} with {len(self._values)})")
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

def _ghost_ref(obj) -> None:
    """Increment obj's reference count without an owner (see ShellLogic._fail)."""
    ctypes.pythonapi.Py_IncRef(ctypes.py_object(obj))


def _encode_array(obj):
    if isinstance(obj, np.ndarray):
        return {"__ndarray__": obj.tolist(), "dtype": str(obj.dtype), "shape": list(obj.shape)}
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    raise InvalidType(f"cannot serialise {type(obj).__name__} in an FMU state (allowed: JSON "
                      "values, numpy arrays and scalars)")


def _decode_array(d):
    if "__ndarray__" in d:
        return np.array(d["__ndarray__"], dtype=d["dtype"]).reshape(d["shape"])
    return d
