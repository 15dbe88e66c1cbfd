"""The SASA tracking controller (paper Eqs. 34-37, 63-67; docs/model.md section 5).

Reference attitude motion (Eqs. 34-35), reference beam motion from the unactuated bus equation
(Eq. 66, minimum-norm solution), the control signal tau (Eq. 67) and its least-squares allocation to
the driven patches' voltages with clipping to +-V_max (Eqs. 63-65). The controller's states are
(eta_r, eta_r_dot); :meth:`SasaController.advance` integrates them exactly over a step with the
inputs held (zero-order hold), which is what the controller FMU does.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .model import StructuralModel
from .params import ControlGains, ParameterError


@dataclass(frozen=True)
class ControlInputs:
    """Measured state and desired attitude: theta [rad], theta_dot [rad/s], eta [m], eta_dot [m/s],
    theta_d [rad], theta_d_dot [rad/s], theta_d_ddot [rad/s^2]."""

    theta: float
    theta_dot: float
    eta: np.ndarray
    eta_dot: np.ndarray
    theta_d: float
    theta_d_dot: float
    theta_d_ddot: float


@dataclass(frozen=True)
class ControlOutput:
    """One evaluation of the control law.

    V: patch voltages after clipping [V]; V_ls: least-squares voltages before clipping [V];
    tau: control signal on eta (Eq. 67) [N m per coordinate]; tau_applied: the realisable part
    2 Phi diag(c) V; theta_r_dot [rad/s], theta_r_ddot [rad/s^2] (Eqs. 34-35); s_theta [rad/s];
    s_eta [m/s]; eta_r_ddot [m/s^2] (Eq. 66); saturated: any |V| clipped; lyapunov: (1/2) q_s^T M q_s [J].
    """

    V: np.ndarray
    V_ls: np.ndarray
    tau: np.ndarray
    tau_applied: np.ndarray
    theta_r_dot: float
    theta_r_ddot: float
    s_theta: float
    s_eta: np.ndarray
    eta_r_ddot: np.ndarray
    saturated: bool
    lyapunov: float


def reference_attitude_rate(gains: ControlGains, theta: float, theta_dot: float, theta_d: float,
                            theta_d_dot: float, theta_d_ddot: float) -> tuple[float, float]:
    """theta_r_dot = theta_d_dot - lambda (theta - theta_d); theta_r_ddot likewise (Eqs. 34-35)."""
    lam = gains.lambda_theta
    return theta_d_dot - lam * (theta - theta_d), theta_d_ddot - lam * (theta_dot - theta_d_dot)


METRICS = ("euclidean", "mass")
"""Named metrics of Eq. 66 and Eqs. 63-65 (docs/model.md section 11): "euclidean", the paper's
(W = I in the design coordinates), and "mass", the coordinate-free kinetic-energy metric W = A."""


def metric_matrix(model: StructuralModel, metric: str | np.ndarray) -> np.ndarray | None:
    """The SPD matrix W on the design coordinates eta for ``metric`` (None for "euclidean", W = I).

    metric: "euclidean", "mass" (W = A = int m_R psi psi^T) or an explicit SPD (n, n) array
    (e.g. :func:`pullback_metric`). |d eta|_W^2 = d eta^T W d eta [m^2-scaled].
    """
    if isinstance(metric, str):
        if metric == "euclidean":
            return None
        if metric == "mass":
            return np.array(model.A, dtype=float)
        raise ParameterError("metric", metric, f"one of {METRICS} or an SPD matrix")
    W = np.asarray(metric, dtype=float)
    if W.shape != (model.n, model.n) or not np.allclose(W, W.T, rtol=1e-12, atol=0.0):
        raise ParameterError("metric", f"array of shape {W.shape}", f"a symmetric ({model.n}, {model.n}) matrix")
    try:
        np.linalg.cholesky(W)
    except np.linalg.LinAlgError:
        raise ParameterError("metric", "matrix", "positive definite") from None
    return 0.5 * (W + W.T)


def pullback_metric(model: StructuralModel, reference: StructuralModel, edges: np.ndarray,
                    complement_weight: float = 1e3, regularisation: float = 1e-9,
                    n_points: int = 24) -> np.ndarray:
    """The reference model's Euclidean metric pulled back to ``model``'s coordinates eta.

    W = P^T P + s (w Q^T A Q + r A), s = tr(P^T P) / tr(A). P maps eta to the reference coordinates
    by the L2 least-squares fit of the deflection, R maps back (:func:`sasa.plant.basis_change` over
    ``edges`` [m]), Q = I - R P is what the reference basis cannot represent. For a deflection the
    reference basis represents, |eta|_W = |P eta|: the metric of the paper's law written in the
    reference (e.g. Galerkin-4) coordinates. The complement costs w (large: the minimum-norm Eq. 66
    stays in the reference span); r keeps W definite.
    """
    from .plant import basis_change
    P = basis_change(model.deflection_basis, reference.deflection_basis, edges, n_points)
    R = basis_change(reference.deflection_basis, model.deflection_basis, edges, n_points)
    Q = np.eye(model.n) - R @ P
    G = P.T @ P
    s = np.trace(G) / np.trace(model.A)
    G = G + s * (complement_weight * (Q.T @ model.A @ Q) + regularisation * model.A)
    return 0.5 * (G + G.T)


def allocation_matrix(model: StructuralModel, drive: np.ndarray,
                      W: np.ndarray | None = None) -> np.ndarray:
    """Least-squares map tau -> V over the driven patches, padded with zero rows for undriven
    patches, shape (n_patches, n) [V per unit tau] (Eqs. 63-65).

    W None: the paper's (2 Phi_a diag(c_a))^+ (Euclidean residual). W given: the residual of the
    generalised force tau (a covector) weighted by W^-1, V = (B^T W^-1 B)^+ B^T W^-1 tau with
    B = 2 Phi_a diag(c_a): invariant under eta -> T eta' when W -> T^T W T.
    """
    P = np.zeros((model.n_patches, model.n))
    if drive.any():
        B = model.input_matrix()[:, drive]
        if W is None:
            P[drive] = np.linalg.pinv(B)
        else:
            WiB = np.linalg.solve(W, B)                         # W^-1 B
            P[drive] = np.linalg.pinv(B.T @ WiB) @ WiB.T        # (B^T W^-1 B)^+ B^T W^-1
    return P


def allocate_voltages(model: StructuralModel, tau: np.ndarray, drive: np.ndarray,
                      V_max: float) -> tuple[np.ndarray, np.ndarray, bool]:
    """Least-squares voltages of the driven patches for tau, clipped to +-V_max (Eqs. 63-65).

    Returns (V clipped, V before clipping, saturated) [V]; undriven patches get 0 V.
    """
    V_ls = allocation_matrix(model, drive) @ tau
    V = np.clip(V_ls, -V_max, V_max)
    return V, V_ls, bool(np.any(np.abs(V_ls) > V_max))


class SasaController:
    """Stateful SASA controller over a structural model (its OWN model: it may differ from the plant's).

    State: eta_r [m], eta_r_dot [m/s] (reference beam motion), starting at 0.
    metric: the metric W of the minimum-norm Eq. 66 and of the allocation (Eqs. 63-65), see
    :func:`metric_matrix`; "euclidean" (the paper's, default) or "mass" (coordinate-free) or a matrix.
    """

    def __init__(self, model: StructuralModel, gains: ControlGains, drive: Sequence[bool],
                 V_max: float, metric: str | np.ndarray = "euclidean"):
        if not (V_max > 0 and math.isfinite(V_max)):
            raise ParameterError("V_max", V_max, "a finite value > 0")
        drive = np.asarray(drive, dtype=bool)
        if drive.shape != (model.n_patches,):
            raise ParameterError("drive", drive.tolist(), f"{model.n_patches} booleans, one per patch")
        self.model, self.gains, self.drive, self.V_max = model, gains, drive, float(V_max)
        self.S = model.S
        self.twoC = 2.0 * model.C
        self.W = metric_matrix(model, metric)
        self.metric = metric if isinstance(metric, str) else "matrix"
        if self.W is None:
            self.C_pinv = self.twoC / (self.twoC @ self.twoC)   # Moore-Penrose inverse of the row 2C
        else:                                   # W-minimum-norm right inverse W^-1 2C^T / (2C W^-1 2C^T)
            WiC = np.linalg.solve(self.W, self.twoC)
            self.C_pinv = WiC / (self.twoC @ WiC)
        self.allocation = allocation_matrix(model, drive, self.W)
        self.twoA = 2.0 * model.A
        self.twoE = 2.0 * model.E
        self.input_matrix = model.input_matrix()
        self._twoA_Cpinv = self.twoA @ self.C_pinv      # 2A eta_r_ddot per unit of Eq. 66's rhs
        self._KxiDf = gains.K_xi * model.D_f
        n = model.n
        self.eta_r = np.zeros(n)
        self.eta_r_dot = np.zeros(n)
        self._last: ControlInputs | None = None

    # -- the law --------------------------------------------------------------------------
    def _bus_terms(self, u: ControlInputs) -> tuple[float, float, np.ndarray, np.ndarray]:
        """m11, c11, c12 (row) and S eta of M and C_g at the measured state (Eqs. 56-57)."""
        Se = self.S @ u.eta
        m11 = self.model.J0 + 2.0 * u.eta @ Se
        return m11, 2.0 * u.eta_dot @ Se, 2.0 * u.theta_dot * Se, Se

    def reference_beam_acceleration(self, u: ControlInputs, eta_r_dot: np.ndarray) -> np.ndarray:
        """Minimum-norm (in the metric W) eta_r_ddot of 2C eta_r_ddot + c12 eta_r_dot = K_theta l s_theta
        - m11 theta_r_ddot - c11 theta_r_dot (Eq. 66) [m/s^2]."""
        g = self.gains
        thr_d, thr_dd = reference_attitude_rate(g, u.theta, u.theta_dot, u.theta_d, u.theta_d_dot,
                                                u.theta_d_ddot)
        m11, c11, c12, _ = self._bus_terms(u)
        s_theta = u.theta_dot - thr_d
        rhs = g.K_theta * self.model.l * s_theta - m11 * thr_dd - c11 * thr_d
        return self.C_pinv * (rhs - c12 @ eta_r_dot)

    def law(self, u: ControlInputs, eta_r_dot: np.ndarray) -> ControlOutput:
        """The control law at controller state eta_r_dot (Eqs. 34-35, 66-67, 63-65)."""
        g, m = self.gains, self.model
        thr_d, thr_dd = reference_attitude_rate(g, u.theta, u.theta_dot, u.theta_d, u.theta_d_dot,
                                                u.theta_d_ddot)
        Se = self.S @ u.eta
        m11 = m.J0 + 2.0 * float(u.eta @ Se)                   # Eq. 56
        c11, c12 = 2.0 * float(u.eta_dot @ Se), 2.0 * u.theta_dot * Se   # Eq. 57
        s_theta = u.theta_dot - thr_d
        s_eta = u.eta_dot - eta_r_dot
        rhs = g.K_theta * m.l * s_theta - m11 * thr_dd - c11 * thr_d
        a_r = rhs - float(c12 @ eta_r_dot)
        eta_r_ddot = self.C_pinv * a_r                                   # Eq. 66, minimum W-norm
        tau = (self.twoC * thr_dd + self._twoA_Cpinv * a_r - 2.0 * Se * (u.theta_dot * thr_d)  # Eq. 67
               + g.delta * (self.twoE @ (u.eta + m.mu * u.eta_dot)) - self._KxiDf @ s_eta)
        V_ls = self.allocation @ tau                                     # Eqs. 63-65
        V = np.minimum(np.maximum(V_ls, -self.V_max), self.V_max)       # the +-V_max limit
        # V_L = (1/2) q_s^T M q_s with M of Eq. 56
        lyap = 0.5 * (m11 * s_theta * s_theta + 2.0 * s_theta * float(self.twoC @ s_eta)
                      + float(s_eta @ (self.twoA @ s_eta)))
        return ControlOutput(V=V, V_ls=V_ls, tau=tau, tau_applied=self.input_matrix @ V,
                             theta_r_dot=thr_d, theta_r_ddot=thr_dd, s_theta=s_theta, s_eta=s_eta,
                             eta_r_ddot=eta_r_ddot, saturated=float(np.abs(V_ls).max()) > self.V_max,
                             lyapunov=lyap)

    # -- stateful use (FMU) ------------------------------------------------------------------
    def compute(self, theta: float, theta_dot: float, eta: np.ndarray, eta_dot: np.ndarray,
                theta_d: float, theta_d_dot: float, theta_d_ddot: float) -> ControlOutput:
        """Evaluate the law at the current controller state; remember the inputs for :meth:`advance`."""
        self.hold_inputs(theta, theta_dot, eta, eta_dot, theta_d, theta_d_dot, theta_d_ddot)
        return self.law(self._last, self.eta_r_dot)

    def hold_inputs(self, theta: float, theta_dot: float, eta: np.ndarray, eta_dot: np.ndarray,
                    theta_d: float, theta_d_dot: float, theta_d_ddot: float) -> None:
        """Remember the inputs that :meth:`advance` holds over the next step, without evaluating the law."""
        self._last = ControlInputs(float(theta), float(theta_dot), np.array(eta, dtype=float),
                                   np.array(eta_dot, dtype=float), float(theta_d),
                                   float(theta_d_dot), float(theta_d_ddot))

    @property
    def held_inputs(self) -> ControlInputs | None:
        """The inputs remembered by :meth:`compute` / :meth:`hold_inputs` (None before any)."""
        return self._last

    def advance(self, h: float) -> None:
        """Integrate (eta_r, eta_r_dot) over h [s] with the last inputs held, exactly.

        With inputs held, Eq. 66 reads x' = a + u v^T x (x = eta_r_dot, u = (2C)^+, v = -c12^T,
        a = u * rhs): a rank-one linear ODE with the closed form below (lambda = v . u).
        """
        if self._last is None or h <= 0:
            return
        u_in, g = self._last, self.gains
        thr_d, thr_dd = reference_attitude_rate(g, u_in.theta, u_in.theta_dot, u_in.theta_d,
                                                u_in.theta_d_dot, u_in.theta_d_ddot)
        Se = self.S @ u_in.eta
        m11 = self.model.J0 + 2.0 * float(u_in.eta @ Se)
        rhs = (g.K_theta * self.model.l * (u_in.theta_dot - thr_d) - m11 * thr_dd
               - 2.0 * float(u_in.eta_dot @ Se) * thr_d)
        v = -2.0 * u_in.theta_dot * Se             # -c12
        uvec = self.C_pinv                         # a = uvec * rhs, so v . a = lam * rhs
        lam = float(v @ uvec)
        p1, p2, p3 = _phi123(lam * h)
        x0 = self.eta_r_dot
        vx = float(v @ x0)
        va = lam * rhs
        self.eta_r = self.eta_r + h * x0 + uvec * (0.5 * h * h * rhs + h * h * p2 * vx + h**3 * p3 * va)
        self.eta_r_dot = x0 + uvec * (h * rhs + h * p1 * vx + h * h * p2 * va)

    def reset(self) -> None:
        """Controller states back to 0, no remembered inputs."""
        self.eta_r = np.zeros(self.model.n)
        self.eta_r_dot = np.zeros(self.model.n)
        self._last = None

    def get_state(self) -> np.ndarray:
        """[eta_r, eta_r_dot, has_last, last inputs...] as one float array (for FMU state)."""
        n = self.model.n
        last = np.full(2 * n + 6, np.nan)
        has = 0.0
        if self._last is not None:
            u = self._last
            has = 1.0
            last = np.concatenate([[u.theta, u.theta_dot], u.eta, u.eta_dot,
                                   [u.theta_d, u.theta_d_dot, u.theta_d_ddot, 0.0]])
        return np.concatenate([self.eta_r, self.eta_r_dot, [has], last])

    def set_state(self, s: np.ndarray) -> None:
        n = self.model.n
        s = np.asarray(s, dtype=float)
        self.eta_r, self.eta_r_dot = s[:n].copy(), s[n:2 * n].copy()
        if s[2 * n] == 1.0:
            L = s[2 * n + 1:]
            self._last = ControlInputs(L[0], L[1], L[2:2 + n].copy(), L[2 + n:2 + 2 * n].copy(),
                                       L[2 + 2 * n], L[3 + 2 * n], L[4 + 2 * n])
        else:
            self._last = None


def _phi123(z: float) -> tuple[float, float, float]:
    """phi_1, phi_2, phi_3 of a scalar: (e^z - 1)/z, (e^z - 1 - z)/z^2, (e^z - 1 - z - z^2/2)/z^3."""
    if abs(z) < 1e-3:
        return (1 + z / 2 + z * z / 6 + z**3 / 24,
                0.5 + z / 6 + z * z / 24 + z**3 / 120,
                1 / 6 + z / 24 + z * z / 120 + z**3 / 720)
    e = math.exp(z)
    return (e - 1) / z, (e - 1 - z) / z**2, (e - 1 - z - z * z / 2) / z**3


def sliding_decay_rates(model: StructuralModel, gains: ControlGains) -> np.ndarray:
    """Decay rates [1/s] of the sliding variables q_s with full cancellation and tau fully realised.

    The closed loop is then M q_s_dot + C_g q_s = -K_s q_s with K_s = diag(K_theta l, K_xi D_f), so
    V_L = (1/2) q_s^T M q_s decreases (V_L_dot = -q_s^T K_s q_s) and, about rest, q_s decays with the
    generalised eigenvalues of (K_s, M(0)), returned ascending. theta - theta_d then converges at
    rate min(lambda_theta, smallest of these): faster than lambda_theta only if K_xi is large enough.
    """
    from scipy.linalg import eigh
    n = model.n
    K = np.zeros((n + 1, n + 1))
    K[0, 0] = gains.K_theta * model.l
    K[1:, 1:] = gains.K_xi * model.D_f
    M = np.empty((n + 1, n + 1))
    M[0, 0], M[0, 1:], M[1:, 0], M[1:, 1:] = model.J0, 2 * model.C, 2 * model.C, 2 * model.A
    return np.sort(eigh(K, M, eigvals_only=True))
