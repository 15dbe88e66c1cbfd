"""One reader from FMU variable values to physics objects.

The FMUs' interface descriptions (:mod:`sasa.fmi.interface`) hold every default (start value).
:func:`sasa.fmi.registry.component_values` gives a component's parameter values by variable
name, the interface defaults overridden by what an FMU instance or a scenario sets; the
functions below turn such values into the physics objects. The FMU shells, the monolithic reference
(:mod:`sasa.study.reference`), ``sasa stability`` (:mod:`sasa.study.stability_cli`) and the main
report's open-loop checks (:mod:`sasa.study.mainreport`) all read parameters here, so they cannot
drift apart. Each component's reader (the function from its values to its physics object) is
named in its registry entry (:mod:`sasa.fmi.registry`).

Indexed groups are read from their members: ``patch_start`` is ``patch_start[1..n]``.
An integer code (an FMI <Enumeration>) is read as its item name with the items tuple of the
interface (:func:`item`); it may be given as the code or as the item name.
SasaController's design model and metric are read by :func:`design_model`,
:func:`controller_metric` and :func:`controller`, SasaMarkers' basis by :func:`marker_basis`.
"""
from __future__ import annotations

import re
from typing import Any, Mapping

import numpy as np

from ..errors import UnknownName
from ..params import (ACTUATOR_READINGS, DISCRETISATIONS, ControlGains, ParameterError, Patch,
                      PointMass, SasaParams)
from .interface import METRICS, SAMPLE_HOLDS, item_names

__all__ = ["sizes_of", "group", "item", "model_params", "control_gains",
           "drive_mask", "trajectory", "plant_options", "bearing_friction", "plant", "design_kind",
           "design_model",
           "controller_metric", "controller", "sample_hold", "marker_basis", "marker_estimator",
           "robust_tuning", "robust_controller", "integral_controller"]

PULLBACK_REFERENCE_N = 4
"""The ``pullback`` metric carries the Euclidean metric of this many Galerkin functions (the
paper's model) to the design basis (:func:`sasa.control.pullback_metric`)."""

_INDEXED = re.compile(r"^(.*)\[(\d+)\]$")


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


def group(values: Mapping[str, Any], name: str) -> np.ndarray:
    """The members name[1], name[2], ... of an indexed group, as floats in index order."""
    out, k = [], 1
    while f"{name}[{k}]" in values:
        out.append(float(values[f"{name}[{k}]"]))
        k += 1
    return np.array(out)


def item(values: Mapping[str, Any], name: str, items, default: int = 0) -> str:
    """The item name of the integer code ``values[name]`` (the code, or the item name itself;
    ``default`` when absent) in ``items`` (an interface items tuple, code k = entry k)."""
    names = item_names(items)
    v = values.get(name, default)
    if isinstance(v, str):
        if v not in names:
            raise ParameterError(name, v, f"one of {names} or a code 0..{len(names) - 1}")
        return v
    k = int(v)
    if not (0 <= k < len(names) and k == v):
        raise ParameterError(name, v, f"one of {names} or a code 0..{len(names) - 1}")
    return names[k]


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
        actuator=item(values, "actuator_reading", ACTUATOR_READINGS),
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
    return {"discretisation": item(values, "discretisation", DISCRETISATIONS),
            "fem_modes": int(values["fem_modes"]), "fem_elements": int(values["fem_elements"]),
            "clamped": bool(values["clamped"]),
            "theta_0": float(values["theta_0"]), "theta_dot_0": float(values["theta_dot_0"]),
            "eta_0": group(values, "eta_0"), "eta_dot_0": group(values, "eta_dot_0"),
            "friction": bearing_friction(values)}


def bearing_friction(values: Mapping[str, Any]):
    """SasaPlant's Coulomb bearing (``bearing_coulomb``, ``bearing_breakaway`` [N m]; none when
    absent): a :class:`sasa.friction.BearingFriction`."""
    from ..friction import BearingFriction
    return BearingFriction(coulomb=float(values.get("bearing_coulomb", 0.0)),
                           breakaway=float(values.get("bearing_breakaway", 0.0)))


def plant(values: Mapping[str, Any], N: int):
    """The :class:`sasa.plant.Plant` of SasaPlant's parameter values at build size N, reset to
    its initial state."""
    from ..plant import Plant
    params, pos = model_params(values)
    o = plant_options(values)
    p = Plant(params, N=N, discretisation=o["discretisation"], fem_modes=o["fem_modes"],
              fem_elements=o["fem_elements"], marker_positions=pos, clamped=o["clamped"],
              friction=o["friction"])
    p.reset(o["theta_0"], o["theta_dot_0"], o["eta_0"], o["eta_dot_0"])
    return p


def design_kind(values: Mapping[str, Any], kind_key: str = "design_model") -> str:
    """The basis of the controller's (``design_model``) or the marker fit's (``basis``)
    coordinates: "galerkin" or "fem"."""
    return item(values, kind_key, DISCRETISATIONS)


def design_model(values: Mapping[str, Any], N: int, kind_key: str = "design_model"):
    """The structural model whose N coordinates the controller (``design_model``) or the marker
    fit (``basis``) uses: Galerkin with N comparison functions (0), or the N lowest clamped modes
    of ``design_elements`` Hermite elements per beam (1; :func:`sasa.plant.plant_model`, the
    same model as SasaPlant's ``discretisation = 1`` with ``fem_modes = N``)."""
    from ..plant import plant_model
    params, _ = model_params(values)
    kind = design_kind(values, kind_key)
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
    name = item(values, "metric", METRICS)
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


def sample_hold(values: Mapping[str, Any]) -> str:
    """The ``hold`` of :class:`sasa.sampled.SampledController` that SasaController's
    ``sample_hold`` selects."""
    return item(values, "sample_hold", SAMPLE_HOLDS)


def marker_basis(values: Mapping[str, Any], N: int):
    """SasaMarkers' basis of the Eq. 71 fit: x [m] -> psi(x), shape (k, N): the comparison
    functions (``basis = 0``) or the controller's fem design model's modes (``basis = 1``)."""
    if design_kind(values, "basis") == "galerkin":
        from ..galerkin import comparison_functions
        l = float(values["l"])
        return lambda x: comparison_functions(np.asarray(x, dtype=float), N, l)
    return design_model(values, N, "basis").deflection_basis


def marker_estimator(values: Mapping[str, Any], N: int):
    """The :class:`sasa.sensing.MarkerEstimator` of SasaMarkers' parameter values at build size N."""
    from ..sensing import MarkerEstimator
    basis = None if design_kind(values, "basis") == "galerkin" else marker_basis(values, N)
    return MarkerEstimator(
        group(values, "marker_position"), N, values["l"], sample_period=values["sample_period"],
        noise_std=values["noise_std"], theta_noise_std=values["theta_noise_std"],
        seed=int(values["seed"]), latency=int(values["latency"]), cutoff=values["cutoff"],
        basis=basis)


def robust_tuning(values: Mapping[str, Any]):
    """The :class:`sasa.robust.RobustTuning` of SasaRobustController's tuning parameters."""
    from dataclasses import fields
    from ..robust import RobustTuning
    return RobustTuning(**{f.name: float(values[f.name]) for f in fields(RobustTuning)})


def robust_controller(values: Mapping[str, Any], N: int):
    """The :class:`sasa.robust.RobustLaw` of SasaRobustController's parameter values at build
    size N: static gains of its design model, the slopes of its Galerkin-N coordinates, tuning,
    driven patches and V_max."""
    from ..galerkin import galerkin_model
    from ..plant import plant_model
    from ..robust import RobustLaw
    params, _ = model_params(values)
    kind = item(values, "design_model", DISCRETISATIONS, default=1)
    modes, elements = int(values["design_modes"]), int(values["design_elements"])
    try:
        model = plant_model(params, N, kind, fem_modes=modes, fem_elements=elements)
    except ParameterError as e:
        if e.field not in ("K", "n_elements"):
            raise
        name = "design_modes" if e.field == "K" else "design_elements"
        raise ParameterError(name, modes if e.field == "K" else elements, e.allowed) from None
    gal = model if kind == "galerkin" else galerkin_model(params, N)
    return RobustLaw(model, gal.Phi, robust_tuning(values), drive_mask(values), params.V_max)


def integral_controller(values: Mapping[str, Any], N: int):
    """The :class:`sasa.baseline.IntegralBaseline` of SasaIntegralController's parameter values
    (its gains, sample period and driven patches; N is not used)."""
    from ..baseline import BaselineGains, IntegralBaseline
    gains = BaselineGains(ki=float(values["ki"]), prefilter=float(values["prefilter"]),
                          polarity=float(values["polarity"]), V_max=float(values["V_max"]),
                          ff_gain=float(values["ff_gain"]))
    return IntegralBaseline(gains, float(values["sample_period"]), drive_mask(values))
