"""The registry of the SASA FMUs: one entry per component, the only place that lists them.

An entry (:class:`Component`) holds every fact about a component that is not its model code:
its name (FMI modelName and modelIdentifier), its description, its variable list
(:mod:`sasa.fmi.interface`) and whether that list takes the build sizes N, n, M, its reader
(the function of :mod:`sasa.fmi.reader` from its parameter values to its physics object), its
pythonfmu shells (FMI 2.0 and 3.0 class names) and the C sources of its native FMU. The reader,
the shells (:mod:`sasa.fmi.shell_logic`), the builders (:mod:`sasa.fmi.build`,
:mod:`sasa.fmi.cbuild`), the build-on-demand hook (:mod:`sasa.fmi.autobuild`), the reference
page ``docs/fmus.md`` (:mod:`sasa.fmi.docs`) and the study read the components here. A new FMU
is one entry here plus its model code: a variable-list function, a shell logic class with its
two backend classes, a reader function and, for a native FMU, its C model files.

**Value references are append-only.** A variable's FMI 2.0 value reference is its position in
the component's variable list (FMI 3.0: the position of its array or scalar in
:func:`~sasa.fmi.interface.fmi3_variables`), and hosts, scenarios and result files address
variables by name and by value reference. A variable list is therefore only ever extended at
its end (per size-dependent group: after every existing variable), and no name, type,
causality, variability or item code of an existing variable changes.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping

from ..errors import SasaError, UnknownName
from . import interface as _iface
from . import reader as _reader
from .interface import Interface, VarSpec

__all__ = ["Component", "COMPONENTS", "NAMES", "UnknownComponent", "component", "interface",
           "component_values", "DefaultExperiment", "PAPER_SLEW_EXPERIMENT"]

C_COMMON = ("models/galerkin.h", "models/galerkin.c", "models/linalg.h", "models/linalg.c")
"""The Galerkin and linear-algebra C sources shared by the beam-model components."""
C_HOOKS = ("FIXED_AT_BUILD", "REFRESH", "INPUTS_SET")
"""The optional functions of a native model file (``sasa/c/include/sasa_model.h``); the generated
config.h sets ``HAS_<hook>`` to 1 for those of :attr:`Component.c_hooks`, and the common FMI code
calls only those: FIXED_AT_BUILD ``model_fixed_at_build`` (rejects parameter values the native
build does not implement), REFRESH ``model_refresh`` (outputs that depend on the current inputs,
recomputed before a get after a set), INPUTS_SET ``model_inputs_set`` (called after each set)."""


@dataclass(frozen=True)
class DefaultExperiment:
    """The <DefaultExperiment> of a modelDescription: start and stop time [s], and the
    communication step [s] (FMI 2.0 and 3.0 ``stepSize``) a host uses when told nothing."""

    start: float
    stop: float
    step: float


PAPER_SLEW_EXPERIMENT = DefaultExperiment(start=0.0, stop=10.0, step=0.01)
"""The paper slew (docs/model.md section 7) as scenarios/sampled/slewing_cfg1_delta1.toml runs
it: 10 s from 0 at the 10 ms communication step."""


class UnknownComponent(SasaError, KeyError):
    """A component name that is not in the registry."""

    exit_status = 2


@dataclass(frozen=True)
class Component:
    """One FMU of the registry.

    Attributes:
        name: FMI modelName and modelIdentifier (the FMU file is ``<name>.fmu``)
        description: the modelDescription's description
        variables: the variable list: ``variables(N, n, M)``, or ``variables()`` when not ``sized``
        sized: whether the variable list takes the build sizes N, n, M
        reader: parameter values (by variable name) and build size N -> the physics object the
            shell steps; None for a component whose shell uses its parameter values as they are
        shell: class name of the FMI 2.0 shell in :mod:`sasa.fmi.shells` (pythonfmu)
        shell3: class name of the FMI 3.0 shell in :mod:`sasa.fmi.shells3` (pythonfmu3)
        c_sources: the native FMU's model C sources, paths in the package's C tree
            (:data:`sasa.ccompiler.C_DIR`), the model header first (config.h includes it);
            empty: no native FMU
        c_hooks: the optional functions (:data:`C_HOOKS`) its native model file defines
        default_experiment: the modelDescription's <DefaultExperiment>
    """

    name: str
    description: str
    variables: Callable[..., list[VarSpec]]
    sized: bool
    reader: Callable[[Mapping[str, Any], int], Any] | None
    shell: str
    shell3: str
    c_sources: tuple[str, ...] = ()
    c_hooks: tuple[str, ...] = ()
    default_experiment: DefaultExperiment = PAPER_SLEW_EXPERIMENT

    def interface(self, N: int = 4, n: int = 2, M: int = 6) -> Interface:
        """The interface at the build sizes N (beam coordinates), n (patches), M (markers);
        a component that is not ``sized`` has the same interface at every size."""
        if not self.sized:
            return Interface(self.name, self.description, self.variables())
        return Interface(self.name, self.description, self.variables(N, n, M),
                         dict(N=N, n=n, M=M))

    def enumerations(self, N: int = 4, n: int = 2, M: int = 6) -> dict[str, tuple[tuple[str, str], ...]]:
        """Each integer-code (FMI <Enumeration>) variable: its (item name, meaning) pairs,
        code k = pair k."""
        return {v.name: tuple(zip(v.items, v.range.labels))
                for v in self.interface(N, n, M) if v.items is not None}


COMPONENTS: dict[str, Component] = {c.name: c for c in (
    Component(
        "SasaPlant",
        "Spacecraft bus with two flexible composite beams with PZT patches (Nakka et al.), "
        "integrated internally (communication-step independent)",
        _iface.plant_variables, sized=True, reader=_reader.plant,
        shell="PlantShell", shell3="PlantShell3",
        c_sources=("models/plant.h", "models/plant.c", "models/bearing.h", "models/modal_plant.h",
                   "models/modal_plant.c", *C_COMMON,
                   "include/stepper_kernel.h",
                   "kernel/stepper_kernel.c", "models/plant_kernel.c",
                   "models/plant_kernel_avx2.c", "models/fem.h", "models/fem.c", "models/eigen.h",
                   "models/eigen.c", "models/fem_plant.h", "models/fem_plant_api.h",
                   "models/fem_plant.c", "models/fem_kernel.c", "models/fem_kernel8.c",
                   "models/fem_kernel8_avx2.c"),
        c_hooks=()),
    Component(
        "SasaController",
        "SASA nonlinear attitude controller (Nakka et al., Eqs. 34-37, 66-67) with voltage "
        "allocation and saturation",
        _iface.controller_variables, sized=True, reader=_reader.controller,
        shell="ControllerShell", shell3="ControllerShell3",
        c_sources=("models/controller.h", "models/controller.c", *C_COMMON),
        c_hooks=("FIXED_AT_BUILD", "REFRESH", "INPUTS_SET")),
    Component(
        "SasaReference",
        "SASA desired attitude profile (sine, step, smooth slew)",
        _iface.reference_variables, sized=False,
        reader=lambda values, N: _reader.trajectory(values),
        shell="ReferenceShell", shell3="ReferenceShell3",
        c_sources=("models/profile.h", "models/profile.c", "models/reference.c")),
    Component(
        "SasaMarkers",
        "Marker sensing chain (Nakka et al. Sec. V.B, Eqs. 70-71): sampled least-squares "
        "Galerkin coordinates, difference rates, noise, latency",
        _iface.markers_variables, sized=True, reader=_reader.marker_estimator,
        shell="MarkersShell", shell3="MarkersShell3",
        c_sources=("models/markers.h", "models/markers.c", *C_COMMON),
        c_hooks=("FIXED_AT_BUILD", "REFRESH")),
    Component(
        "SasaVoltage",
        "Open-loop PZT patch voltages: V_i = a_i u(t - t0) (step) or a_i sin(2 pi f (t - t0)) "
        "for t >= t0 (sine)",
        _iface.voltage_variables, sized=True, reader=None,
        shell="VoltageShell", shell3="VoltageShell3",
        c_sources=("models/profile.h", "models/profile.c", "models/voltage.c")),
    Component(
        "SasaRobustController",
        "Robust SASA attitude controller: sampled integral loop on theta with a reference model, "
        "static-inverse feedforward, roll-off, anti-windup at V_max and collocated beam damping "
        "(sasa.robust), with SasaController's inputs and voltage outputs",
        _iface.robust_controller_variables, sized=True, reader=_reader.robust_controller,
        shell="RobustControllerShell", shell3="RobustControllerShell3",
        c_sources=("models/robust.h", "models/robust.c", *C_COMMON, "models/fem.h", "models/fem.c",
                   "models/eigen.h", "models/eigen.c"),
        c_hooks=("REFRESH",)),
    Component(
        "SasaIntegralController",
        "Integral baseline attitude controller (a model-free integral loop on theta with a "
        "first-order command prefilter, sampled at the communication step) with SasaController's "
        "inputs and outputs",
        _iface.integral_controller_variables, sized=True, reader=_reader.integral_controller,
        shell="IntegralControllerShell", shell3="IntegralControllerShell3",
        c_sources=("models/integral.h", "models/integral.c"), c_hooks=("REFRESH",)),
)}
"""The components by name, in build order."""

NAMES: tuple[str, ...] = tuple(COMPONENTS)
"""The component names, in build order (``build_fmus`` returns the FMUs in this order)."""


def component(name: str) -> Component:
    """The registry entry of ``name``; :class:`UnknownComponent` if there is none."""
    try:
        return COMPONENTS[name]
    except KeyError:
        raise UnknownComponent(f"component = {name!r}: allowed one of {', '.join(NAMES)}") from None


def interface(name: str, N: int = 4, n: int = 2, M: int = 6) -> Interface:
    """The interface of component ``name`` at the build sizes N, n, M."""
    return component(name).interface(N, n, M)


def component_values(component: str, overrides: Mapping[str, Any] | None = None,
                     N: int = 4, n: int = 2, M: int = 6) -> dict[str, Any]:
    """Every parameter of a component by name: the interface default, or the override.

    Raises UnknownName (a KeyError) for an override that is not a parameter of the component.
    """
    iface = interface(component, N, n, M)
    values = {v.name: v.start for v in iface if v.causality == "parameter"}
    for name, value in (overrides or {}).items():
        if name not in values:
            raise UnknownName(f"{name!r} is not a parameter of {component} (N={N}, n={n}, M={M}; "
                              f"allowed: {', '.join(values)})")
        values[name] = value
    return values
