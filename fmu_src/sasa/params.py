"""Parameter sets of the spacecraft-beam system and of the SASA controller.

All values are SI. Parameters are frozen dataclasses validated once, at construction: an invalid
value raises :class:`ParameterError` naming the field, its value and the allowed range.

Presets: :func:`table1` (the paper's Table 1, the default) and :func:`testbed` (the authors'
laboratory set, from their public MATLAB code; docs/model.md section 1).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable

from .errors import SasaError

ACTUATOR_READINGS = ("composite", "literal")
"""Readings of the actuator constant c (:mod:`sasa.beam`); the FMUs' ``actuator_reading`` codes
0, 1 in this order."""
DISCRETISATIONS = ("galerkin", "fem")
"""Structural models of the beam (:func:`sasa.plant.plant_model`); SasaPlant's
``discretisation`` codes and SasaController's ``design_model`` / SasaMarkers' ``basis`` codes
0, 1 in this order."""


class ParameterError(SasaError, ValueError):
    """An invalid model or controller parameter: names the field, its value and the allowed range."""

    exit_status = 2

    def __init__(self, field_name: str, value: object, allowed: str):
        self.field = field_name
        self.value = value
        self.allowed = allowed
        super().__init__(f"invalid parameter {field_name} = {value!r}: allowed {allowed}")


def _positive(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ParameterError(name, value, "a finite value > 0")


def _non_negative(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
        raise ParameterError(name, value, "a finite value >= 0")


def _finite(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value)):
        raise ParameterError(name, value, "a finite number")


@dataclass(frozen=True)
class Patch:
    """A PZT patch bonded on each beam, spanning [start, end] m from the beam root."""

    start: float
    end: float


@dataclass(frozen=True)
class PointMass:
    """A point mass (e.g. a Vicon marker) of ``mass`` kg at ``position`` m from the beam root."""

    position: float
    mass: float


@dataclass(frozen=True)
class SasaParams:
    """Spacecraft bus + two identical composite beams (docs/model.md section 1).

    Attributes (SI units):
        l: beam length [m]; w: beam and PZT width [m]
        t_b, t_p: beam and PZT thickness [m]
        E_b, E_p: Young's moduli [Pa]; rho_b, rho_p: densities [kg/m^3]
        d31: piezoelectric coefficient [m/V] (its sign only sets the voltage polarity)
        patches: PZT patches bonded on each beam (all bonded; a controller chooses which it drives)
        point_masses: point masses on each beam (markers)
        r: bus radius [m]; J_theta: bus inertia [kg m^2]
        mu: Kelvin-Voigt damping constant [s]
        V_max: actuator saturation [V]
        m_b_override: beam mass per length [kg/m], replacing rho_b w t_b when set (testbed)
        actuator: reading of the actuator constant c: "composite" (default) or "literal"
        bearing_friction: viscous friction of the bus bearing [N m s/rad] (0: none)
    """

    l: float = 0.297
    w: float = 0.036
    t_b: float = 0.45e-3
    t_p: float = 0.48e-3
    E_b: float = 68.9e9
    E_p: float = 66e9
    rho_b: float = 2738.0
    rho_p: float = 7800.0
    d31: float = 190e-12
    patches: tuple[Patch, ...] = (Patch(0.011, 0.08144), Patch(0.08614, 0.15858))
    point_masses: tuple[PointMass, ...] = ()
    r: float = 0.006
    J_theta: float = 1.0759e-6
    mu: float = 1e-4
    V_max: float = 200.0
    m_b_override: float | None = None
    actuator: str = "composite"
    bearing_friction: float = 0.0

    def __post_init__(self) -> None:
        for name in ("l", "w", "t_b", "t_p", "E_b", "E_p", "rho_b", "rho_p", "J_theta", "V_max"):
            _positive(name, getattr(self, name))
        _finite("d31", self.d31)
        if self.d31 == 0:
            raise ParameterError("d31", self.d31, "a finite non-zero value")
        _non_negative("r", self.r)
        _non_negative("mu", self.mu)
        _non_negative("bearing_friction", self.bearing_friction)
        if self.m_b_override is not None:
            _positive("m_b_override", self.m_b_override)
        if self.actuator not in ACTUATOR_READINGS:
            raise ParameterError("actuator", self.actuator, f"one of {ACTUATOR_READINGS}")
        # normalise sequences to tuples of the right type, so the dataclass stays hashable
        object.__setattr__(self, "patches", tuple(_as_patch(p) for p in self.patches))
        object.__setattr__(self, "point_masses", tuple(_as_point_mass(m) for m in self.point_masses))
        for i, p in enumerate(self.patches, start=1):
            name = f"patches[{i}]"
            _finite(name + ".start", p.start)
            _finite(name + ".end", p.end)
            if not (0.0 <= p.start < p.end <= self.l):
                raise ParameterError(name, (p.start, p.end), f"0 <= start < end <= l = {self.l} m")
        order = sorted(range(len(self.patches)), key=lambda i: self.patches[i].start)
        for a, b in zip(order, order[1:]):
            if self.patches[b].start < self.patches[a].end:
                raise ParameterError(
                    f"patches[{b + 1}]", (self.patches[b].start, self.patches[b].end),
                    f"no overlap with patches[{a + 1}] = "
                    f"({self.patches[a].start}, {self.patches[a].end})")
        for k, m in enumerate(self.point_masses, start=1):
            name = f"point_masses[{k}]"
            _finite(name + ".position", m.position)
            if not (0.0 < m.position <= self.l):
                raise ParameterError(name + ".position", m.position, f"0 < position <= l = {self.l} m")
            _non_negative(name + ".mass", m.mass)

    @property
    def n_patches(self) -> int:
        return len(self.patches)

def _as_patch(p: Patch | Iterable[float]) -> Patch:
    if isinstance(p, Patch):
        return p
    start, end = p
    return Patch(float(start), float(end))


def _as_point_mass(m: PointMass | Iterable[float]) -> PointMass:
    if isinstance(m, PointMass):
        return m
    position, mass = m
    return PointMass(float(position), float(mass))


@dataclass(frozen=True)
class ControlGains:
    """SASA controller gains (docs/model.md section 5).

    lambda_theta [1/s], K_theta [kg m/s, scaled by l in Eq. 66], K_xi [kg/s per m of beam],
    delta in [0, 1]: fraction of the beam stiffness cancelled (1: full cancellation).
    """

    lambda_theta: float = 3.0
    K_theta: float = 0.5
    K_xi: float = 0.5
    delta: float = 1.0

    def __post_init__(self) -> None:
        for name in ("lambda_theta", "K_theta", "K_xi"):
            _positive(name, getattr(self, name))
        _finite("delta", self.delta)
        if not (0.0 <= self.delta <= 1.0):
            raise ParameterError("delta", self.delta, "0 <= delta <= 1")


def validate_n_functions(N: int, field_name: str = "N") -> int:
    """Number of Galerkin functions: an integer >= 1."""
    if isinstance(N, bool) or not isinstance(N, int) or N < 1:
        raise ParameterError(field_name, N, "an integer >= 1")
    return N


def table1(**changes) -> SasaParams:
    """The paper's Table 1 parameter set (default), optionally with fields changed."""
    return SasaParams(**changes)


def default_marker_positions(M: int, l: float) -> list[float]:
    """Default marker positions [m]: 0.05, 0.10, ... and the last at the tip (paper, Sec. V.B).

    For M = 6 and l = 0.297 m: 0.05, 0.10, 0.15, 0.20, 0.25, 0.297. If 0.05 (M - 1) does not fit
    in the beam, the markers are spread evenly instead: l k / M. The FMUs' ``marker_position``
    start values.
    """
    if M <= 0:
        return []
    if 0.05 * (M - 1) < l:
        return [round(0.05 * k, 12) for k in range(1, M)] + [l]
    return [l * k / M for k in range(1, M + 1)]


TESTBED_MARKER_MASS = 0.8e-3
"""Vicon marker point mass per marker [kg] (authors' code: 2 x 0.40 g)."""


def testbed(**changes) -> SasaParams:
    """The authors' testbed set (public MATLAB code, docs/model.md section 1).

    E_b = 70 GPa, E_p = 52 GPa, rho_b = 2758, beam mass per length 0.040426488 kg/m, patches of
    0.0724 m from 0.011 m with a 0.0047 m gap, 6 markers of 0.8 g per beam at 0.05 ... 0.30 m.
    The beam is 0.297 m long, so the marker the code puts at 0.30 m is placed at the tip.
    """
    l = 0.297
    p1 = (0.011, 0.011 + 0.0724)
    p2 = (p1[1] + 0.0047, p1[1] + 0.0047 + 0.0724)
    markers = tuple(PointMass(min(0.05 * k, l), TESTBED_MARKER_MASS) for k in range(1, 7))
    base = dict(l=l, E_b=70e9, E_p=52e9, rho_b=2758.0, m_b_override=0.040426488,
                patches=(Patch(*p1), Patch(*p2)), point_masses=markers)
    base.update(changes)
    return SasaParams(**base)


PRESETS = {"table1": table1, "testbed": testbed}


def preset(name: str, **changes) -> SasaParams:
    """A named preset ("table1" or "testbed") with optional changes."""
    try:
        factory = PRESETS[name]
    except KeyError:
        raise ParameterError("preset", name, f"one of {tuple(PRESETS)}") from None
    return factory(**changes)
