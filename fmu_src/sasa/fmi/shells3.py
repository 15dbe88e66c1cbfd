"""FMI 3.0 co-simulation shells (pythonfmu3 0.3.4) over the physics objects.

The same shell logic as the FMI 2.0 shells (:mod:`sasa.fmi.shells`: :class:`ShellLogic` and the
per-component ``*Logic`` mixins) on pythonfmu3's ``Fmi3Slave``; only the backend differs:

* variables are registered from the same interface description (:mod:`sasa.fmi.interface`,
  :func:`~sasa.fmi.interface.fmi3_variables`): Real -> Float64, Integer -> Int32 (an integer
  code with item names -> Enumeration, read and written as Int64), Boolean -> Boolean; each indexed group (``eta[1]``..``eta[N]``) is **one array** ``eta`` with
  ``<Dimension start="N"/>``, every other VarSpec a scalar of the same name; the FMI 3.0 value
  reference is the position in that list (a master addresses elements by name ``eta[1]``
  through :mod:`sasa.cosim.fmi3`, which maps them onto (array, index));
* FMI 3.0 requires an independent variable: ``time`` is registered last;
* getters/setters are pythonfmu3's ``get_float64``/``set_float64``/``get_int32``/
  ``get_boolean``/... over the flattened elements (row-major, as FMI 3.0 transfers arrays),
  mapped to the shared ones on interface positions; ``setup_experiment(start_time)`` is called by pythonfmu3's
  fmi3EnterInitializationMode; ``do_step`` returning False becomes fmi3Discard;
* FMU state (fmi3GetFMUState / fmi3SerializeFMUState) is the shared state capture.

Timing semantics, validation and errors are those of the FMI 2.0 shells (module doc of
:mod:`sasa.fmi.shells`), with fmi3 in place of fmi2 in the status names; the FMI 3.0 FMUs have no
status shim, so errors take the fallback there (fmi3Fatal for an invalid parameter, fmi3Discard
for a non-finite input).
"""
from __future__ import annotations

from pythonfmu3.enums import Fmi3Causality, Fmi3Initial, Fmi3Status, Fmi3Variability
from pythonfmu3.fmi3slave import Fmi3Slave
from pythonfmu3.variables import Boolean, Dimension, Enumeration, Float64, Int32

from ..errors import InternalError
from .interface import fmi3_variables
from .controller_shell import ControllerLogic
from .integral_shell import IntegralControllerLogic
from .markers_shell import MarkersLogic
from .plant_shell import PlantLogic
from .reference_shell import ReferenceLogic
from .robust_shell import RobustControllerLogic
from .shell_logic import ShellLogic
from .voltage_shell import VoltageLogic

_TYPES3 = {"Real": Float64, "Integer": Int32, "Boolean": Boolean}
_CAUSALITY3 = {c.name: c for c in Fmi3Causality}
_VARIABILITY3 = {v.name: v for v in Fmi3Variability}
_INITIAL3 = {i.name: i for i in Fmi3Initial}


class SasaShell3(ShellLogic, Fmi3Slave):
    """FMI 3.0 (pythonfmu3) backend of :class:`sasa.fmi.shell_logic.ShellLogic`."""

    _LOG_ERROR = Fmi3Status.error
    _LOG_WARNING = Fmi3Status.warning

    def _register_interface(self) -> None:
        self._vars3 = fmi3_variables(self.iface)
        self._pos3 = [list(v.positions) for v in self._vars3]
        for v in self._vars3:
            self.register_variable(self._make_variable3(v), nested=False)
        self._time_vr = len(self._vars3)
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous,
                                       description="simulation time [s]",
                                       getter=lambda: self._time), nested=False)

    def _make_variable3(self, v):
        spec = v.spec
        kwargs = dict(causality=_CAUSALITY3[spec.causality],
                      variability=_VARIABILITY3[spec.variability],
                      initial=_INITIAL3[spec.initial] if spec.initial else None,
                      description=v.description, getter=_no_access, setter=_no_access)
        if v.is_array:
            kwargs["dimensions"] = [Dimension(start=str(len(v.positions)))]
        if spec.type == "Real":
            kwargs["unit"] = spec.unit
        if spec.items is not None:
            return Enumeration(v.name, declared_type=spec.declared_type, **kwargs)
        return _TYPES3[spec.type](v.name, **kwargs)

    def _positions(self, vrs):
        """FMI 3.0 value references -> interface positions of their elements (row-major)."""
        pos = self._pos3
        if len(vrs) == 1:
            return pos[vrs[0]]
        out = []
        for i in vrs:
            out.extend(pos[i])
        return out

    # pythonfmu3 getters/setters -> the shared ones (on interface positions)
    def get_float64(self, vrs):
        t = self._time_vr
        if t in vrs:
            out = []
            for i in vrs:
                out.extend([self._time] if i == t else self.get_real(self._pos3[i]))
            return out
        return self.get_real(self._positions(vrs))

    def get_int32(self, vrs):
        return self.get_integer(self._positions(vrs))

    def get_int64(self, vrs):   # the Enumeration variables
        return self.get_integer(self._positions(vrs))

    def get_boolean(self, vrs):
        return ShellLogic.get_boolean(self, self._positions(vrs))

    def set_float64(self, vrs, values):
        t = self._time_vr
        if t in vrs:   # time (independent) cannot be set
            self.log(f"{self.COMPONENT} '{self.instance_name}': time cannot be set; value ignored",
                     self._LOG_WARNING)
            k = vrs.index(t)
            off = sum(len(self._pos3[i]) for i in vrs[:k])
            vrs = list(vrs[:k]) + list(vrs[k + 1:])
            values = list(values[:off]) + list(values[off + 1:])
        self.set_real(self._positions(vrs), values)

    def set_int32(self, vrs, values):
        self.set_integer(self._positions(vrs), values)

    def set_int64(self, vrs, values):   # the Enumeration variables
        self.set_integer(self._positions(vrs), [int(x) for x in values])

    def set_boolean(self, vrs, values):
        ShellLogic.set_boolean(self, self._positions(vrs), values)


def _no_access(*_):  # pragma: no cover - get/set go through get_float64/set_float64/...
    raise InternalError("sasa FMI 3 variables are accessed through get_float64/set_float64")


class ReferenceShell3(ReferenceLogic, SasaShell3):
    """FMI 3.0 SasaReference."""


class PlantShell3(PlantLogic, SasaShell3):
    """FMI 3.0 SasaPlant."""


class ControllerShell3(ControllerLogic, SasaShell3):
    """FMI 3.0 SasaController."""


class MarkersShell3(MarkersLogic, SasaShell3):
    """FMI 3.0 SasaMarkers."""


class VoltageShell3(VoltageLogic, SasaShell3):
    """FMI 3.0 SasaVoltage."""


class RobustControllerShell3(RobustControllerLogic, SasaShell3):
    """FMI 3.0 SasaRobustController."""


class IntegralControllerShell3(IntegralControllerLogic, SasaShell3):
    """FMI 3.0 SasaIntegralController (see :class:`IntegralControllerLogic`)."""
