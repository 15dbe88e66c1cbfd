"""The continuous closed loop (plant + SASA controller) as one ODE with its analytic Jacobian.

State z = [theta, eta (n), theta_dot, eta_dot (n), eta_r (N), eta_r_dot (N)]: the plant's state
(:mod:`sasa.dynamics`, n coordinates) and the controller's (N coordinates of its own model);
the controller measures eta_c = P eta and eta_c_dot = P eta_dot. The right-hand side is the
composition of :meth:`sasa.control.SasaController.law` (Eqs. 34-35, 66-67, 63-65) and
:class:`sasa.dynamics.EquationsOfMotion` (Eqs. 56-58), written out with the constant linear maps
folded together (:meth:`ClosedLoopODE.compiled_rhs`: the same in C);
:meth:`ClosedLoopODE.jacobian` is its exact derivative (the +-V_max clip contributes zero rows
for the saturated patches), so an implicit integrator (Radau, BDF) needs no finite-difference
Jacobian.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from .control import SasaController
from .dynamics import EquationsOfMotion
from .errors import InvalidValue

Trajectory = Callable[[float], tuple[float, float, float]]


class ClosedLoopODE:
    """dz/dt and d(dz/dt)/dz of the continuous closed loop of ``eom`` under ``controller``
    tracking ``trajectory`` (t [s] -> theta_d [rad], theta_d_dot [rad/s], theta_d_ddot [rad/s^2]);
    ``to_galerkin`` (N, n) maps plant coordinates to the controller's (None: identity)."""

    def __init__(self, eom: EquationsOfMotion, controller: SasaController, trajectory: Trajectory,
                 to_galerkin: np.ndarray | None = None):
        pm, c = eom.model, controller.model
        n, N = self.n, self.N = eom.n, c.n
        if pm.clamped:
            raise InvalidValue("the plant model is clamped: ClosedLoopODE models a free bus "
                               "(allowed: clamped = false)")
        P = np.eye(n) if to_galerkin is None else np.asarray(to_galerkin, dtype=float)
        if P.shape != (N, n):
            raise InvalidValue(f"to_galerkin has shape {P.shape}: allowed ({N}, {n})")
        self.traj = trajectory
        self.identity = to_galerkin is None
        self.P = P
        g = controller.gains
        self.lam, self.Kl = g.lambda_theta, g.K_theta * c.l
        self.J0c, self.Sc = c.J0, c.S
        self.Cp = controller.C_pinv                                      # Eq. 66's right inverse
        self.V_max = controller.V_max
        alloc = controller.allocation                                    # Eqs. 63-65
        self.alloc = alloc
        self.aC = alloc @ controller.twoC                                # per theta_r_ddot
        self.aT = alloc @ controller._twoA_Cpinv                         # per a_r (Eq. 66 rhs)
        self.aS = alloc @ c.S                                            # per eta_c (x -2 thd thr_d)
        dE = g.delta * controller.twoE
        self.K_e = alloc @ dE                                            # delta 2E eta_c
        self.K_ed = alloc @ (c.mu * dE - controller._KxiDf)              # delta 2E mu - K_xi D_f
        self.K_er = alloc @ controller._KxiDf                            # + K_xi D_f eta_r_dot
        m = 2 * n + 2 + 2 * N
        self.size = m
        ie, ied, ier = slice(1, n + 1), slice(n + 2, 2 * n + 2), slice(2 * n + 2 + N, m)
        self.ie, self.ied, self.ier = ie, ied, ier
        Kz = np.zeros((alloc.shape[0], m))                               # V_ls's linear part
        Kz[:, ie] = self.K_e @ P
        Kz[:, ied] = self.K_ed @ P
        Kz[:, ier] = self.K_er
        self.Kz = Kz
        # plant (Eqs. 56-58): M(eta) q_ddot = f, M(eta) = M0 + 2 eta^T S eta e1 e1^T
        self.Sp, self.b, self.G = pm.S, pm.bearing_friction, eom.G
        Ez = np.zeros((n, m))                                            # 2E (eta + mu eta_dot)
        Ez[:, ie] = eom.twoE
        Ez[:, ied] = pm.mu * eom.twoE
        self.Ez = Ez
        self.M0inv, self.w = eom.M0inv, eom.w
        self.w0 = float(eom.w[0])
        self.m0col, self.m0rest = eom.M0inv[:, 0].copy(), eom.M0inv[:, 1:].copy()

    def _terms(self, t: float, z: np.ndarray):
        """The law's intermediate values at (t, z)."""
        n = self.n
        th, eta, thd, etad, erd = z[0], z[self.ie], z[n + 1], z[self.ied], z[self.ier]
        d, dd, ddd = self.traj(t)
        if self.identity:
            e, ed = eta, etad
        else:
            e, ed = self.P @ eta, self.P @ etad
        lam = self.lam
        thr_d = dd - lam * (th - d)                                      # Eqs. 34-35
        thr_dd = ddd - lam * (thd - dd)
        Sec = self.Sc @ e
        m11 = self.J0c + 2.0 * (e @ Sec)                                 # Eq. 56
        c11 = 2.0 * (ed @ Sec)                                           # Eq. 57
        Ser = Sec @ erd
        a_r = self.Kl * (thd - thr_d) - m11 * thr_dd - c11 * thr_d - 2.0 * thd * Ser   # Eq. 66
        V_ls = (self.aC * thr_dd + self.aT * a_r - (2.0 * thd * thr_d) * (self.aS @ e)  # Eq. 67
                + self.Kz @ z)
        return th, eta, thd, etad, erd, e, ed, thr_d, thr_dd, Sec, m11, c11, Ser, a_r, V_ls

    def rhs(self, t: float, z: np.ndarray) -> np.ndarray:
        """dz/dt at time t [s]."""
        n, N = self.n, self.N
        (_, eta, thd, etad, erd, _, _, _, _, _, _, _, _, a_r, V_ls) = self._terms(t, z)
        V = np.minimum(np.maximum(V_ls, -self.V_max), self.V_max)
        Sep = self.Sp @ eta
        f0 = -4.0 * thd * (etad @ Sep) - self.b * thd                    # Eq. 58, bus row
        f1 = (2.0 * thd * thd) * Sep - self.Ez @ z + self.G @ V
        a = self.m0col * f0 + self.m0rest @ f1
        delta = 2.0 * (eta @ Sep)
        a -= self.w * (delta * a[0] / (1.0 + delta * self.w0))           # Sherman-Morrison
        out = np.empty(self.size)
        out[:n + 1] = z[n + 1:2 * n + 2]
        out[n + 1:2 * n + 2] = a
        out[2 * n + 2:2 * n + 2 + N] = erd
        out[2 * n + 2 + N:] = self.Cp * a_r                              # eta_r_ddot, Eq. 66
        return out

    def compiled_rhs(self) -> Callable[[float, np.ndarray], np.ndarray] | None:
        """:meth:`rhs` in C (:mod:`sasa.closedloop_kernel`, the same arithmetic; about 10 times
        less CPU a call), or None without a compiled kernel."""
        from . import closedloop_kernel
        lib = closedloop_kernel.load()
        return None if lib is None else closedloop_kernel.KernelRHS(lib, self)

    def voltages(self, t: float, z: np.ndarray) -> np.ndarray:
        """The clipped patch voltages V [V] at (t, z)."""
        V_ls = self._terms(t, z)[-1]
        return np.minimum(np.maximum(V_ls, -self.V_max), self.V_max)

    def jacobian(self, t: float, z: np.ndarray) -> np.ndarray:
        """d(dz/dt)/dz at time t [s] (zero derivative of a saturated patch's voltage)."""
        n, N, m = self.n, self.N, self.size
        (_, eta, thd, etad, erd, e, ed, thr_d, thr_dd, Sec, m11, c11, Ser, a_r,
         V_ls) = self._terms(t, z)
        lam, Sc, P = self.lam, self.Sc, self.P
        ie, ied, ier = self.ie, self.ied, self.ier
        # a_r (Eq. 66) by th, thd, eta_c, eta_c_dot, eta_r_dot
        ar = np.zeros(m)
        ar[0] = lam * (self.Kl + c11)
        ar[n + 1] = self.Kl + lam * m11 - 2.0 * Ser
        ar_e = -4.0 * thr_dd * Sec - 2.0 * thr_d * (Sc @ ed) - 2.0 * thd * (Sc @ erd)
        ar_ed = -2.0 * thr_d * Sec
        ar[ie] = ar_e @ P
        ar[ied] = ar_ed @ P
        ar[ier] = -2.0 * thd * Sec
        # V_ls (Eq. 67 through Eqs. 63-65)
        aSe = self.aS @ e
        JV = np.outer(self.aT, ar) + self.Kz
        JV[:, 0] += 2.0 * lam * thd * aSe
        JV[:, n + 1] += -lam * self.aC - 2.0 * thr_d * aSe
        JV[:, ie] -= (2.0 * thd * thr_d) * (self.aS @ P)
        JV[np.abs(V_ls) > self.V_max] = 0.0                             # the clip
        V = np.minimum(np.maximum(V_ls, -self.V_max), self.V_max)
        # plant forces f = [f0; f1] by z (Eq. 58), through V too
        Sp = self.Sp
        Sep = Sp @ eta
        f0 = -4.0 * thd * (etad @ Sep) - self.b * thd
        f1 = (2.0 * thd * thd) * Sep - self.Ez @ z + self.G @ V
        Jf = np.zeros((n + 1, m))
        Jf[0, ie] = -4.0 * thd * (Sp @ etad)
        Jf[0, n + 1] = -4.0 * (etad @ Sep) - self.b
        Jf[0, ied] = -4.0 * thd * Sep
        Jf[1:] = self.G @ JV - self.Ez
        Jf[1:, ie] += (2.0 * thd * thd) * Sp
        Jf[1:, n + 1] += 4.0 * thd * Sep
        # q_ddot = M(eta)^-1 f with dM/deta = 4 S eta e1 e1^T (Eq. 56)
        a = self.m0col * f0 + self.m0rest @ f1
        delta = 2.0 * (eta @ Sep)
        k = delta / (1.0 + delta * self.w0)
        a -= self.w * (k * a[0])
        Jf[0, ie] -= 4.0 * Sep * a[0]
        Ja = self.M0inv @ Jf
        Ja -= np.outer(self.w, k * Ja[0])
        J = np.zeros((m, m))
        J[:n + 1, n + 1:2 * n + 2] = np.eye(n + 1)
        J[n + 1:2 * n + 2] = Ja
        J[2 * n + 2:2 * n + 2 + N, ier] = np.eye(N)
        J[2 * n + 2 + N:] = np.outer(self.Cp, ar)
        return J
