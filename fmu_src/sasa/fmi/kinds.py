"""Which kind of FMU runs an instance: the native (C) one of ``<build>/native`` where it can serve
the instance's parameters, else the pythonfmu one of ``<build>``.

The native SasaController and SasaMarkers fix at build what needs sasa's numpy/scipy models at
initialisation (the finite-element design model and marker basis, the pullback metric, the
markers' noise generator; the native SasaPlant has the Galerkin and the finite-element plant, the
native SasaRobustController both design models, up to its limits of modes and elements);
:func:`native_refusal` names the parameter that needs the pythonfmu FMU. `sasa run` and
`sasa robustness` use :func:`prefer_native` when no ``--build-dir`` is given, as `make all` does.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Mapping

from ..params import DISCRETISATIONS
from .interface import METRICS
from .reader import item, sizes_of

__all__ = ["native_refusal", "prefer_native", "NativeChoice"]

ROBUST_MAX_MODES = 32
"""The native SasaRobustController's largest ``design_modes`` (``MAX_MODES`` of models/robust.c)."""
ROBUST_MAX_ELEMENTS = 500
"""Its largest ``design_elements`` (``SASA_FEM_MAX_ELEMENTS`` of models/fem.h)."""


def native_refusal(component: str, values: Mapping[str, Any]) -> str | None:
    """Why the native ``component`` FMU cannot run an instance with parameter ``values`` (the
    scenario's; absent ones take the interface default), or None where it can."""
    def kind(name: str, items) -> str:
        return item(values, name, items)

    if component == "SasaController":
        if kind("design_model", DISCRETISATIONS) != "galerkin":
            return "design_model = fem: the native controller is Galerkin-only (fixed at build)"
        if kind("metric", METRICS) == "pullback":
            return "metric = pullback: the native controller has the euclidean and mass metrics only"
    if component == "SasaRobustController" and kind("design_model", DISCRETISATIONS) == "fem":
        for name, most in (("design_modes", ROBUST_MAX_MODES),
                           ("design_elements", ROBUST_MAX_ELEMENTS)):
            if int(values.get(name, 0)) > most:
                return (f"{name} = {int(values[name])}: the native robust controller takes at "
                        f"most {most}")
    if component == "SasaMarkers":
        if kind("basis", DISCRETISATIONS) != "galerkin":
            return "basis = fem: the native markers fit Galerkin coordinates only (fixed at build)"
        for name in ("noise_std", "theta_noise_std"):
            if float(values.get(name, 0.0)) != 0.0:
                return f"{name} = {values[name]:g}: the native markers have no noise (fixed at build to 0)"
    return None


@dataclasses.dataclass(frozen=True)
class NativeChoice:
    """The FMU each instance runs: instance name -> (kind, FMU path, why it is not native or
    None); kind "native", "pythonfmu" (a standard FMU of the build directory) or "file" (an FMU
    the scenario names by path)."""

    kinds: dict[str, tuple[str, Path, str | None]]

    def standard(self) -> bool:
        """Whether any instance runs a standard FMU (native or pythonfmu)."""
        return any(kind != "file" for kind, _, _ in self.kinds.values())

    def lines(self) -> list[str]:
        """One line per instance: name, kind, FMU file and (pythonfmu) why."""
        return [f"{name}: {kind} {path}" + (f" ({why})" if why else "")
                for name, (kind, path, why) in self.kinds.items()]


def prefer_native(sc, build_dir: Path, native_dir: Path | None = None,
                  doc: Mapping[str, Any] | None = None):
    """Scenario ``sc`` (loaded with its bare FMU names in ``build_dir``) with each instance of a
    standard FMU of ``build_dir`` moved to the native FMU of the same name in ``native_dir``
    (default ``build_dir/native``) where that FMU exists, has the instance's FMI version and can
    serve its parameters (:func:`native_refusal`). ``doc``: the scenario document ``sc`` was
    loaded from (:func:`sasa.cosim.scenario.load_scenario_doc`), when not its file ``sc.path``.
    Returns (scenario, :class:`NativeChoice`)."""
    from ..cosim.scenario import ScenarioError, load_scenario, load_scenario_doc
    from . import registry

    build_dir = Path(build_dir).resolve()
    native_dir = Path(native_dir).resolve() if native_dir else build_dir / "native"
    kinds: dict[str, tuple[str, Path, str | None]] = {}
    wanted: dict[str, Path] = {}
    for name, inst in sc.instances.items():
        fmu = Path(inst.fmu).resolve()
        component = fmu.stem
        if fmu.parent != build_dir or component not in registry.COMPONENTS:
            kinds[name] = ("file", fmu, None)
            continue
        native = native_dir / fmu.name
        why = None
        if inst.fmi_version != "2.0":
            why = f"FMI {inst.fmi_version}: the native FMUs of {native_dir} are FMI 2.0"
        elif not native.is_file():
            why = f"no {native}"
        else:
            values = registry.component_values(component, inst.parameters,
                                                **sizes_of(inst.variables))
            why = native_refusal(component, values)
        if why:
            kinds[name] = ("pythonfmu", fmu, why)
        else:
            wanted[name] = native
            kinds[name] = ("native", native, None)
    if not wanted:
        return sc, NativeChoice(kinds)
    try:   # the same scenario validated against the native FMUs' model descriptions
        nat = (load_scenario(sc.path, build_dir=native_dir) if doc is None
               else load_scenario_doc(dict(doc), sc.path, build_dir=native_dir))
    except ScenarioError as e:
        reason = f"the scenario does not validate against {native_dir}: {str(e).splitlines()[0]}"
        for name in wanted:
            kinds[name] = ("pythonfmu", sc.instances[name].fmu, reason)
        return sc, NativeChoice(kinds)
    # the native FMU's description with the instance's parameters (sc may have been changed
    # after it was loaded from its file)
    instances = {name: (dataclasses.replace(nat.instances[name], parameters=inst.parameters,
                                            mult=inst.mult) if name in wanted else inst)
                 for name, inst in sc.instances.items()}
    return dataclasses.replace(sc, instances=instances), NativeChoice(kinds)
