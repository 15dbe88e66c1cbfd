"""FMI 2.0 co-simulation shells (pythonfmu 0.7.0) over the physics objects.

A shell only moves values between FMI variables and a physics object (:class:`sasa.plant.Plant`,
:class:`sasa.control.SasaController`, :class:`sasa.trajectory.Trajectory`), validates the
parameters and rejects bad inputs. Its variables come from one interface description
(:mod:`sasa.fmi.interface`); the value reference of a variable is its position in that list.

The FMU scripts that :mod:`sasa.fmi.build` generates subclass these shells and fix the sizes
(class attributes ``N``, ``n``, ``M``).

The logic is backend-free (:class:`~sasa.fmi.shell_logic.ShellLogic` in :mod:`sasa.fmi.shell_logic`
and one ``*Logic`` mixin per component in ``sasa.fmi.<component>_shell``); :class:`SasaShell`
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

from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.fmi2slave import Fmi2Slave
from pythonfmu.variables import Boolean, Integer, Real

from . import native
from .controller_shell import ControllerLogic
from .integral_shell import IntegralControllerLogic
from .markers_shell import MarkersLogic
from .plant_shell import PlantLogic, model_params_from  # noqa: F401 - part of this module's API
from .reference_shell import ReferenceLogic
from .robust_shell import RobustControllerLogic
from .shell_logic import ShellError, ShellLogic  # noqa: F401 - part of this module's API
from .voltage_shell import VoltageLogic

_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
_CAUSALITY = {c.name: c for c in Fmi2Causality}
_VARIABILITY = {v.name: v for v in Fmi2Variability}
_INITIAL = {i.name: i for i in Fmi2Initial}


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


class RobustControllerShell(RobustControllerLogic, SasaShell):
    """FMI 2.0 SasaRobustController (see :class:`RobustControllerLogic`)."""


class IntegralControllerShell(IntegralControllerLogic, SasaShell):
    """FMI 2.0 SasaIntegralController (see :class:`IntegralControllerLogic`)."""
