"""The discretised spacecraft-beam model shared by the Galerkin and finite-element discretisations.

Any linear discretisation of the beam deflection, xi(x, t) = psi(x)^T eta(t), turns the ODE-PDE
system into the same nonlinear ODE (docs/model.md section 4, paper Eqs. 56-59) with the matrices below;
only the basis psi differs (Galerkin comparison functions, Eq. 55, or finite-element shape functions
and their modes). :class:`StructuralModel` holds those matrices; :mod:`sasa.dynamics` uses them.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Callable

import numpy as np

BasisFn = Callable[[np.ndarray], np.ndarray]
"""Maps positions x [m] (shape (k,)) to basis values, shape (k, n)."""


@dataclass(frozen=True, eq=False)
class StructuralModel:
    """Matrices of the discretised two-beam spacecraft (Eq. 59; every beam integral for ONE beam).

    Attributes:
        A: int m_R psi psi^T [kg-scaled], shape (n, n)
        B: int p psi' psi'^T, centrifugal tension p(x) = int_x^l m_R(s)(r + s) ds, shape (n, n)
        C: int m_R (x + r) psi, shape (n,)
        D_f: int psi psi^T, shape (n, n)
        E: int EI psi'' psi''^T (weak form), shape (n, n)
        J0: J_theta + 2 int m_R (x + r)^2 [kg m^2]
        Phi: input map, Phi[j, i] = psi_j'(l2i) - psi_j'(l1i) (Eq. 63), shape (n, n_patches)
        c: actuator constant of each patch [N m/V], shape (n_patches,)
        mu: Kelvin-Voigt damping constant [s]
        bearing_friction: viscous bus friction [N m s/rad]
        l, r: beam length and bus radius [m]
        deflection_basis: x -> psi(x), shape (k, n); xi(x) = deflection_basis(x) @ eta [m]
        curvature_basis: x -> psi''(x), shape (k, n) [1/m per unit eta]
        kind: "galerkin", "fem" or "fem-modal"
        clamped: True if the bus is held fixed (theta = 0; cantilever tests)
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D_f: np.ndarray
    E: np.ndarray
    J0: float
    Phi: np.ndarray
    c: np.ndarray
    mu: float
    bearing_friction: float
    l: float
    r: float
    deflection_basis: BasisFn
    curvature_basis: BasisFn
    kind: str = "galerkin"
    clamped: bool = False
    info: dict = field(default_factory=dict)

    @cached_property
    def S(self) -> np.ndarray:
        """A - B: how the deflection changes the bus inertia, m11 = J0 + 2 eta^T S eta (Eq. 56)."""
        return self.A - self.B

    @property
    def n(self) -> int:
        """Number of beam coordinates."""
        return self.A.shape[0]

    @property
    def n_patches(self) -> int:
        return self.Phi.shape[1]

    def input_matrix(self) -> np.ndarray:
        """Generalised force per volt on eta for both beams, 2 Phi diag(c) [N m/V per coordinate] (Eq. 63)."""
        return 2.0 * self.Phi * self.c[None, :]

    def tip_map(self) -> np.ndarray:
        """Row vector giving the tip deflection xi(l) = tip_map @ eta [m]."""
        return self.deflection_basis(np.array([self.l]))[0]
