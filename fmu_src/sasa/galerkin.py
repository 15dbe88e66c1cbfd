"""Galerkin discretisation of the beam (paper Eqs. 54-59, 63; docs/model.md section 4).

xi(x, t) = phi(x)^T eta(t) with the comparison functions of Eq. 55. All integrals are evaluated
piecewise on the section segments (every patch end and point-mass position is a segment edge) by
Gauss-Legendre quadrature of high order, exact to round-off for the smooth integrands on each piece;
point masses enter as point terms. The stiffness uses the weak form E = int EI phi'' phi''^T.
"""
from __future__ import annotations

from functools import partial

import numpy as np

from .beam import BeamLayout, actuator_constant, beam_layout
from .model import StructuralModel
from .params import SasaParams, validate_n_functions


def _wavenumbers(N: int, l: float) -> tuple[np.ndarray, np.ndarray]:
    j = np.arange(1, N + 1)
    return j * np.pi / l, (-1.0) ** (j + 1)


def comparison_functions(x: np.ndarray, N: int, l: float) -> np.ndarray:
    """phi_j(x) = 1 - cos(j pi x / l) + (1/2)(-1)^(j+1)(j pi x / l)^2, shape (len(x), N) [1] (Eq. 55)."""
    k, s = _wavenumbers(N, l)
    kx = np.outer(np.atleast_1d(x), k)
    return 1.0 - np.cos(kx) + 0.5 * s * kx**2


def comparison_slopes(x: np.ndarray, N: int, l: float) -> np.ndarray:
    """phi_j'(x) [1/m], shape (len(x), N) (derivative of Eq. 55)."""
    k, s = _wavenumbers(N, l)
    kx = np.outer(np.atleast_1d(x), k)
    return k * np.sin(kx) + s * k * kx


def comparison_curvatures(x: np.ndarray, N: int, l: float) -> np.ndarray:
    """phi_j''(x) [1/m^2], shape (len(x), N) (second derivative of Eq. 55)."""
    k, s = _wavenumbers(N, l)
    kx = np.outer(np.atleast_1d(x), k)
    return k**2 * (np.cos(kx) + s)


def quadrature_edges(layout: BeamLayout) -> np.ndarray:
    """Segment edges for piecewise quadrature: section changes and point-mass positions [m]."""
    cuts = set(layout.edges.tolist()) | {pos for pos, _ in layout.masses}
    return np.array(sorted(cuts))


def piecewise_gauss(edges: np.ndarray, n_points: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights on every segment [edges[k], edges[k+1]].

    Returns (x, w, seg): positions [m], weights [m] and the index of each node's segment.
    """
    g, gw = np.polynomial.legendre.leggauss(n_points)
    a, b = edges[:-1], edges[1:]
    half = 0.5 * (b - a)
    x = (0.5 * (a + b))[:, None] + half[:, None] * g[None, :]
    w = half[:, None] * gw[None, :]
    seg = np.repeat(np.arange(len(a)), n_points)
    return x.ravel(), w.ravel(), seg


def mass_per_length_at(layout: BeamLayout, x: np.ndarray) -> np.ndarray:
    """Distributed mass per length m_b + k(x) m_p at x, without point masses [kg/m] (Eq. 4)."""
    idx = np.clip(np.searchsorted(layout.edges, x, side="right") - 1, 0, len(layout.mass) - 1)
    return layout.mass[idx]


def rigidity_at(layout: BeamLayout, x: np.ndarray) -> np.ndarray:
    """Bending rigidity EI(x) [N m^2] (Eqs. 6-7)."""
    idx = np.clip(np.searchsorted(layout.edges, x, side="right") - 1, 0, len(layout.EI) - 1)
    return layout.EI[idx]


def centrifugal_tension(layout: BeamLayout, x: np.ndarray) -> np.ndarray:
    """p(x) = int_x^l m_R(s)(r + s) ds, point masses included [kg m/s^2 per (rad/s)^2] (Eq. 59).

    Exact: m_R is piecewise constant, so p is piecewise quadratic, plus a step m_v (r + x_v)
    for every point mass beyond x.
    """
    x = np.atleast_1d(np.asarray(x, dtype=float))
    r, edges, m = layout.r, layout.edges, layout.mass
    prim = lambda s: r * s + 0.5 * s**2  # noqa: E731  antiderivative of (r + s)
    # tension carried by each whole segment, accumulated from the tip
    seg_load = m * (prim(edges[1:]) - prim(edges[:-1]))
    beyond = np.concatenate([np.cumsum(seg_load[::-1])[::-1][1:], [0.0]])  # segments after k
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(m) - 1)
    p = m[idx] * (prim(edges[idx + 1]) - prim(x)) + beyond[idx]
    for pos, mass in layout.masses:
        p = p + np.where(x < pos, mass * (r + pos), 0.0)
    return p


def galerkin_model(p: SasaParams, N: int = 4, clamped: bool = False,
                   n_quad: int | None = None) -> StructuralModel:
    """The Galerkin model of ``p`` with N comparison functions (Eqs. 55, 59, 63).

    Returns a :class:`StructuralModel` whose coordinates eta [m] are the amplitudes of phi_j.
    ``clamped`` holds the bus fixed (cantilever). ``n_quad`` Gauss points per segment
    (default max(32, 3N + 16): exact to round-off for these trigonometric-polynomial integrands).
    """
    N = validate_n_functions(N)
    layout = beam_layout(p)
    l, r = p.l, p.r
    edges = quadrature_edges(layout)
    x, w, _ = piecewise_gauss(edges, n_quad or max(32, 3 * N + 16))
    phi = comparison_functions(x, N, l)
    dphi = comparison_slopes(x, N, l)
    ddphi = comparison_curvatures(x, N, l)
    m = mass_per_length_at(layout, x)
    EI = rigidity_at(layout, x)
    pt = centrifugal_tension(layout, x)

    A = (phi * (w * m)[:, None]).T @ phi                  # int m_R phi phi^T        (Eq. 59)
    B = (dphi * (w * pt)[:, None]).T @ dphi               # int p phi' phi'^T        (Eq. 59)
    C = (w * m * (x + r)) @ phi                           # int m_R (x + r) phi^T    (Eq. 59)
    D_f = (phi * w[:, None]).T @ phi                      # int phi phi^T            (Eq. 59)
    E = (ddphi * (w * EI)[:, None]).T @ ddphi             # int EI phi'' phi''^T (weak form)
    J0 = p.J_theta + 2.0 * float(np.sum(w * m * (x + r) ** 2))   # J_theta + 2 int m_R (x+r)^2
    for pos, mass in layout.masses:                       # point masses m_v delta(x - l_v) (Eq. 4)
        f = comparison_functions(np.array([pos]), N, l)[0]
        A += mass * np.outer(f, f)
        C += mass * (pos + r) * f
        J0 += 2.0 * mass * (pos + r) ** 2
    A, B, D_f, E = (0.5 * (M + M.T) for M in (A, B, D_f, E))

    Phi = input_map(p, N)
    c = np.full(p.n_patches, actuator_constant(p))
    return StructuralModel(
        A=A, B=B, C=C, D_f=D_f, E=E, J0=J0, Phi=Phi, c=c, mu=p.mu,
        bearing_friction=p.bearing_friction, l=l, r=r,
        deflection_basis=partial(comparison_functions, N=N, l=l),
        curvature_basis=partial(comparison_curvatures, N=N, l=l),
        kind="galerkin", clamped=clamped, info={"N": N, "edges": edges})


def input_map(p: SasaParams, N: int) -> np.ndarray:
    """Phi[j, i] = phi_j'(l2i) - phi_j'(l1i), shape (N, n_patches) [1/m] (Eq. 63)."""
    if p.n_patches == 0:
        return np.zeros((N, 0))
    starts = np.array([q.start for q in p.patches])
    ends = np.array([q.end for q in p.patches])
    return (comparison_slopes(ends, N, p.l) - comparison_slopes(starts, N, p.l)).T
