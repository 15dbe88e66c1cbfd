"""The plant's internal integrator: exponential Runge-Kutta (ETDRK4) with the linear part exact.

The equations of motion split as y' = L y + g(y, V): L is the linearisation about rest (bus
inertia coupling, beam stiffness, Kelvin-Voigt damping, bearing friction), known in closed form
through matrix exponentials; g holds the voltage forcing (constant over a step) and the small
nonlinear terms (centrifugal stiffening and softening, gyroscopic coupling, the eta-dependent
inertia). The stiff, fast Kelvin-Voigt modes are then integrated exactly, and only the tiny
nonlinear remainder carries a (fourth-order) truncation error.

Cox & Matthews (2002) ETDRK4 in the phi-function form of Hochbruck & Ostermann (2005); the
phi-functions phi_k(hL) come from one augmented matrix exponential (Sidje 1998), cached per h.

Each step ends with a projection onto the invariant I = m11 theta_dot + 2 C . eta_dot + b theta
(the total angular momentum, Eq. 30, plus the bearing friction's angular impulse; the patches'
moments are internal): theta_dot is corrected by (I0 - I) / m11, a change of the size of the
scheme's error. The projection (Hairer, Lubich & Wanner, Geometric Numerical Integration, section
IV.4) keeps the scheme's order and removes the one error the closed loop cannot correct: an error
in I (biased round-off, or the nonlinear remainder's truncation at large rates) makes the bus
drift at (I - I0) / J (docs/model.md section 4).

The substep loop runs in compiled code when :mod:`sasa.stepper_kernel` is available (the same
operations in C, about 20 times faster); this numpy code is the reference and the fallback.
"""
from __future__ import annotations

import ctypes
import dataclasses
import math

import numpy as np
from scipy.linalg import expm

from . import stepper_kernel
from .dynamics import EquationsOfMotion, bus_inertia, linearised, momentum_invariant
from .errors import InvalidValue, MissingDependency, NonFiniteState
from .friction import BearingFriction, holding_torque, slip, torque_response
from .model import StructuralModel


def phi_functions(Z: np.ndarray, k_max: int = 3) -> list[np.ndarray]:
    """[exp(Z), phi_1(Z), ..., phi_kmax(Z)], phi_k(Z) = sum_j Z^j / (j + k)!, from one expm."""
    m = Z.shape[0]
    big = np.zeros(((k_max + 1) * m, (k_max + 1) * m))
    big[:m, :m] = Z
    for k in range(k_max):
        big[k * m:(k + 1) * m, (k + 1) * m:(k + 2) * m] = np.eye(m)
    ex = expm(big)
    return [ex[:m, k * m:(k + 1) * m] for k in range(k_max + 1)]


def _ptr(a: np.ndarray):
    """ctypes double* to a C-contiguous float64 array (the caller keeps the array alive)."""
    assert a.dtype == np.float64 and a.flags.c_contiguous
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


class _StepCoefficients:
    """Matrices of one ETDRK4 step of size h (and of the ETD2RK step used for short substeps)."""

    def __init__(self, L: np.ndarray, h: float):
        self.kernel_ref = None   # ctypes view for the compiled kernel (PlantStepper sets it)
        self.torque_response = None   # sasa.friction.torque_response (PlantStepper sets it)
        e2, p1h, _, _ = phi_functions(0.5 * h * L)
        e, p1, p2, p3 = phi_functions(h * L)
        self.P1 = h * p1
        self.P2 = h * p2
        self.E2 = e2
        self.Q2 = 0.5 * h * p1h
        self.E = e
        self.F1 = h * (p1 - 3 * p2 + 4 * p3)
        self.F2 = h * 2 * (p2 - 2 * p3)
        self.F3 = h * (4 * p3 - p2)
        for k in ("P1", "P2", "E2", "Q2", "E", "F1", "F2", "F3"):   # row-major for the kernel
            setattr(self, k, np.ascontiguousarray(getattr(self, k)))


class PlantStepper:
    """Advances the plant state y = [theta, eta, theta_dot, eta_dot] with voltages V held over a step.

    ``max_substep`` [s] bounds the internal step: a communication step h is split into
    ceil(h / max_substep) equal substeps, so results do not depend on h beyond round-off and the
    (tiny) error of the nonlinear remainder. Substeps up to ``etd2_below`` [s] use the two-stage
    ETD2RK (Cox & Matthews 2002), whose error there is far below that of the 1 ms ETDRK4 steps;
    longer ones use ETDRK4.

    ``friction``: Coulomb friction and stiction of the bearing (:mod:`sasa.friction`; default
    none): the substeps then switch between the held bus (stuck) and the free one (slipping).

    ``use_kernel``: True requires the compiled kernel, False forces numpy, None (default) uses the
    kernel when it can be loaded.
    """

    def __init__(self, model: StructuralModel, max_substep: float = 2e-3, etd2_below: float = 1e-4,
                 use_kernel: bool | None = None, friction: BearingFriction | None = None):
        if not (max_substep > 0 and math.isfinite(max_substep)):
            raise InvalidValue(f"max_substep = {max_substep!r}: allowed a finite value > 0")
        self.model = model
        self.friction = BearingFriction() if friction is None else friction
        self._held: PlantStepper | None = None     # the bus held (stuck), for the friction
        self.eom = EquationsOfMotion(model)
        self.max_substep = max_substep
        self.etd2_below = etd2_below
        n = model.n
        lin = linearised(model)
        # L = [[0, I], [-M0^-1 K, -M0^-1 D]]; for a clamped model M0^-1 has a zero bus row and
        # column (theta is held), so the beam's own dynamics 2A eta'' + 2E(eta + mu eta') remain
        Minv = self.eom.M0inv
        L = np.zeros((2 * n + 2, 2 * n + 2))
        L[:n + 1, n + 1:] = np.eye(n + 1)
        L[n + 1:, :n + 1] = -Minv @ lin.K
        L[n + 1:, n + 1:] = -Minv @ lin.D
        if model.clamped:
            L[0, n + 1] = 0.0
        self.L = L
        self._coef: dict[float, _StepCoefficients] = {}
        self._n = n
        self._prepare_nonlinear()
        self._kernel = None
        if use_kernel is not False:
            lib = stepper_kernel.load()
            if lib is None and use_kernel:
                raise MissingDependency("use_kernel = True, but the compiled plant kernel is not available "
                                        "(it needs a C compiler: install gcc, or allow use_kernel = None)")
            if lib is not None:
                self._prepare_kernel(lib)

    @property
    def uses_kernel(self) -> bool:
        """True if the substeps run in the compiled kernel."""
        return self._kernel is not None

    def _prepare_kernel(self, lib) -> None:
        """Contiguous copies of the constants of g, in the layout of ``sasa_plant_terms``."""
        eom, n, p = self.eom, self._n, self._Bacc.shape[1]
        keep = {"S": eom.S, "Minv_t": self._Minv_t, "Minv_e": self._Minv_e, "w": eom.w,
                "lin_row": self._lin_row, "Bacc": self._Bacc, "bw": self._bw, "twoC": self._twoC}
        self._kernel_arrays = {k: np.ascontiguousarray(v, dtype=float) for k, v in keep.items()}
        terms = stepper_kernel.PlantTerms(n=n, p=p, clamped=int(self.model.clamped),
                                          J0=float(self.model.J0), b=float(eom.b),
                                          **{k: _ptr(v) for k, v in self._kernel_arrays.items()})
        self._kernel_terms = terms
        self._kernel_terms_ref = ctypes.byref(terms)
        self._ybuf = np.zeros(2 * n + 2)
        self._Vbuf = np.zeros(p)
        self._Rbuf = np.zeros(p)
        self._kernel = lib.sasa_plant_substeps

    def _prepare_nonlinear(self) -> None:
        """Constants of g: with f = f_lin + df, the accelerations are M(eta)^-1 f and L holds M0^-1 f_lin."""
        eom, n = self.eom, self._n
        Minv = eom.M0inv
        self._Minv_t = Minv[:, 0].copy()          # M0^-1 e1: how a bus torque accelerates q
        self._Minv_e = Minv[:, 1:].copy()         # M0^-1 on beam forces
        # w . f_lin as a row over y (w = M0^-1 e1): -b w0 theta_dot - w_eta . 2E (eta + mu eta_dot)
        w = eom.w
        we = w[1:] @ eom.twoE
        self._lin_row = np.zeros(2 * n + 2)
        self._lin_row[1:n + 1] = -we
        self._lin_row[n + 1] = -eom.b * w[0]
        self._lin_row[n + 2:] = -eom.mu * we
        # the voltage forcing per volt: accelerations M0^-1 [0; G] and w . [0; G] (a clamped
        # model's M0^-1 has a zero bus row: no bus acceleration)
        G = np.zeros((n + 1, eom.G.shape[1]))
        G[1:] = eom.G
        self._Bacc = Minv @ G
        self._bw = w @ G
        self._twoC = 2.0 * np.asarray(self.model.C, dtype=float)

    def conserve_momentum(self, I0: float, y: np.ndarray) -> np.ndarray:
        """y moved along theta_dot back onto the invariant I = I0 (a free bus;
        :func:`sasa.dynamics.momentum_invariant`). The substeps conserve I only approximately;
        without the projection the bus drifts at (I - I0) / J, which no internal control corrects
        (docs/model.md section 4)."""
        if self.model.clamped:
            return y
        n = self._n
        y = y.copy()
        y[n + 1] += (I0 - momentum_invariant(self.model, y)) / bus_inertia(self.model, y[1:n + 1])
        return y

    def _nonlinear(self, y: np.ndarray, GV_acc: np.ndarray, wGV: float) -> np.ndarray:
        """g(y, V) = f(y, V) - L y: the voltage forcing and the nonlinear remainder (Eqs. 56-58).

        df = [-4 theta_dot eta_dot^T S eta; 2 S eta theta_dot^2] (gyroscopic and centrifugal terms),
        and M(eta)^-1 = M0^-1 - w w^T d / (1 + d w0), d = 2 eta^T S eta (Sherman-Morrison).
        """
        n = self._n
        eta, thd, etad = y[1:n + 1], y[n + 1], y[n + 2:]
        Se = self.eom.S @ eta
        df0 = -4.0 * thd * float(etad @ Se)
        dfe = (2.0 * thd * thd) * Se
        acc = GV_acc + self._Minv_t * df0 + self._Minv_e @ dfe
        g = np.zeros(2 * n + 2)
        if not self.model.clamped:
            d = 2.0 * float(eta @ Se)
            w = self.eom.w
            a0 = float(self._lin_row @ y) + wGV + w[0] * df0 + float(w[1:] @ dfe)
            acc = acc - w * (d * a0 / (1.0 + d * w[0]))
        else:
            acc[0] = 0.0
        g[n + 1:] = acc
        return g

    def coefficients(self, h: float) -> _StepCoefficients:
        c = self._coef.get(h)
        if c is None:
            if len(self._coef) > 64:
                self._coef.clear()
            c = self._coef[h] = _StepCoefficients(self.L, h)
            if self._kernel is not None:
                mats = stepper_kernel.StepMatrices(**{k: _ptr(getattr(c, k)) for k in
                                                      ("E", "E2", "Q2", "F1", "F2", "F3", "P1", "P2")})
                c.kernel_ref = (mats, ctypes.byref(mats))
        return c

    def _forcing(self, V: np.ndarray) -> tuple[np.ndarray, float]:
        """(M0^-1 [0; G V], w . [0; G V]): the linear response to the voltages V [V]."""
        return self._Bacc @ V, float(self._bw @ V)

    def step(self, y: np.ndarray, V: np.ndarray, h: float,
             V_rate: np.ndarray | None = None) -> np.ndarray:
        """State after h [s] with voltages V(t) = V + V_rate (t - t0) [V] (V_rate None or 0: held).

        The stages see the voltage at their own times, so the linear response to a ramp is exact
        (a first-order hold) in both schemes.
        """
        if h <= 0:
            return np.array(y, dtype=float)
        k = max(1, math.ceil(h / self.max_substep - 1e-9))
        hs = h / k
        if self.friction.active and not self.model.clamped:
            return self._step_with_friction(y, V, k, hs, V_rate)
        return self._substeps(y, V, k, hs, V_rate, h)

    def _step_with_friction(self, y: np.ndarray, V: np.ndarray, k: int, hs: float,
                            V_rate: np.ndarray | None) -> np.ndarray:
        """k substeps of hs [s] of the stick/slip model of :mod:`sasa.friction`: a stuck bus
        (theta_dot = 0) takes the held bus's substep while the holding torque at its end is at
        most the breakaway torque; otherwise the frictionless substep plus the response to the
        Coulomb torque."""
        V = np.asarray(V, dtype=float)
        rate = None if V_rate is None else np.asarray(V_rate, dtype=float)
        c = self.coefficients(hs)
        if c.torque_response is None:
            c.torque_response = torque_response(c.P1, self._Minv_t)
        held = self._held_stepper()
        n, fr = self._n, self.friction
        u = np.array(y, dtype=float)
        for s in range(k):
            Vs = V if rate is None else V + (s * hs) * rate
            if u[n + 1] == 0.0:
                uh = held._substeps(u, Vs, 1, hs, rate, hs)
                uh[0], uh[n + 1] = u[0], 0.0
                V1 = V if rate is None else V + ((s + 1) * hs) * rate
                if abs(holding_torque(self.model, held.L, held._Bacc, uh, V1)) <= fr.static:
                    u = uh
                    continue
            free = self._substeps(u, Vs, 1, hs, rate, hs)
            u = slip(self.model, free, c.torque_response, hs, fr.coulomb)
        return u

    def _held_stepper(self) -> "PlantStepper":
        """The stepper of the same model with the bus held (clamped; no friction), made once."""
        if self._held is None:
            self._held = PlantStepper(dataclasses.replace(self.model, clamped=True),
                                      self.max_substep, self.etd2_below,
                                      use_kernel=self._kernel is not None)
        return self._held

    def _substeps(self, y: np.ndarray, V: np.ndarray, k: int, hs: float,
                  V_rate: np.ndarray | None, h: float) -> np.ndarray:
        """k frictionless substeps of hs [s] (h = k hs) from y, ending on the invariant of y."""
        c = self.coefficients(hs)
        etd2 = hs <= self.etd2_below
        if self._kernel is not None:
            yb, Vb = self._ybuf, self._Vbuf
            yb[:] = y
            Vb[:] = V
            rate = None
            if V_rate is not None:
                self._Rbuf[:] = V_rate
                rate = self._Rbuf.ctypes.data
            if self._kernel(self._kernel_terms_ref, c.kernel_ref[1], k, etd2, hs,
                            Vb.ctypes.data, rate, yb.ctypes.data):
                raise NonFiniteState(f"the plant state became non-finite within a {h} s step")
            return yb.copy()
        V = np.asarray(V, dtype=float)
        rate = None if V_rate is None else np.asarray(V_rate, dtype=float)
        f1 = self._forcing(V)
        u = np.array(y, dtype=float)
        I0 = momentum_invariant(self.model, u)
        g = self._nonlinear
        for s in range(k):
            f0 = f1
            if rate is None:
                fh = f0
            else:
                fh = self._forcing(V + (s + 0.5) * hs * rate)
                f1 = self._forcing(V + (s + 1.0) * hs * rate)
            Nu = g(u, *f0)
            if etd2:
                a = c.E @ u + c.P1 @ Nu
                u = a + c.P2 @ (g(a, *f1) - Nu)
                continue
            Eu = c.E2 @ u
            a = Eu + c.Q2 @ Nu
            Na = g(a, *fh)
            b = Eu + c.Q2 @ Na
            Nb = g(b, *fh)
            cc = c.E2 @ a + c.Q2 @ (2.0 * Nb - Nu)
            Nc = g(cc, *f1)
            u = c.E @ u + c.F1 @ Nu + c.F2 @ (Na + Nb) + c.F3 @ Nc
        return self.conserve_momentum(I0, u)
