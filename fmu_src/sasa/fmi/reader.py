"""One reader from FMU variable values to physics objects.

The FMUs' interface descriptions (:mod:`sasa.fmi.interface`) hold every default (start value).
:func:`component_values` gives a component's parameter values by variable name, the interface
defaults overridden by what an FMU instance or a scenario sets; the functions below turn such
values into the physics objects. The FMU shells, the monolithic reference
(:mod:`sasa.study.reference`) and ``sasa stability`` (:mod:`sasa.study.stability_cli`) all read
parameters here, so they cannot drift apart.

Indexed groups are read from their members: ``patch_start`` is ``patch_start[1..n]``.
SasaController's design model and metric are read by :func:`design_model`,
:func:`controller_metric` and :func:`controller`, SasaMarkers' basis by :func:`marker_basis`.
"""
from __future__ import annotations

import re
from typing import Any, Mapping

import numpy as np

from ..params import ControlGains, ParameterError, Patch, PointMass, SasaParams
from .interface import INTERFACES, Interface

__all__ = ["interface_for", "component_values", "sizes_of", "group", "model_params",
           "control_gains", "drive_mask", "trajectory", "plant_options", "design_model",
           "controller_metric", "controller", "marker_basis", "ACTUATOR_READINGS",
           "DISCRETISATIONS", "DESIGN_MODELS", "METRICS"]

ACTUATOR_READINGS = ("composite", "literal")
"""``actuator_reading`` codes 0, 1 (see :mod:`sasa.beam`)."""
DISCRETISATIONS = ("galerkin", "fem")
"""``discretisation`` codes 0, 1 of SasaPlant."""
DESIGN_MODELS = ("galerkin", "fem")
"""``design_model`` codes 0, 1 of SasaController and ``basis`` codes of SasaMarkers."""
METRICS = ("euclidean", "mass", "pullback")
"""``metric`` codes 0, 1, 2 of SasaController (docs/model.md section 11)."""
PULLBACK_REFERENCE_N = 4
"""The ``pullback`` metric carries the Euclidean metric of this many Galerkin functions (the
paper's model) to the design basis (:func:`sasa.control.pullback_metric`)."""

_INDEXED = re.compile(r"^(.*)\[(\d+)\]$")


def interface_for(component: str, N: int = 4, n: int = 2, M: int = 6) -> Interface:
    """The interface description of a component at the build sizes N, n, M."""
    make = INTERFACES[component]
    return make() if component == "SasaReference" else make(N, n, M)


def sizes_of(names) -> dict[str, int]:
    """The build sizes N, n, M seen in a component's variable names (e.g. an FMU's)."""
    counts = {"N": 0, "n": 0, "M": 0}
    for name in names:
        m = _INDEXED.match(name)
        if m is None:
            continue
        base, k = m.group(1), int(m.group(2))
        key = {"eta": "N", "eta_0": "N", "patch_start": "n", "V": "n", "drive": "n",
               "marker_position": "M", "marker_deflection": "M"}.get(base)
        if key:
            counts[key] = max(counts[key], k)
    return counts


def component_values(component: str, overrides: Mapping[str, Any] | None = None,
                     N: int = 4, n: int = 2, M: int = 6) -> dict[str, Any]:
    """Every parameter of a component by name: the interface default, or the override.

    Raises KeyError for an override that is not a parameter of the component.
    """
    iface = interface_for(component, N, n, M)
    values = {v.name: v.start for v in iface if v.causality == "parameter"}
    for name, value in (overrides or {}).items():
        if name not in values:
            raise KeyError(f"{name!r} is not a parameter of {component} (N={N}, n={n}, M={M})")
        values[name] = value
    return values


def group(values: Mapping[str, Any], name: str) -> np.ndarray:
    """The members name[1], name[2], ... of an indexed group, as floats in index order."""
    out, k = [], 1
    while f"{name}[{k}]" in values:
        out.append(float(values[f"{name}[{k}]"]))
        k += 1
    return np.array(out)


def model_params(values: Mapping[str, Any]) -> tuple[SasaParams, np.ndarray]:
    """SasaParams from the model parameters (SasaPlant's or the controller's own copy), and the
    marker positions [m]. Raises ParameterError naming the variable for an inconsistent set."""
    l = float(values["l"])
    starts, ends = group(values, "patch_start"), group(values, "patch_end")
    for i, (a, b) in enumerate(zip(starts, ends), start=1):
        if not a < b:
            raise ParameterError(f"patch_end[{i}]", float(b), f"> patch_start[{i}] = {a:g} m")
        if not b <= l:
            raise ParameterError(f"patch_end[{i}]", float(b), f"<= l = {l:g} m")
    pos, mass = group(values, "marker_position"), group(values, "marker_mass")
    for k, x in enumerate(pos, start=1):
        if not 0.0 < x <= l:
            raise ParameterError(f"marker_position[{k}]", float(x), f"(0, l = {l:g}] m")
    m_b = float(values["m_b"])
    f = {k: float(values[k]) for k in ("w", "t_b", "t_p", "E_b", "E_p", "rho_b", "rho_p", "d31",
                                       "r", "J_theta", "mu", "V_max", "bearing_friction")}
    params = SasaParams(
        l=l, **f,
        patches=tuple(Patch(float(a), float(b)) for a, b in zip(starts, ends)),
        point_masses=tuple(PointMass(float(x), float(m)) for x, m in zip(pos, mass) if m > 0),
        m_b_override=(m_b if m_b > 0 else None),
        actuator=ACTUATOR_READINGS[int(values["actuator_reading"])],
    )
    return params, pos


def control_gains(values: Mapping[str, Any]) -> ControlGains:
    """The SASA controller's gains (Eqs. 34-35, 66-67)."""
    return ControlGains(lambda_theta=float(values["lambda_theta"]),
                        K_theta=float(values["K_theta"]), K_xi=float(values["K_xi"]),
                        delta=float(values["delta"]))


def drive_mask(values: Mapping[str, Any]) -> list[bool]:
    """Which patches the controller drives (``drive[i]``)."""
    out, k = [], 1
    while f"drive[{k}]" in values:
        out.append(bool(values[f"drive[{k}]"]))
        k += 1
    return out


def trajectory(values: Mapping[str, Any]):
    """The desired-attitude profile of SasaReference (:class:`sasa.trajectory.Trajectory`)."""
    from ..trajectory import Trajectory
    return Trajectory(profile=int(values["profile"]), amplitude=float(values["amplitude"]),
                      frequency=float(values["frequency"]),
                      start_time=float(values["start_time"]), duration=float(values["duration"]))


def plant_options(values: Mapping[str, Any]) -> dict[str, Any]:
    """SasaPlant's discretisation and initial state: the keyword arguments of
    :class:`sasa.plant.Plant` beyond the parameters, and the initial state."""
    return {"discretisation": DISCRETISATIONS[int(values["discretisation"])],
            "fem_modes": int(values["fem_modes"]), "fem_elements": int(values["fem_elements"]),
            "clamped": bool(values["clamped"]),
            "theta_0": float(values["theta_0"]), "theta_dot_0": float(values["theta_dot_0"]),
            "eta_0": group(values, "eta_0"), "eta_dot_0": group(values, "eta_dot_0")}


def design_model(values: Mapping[str, Any], N: int, kind_key: str = "design_model"):
    """The structural model whose N coordinates the controller (``design_model``) or the marker
    fit (``basis``) uses: Galerkin with N comparison functions (0), or the N lowest clamped modes
    of ``design_elements`` Hermite elements per beam (1; :func:`sasa.plant.plant_model`, the
    same model as SasaPlant's ``discretisation = 1`` with ``fem_modes = N``)."""
    from ..plant import plant_model
    params, _ = model_params(values)
    kind = DESIGN_MODELS[int(values.get(kind_key, 0))]
    elements = int(values.get("design_elements", 60))
    try:
        return plant_model(params, N, kind, fem_modes=N, fem_elements=elements)
    except ParameterError as e:
        if e.field not in ("K", "n_elements"):
            raise
        raise ParameterError("design_elements", elements,
                             f"enough elements for the N = {N} clamped modes of the build "
                             f"({e.field} = {e.value!r}: {e.allowed})") from None


def controller_metric(values: Mapping[str, Any], model) -> str | np.ndarray:
    """The ``metric`` argument of :class:`sasa.control.SasaController` for ``model``: "euclidean",
    "mass", or the pullback matrix of the Galerkin-4 Euclidean metric onto ``model``'s basis."""
    name = METRICS[int(values.get("metric", 0))]
    if name != "pullback":
        return name
    from ..beam import beam_layout
    from ..control import pullback_metric
    from ..galerkin import galerkin_model, quadrature_edges
    params, _ = model_params(values)
    return pullback_metric(model, galerkin_model(params, PULLBACK_REFERENCE_N),
                           quadrature_edges(beam_layout(params)))


def controller(values: Mapping[str, Any], N: int):
    """The :class:`sasa.control.SasaController` of SasaController's parameter values at build
    size N: its design model, gains, driven patches, V_max and metric."""
    from ..control import SasaController
    params, _ = model_params(values)
    model = design_model(values, N)
    return SasaController(model, control_gains(values), drive_mask(values), params.V_max,
                          metric=controller_metric(values, model))


def marker_basis(values: Mapping[str, Any], N: int):
    """SasaMarkers' basis of the Eq. 71 fit: x [m] -> psi(x), shape (k, N): the comparison
    functions (``basis = 0``) or the controller's fem design model's modes (``basis = 1``)."""
    if int(values.get("basis", 0)) == 0:
        from ..galerkin import comparison_functions
        l = float(values["l"])
        return lambda x: comparison_functions(np.asarray(x, dtype=float), N, l)
    return design_model(values, N, "basis").deflection_basis
