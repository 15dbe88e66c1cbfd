"""Equations of motion of the bus + two beams (paper Eqs. 30, 56-58; docs/model.md section 4).

Generalised coordinates q = (theta, eta); the state of every function here is
y = [theta, eta (n), theta_dot, eta_dot (n)] with theta [rad] and eta in the model's coordinates
(Galerkin amplitudes [m], or finite-element / modal coordinates).

    M(eta) q_ddot + C_g(q, q_dot) q_dot + [b theta_dot; 2 E (eta + mu eta_dot)] = [0; Q],
    Q = 2 Phi diag(c) V,

with b the (optional) viscous bearing friction; a Coulomb bearing's torque is added by the plant's
stepper (:mod:`sasa.friction`). A clamped model holds theta = theta_dot = 0.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model import StructuralModel


def split_state(y: np.ndarray, n: int) -> tuple[float, np.ndarray, float, np.ndarray]:
    """(theta, eta, theta_dot, eta_dot) from a state vector of length 2n + 2."""
    return y[0], y[1:n + 1], y[n + 1], y[n + 2:]


def mass_matrix(model: StructuralModel, eta: np.ndarray) -> np.ndarray:
    """M(eta) = [[m11, 2C], [2C^T, 2A]], m11 = J0 + 2 eta^T (A - B) eta [kg m^2 ...] (Eq. 56)."""
    n = model.n
    M = np.empty((n + 1, n + 1))
    M[0, 0] = model.J0 + 2.0 * eta @ model.S @ eta
    M[0, 1:] = M[1:, 0] = 2.0 * model.C
    M[1:, 1:] = 2.0 * model.A
    return M


def coriolis_matrix(model: StructuralModel, eta: np.ndarray, theta_dot: float,
                    eta_dot: np.ndarray) -> np.ndarray:
    """C_g = [[2 eta_dot^T S eta, 2 theta_dot eta^T S], [-2 S eta theta_dot, 0]], S = A - B (Eq. 57)."""
    n = model.n
    Se = model.S @ eta
    Cg = np.zeros((n + 1, n + 1))
    Cg[0, 0] = 2.0 * eta_dot @ Se
    Cg[0, 1:] = 2.0 * theta_dot * Se
    Cg[1:, 0] = -2.0 * Se * theta_dot
    return Cg


def mass_matrix_rate(model: StructuralModel, eta: np.ndarray, eta_dot: np.ndarray) -> np.ndarray:
    """dM/dt = [[4 eta_dot^T S eta, 0], [0, 0]] (time derivative of Eq. 56)."""
    n = model.n
    Md = np.zeros((n + 1, n + 1))
    Md[0, 0] = 4.0 * eta_dot @ model.S @ eta
    return Md


def bus_inertia(model: StructuralModel, eta: np.ndarray) -> float:
    """m11 = J0 + 2 eta^T S eta [kg m^2], the bus entry of M(eta) (Eq. 56)."""
    return float(model.J0 + 2.0 * (eta @ model.S @ eta))


def angular_momentum(model: StructuralModel, y: np.ndarray) -> float:
    """z1 = m11 theta_dot + 2 C eta_dot, total angular momentum [kg m^2/s] (Eq. 30)."""
    n = model.n
    m11 = bus_inertia(model, y[1:n + 1])
    return float(m11 * y[n + 1] + 2.0 * (model.C @ y[n + 2:]))


def momentum_invariant(model: StructuralModel, y: np.ndarray) -> float:
    """I = z1 + b theta [kg m^2/s]: the angular momentum plus the bearing friction's angular
    impulse, constant along every solution of a free bus whatever the voltages (the patches'
    moments are internal; dz1/dt = -b theta_dot)."""
    return angular_momentum(model, y) + model.bearing_friction * float(y[0])


def energy(model: StructuralModel, y: np.ndarray) -> float:
    """Mechanical energy (1/2) q_dot^T M q_dot + eta^T E eta [J] (conserved for mu = 0, V = 0)."""
    _, eta, thd, etad = split_state(y, model.n)
    qd = np.concatenate([[thd], etad])
    return float(0.5 * qd @ mass_matrix(model, eta) @ qd + eta @ model.E @ eta)


class EquationsOfMotion:
    """Fast right-hand side of the nonlinear equations of motion for one model.

    M(eta) differs from M0 = M(0) by the rank-one term 2 eta^T S eta e1 e1^T, so M(eta)^-1 is applied
    with the Sherman-Morrison formula from a precomputed M0^-1: no linear solve per call.
    """

    def __init__(self, model: StructuralModel):
        self.model = model
        n = self.n = model.n
        self.S = model.S
        self.twoE = 2.0 * model.E
        self.mu = model.mu
        self.b = model.bearing_friction
        self.G = model.input_matrix()
        if model.clamped:
            self.M0inv = np.zeros((n + 1, n + 1))
            self.M0inv[1:, 1:] = np.linalg.inv(2.0 * model.A)
        else:
            self.M0inv = np.linalg.inv(mass_matrix(model, np.zeros(n)))
        self.w = self.M0inv[:, 0].copy()  # M0^-1 e1

    def forces(self, y: np.ndarray, V: np.ndarray) -> np.ndarray:
        """Right side f = -C_g q_dot - [b theta_dot; 2E(eta + mu eta_dot)] + [0; Q] (Eq. 58)."""
        n = self.n
        eta, thd, etad = y[1:n + 1], y[n + 1], y[n + 2:]
        Se = self.S @ eta
        f = np.empty(n + 1)
        f[0] = -4.0 * thd * (etad @ Se) - self.b * thd
        f[1:] = 2.0 * Se * thd * thd - self.twoE @ (eta + self.mu * etad) + self.G @ V
        return f

    def accelerations(self, y: np.ndarray, V: np.ndarray) -> np.ndarray:
        """q_ddot = M(eta)^-1 f (Eqs. 56-58)."""
        n = self.n
        eta = y[1:n + 1]
        f = self.forces(y, V)
        a = self.M0inv @ f
        if self.model.clamped:
            return a
        delta = 2.0 * eta @ self.S @ eta
        return a - self.w * (delta * a[0] / (1.0 + delta * self.w[0]))

    def rhs(self, t: float, y: np.ndarray, V: np.ndarray) -> np.ndarray:
        """dy/dt for state y = [theta, eta, theta_dot, eta_dot] under voltages V (usable by any integrator)."""
        n = self.n
        dy = np.empty(2 * n + 2)
        dy[:n + 1] = y[n + 1:]
        dy[n + 1:] = self.accelerations(y, V)
        return dy


def rhs(model: StructuralModel, t: float, y: np.ndarray, V: np.ndarray) -> np.ndarray:
    """dy/dt of the nonlinear equations of motion (Eqs. 56-58); see :class:`EquationsOfMotion`."""
    return EquationsOfMotion(model).rhs(t, y, V)


@dataclass(frozen=True)
class LinearModel:
    """Linearisation about rest (eta = 0, q_dot = 0): M q_ddot + D q_dot + K q = G V.

    M [kg m^2 ...], D (Kelvin-Voigt + bearing), K = diag(0, 2E), G = [0; 2 Phi diag(c)].
    """

    M: np.ndarray
    D: np.ndarray
    K: np.ndarray
    G: np.ndarray

    def state_space(self) -> tuple[np.ndarray, np.ndarray]:
        """(A_ss, B_ss) of x = [q, q_dot]: x_dot = A_ss x + B_ss V."""
        m = self.M.shape[0]
        Minv = np.linalg.inv(self.M)
        A = np.zeros((2 * m, 2 * m))
        A[:m, m:] = np.eye(m)
        A[m:, :m] = -Minv @ self.K
        A[m:, m:] = -Minv @ self.D
        B = np.zeros((2 * m, self.G.shape[1]))
        B[m:] = Minv @ self.G
        return A, B


def linearised(model: StructuralModel) -> LinearModel:
    """Linear model about rest (Eqs. 56-58 with eta = 0, q_dot = 0)."""
    n = model.n
    M = mass_matrix(model, np.zeros(n))
    K = np.zeros((n + 1, n + 1))
    K[1:, 1:] = 2.0 * model.E
    D = model.mu * K
    D[0, 0] = model.bearing_friction
    G = np.zeros((n + 1, model.n_patches))
    G[1:] = model.input_matrix()
    return LinearModel(M=M, D=D, K=K, G=G)


def clamped_frequencies(model: StructuralModel, k: int | None = None) -> np.ndarray:
    """Natural frequencies of the beam clamped to a fixed bus [Hz], lowest first (E v = w^2 A v)."""
    from scipy.linalg import eigh
    w2 = eigh(model.E, model.A, eigvals_only=True)
    f = np.sqrt(np.abs(w2)) / (2 * np.pi)
    return f[:k] if k else f


def free_modes(model: StructuralModel) -> tuple[np.ndarray, np.ndarray]:
    """Frequencies [Hz] and mode shapes (columns over q = (theta, eta)) of the free bus + two beams.

    The first mode is the rigid-body rotation (0 Hz); the others are the coupled flexible modes.
    """
    from scipy.linalg import eigh
    lin = linearised(model)
    w2, vecs = eigh(lin.K, lin.M)
    return np.sqrt(np.clip(w2, 0.0, None)) / (2 * np.pi), vecs


def bus_inertia_with_free_beams(model: StructuralModel) -> float:
    """m_s = J0 - 2 C A^-1 C^T, the bus inertia seen with the beam coordinates free [kg m^2] (docs/model.md section 6)."""
    return float(model.J0 - 2.0 * model.C @ np.linalg.solve(model.A, model.C))


def admissible_deflection_bound(model: StructuralModel) -> float:
    """Largest |eta| (2-norm) for which M(eta) is positive definite in every direction (Eqs. 31-32).

    M(eta) > 0 iff its Schur complement m_s + 2 eta^T (A - B) eta > 0; A - B is indefinite (the
    centrifugal foreshortening B outweighs A in stiff directions), so the envelope is
    |eta|^2 < m_s / (2 |lambda_min(A - B)|); +inf if A - B is positive semidefinite.
    """
    lam = float(np.linalg.eigvalsh(model.S).min())
    if lam >= 0:
        return float("inf")
    return float(np.sqrt(bus_inertia_with_free_beams(model) / (2.0 * -lam)))
