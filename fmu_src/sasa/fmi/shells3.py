"""FMI 3.0 co-simulation shells (pythonfmu3 0.3.4) over the physics objects.

The same shell logic as the FMI 2.0 shells (:mod:`sasa.fmi.shells`: :class:`ShellLogic` and the
per-component ``*Logic`` mixins) on pythonfmu3's ``Fmi3Slave``; only the backend differs:

* variables are registered from the same interface description (:mod:`sasa.fmi.interface`):
  Real -> Float64, Integer -> Int32, Boolean -> Boolean, one **scalar** per VarSpec with the
  same name (``eta[1]``...) and the same value reference (its position in the list), so a
  scenario or master addresses FMI 2.0 and FMI 3.0 FMUs alike;
* FMI 3.0 requires an independent variable: ``time`` is registered last (value reference
  ``len(interface)``), so the interface's value references stay unchanged;
* getters/setters are pythonfmu3's ``get_float64``/``set_float64``/``get_int32``/... mapped to
  the shared ones; ``setup_experiment(start_time)`` is called by pythonfmu3's
  fmi3EnterInitializationMode; ``do_step`` returning False becomes fmi3Discard;
* FMU state (fmi3GetFMUState / fmi3SerializeFMUState) is the shared state capture.

Timing semantics, validation and errors are those of the FMI 2.0 shells (module doc of
:mod:`sasa.fmi.shells`), with fmi3 in place of fmi2 in the status names.
"""
from __future__ import annotations

from pythonfmu3.enums import Fmi3Causality, Fmi3Initial, Fmi3Status, Fmi3Variability
from pythonfmu3.fmi3slave import Fmi3Slave
from pythonfmu3.variables import Boolean, Float64, Int32

from .shells import (ControllerLogic, MarkersLogic, PlantLogic, ReferenceLogic, ShellLogic,
                     VoltageLogic)

_TYPES3 = {"Real": Float64, "Integer": Int32, "Boolean": Boolean}
_CAUSALITY3 = {c.name: c for c in Fmi3Causality}
_VARIABILITY3 = {v.name: v for v in Fmi3Variability}
_INITIAL3 = {i.name: i for i in Fmi3Initial}


class SasaShell3(ShellLogic, Fmi3Slave):
    """FMI 3.0 (pythonfmu3) backend of :class:`sasa.fmi.shells.ShellLogic`."""

    _LOG_ERROR = Fmi3Status.error
    _LOG_WARNING = Fmi3Status.warning

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._n_iface = len(self.iface)
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous,
                                       description="simulation time [s]",
                                       getter=lambda: self._time), nested=False)

    def _make_variable(self, spec, getter, setter):
        kwargs = dict(causality=_CAUSALITY3[spec.causality],
                      variability=_VARIABILITY3[spec.variability],
                      initial=_INITIAL3[spec.initial] if spec.initial else None,
                      description=spec.description, getter=getter, setter=setter)
        if spec.type == "Real":
            kwargs["unit"] = spec.unit
        return _TYPES3[spec.type](spec.name, **kwargs)

    # pythonfmu3 getters/setters -> the shared ones (value reference = interface position)
    def get_float64(self, vrs):
        n = self._n_iface
        if any(i >= n for i in vrs):
            return [self._time if i >= n else self.get_real([i])[0] for i in vrs]
        return self.get_real(vrs)

    def get_int32(self, vrs):
        return self.get_integer(vrs)

    def set_float64(self, vrs, values):
        n = self._n_iface
        if any(i >= n for i in vrs):   # time (independent) cannot be set
            self.log(f"{self.COMPONENT} '{self.instance_name}': time cannot be set; value ignored",
                     self._LOG_WARNING)
            kept = [(i, x) for i, x in zip(vrs, values) if i < n]
            vrs, values = [i for i, _ in kept], [x for _, x in kept]
        self.set_real(vrs, values)

    def set_int32(self, vrs, values):
        self.set_integer(vrs, values)

    # get_boolean / set_boolean: the shared ones carry the FMI 3 names already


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
