"""Finite-element (Hermite cubic) discretisation of the composite beam, the truth model (docs/model.md section 4).

One beam on [0, l] is cut into Euler-Bernoulli elements with Hermite cubic shape functions; a node
sits at every section change (patch ends) and at every point mass, so the rigidity EI, the mass per
length m_R and the centrifugal tension p(x) are smooth on each element and every element integral is
exact. The root node is clamped (its w and w' removed): the coordinates eta are the nodal
deflections and slopes (w_1, w'_1, ..., w_n, w'_n) [m, rad] of the remaining nodes, and
xi(x, t) = psi(x)^T eta(t) with psi the global Hermite shape functions. The matrices are those of
:class:`sasa.model.StructuralModel` for ONE beam (the dynamics multiplies by 2 for the two beams).

The beam PDE discretised here is the paper's Eq. 21, in the weak form of docs/model.md section 4.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
import scipy.linalg

from .beam import actuator_constant, beam_layout, neutral_axis
from .errors import InvalidValue
from .model import StructuralModel
from .params import ParameterError, SasaParams

_GAUSS_POINTS = 5  # Gauss-Legendre points per element: exact for polynomials of degree <= 9


# ---------------------------------------------------------------------------------------------
# Hermite cubic shape functions on an element of length h, local coordinate s = (x - x_a)/h in [0, 1]
# ---------------------------------------------------------------------------------------------

def _hermite(s: np.ndarray, h: np.ndarray, deriv: int) -> np.ndarray:
    """Hermite cubic shape functions (w_a, w'_a, w_b, w'_b) or their x-derivatives, shape s.shape + (4,).

    ``s`` and ``h`` broadcast together; derivative order 0, 1 or 2 with respect to x [1/m^deriv].
    """
    s, h = np.broadcast_arrays(np.asarray(s, float), np.asarray(h, float))
    if deriv == 0:
        N = (1 - 3 * s**2 + 2 * s**3, h * (s - 2 * s**2 + s**3), 3 * s**2 - 2 * s**3, h * (s**3 - s**2))
    elif deriv == 1:
        N = ((-6 * s + 6 * s**2) / h, 1 - 4 * s + 3 * s**2, (6 * s - 6 * s**2) / h, 3 * s**2 - 2 * s)
    elif deriv == 2:
        N = ((-6 + 12 * s) / h**2, (-4 + 6 * s) / h, (6 - 12 * s) / h**2, (6 * s - 2) / h)
    else:  # pragma: no cover - internal
        raise InvalidValue(f"derivative order {deriv}: allowed 0, 1, 2")
    return np.stack(N, axis=-1)


def _mesh(p: SasaParams, n_elements: int) -> np.ndarray:
    """Node positions [m]: every patch end and point mass is a node, the rest as uniform as possible."""
    l = p.l
    cuts = [0.0, l]
    for q in p.patches:
        cuts += [q.start, q.end]
    cuts += [m.position for m in p.point_masses]
    cuts = np.unique(np.asarray(cuts, float))
    tol = 1e-12 * l
    keep = np.concatenate(([True], np.diff(cuts) > tol))
    cuts = cuts[keep]
    cuts[-1] = l
    lengths = np.diff(cuts)
    h_target = l / n_elements
    counts = np.maximum(1, np.rint(lengths / h_target).astype(int))
    pieces = [np.linspace(a, b, k + 1)[:-1] for a, b, k in zip(cuts[:-1], cuts[1:], counts)]
    return np.concatenate(pieces + [np.array([l])])


def fem_model(p: SasaParams, n_elements: int = 60, clamped: bool = False) -> StructuralModel:
    """Hermite cubic finite-element model of one beam of ``p`` (kind "fem"; paper Eq. 21, weak form).

    Args:
        p: system parameters (SI).
        n_elements: approximate number of elements; nodes are added at every patch end and point
            mass, and the remaining elements are spread so their lengths are as uniform as possible.
        clamped: stored in the model: True when the bus is held (theta = 0, cantilever tests).

    Returns:
        A :class:`StructuralModel` whose coordinates eta are the nodal (w [m], w' [rad]) of the
        non-root nodes. ``info`` holds "edges" (node positions [m]), "element_mass" [kg/m],
        "element_EI" [N m^2] and "n_elements".
    """
    if isinstance(n_elements, bool) or not isinstance(n_elements, (int, np.integer)) or n_elements < 1:
        raise ParameterError("n_elements", n_elements, "an integer >= 1")
    layout = beam_layout(p)
    r = layout.r
    x = _mesh(p, int(n_elements))
    ne = x.size - 1
    xa, xb = x[:-1], x[1:]
    h = xb - xa
    mid = 0.5 * (xa + xb)
    seg = np.clip(np.searchsorted(layout.edges, mid, side="right") - 1, 0, layout.mass.size - 1)
    m_e = layout.mass[seg]
    EI_e = layout.EI[seg]

    # point masses sit on nodes (global w DOF 2 * node)
    pm_x = np.array([pos for pos, _ in layout.masses], float)
    pm_m = np.array([mass for _, mass in layout.masses], float)
    pm_node = np.array([int(np.argmin(np.abs(x - pos))) for pos in pm_x], int)

    # centrifugal tension p(x) = int_x^l m_R(s) (r + s) ds, point masses included (docs/model.md section 4, B of Eq. 59):
    # on element e, p(x) = P_b[e] + m_e [(r x_b + x_b^2/2) - (r x + x^2/2)], P_b the tension just left of x_b
    F = lambda z: r * z + 0.5 * z**2  # noqa: E731 - antiderivative of (r + s)
    seg_int = m_e * (F(xb) - F(xa))
    beyond = np.concatenate((np.cumsum(seg_int[::-1])[::-1][1:], [0.0]))  # distributed, right of x_b
    P_b = beyond.copy()
    for xv, mv, nv in zip(pm_x, pm_m, pm_node):
        P_b[: nv] += mv * (r + xv)  # elements 0..nv-1 lie left of (or end at) the mass

    # Gauss-Legendre quadrature, vectorised over elements
    gs, gw = np.polynomial.legendre.leggauss(_GAUSS_POINTS)
    s = 0.5 * (gs + 1.0)                       # (g,)
    wq = 0.5 * gw[None, :] * h[:, None]        # (ne, g) weights in x
    xq = xa[:, None] + h[:, None] * s[None, :]  # (ne, g)
    N0 = _hermite(s[None, :], h[:, None], 0)    # (ne, g, 4)
    N1 = _hermite(s[None, :], h[:, None], 1)
    N2 = _hermite(s[None, :], h[:, None], 2)
    p_q = P_b[:, None] + m_e[:, None] * (F(xb)[:, None] - F(xq))

    Me = np.einsum("eg,egi,egj->eij", wq * m_e[:, None], N0, N0)          # int m_R N N^T (Eq. 59, A)
    De = np.einsum("eg,egi,egj->eij", wq, N0, N0)                          # int N N^T (Eq. 59, D_f)
    # int EI N'' N''^T (Eq. 59, E): EI is constant per element, closed form (fewer roundoffs than quadrature)
    K0 = np.array([[12, 6, -12, 6], [6, 4, -6, 2], [-12, -6, 12, -6], [6, 2, -6, 4]], float)
    sc = np.stack((np.ones_like(h), h, np.ones_like(h), h), axis=1)         # (ne, 4): w, w' scaling
    Ke = (EI_e / h**3)[:, None, None] * K0[None] * sc[:, :, None] * sc[:, None, :]
    Be = np.einsum("eg,egi,egj->eij", wq * p_q, N1, N1)                   # int p N' N'^T (Eq. 59, B)
    Ce = np.einsum("eg,egi->ei", wq * m_e[:, None] * (xq + r), N0)        # int m_R (x + r) N (Eq. 59, C)

    Me, De, Ke, Be = (0.5 * (X + X.transpose(0, 2, 1)) for X in (Me, De, Ke, Be))  # exactly symmetric

    # assemble straight into the reduced DOFs: the root node is clamped (w_0 = w'_0 = 0), so global
    # DOF g maps to g - 2 and entries touching the root DOFs are dropped
    n = 2 * x.size - 2
    dofs = 2 * np.arange(ne)[:, None] + np.arange(4)[None, :] - 2         # (ne, 4), -2/-1 = root
    rows = np.broadcast_to(dofs[:, :, None], (ne, 4, 4)).ravel()
    cols = np.broadcast_to(dofs[:, None, :], (ne, 4, 4)).ravel()
    keep = (rows >= 0) & (cols >= 0)
    flat = rows[keep] * n + cols[keep]

    def assemble(Ke_: np.ndarray) -> np.ndarray:
        return np.bincount(flat, weights=Ke_.ravel()[keep], minlength=n * n).reshape(n, n)

    A = assemble(Me)
    D_f = assemble(De)
    E = assemble(Ke)
    B = assemble(Be)
    keep1 = dofs.ravel() >= 0
    C = np.bincount(dofs.ravel()[keep1], weights=Ce.ravel()[keep1], minlength=n)
    for xv, mv, nv in zip(pm_x, pm_m, pm_node):
        A[2 * nv - 2, 2 * nv - 2] += mv         # m_v N(x_v) N(x_v)^T (Eq. 4 point terms)
        C[2 * nv - 2] += mv * (xv + r)          # m_v (x_v + r) N(x_v)
    J_beam = float(np.sum(wq * m_e[:, None] * (xq + r) ** 2) + np.sum(pm_m * (pm_x + r) ** 2))
    J0 = p.J_theta + 2.0 * J_beam               # J_0 = J_theta + 2 int m_R (x + r)^2 (Eq. 59)

    # Phi[:, i] = psi'(l2_i) - psi'(l1_i): patch ends are nodes, so slope DOF unit vectors (Eq. 63)
    Phi = np.zeros((n, p.n_patches))
    for i, q in enumerate(p.patches):
        for pos, sign in ((q.end, 1.0), (q.start, -1.0)):
            node = int(np.argmin(np.abs(x - pos)))
            if node > 0:
                Phi[2 * node + 1 - 2, i] += sign
    c = np.full(p.n_patches, actuator_constant(p))

    def _basis(deriv: int) -> Callable[[np.ndarray], np.ndarray]:
        def basis(xs: np.ndarray) -> np.ndarray:
            return _evaluate(x, np.atleast_1d(np.asarray(xs, float)), deriv)
        basis.__doc__ = ("Hermite shape functions" if deriv == 0 else
                         f"x-derivative {deriv} of the Hermite shape functions") + \
            " at positions x [m], shape (len(x), n); at a node the element to the right is used."
        return basis

    info = dict(edges=x, element_mass=m_e, element_EI=EI_e, n_elements=ne,
                slope_basis=_basis(1), params=p)
    return StructuralModel(A=A, B=B, C=C, D_f=D_f, E=E, J0=J0, Phi=Phi, c=c, mu=p.mu,
                           bearing_friction=p.bearing_friction, l=p.l, r=p.r,
                           deflection_basis=_basis(0), curvature_basis=_basis(2),
                           kind="fem", clamped=bool(clamped), info=info)


def _evaluate(nodes: np.ndarray, xs: np.ndarray, deriv: int) -> np.ndarray:
    """Global Hermite basis (derivative ``deriv``) at xs [m], root DOFs removed: shape (len(xs), n)."""
    l = nodes[-1]
    tol = 1e-9 * l
    if xs.size and (xs.min() < -tol or xs.max() > l + tol):
        raise InvalidValue(f"positions [{xs.min()}, {xs.max()}] m: allowed within [0, l = {l}] m")
    xs = np.clip(xs, 0.0, l)
    ne = nodes.size - 1
    e = np.clip(np.searchsorted(nodes, xs, side="right") - 1, 0, ne - 1)
    h = nodes[e + 1] - nodes[e]
    Nloc = _hermite((xs - nodes[e]) / h, h, deriv)      # (k, 4)
    out = np.zeros((xs.size, 2 * nodes.size))
    cols = 2 * e[:, None] + np.arange(4)[None, :]
    np.put_along_axis(out, cols, Nloc, axis=1)
    return out[:, 2:]


# ---------------------------------------------------------------------------------------------
# Modal truncation, frequencies, statics, projections, strain
# ---------------------------------------------------------------------------------------------

def _clamped_modes(model: StructuralModel, K: int, vectors: bool):
    """K lowest solutions of E u = omega^2 A u, as the K largest of A u = (1/omega^2) E u.

    The inverse form is far better conditioned for the low modes: E of a fine mesh has condition
    number ~ (l/h)^4, and the direct form loses ~eps*cond of omega_1^2 (1e-5 relative at 320
    elements), the inverse form only ~eps*(omega_1/omega_K)^2-type errors.
    """
    n = model.n
    res = scipy.linalg.eigh(model.A, model.E, eigvals_only=not vectors,
                            subset_by_index=[n - K, n - 1])
    lam = res if not vectors else res[0]
    lam = lam[::-1]                                 # largest 1/omega^2 first = lowest omega first
    omega = 1.0 / np.sqrt(lam)
    if not vectors:
        return omega, None
    U = res[1][:, ::-1] / np.sqrt(lam)[None, :]     # U^T E U = diag(1/lam) -> U^T A U = I
    return omega, U


def _validate_count(name: str, k: int, upper: int) -> int:
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not (1 <= k <= upper):
        raise ParameterError(name, k, f"an integer with 1 <= {name} <= {upper}")
    return int(k)


def modal_truncation(model: StructuralModel, K: int) -> StructuralModel:
    """The model in the coordinates q of its K lowest clamped-beam modes, eta = U q (kind "fem-modal").

    Solves E u = omega^2 A u (bus held, Eq. 21 without rotation; computed in the better
    conditioned inverse form A u = omega^-2 E u), keeps the K lowest modes,
    mass-normalised (U^T A U = I, so A_r = I and E_r = diag(omega^2)), each signed so its tip
    deflection is >= 0. ``info`` holds "U" (n x K), "omega" [rad/s] and the parent's "edges".
    """
    K = _validate_count("K", K, model.n)
    omega, U = _clamped_modes(model, K, vectors=True)
    tip = model.tip_map() @ U
    U = U * np.where(tip < 0, -1.0, 1.0)[None, :]
    T = lambda M: U.T @ M @ U  # noqa: E731
    fd, fc = model.deflection_basis, model.curvature_basis
    info = {k: v for k, v in model.info.items() if k in ("edges", "params")}
    if "slope_basis" in model.info:
        fs = model.info["slope_basis"]
        info["slope_basis"] = lambda xs: fs(xs) @ U
    info.update(U=U, omega=omega, parent=model)
    return StructuralModel(A=T(model.A), B=T(model.B), C=U.T @ model.C, D_f=T(model.D_f),
                           E=T(model.E), J0=model.J0, Phi=U.T @ model.Phi, c=model.c.copy(),
                           mu=model.mu, bearing_friction=model.bearing_friction, l=model.l,
                           r=model.r, deflection_basis=lambda xs: fd(xs) @ U,
                           curvature_basis=lambda xs: fc(xs) @ U, kind="fem-modal",
                           clamped=model.clamped, info=info)


def clamped_frequencies(model: StructuralModel, k: int) -> np.ndarray:
    """First k natural frequencies [Hz] of the beam clamped at the root (bus held), from E u = w^2 A u."""
    k = _validate_count("k", k, model.n)
    return _clamped_modes(model, k, vectors=False)[0] / (2 * np.pi)


def static_deflection(model: StructuralModel, V: np.ndarray) -> np.ndarray:
    """Static coordinates eta of the clamped beam under patch voltages V [V], shape (n_patches,).

    Solves E eta = Phi diag(c) V (Eq. 63 at rest; the factor 2 of the two beams cancels with 2E).
    The deflection at x is ``model.deflection_basis(x) @ eta`` [m].
    """
    V = np.asarray(V, float).reshape(-1)
    if V.size != model.n_patches:
        raise InvalidValue(f"V has {V.size} entries: allowed {model.n_patches}, one per patch of the model")
    return scipy.linalg.solve(model.E, model.Phi @ (model.c * V), assume_a="pos")


def galerkin_projection(model: StructuralModel, galerkin_basis: Callable[[np.ndarray], np.ndarray],
                        l: float, n_quad: int = 8) -> np.ndarray:
    """P (N x n): least-squares Galerkin coordinates eta_g = P eta of the model's deflection field.

    Minimises int_0^l (phi(x)^T eta_g - psi(x)^T eta)^2 dx, so P = G^-1 int phi psi^T dx with
    G = int phi phi^T dx; ``galerkin_basis`` maps x [m] (k,) to phi values (k, N). Composite
    Gauss-Legendre with ``n_quad`` points on each FE element (model.info["edges"], else 200 equal
    intervals): exact on the piecewise-cubic psi, and accurate for smooth phi.
    """
    edges = np.asarray(model.info.get("edges", np.linspace(0.0, l, 201)), float)
    if not np.isclose(edges[-1], l, rtol=1e-9):
        raise InvalidValue(f"l = {l} m differs from the model's beam length (allowed: {edges[-1]} m)")
    gs, gw = np.polynomial.legendre.leggauss(int(n_quad))
    h = np.diff(edges)
    xq = (edges[:-1, None] + 0.5 * h[:, None] * (gs[None, :] + 1.0)).ravel()
    wq = (0.5 * h[:, None] * gw[None, :]).ravel()
    phi = np.asarray(galerkin_basis(xq), float)
    psi = model.deflection_basis(xq)
    G = phi.T @ (wq[:, None] * phi)
    R = phi.T @ (wq[:, None] * psi)
    return scipy.linalg.solve(G, R, assume_a="pos")


def root_strain_map(p: SasaParams, model: StructuralModel) -> np.ndarray:
    """Row vector s with root bending strain eps_root = s @ eta [1 per unit eta].

    Sign convention: eps = +y_o xi''(0), the axial strain of the outer fibre on the -xi side of the
    beam (with z the coordinate along +xi, eps(z) = -z xi''); positive = tension when the beam curves
    toward +xi. y_o = t_b / 2 on the bare root segment; if a patch covers the root, y_o is the larger
    distance from the neutral axis h_n (Eq. 5) to an outer surface, max(h_n, t_b + t_p - h_n).
    The root curvature is that of the first element (psi''(0^+)).
    """
    covered = any(q.start <= 1e-12 * p.l for q in p.patches)
    if covered:
        hn = neutral_axis(p)
        y_o = max(hn, p.t_b + p.t_p - hn)
    else:
        y_o = 0.5 * p.t_b
    return y_o * model.curvature_basis(np.array([0.0]))[0]
