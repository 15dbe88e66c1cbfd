"""Composite beam section properties and the PZT actuator (paper Eqs. 3-12, docs/model.md sections 2-3).

The beam is piecewise uniform: aluminium alone, or aluminium with a bonded PZT patch. A
:class:`BeamLayout` lists its segments (each with mass per length and bending rigidity), the patch
spans and the point masses: the one description the Galerkin and finite-element models share.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InvalidValue
from .params import SasaParams


def beam_mass_per_length(p: SasaParams) -> float:
    """Aluminium mass per unit length m_b = rho_b w t_b [kg/m] (Eq. 3), or the override."""
    return p.m_b_override if p.m_b_override is not None else p.rho_b * p.w * p.t_b


def pzt_mass_per_length(p: SasaParams) -> float:
    """PZT mass per unit length m_p = rho_p w t_p [kg/m] (Eq. 3)."""
    return p.rho_p * p.w * p.t_p


def neutral_axis(p: SasaParams) -> float:
    """Neutral axis h_n of the composite section, from the PZT's outer surface [m] (Eq. 5)."""
    Ep, tp, Eb, tb = p.E_p, p.t_p, p.E_b, p.t_b
    return (Ep * tp**2 + Eb * tb * (tb + 2 * tp)) / (2 * (Ep * tp + Eb * tb))


def bending_rigidity_bare(p: SasaParams) -> float:
    """EI_b = E_b w t_b^3 / 12 of the bare beam [N m^2] (Eq. 7)."""
    return p.E_b * p.w * p.t_b**3 / 12.0


def bending_rigidity_composite(p: SasaParams) -> float:
    """EI_t = E_b I_b + E_p I_p of the beam with a bonded patch, about h_n [N m^2] (Eq. 6)."""
    hn = neutral_axis(p)
    Ib = p.w * p.t_b**3 / 12 + p.w * p.t_b * (p.t_p + p.t_b / 2 - hn) ** 2
    Ip = p.w * p.t_p**3 / 12 + p.w * p.t_p * (hn - p.t_p / 2) ** 2
    return p.E_b * Ib + p.E_p * Ip


def _denominator(p: SasaParams) -> float:
    """D of Eqs. 9-10 [Pa^2 m^4]."""
    Eb, Ep, tb, tp = p.E_b, p.E_p, p.t_b, p.t_p
    return (Eb**2 * tb**4 + 4 * Eb * Ep * tb**3 * tp + 6 * Eb * Ep * tb**2 * tp**2
            + 4 * Eb * Ep * tb * tp**3 + Ep**2 * tp**4)


def free_strain(p: SasaParams, V: float) -> float:
    """Free PZT strain eps_p = d31 V / t_p [1] (Eq. 8)."""
    return p.d31 * V / p.t_p


def induced_curvature(p: SasaParams, V: float) -> float:
    """Curvature kappa induced by voltage V in the composite section [1/m] (Eq. 9)."""
    eps = free_strain(p, V)
    return 6 * p.E_b * p.E_p * eps * p.t_b * p.t_p * (p.t_b + p.t_p) / _denominator(p)


def induced_extension(p: SasaParams, V: float) -> float:
    """Axial strain eps_0 induced by voltage V [1] (Eq. 10; neglected in the dynamics)."""
    eps = free_strain(p, V)
    return eps * p.E_p * p.t_p * (p.E_p * p.t_p**3 + p.E_b * p.t_b**3) / _denominator(p)


def actuator_constant(p: SasaParams, reading: str | None = None) -> float:
    """Patch moment per volt c, with M_b = c V [N m/V] (Eq. 11; docs/model.md section 3).

    "composite": c = EI_t kappa / V, the moment that makes the beam equation reproduce the free
    curvature kappa (default). "literal": c = 6 E_b^2 I_b E_p d31 t_b (t_b + t_p) / D with
    I_b = w t_b^3 / 12, as the authors' code reads Eq. 11 (about 8.6 times smaller).
    """
    reading = reading or p.actuator
    if reading == "composite":
        return bending_rigidity_composite(p) * induced_curvature(p, 1.0)
    if reading == "literal":
        Ib = p.w * p.t_b**3 / 12
        return 6 * p.E_b**2 * Ib * p.E_p * p.d31 * p.t_b * (p.t_b + p.t_p) / _denominator(p)
    raise InvalidValue(f"actuator reading {reading!r}: allowed 'composite' or 'literal'")


@dataclass(frozen=True)
class BeamLayout:
    """Piecewise-uniform beam on [0, l]: segment k spans [edges[k], edges[k+1]].

    Attributes:
        edges: segment boundaries [m], increasing from 0 to l (every patch end is an edge)
        mass: mass per length of each segment [kg/m] (Eq. 4 without point masses)
        EI: bending rigidity of each segment [N m^2] (Eqs. 6-7)
        patch_spans: (start, end) of each patch [m]
        masses: point masses as (position [m], mass [kg])
        r: bus radius [m], the clamp's distance from the rotation axis
    """

    edges: np.ndarray
    mass: np.ndarray
    EI: np.ndarray
    patch_spans: tuple[tuple[float, float], ...]
    masses: tuple[tuple[float, float], ...]
    r: float

    @property
    def length(self) -> float:
        return float(self.edges[-1])


def beam_layout(p: SasaParams) -> BeamLayout:
    """Segments of one beam of ``p`` with their mass per length and rigidity (Eqs. 3-7)."""
    cuts = {0.0, p.l}
    for patch in p.patches:
        cuts.update((patch.start, patch.end))
    edges = np.array(sorted(cuts))
    mids = 0.5 * (edges[:-1] + edges[1:])
    on_patch = np.array([any(q.start <= x <= q.end for q in p.patches) for x in mids])
    mb, mp = beam_mass_per_length(p), pzt_mass_per_length(p)
    mass = np.where(on_patch, mb + mp, mb)
    EI = np.where(on_patch, bending_rigidity_composite(p), bending_rigidity_bare(p))
    return BeamLayout(edges=edges, mass=mass, EI=EI,
                      patch_spans=tuple((q.start, q.end) for q in p.patches),
                      masses=tuple((m.position, m.mass) for m in p.point_masses), r=p.r)


def outer_fibre_distance(p: SasaParams, x: float) -> float:
    """Distance from the neutral axis to the outer aluminium fibre at x [m] (bending strain = distance * curvature).

    On a bare segment the neutral axis is mid-thickness (t_b / 2); on a patch it is h_n from the PZT's
    outer surface (Eq. 5), so the aluminium's free surface is t_b + t_p - h_n away.
    """
    on_patch = any(q.start <= x <= q.end for q in p.patches)
    return (p.t_b + p.t_p - neutral_axis(p)) if on_patch else 0.5 * p.t_b
