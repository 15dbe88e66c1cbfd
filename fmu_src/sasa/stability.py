"""Sampled-data stability of the SASA loop: plant + controller coupled at communication points.

The continuous closed loop has a real pole near -K_theta l / m_s (docs/model.md section 6); a controller
sampled with zero-order hold (ZOH) over a period T is stable only if T times that pole is of order
one. This module linearises the loop about a point (rest, or a given state) and discretises it
EXACTLY over T, in the orderings a fixed-step co-simulation master offers, so that
x_{k+1} = Phi(T) x_k; the spectral radius of Phi, with the structural unit eigenvalues removed,
decides stability.

Ingredients (all exact for a linear system; about rest the nonlinear terms of the plant and the
law are quadratic, so the linearisation there is exact to first order):

* plant: y' = A y + B V, y = [theta, eta, theta_dot, eta_dot] (2N+2); ZOH over T with one
  augmented matrix exponential: Ad = e^{AT}, Bd = int_0^T e^{As} ds B (:func:`zoh`). This is what
  the plant FMU does (it integrates with V held, the linear part exactly).
* controller law: V = Ly y + Le eta_r_dot (+ reference terms, which do not affect stability),
  the unclipped least-squares allocation of tau (Eqs. 63-67). Ly, Le come from central finite
  differences of :meth:`sasa.control.SasaController.law` about the point (exact to round-off at
  rest, where the law is linear up to quadratic terms).
* controller state: eta_r_dot_{k+1} = F eta_r_dot_k + G y_in, the exact update of
  :meth:`SasaController.advance` with its inputs y_in held over T (finite differences of that
  closed form about the point; at rest F = I, G = T d(eta_r_ddot)/dy). eta_r itself is not read by
  the law: it is an output-only integrator with N eigenvalues exactly 1 that say nothing about the
  loop, and is left out of the state (the quotient by its invariant subspace, which is exact because
  nothing depends on it).

Coupling orderings (``scheme``), with y_k the plant outputs and V_k the voltages the plant holds
over [t_k, t_k+1]:

* ``"sampled"``: ideal sampled-data loop (:func:`sasa.simulate.simulate_closed_loop` with a sample
  period): V_k = L(y_k, e_k), e_{k+1} = F e_k + G y_k.
* ``"gauss-seidel"``: the master's Gauss-Seidel with the plant stepped before the controller (the
  paper scenarios): the controller's inputs are the plant outputs at t_{k+1} when it steps, so
  V_k = L(y_k, e_k), e_{k+1} = F e_k + G y_{k+1}.
* ``"gauss-seidel-controller-first"``: controller stepped first: e_{k+1} = F e_k + G y_k and the
  voltages read after its step are V_k = L(y_k, e_{k+1}).
* ``"jacobi"``: every FMU steps from the values exchanged at t_k; the plant holds the voltages read
  at the end of the previous step, V_k = L(y_{k-1}, e_k): one step of extra delay (the state then
  includes V).
* ``"implicit"``: the master :mod:`sasa.cosim.implicit` as it runs by default: the plant ramps
  its voltages from V_k = L(y_k, e_k) to V_{k+1} = L(y_{k+1}, e_{k+1}) over the step (first-order
  hold through ``V_rate``, :func:`foh`), the controller advances with its inputs held at
  (1 - theta) y_k + theta y_{k+1}; the coupling equations are solved (here exactly).
* ``"implicit-hold"``: the same master with ``input_rates = false``: the plant holds
  U_k = (1 - theta) L(y_k, e_k) + theta L(y_{k+1}, e_{k+1}).

The sampled-data realisation (:class:`sasa.sampled.SampledController`, the mean voltage of a
prediction of the controller's model over the period) is a discrete controller of its own,
V_k = Ky y_k + Ke e_k (+ Kv V_{k-1} with delay compensation), e_{k+1} = Fy y_k + Fe e_k (+ Fv
V_{k-1}); its matrices are central differences of the implementation's own
:meth:`~sasa.sampled.SampledController.predict` at rest (linear plus quadratic there: exact to
round-off). Its orderings (:func:`sampled_data_matrix`):

* ``"sampled-data"``: Gauss-Seidel, either order: the plant holds over [t_k, t_k+1] the sample
  taken from y_k (the FMU takes the sample at doStep from the inputs it then has, and outputs it
  until the inputs change, :mod:`sasa.sampled`): the ideal sampled loop.
* ``"sampled-data-jacobi"``: the sample from y_k reaches the plant one period late (held over
  [t_k+1, t_k+2]), with ``sample_delay = 0`` (no compensation).
* ``"sampled-data-jacobi-compensated"``: the same host with ``sample_delay = 1``: the controller
  first propagates y_k over one period under the voltage the plant holds meanwhile.

Structural invariants
---------------------
The voltages act on the beams only (an internal torque), so the total angular momentum
z1 = m11 theta_dot + 2 C eta_dot (Eq. 30) is conserved whatever V: its gradient w1 is a left null
vector of [A B]. Its integral w2 (w2 A = w1, w2 B = 0; at rest w2 y = J0 theta + 2 C eta, the
"angle of the total momentum") moves only with z1. Because they do not see V, for every coupling
and every controller w1 Phi = w1 and w2 Phi = w2 + T w1 exactly: a Jordan block at 1 that is a
property of the plant (a free-floating spacecraft cannot change its total momentum with internal
actuators), not of the sampling. :func:`structural_invariants` finds them numerically as the left
null space of [A B] (SVD) and its integral chain; :func:`reduced_spectrum` restricts Phi to their
common kernel ker W, which Phi maps into itself, and returns the remaining eigenvalues. Their
spectral radius is the stability margin reported everywhere here (``rho``); ``rho_full`` is the
radius of the whole Phi (1 whenever the invariants are present). With bearing friction z1 decays,
[A B] has no left null vector and nothing is removed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable, Sequence

import numpy as np
from scipy.linalg import expm, null_space

from .control import ControlInputs, SasaController
from .dynamics import EquationsOfMotion, linearised
from .errors import InvalidValue
from .model import StructuralModel
from .params import ControlGains, SasaParams
from .schemes import SAMPLED_DATA_SCHEMES, SCHEMES  # noqa: F401  (re-exported)

GAIN_NAMES = ("lambda_theta", "K_theta", "K_xi")


# ----------------------------------------------------------------------------------------------
# generic sampled-data machinery


def zoh(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation: (e^{AT}, int_0^T e^{As} ds B) from one expm."""
    n, m = A.shape[0], B.shape[1]
    big = np.zeros((n + m, n + m))
    big[:n, :n] = A * T
    big[:n, n:] = B * T
    ex = expm(big)
    return ex[:n, :n], ex[:n, n:]


def foh(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact first-order-hold discretisation: y1 = Ad y0 + B0 u0 + B1 u1 for an input ramping
    linearly from u0 to u1 over T (B0 = T phi1 B - T phi2 B, B1 = T phi2 B), from one expm."""
    n, m = A.shape[0], B.shape[1]
    big = np.zeros((n + 2 * m, n + 2 * m))
    big[:n, :n] = A * T
    big[:n, n:n + m] = B * T
    big[n:n + m, n + m:] = np.eye(m)
    ex = expm(big)
    P1B, P2B = ex[:n, n:n + m], ex[:n, n + m:]     # T phi1(AT) B and T phi2(AT) B
    return ex[:n, :n], P1B - P2B, P2B


def closed_loop_matrix(Ad: np.ndarray, Bd: np.ndarray, Ly: np.ndarray, Le: np.ndarray,
                       F: np.ndarray, G: np.ndarray, scheme: str = "gauss-seidel",
                       theta: float = 0.5, Bd1: np.ndarray | None = None) -> np.ndarray:
    """Phi of one communication step for a discretised plant (Ad, Bd) and a linear controller.

    Controller: output V = Ly y + Le e, state update e+ = F e + G y_in (y_in: the inputs held over
    the step). State x = [y, e] (and [y, e, V] for "jacobi"). See the module docstring for the
    orderings. Shapes: Ad (ny, ny), Bd (ny, nu), Ly (nu, ny), Le (nu, ne), F (ne, ne), G (ne, ny).
    """
    ny, nu = Bd.shape
    ne = F.shape[0]
    Ly, Le = np.asarray(Ly, float).reshape(nu, ny), np.asarray(Le, float).reshape(nu, ne)
    F, G = np.asarray(F, float).reshape(ne, ne), np.asarray(G, float).reshape(ne, ny)
    if scheme == "sampled":
        Y = np.hstack([Ad + Bd @ Ly, Bd @ Le])
        E = np.hstack([G, F])
        return np.vstack([Y, E])
    if scheme == "gauss-seidel":
        Y = np.hstack([Ad + Bd @ Ly, Bd @ Le])
        E = np.hstack([np.zeros((ne, ny)), F]) + G @ Y
        return np.vstack([Y, E])
    if scheme == "gauss-seidel-controller-first":
        E = np.hstack([G, F])
        V = np.hstack([Ly, np.zeros((nu, ne))]) + Le @ E
        Y = np.hstack([Ad, np.zeros((ny, ne))]) + Bd @ V
        return np.vstack([Y, E])
    if scheme == "jacobi":
        n = ny + ne + nu
        P = np.zeros((n, n))
        P[:ny, :ny], P[:ny, ny + ne:] = Ad, Bd
        P[ny:ny + ne, :ny], P[ny:ny + ne, ny:ny + ne] = G, F
        P[ny + ne:, :ny] = Ly + Le @ G
        P[ny + ne:, ny:ny + ne] = Le @ F
        return P
    if scheme == "implicit":
        # first-order hold: y1 = Ad y + Bd U0 + Bd1 U1 with U0 = Ly y + Le e (the law at t_k),
        # U1 = Ly y1 + Le e1, e1 = F e + G ((1-th) y + th y1): solve for U1.
        if Bd1 is None:
            raise InvalidValue("Bd1 = None: scheme 'implicit' (first-order hold) needs it (allowed: the "
                               "first-order-hold input matrix, see foh)")
        th = float(theta)
        Bd1 = np.asarray(Bd1, float).reshape(ny, nu)
        U0 = np.hstack([Ly, Le])
        S = np.eye(nu) - Ly @ Bd1 - th * Le @ G @ Bd1
        Ry = Ly @ Ad + (1 - th) * Le @ G + th * Le @ G @ Ad
        R = np.hstack([Ry, Le @ F]) + (Ly @ Bd + th * Le @ G @ Bd) @ U0
        U1 = np.linalg.solve(S, R)
        Y = np.hstack([Ad, np.zeros((ny, ne))]) + Bd @ U0 + Bd1 @ U1
        E = np.hstack([(1 - th) * G, F]) + th * G @ Y
        return np.vstack([Y, E])
    if scheme == "implicit-hold":
        th = float(theta)
        # U = (1-th) (Ly y + Le e) + th (Ly y1 + Le e1), y1 = Ad y + Bd U,
        # e1 = F e + G ((1-th) y + th y1): solve the linear coupling equations for U.
        S = np.eye(nu) - th * Ly @ Bd - th * th * Le @ G @ Bd
        Ry = (1 - th) * Ly + th * Ly @ Ad + th * (1 - th) * Le @ G + th * th * Le @ G @ Ad
        Re = (1 - th) * Le + th * Le @ F
        U = np.linalg.solve(S, np.hstack([Ry, Re]))
        Y = np.hstack([Ad, np.zeros((ny, ne))]) + Bd @ U
        E = np.hstack([(1 - th) * G, F]) + th * G @ Y
        return np.vstack([Y, E])
    raise InvalidValue(f"scheme = {scheme!r}: allowed one of {SCHEMES}")


def sampled_data_matrix(Ad: np.ndarray, Bd: np.ndarray, K: np.ndarray, F: np.ndarray,
                        scheme: str = "sampled-data") -> np.ndarray:
    """Phi of one period for a discretised plant (Ad, Bd) under a discrete controller
    [V; e+] = [K; F] [y; e; V_held] (K (nu, ny+ne+nu), F (ne, ny+ne+nu); the V_held columns are 0
    without delay compensation). State [y, e] for "sampled-data", [y, e, V] (V: the voltage the
    plant holds over the period) for the Jacobi schemes."""
    ny, nu = Bd.shape
    ne = F.shape[0]
    Ky, Ke, Kv = K[:, :ny], K[:, ny:ny + ne], K[:, ny + ne:]
    Fy, Fe, Fv = F[:, :ny], F[:, ny:ny + ne], F[:, ny + ne:]
    if scheme == "sampled-data":
        return np.vstack([np.hstack([Ad + Bd @ Ky, Bd @ Ke]), np.hstack([Fy, Fe])])
    if scheme in ("sampled-data-jacobi", "sampled-data-jacobi-compensated"):
        return np.vstack([np.hstack([Ad, np.zeros((ny, ne)), Bd]),
                          np.hstack([Fy, Fe, Fv]),
                          np.hstack([Ky, Ke, Kv])])
    raise InvalidValue(f"scheme = {scheme!r}: allowed one of {SAMPLED_DATA_SCHEMES}")


def sampled_data_linearisation(sc, ny: int, to_galerkin: np.ndarray | None = None
                               ) -> tuple[np.ndarray, np.ndarray]:
    """(K, F) of a :class:`sasa.sampled.SampledController` about rest: central differences of
    its predict over [y (plant coordinates, ny), e, V_held] (V_held only if sc.delay), the
    controller state e being eta_r_dot, and for hold = "model" also the internal model's plant
    state y_model (2N + 2, the controller's coordinates)."""
    N = sc.N
    n = (ny - 2) // 2
    P = np.eye(n) if to_galerkin is None else np.asarray(to_galerkin, float)
    nu = sc.np
    nv = nu if sc.delay else 0
    nm = 2 * N + 2 if sc.hold == "model" else 0
    zero_r = np.zeros(N)

    def f(x: np.ndarray) -> np.ndarray:
        y = x[:ny]
        u = ControlInputs(float(y[0]), float(y[n + 1]), P @ y[1:n + 1], P @ y[n + 2:], 0.0, 0.0, 0.0)
        o = sc.predict(u, x[ny:ny + N], zero_r, x[ny + N + nm:] if nv else None,
                       x[ny + N:ny + N + nm] if nm else None)
        return np.concatenate([o.V_ls, o.eta_r_dot] + ([o.y_model] if nm else []))

    ymscale = np.concatenate([[1e-3], np.full(N, 1e-5), [1e-1], np.full(N, 1e-3)])
    scale = np.concatenate([[1e-3], np.full(n, 1e-5), [1e-1], np.full(n, 1e-3), np.full(N, 1e-3),
                            ymscale if nm else np.zeros(0), np.ones(nv)])
    J = _fd_jacobian(f, np.zeros(ny + N + nm + nv), 1e-6 * scale)
    J = np.hstack([J, np.zeros((J.shape[0], nu - nv))])     # V_held columns 0 without compensation
    return J[:nu], J[nu:]


def left_null_space(M: np.ndarray, rtol: float = 1e-10) -> np.ndarray:
    """Rows w with w M = 0 (SVD after scaling each row of M by its largest entry, so that
    equations in mixed units weigh alike); shape (k, M.shape[0])."""
    r = np.abs(M).max(axis=1)
    r = np.where(r > 0, r, 1.0)
    u, sv, _ = np.linalg.svd(M / r[:, None])
    tol = rtol * (sv[0] if sv.size and sv[0] > 0 else 1.0)
    rank = int(np.sum(sv > tol))
    W = u[:, rank:].T / r[None, :]
    return W / np.linalg.norm(W, axis=1, keepdims=True) if W.size else W.reshape(0, M.shape[0])


def structural_invariants(A: np.ndarray, B: np.ndarray, rtol: float = 1e-10) -> np.ndarray:
    """Rows W of the linear functionals of y conserved under any input, and their integrals.

    w1: left null space of [A B] (w A = 0, w B = 0: conserved whatever V); for each, the integral
    w2 with w2 A = w1, w2 B = 0 when it exists (a Jordan chain). Returns W of shape (m, ny) with
    rows [w1..., w2...]; m = 0 when there is none.
    """
    ny = A.shape[0]
    AB = np.hstack([A, B])
    W1 = left_null_space(AB, rtol)
    if W1.shape[0] == 0:
        return np.zeros((0, ny))
    rows = [W1]
    chain = []
    for w1 in W1:
        # w2 [A B] = [w1 0]
        rhs = np.concatenate([w1, np.zeros(B.shape[1])])
        sol, *_ = np.linalg.lstsq(AB.T, rhs, rcond=None)
        if np.linalg.norm(sol @ AB - rhs) <= 1e-8 * np.linalg.norm(rhs):
            chain.append(sol)
    if chain:
        rows.append(np.array(chain))
    return np.vstack(rows)


def controller_invariants(F: np.ndarray, G: np.ndarray, rtol: float = 1e-10) -> np.ndarray:
    """Rows p of the functionals of the controller state that its update never moves:
    p (F - I) = 0 and p G = 0 (whatever the inputs). For the SASA controller these are the N - 1
    directions of eta_r_dot orthogonal to C: Eq. 66 fixes only the component of eta_r_ddot along
    C (minimum-norm solution), so the others keep their initial value (0) forever."""
    ne = F.shape[0]
    if ne == 0:
        return np.zeros((0, 0))
    return left_null_space(np.hstack([F - np.eye(ne), G]), rtol)


@dataclass(frozen=True)
class Spectrum:
    """Eigenvalues of one Phi: ``eigenvalues`` without the structural invariants, ``invariant``
    the removed ones (exactly 1 here), ``residual`` = ||W Phi - J W|| / ||W|| (how exactly W is
    invariant), ``rho`` the stability margin max |eigenvalues|, ``rho_full`` max over all of Phi."""

    eigenvalues: np.ndarray
    invariant: np.ndarray
    residual: float
    rho: float
    rho_full: float


def reduced_spectrum(Phi: np.ndarray, W: np.ndarray) -> Spectrum:
    """Spectrum of Phi restricted to ker W (W: rows of left-invariant functionals over Phi's state,
    W Phi = J W). Phi maps ker W into itself, so with an orthonormal basis U of ker W,
    Phi U = U (U^T Phi U); the eigenvalues of U^T Phi U are those of Phi without the invariants'
    (those of J). Phi is first balanced by a diagonal similarity (eigenvalues unchanged)."""
    from scipy.linalg import matrix_balance
    n = Phi.shape[0]
    _, (D, _) = matrix_balance(Phi, permute=False, separate=True)
    Pb = Phi * (1.0 / D)[:, None] * D[None, :]            # D^-1 Phi D
    full = np.linalg.eigvals(Pb)
    rho_full = float(np.abs(full).max())
    if W.shape[0] == 0:
        return Spectrum(full, np.zeros(0, complex), 0.0, rho_full, rho_full)
    Wb = W * D[None, :]                                   # the functionals in balanced coordinates
    Wb = Wb / np.linalg.norm(Wb, axis=1, keepdims=True)
    Jm = np.linalg.lstsq(Wb.T, (Wb @ Pb).T, rcond=None)[0].T   # W Phi = J W
    residual = float(np.linalg.norm(Wb @ Pb - Jm @ Wb) / np.linalg.norm(Wb))
    U = null_space(Wb)
    ev = np.linalg.eigvals(U.T @ Pb @ U)
    inv = np.linalg.eigvals(Jm)
    assert ev.size + inv.size == n
    return Spectrum(ev, inv, residual, float(np.abs(ev).max()) if ev.size else 0.0, rho_full)


# ----------------------------------------------------------------------------------------------
# a linearised loop


@dataclass
class LinearLoop:
    """Linearised plant + controller about a point.

    A, B: continuous plant Jacobians (y' = A y + B V); Ly, Le: law Jacobians (V = Ly y + Le e, e =
    eta_r_dot); advance(T) -> (F, G): the controller state update over T with inputs held;
    W: structural invariants of the plant (rows over y).
    """

    A: np.ndarray
    B: np.ndarray
    Ly: np.ndarray
    Le: np.ndarray
    advance: Callable[[float], tuple[np.ndarray, np.ndarray]]
    W: np.ndarray = field(default=None)  # type: ignore[assignment]
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.W is None:
            self.W = structural_invariants(self.A, self.B)

    def phi(self, T: float, scheme: str = "gauss-seidel", theta: float = 0.5) -> np.ndarray:
        """The one-step matrix Phi(T) of ``scheme``."""
        F, G = self.advance(T)
        if scheme == "implicit":
            Ad, B0, B1 = foh(self.A, self.B, T)
            return closed_loop_matrix(Ad, B0, self.Ly, self.Le, F, G, scheme, theta, Bd1=B1)
        Ad, Bd = zoh(self.A, self.B, T)
        return closed_loop_matrix(Ad, Bd, self.Ly, self.Le, F, G, scheme, theta)

    def invariants(self, T: float, scheme: str = "gauss-seidel") -> np.ndarray:
        """All structural invariants as rows over the state of ``scheme``'s Phi: the plant's
        (momentum and its integral, on y) and the controller's (on eta_r_dot)."""
        ny, nu, ne = self.A.shape[0], self.B.shape[1], self.Le.shape[1]
        n = ny + ne + (nu if scheme == "jacobi" else 0)
        P = controller_invariants(*self.advance(T))
        W = np.zeros((self.W.shape[0] + P.shape[0], n))
        W[:self.W.shape[0], :ny] = self.W
        W[self.W.shape[0]:, ny:ny + ne] = P
        return W

    def spectrum(self, T: float, scheme: str = "gauss-seidel", theta: float = 0.5) -> Spectrum:
        return reduced_spectrum(self.phi(T, scheme, theta), self.invariants(T, scheme))

    def spectral_radius(self, T: float, scheme: str = "gauss-seidel", theta: float = 0.5) -> float:
        """Spectral radius of Phi(T) without the structural invariants (< 1: stable)."""
        return self.spectrum(T, scheme, theta).rho

def first_order_loop(a: float, b: float, k: float) -> LinearLoop:
    """x' = -a x + b u, u = -k x (static, no controller state): the hand-computable case."""
    return LinearLoop(A=np.array([[-a]]), B=np.array([[b]]), Ly=np.array([[-k]]),
                      Le=np.zeros((1, 0)), advance=lambda T: (np.zeros((0, 0)), np.zeros((0, 1))))


# ----------------------------------------------------------------------------------------------
# the SASA loop


def _fd_jacobian(f: Callable[[np.ndarray], np.ndarray], x0: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """Central differences of f about x0 with per-component steps."""
    cols = []
    for j, h in enumerate(steps):
        e = np.zeros_like(x0)
        e[j] = h
        cols.append((f(x0 + e) - f(x0 - e)) / (2 * h))
    return np.array(cols).T


def _steps(x: np.ndarray, scale: np.ndarray, rel: float = 1e-6) -> np.ndarray:
    return rel * np.maximum(np.abs(x), scale)


def sasa_loop(plant_model: StructuralModel, controller: SasaController,
              y0: np.ndarray | None = None, eta_r_dot0: np.ndarray | None = None,
              reference: tuple[float, float, float] | None = None,
              to_galerkin: np.ndarray | None = None) -> LinearLoop:
    """Linearise plant ``plant_model`` + ``controller`` about y0 (default: rest) with controller
    state eta_r_dot0 (default 0) and desired attitude ``reference`` = (theta_d, theta_d_dot,
    theta_d_ddot) (default: theta_d = theta(y0), at rest). ``to_galerkin`` maps the plant's
    coordinates to the controller's (identity for a Galerkin plant).

    About rest the plant Jacobians are :func:`sasa.dynamics.linearised` (exact); elsewhere central
    finite differences of the equations of motion (a frozen-point linearisation: the invariants are
    then exact only to first order, see ``Spectrum.residual``).
    """
    n = plant_model.n
    N = controller.model.n
    ny = 2 * n + 2
    P = np.eye(n) if to_galerkin is None else np.asarray(to_galerkin, float)
    y0 = np.zeros(ny) if y0 is None else np.asarray(y0, float)
    e0 = np.zeros(N) if eta_r_dot0 is None else np.asarray(eta_r_dot0, float)
    ref = (float(y0[0]), 0.0, 0.0) if reference is None else tuple(float(x) for x in reference)
    at_rest = not np.any(y0[1:]) and not np.any(e0) and ref[1] == 0 and ref[2] == 0
    # state scales: 1 mrad, 1e-5 m deflection, rates over 10 ms
    scale = np.concatenate([[1e-3], np.full(n, 1e-5), [1e-1], np.full(n, 1e-3)])
    escale = np.full(N, 1e-3)

    def inputs(y: np.ndarray) -> ControlInputs:
        return ControlInputs(float(y[0]), float(y[n + 1]), P @ y[1:n + 1], P @ y[n + 2:], *ref)

    def law_V(x: np.ndarray) -> np.ndarray:
        return controller.law(inputs(x[:ny]), x[ny:]).V_ls

    x0 = np.concatenate([y0, e0])
    J = _fd_jacobian(law_V, x0, _steps(x0, np.concatenate([scale, escale])))
    Ly, Le = J[:, :ny], J[:, ny:]
    V0 = law_V(x0)
    if at_rest:
        A, B = linearised(plant_model).state_space()
    else:
        eom = EquationsOfMotion(plant_model)
        A = _fd_jacobian(lambda y: eom.rhs(0.0, y, V0), y0, _steps(y0, scale))
        B = _fd_jacobian(lambda V: eom.rhs(0.0, y0, V), V0, _steps(V0, np.ones_like(V0)))

    def advance_map(T: float, x: np.ndarray) -> np.ndarray:
        """eta_r_dot after T from controller state x[ny:] with inputs x[:ny] held: the
        controller's own :meth:`SasaController.advance` (what the FMU's doStep calls)."""
        saved = controller.get_state()
        try:
            controller.reset()
            controller.eta_r_dot = x[ny:].copy()
            controller._last = inputs(x[:ny])
            controller.advance(T)
            return controller.eta_r_dot.copy()
        finally:
            controller.set_state(saved)

    cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    def advance(T: float) -> tuple[np.ndarray, np.ndarray]:
        if T not in cache:
            Jt = _fd_jacobian(lambda x: advance_map(T, x), x0, _steps(x0, np.concatenate([scale, escale])))
            if len(cache) > 256:
                cache.clear()
            cache[T] = (Jt[:, ny:], Jt[:, :ny])
        return cache[T]

    return LinearLoop(A=A, B=B, Ly=Ly, Le=Le, advance=advance,
                      info={"at_rest": at_rest, "V0": V0, "y0": y0})


@dataclass
class SasaStability:
    """Stability analysis of the SASA loop for one parameter set, plant size and controller setup.

    params: physical parameters of the plant (and of the controller's model unless
    controller_params is given); gains; N Galerkin functions; drive: which patches the controller
    drives; point: (y0, eta_r_dot0, reference) or None (rest). The sampled-data schemes
    (SAMPLED_DATA_SCHEMES) are analysed about rest only.
    """

    params: SasaParams = field(default_factory=SasaParams)
    gains: ControlGains = field(default_factory=ControlGains)
    N: int = 4
    drive: Sequence[bool] = (True, False)
    point: tuple | None = None

    controller_params: SasaParams | None = None
    sample_hold: str = "theta"
    """the sampled-data schemes' held voltage (:data:`sasa.sampled.HOLDS`)"""

    def __post_init__(self):
        from .galerkin import galerkin_model
        self.model = galerkin_model(self.params, self.N)
        self.controller_model = (self.model if self.controller_params is None
                                 else galerkin_model(self.controller_params, self.N))
        self._loops: dict[ControlGains, LinearLoop] = {}
        self._sampled: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
        self._plant_ss: tuple[np.ndarray, np.ndarray] | None = None

    def loop(self, gains: ControlGains | None = None) -> LinearLoop:
        g = gains or self.gains
        lp = self._loops.get(g)
        if lp is None:
            ctrl = SasaController(self.controller_model, g, self.drive, self.params.V_max)
            y0, e0, ref = self.point if self.point else (None, None, None)
            lp = self._loops[g] = sasa_loop(self.model, ctrl, y0, e0, ref)
        return lp

    def with_gain(self, name: str, value: float) -> ControlGains:
        return replace(self.gains, **{name: float(value)})

    def sampled_data_phi(self, T: float, scheme: str = "sampled-data",
                         gains: ControlGains | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(Phi, W) of the sampled-data realisation at period T [s] in ``scheme`` (one of
        SAMPLED_DATA_SCHEMES): the exact one-period map about rest and its invariants."""
        from .sampled import SampledController
        g = gains or self.gains
        delay = 1 if scheme == "sampled-data-jacobi-compensated" else 0
        key = (g, float(T), delay, self.sample_hold)
        KF = self._sampled.get(key)
        if KF is None:
            ctrl = SasaController(self.controller_model, g, self.drive, self.params.V_max)
            KF = sampled_data_linearisation(SampledController(ctrl, T, delay, hold=self.sample_hold),
                                            2 * self.model.n + 2)
            if len(self._sampled) > 512:
                self._sampled.clear()
            self._sampled[key] = KF
        if self._plant_ss is None:
            self._plant_ss = linearised(self.model).state_space()
        A, B = self._plant_ss
        Ad, Bd = zoh(A, B, T)
        K, F = KF
        Phi = sampled_data_matrix(Ad, Bd, K, F, scheme)
        ny, ne, nu = A.shape[0], F.shape[0], B.shape[1]
        Wp = self.loop(g).W
        Pc = left_null_space(np.hstack([F[:, ny:ny + ne] - np.eye(ne), F[:, :ny], F[:, ny + ne:]]))
        Wc = Pc[:, :ne]
        N = self.controller_model.n
        if ne > N:
            # hold = "model": the internal model's state [eta_r_dot, y_model] conserves its own
            # angular momentum and the angle tied to it (a Jordan chain Pc does not find): add the
            # controller model's structural invariants on y_model, then one basis of the span
            Am, Bm = linearised(self.controller_model).state_space()
            Wm = structural_invariants(Am, Bm)
            R = np.vstack([Wc, np.hstack([np.zeros((Wm.shape[0], N)), Wm])])
            R = R / np.linalg.norm(R, axis=1, keepdims=True)
            _, sv, vt = np.linalg.svd(R)
            Wc = vt[:int(np.sum(sv > 1e-8 * sv[0]))]
        W = np.zeros((Wp.shape[0] + Wc.shape[0], Phi.shape[0]))
        W[:Wp.shape[0], :ny] = Wp
        W[Wp.shape[0]:, ny:ny + ne] = Wc
        return Phi, W

    def spectrum(self, T: float, scheme: str = "gauss-seidel", gains: ControlGains | None = None,
                 theta: float = 0.5) -> Spectrum:
        if scheme in SAMPLED_DATA_SCHEMES:
            return reduced_spectrum(*self.sampled_data_phi(T, scheme, gains))
        return self.loop(gains).spectrum(T, scheme, theta)

    def spectral_radius(self, T: float, scheme: str = "gauss-seidel",
                        gains: ControlGains | None = None, theta: float = 0.5) -> float:
        if scheme in SAMPLED_DATA_SCHEMES:
            return self.spectrum(T, scheme, gains).rho
        return self.loop(gains).spectral_radius(T, scheme, theta)

    def largest_stable_period(self, scheme: str = "gauss-seidel", gains: ControlGains | None = None,
                              T_min: float = 1e-7, T_max: float = 1.0, theta: float = 0.5,
                              rtol: float = 1e-4) -> float:
        """Largest T such that the loop is stable for every period in [T_min, T] (inf if stable up
        to T_max; 0 if unstable at T_min)."""
        return largest_stable(lambda T: self.spectral_radius(T, scheme, gains, theta), T_min, T_max,
                              rtol)

    def stable_gain_intervals(self, name: str | Sequence[str], T: float,
                              scheme: str = "gauss-seidel", lo: float = 1e-5, hi: float = 1e2,
                              theta: float = 0.5, rtol: float = 1e-3) -> list[tuple[float, float]]:
        """Intervals of stable values at period T of gain ``name`` (lambda_theta, K_theta or K_xi,
        the others as in ``gains``), or, for a tuple of names, of a common factor s applied to
        those gains (s = 1: ``gains`` as given)."""
        names = (name,) if isinstance(name, str) else tuple(name)
        for nm in names:
            if nm not in GAIN_NAMES:
                raise InvalidValue(f"gain {nm!r}: allowed one of {GAIN_NAMES}")
        if len(names) == 1:
            make = lambda g: self.with_gain(names[0], g)  # noqa: E731
        else:
            make = lambda s: replace(self.gains, **{nm: s * getattr(self.gains, nm) for nm in names})  # noqa: E731
        return stable_intervals(lambda g: self.spectral_radius(T, scheme, make(g), theta), lo, hi, rtol, 40)

    def largest_stable_gain(self, name: str | Sequence[str], T: float, scheme: str = "gauss-seidel",
                            lo: float = 1e-5, hi: float = 1e2, theta: float = 0.5,
                            rtol: float = 1e-3) -> float:
        """Largest stable value of gain ``name`` at period T, the others as in ``gains`` (0: no
        stable value in [lo, hi]); for a tuple of names the largest stable common factor. The
        stable set need not start at lo: see :meth:`stable_gain_intervals`."""
        iv = self.stable_gain_intervals(name, T, scheme, lo, hi, theta, rtol)
        return iv[-1][1] if iv else 0.0

    def sweep_period(self, periods: Sequence[float], scheme: str = "gauss-seidel",
                     gains: ControlGains | None = None, theta: float = 0.5) -> np.ndarray:
        return np.array([self.spectral_radius(T, scheme, gains, theta) for T in periods])


def _edge(rho: Callable[[float], float], a: float, b: float, stable_a: bool, rtol: float) -> float:
    """The stability transition in [a, b] (rho < 1 at a iff ``stable_a``, at b the other way)
    by bisection in log to relative width rtol; returns the stable end of the last bracket."""
    while b - a > rtol * a:
        m = math.sqrt(a * b)
        if (rho(m) < 1.0) == stable_a:
            a = m
        else:
            b = m
    return a if stable_a else b


def stable_intervals(rho: Callable[[float], float], lo: float, hi: float, rtol: float = 1e-4,
                     n_scan: int = 240) -> list[tuple[float, float]]:
    """Intervals of [lo, hi] where rho < 1: a log scan of n_scan points, each stable/unstable
    transition refined by bisection to relative width rtol. Windows narrower than the scan
    spacing can be missed."""
    xs = np.geomspace(lo, hi, n_scan)
    ok = [rho(x) < 1.0 for x in xs]
    out: list[tuple[float, float]] = []
    start = xs[0] if ok[0] else None
    for i in range(1, n_scan):
        if ok[i] and not ok[i - 1]:
            start = _edge(rho, xs[i - 1], xs[i], False, rtol)
        elif not ok[i] and ok[i - 1]:
            out.append((start, _edge(rho, xs[i - 1], xs[i], True, rtol)))
            start = None
    if start is not None:
        out.append((start, math.inf))
    return out


def largest_stable(rho: Callable[[float], float], lo: float, hi: float, rtol: float = 1e-4,
                   n_scan: int = 240) -> float:
    """Largest x with rho < 1 on all of [lo, x] (inf if stable up to hi, 0 if unstable at lo):
    the first interval of :func:`stable_intervals` on the same scan (:func:`largest_stable_on`
    a log scan of n_scan points)."""
    return largest_stable_on(rho, np.geomspace(lo, hi, n_scan), rtol)


def largest_stable_on(rho: Callable[[float], float], xs: Sequence[float], rtol: float = 1e-4
                      ) -> float:
    """Largest x with rho < 1 on all of [xs[0], x], judged on the increasing scan ``xs`` (rho
    is evaluated only up to its first unstable point), the transition refined by bisection to
    relative width rtol; inf if every scan point is stable, 0 if xs[0] is not."""
    if not rho(xs[0]) < 1.0:
        return 0.0
    for i in range(1, len(xs)):
        if not rho(xs[i]) < 1.0:
            return _edge(rho, float(xs[i - 1]), float(xs[i]), True, rtol)
    return math.inf


# ----------------------------------------------------------------------------------------------
# report and plot


def plot_spectral_radius(st: SasaStability, out, schemes: Sequence[str] = ("gauss-seidel", "jacobi"),
                         periods: np.ndarray | None = None, mark: float | None = None,
                         theta: float = 0.5) -> None:
    """rho - 1 (invariants removed) against the period on a symmetric-log axis, the stable region
    (rho < 1) shaded, T_max of each scheme dashed; PNG to ``out``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    T = np.geomspace(1e-6, 3e-2, 300) if periods is None else np.asarray(periods)
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    lo, hi = -1.0, 1.0
    for s in schemes:
        r = st.sweep_period(T, s, theta=theta) - 1.0
        lo, hi = min(lo, r.min()), max(hi, r.max())
        Tm = st.largest_stable_period(s, theta=theta)
        line, = ax.plot(T, r, label=f"{s}: T_max = {Tm:.3g} s")
        if math.isfinite(Tm) and Tm > 0:
            ax.axvline(Tm, color=line.get_color(), ls="--", lw=0.8)
    ax.set_xscale("log")
    ax.set_yscale("symlog", linthresh=1e-6)
    ax.axhspan(lo * 1.5, 0.0, color="tab:green", alpha=0.12, label="stable (rho < 1)")
    ax.axhline(0.0, color="k", lw=0.8)
    if mark:
        ax.axvline(mark, color="tab:red", ls=":", lw=1.2, label=f"period {mark:g} s")
    ax.set_ylim(lo * 1.5, hi * 1.5)
    g = st.gains
    ax.set_xlabel("communication / sampling period T [s]")
    ax.set_ylabel("spectral radius - 1 (invariants removed)")
    ax.set_title(f"SASA sampled loop: lambda={g.lambda_theta:g}, K_theta={g.K_theta:g}, "
                 f"K_xi={g.K_xi:g}, delta={g.delta:g}", fontsize=9)
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
