"""Sampled-data realisation of the SASA law: predict over the period, hold one voltage.

A fixed-step host samples the controller's inputs every T and holds its output over the period.
Holding the continuous law's voltage V(t_k) (the zero-order hold of :mod:`sasa.control`) is
stable only for T of order 1 / |pole| with the pole near -K_theta l / m_s (docs/model.md section 6):
about 7.5e-5 s with the paper's gains. This module realises the same law as a sampled-data
controller in the sense of emulation with an exact discrete-time model of the controller's own
closed loop (Nesic & Teel 2004; Chen & Francis 1995, ch. 3; Franklin, Powell & Workman, ch. 6):

1. the prediction's initial state is the measured state y_k (``hold = "theta"``, the default,
   and ``"mean"``), or the controller's internal model state, the plant state of the previous
   sample's prediction at its end (``hold = "model"``; y_k at the first sample); the model is
   the controller's own Galerkin model, the one the law cancels with;
2. over [t_k, t_k + T] the continuous law drives that model (Eqs. 34-37, 66-67 with the
   least-squares allocation 63-65, unclipped), the desired attitude extrapolated with its held
   acceleration, and eta_r, eta_r_dot advance along this prediction (Eq. 66);
3. the output is a constant voltage for the host to hold: the prediction's mean voltage
   (1/T) int V dt, corrected by least squares over the driven patches so that the controller's
   model under the held voltage, started from the measured state y_k, ends the period at the
   prediction's attitude theta(t_k + T) (``hold = "mean"`` keeps the plain mean), clipped to
   +-V_max; the controller states and the internal model take the prediction's end values.

With ``hold = "model"`` the law runs on the internal model, and the measurement closes the loop
through step 3 only: the plant's attitude is put, sample by sample, where the continuous law puts
the model's: model following with a one-step attitude servo, a two-degree-of-freedom structure
(Astrom & Wittenmark, Computer-Controlled Systems, 3rd ed. 1997, model following). Its stability is
the exact linear analysis' (:mod:`sasa.stability`, which carries the internal model as controller
state). On the controller's own model the plant's attitude at the samples is the continuous law's.

Why not the measured state as the prediction's start (``hold = "theta"``): one held voltage lands
theta but not theta_dot and the beam state. At 10 ms, in steady tracking, the plant leaves each
period with theta_dot 2.3e-4 rad/s off the prediction's (theta_d_dot's amplitude: 1.3e-4 rad/s; the
continuous closed loop has a beam mode at 626 rad/s, next to the 628 rad/s sample frequency, that a
held voltage barely reaches); restarting the law from that state each sample leaves, with the
paper's gains and delta = 1, 2.4e-8 rad of tracking error on the 1 mrad, 0.02 Hz sine against the
continuous law's 5.3e-9 (5.7e-9 at 5 ms, 3.8e-8 at 20 ms). The internal model does not restart from
it: 5.29e-9 at 10 ms. Holding the plain mean (``hold = "mean"``) is far worse (7.6e-6 rad, a lag
near 0.06 s x theta_d_dot). But the internal model needs the plant's state: behind the marker chain
(estimated, low-passed rates, :mod:`sasa.sensing`) the one-step attitude servo diverges, where
``hold = "theta"`` settles; so ``"theta"`` stays the default and the FMUs select ``"model"`` by
``sample_hold = 1``. Measured figures (and the other holds tried):
docs/measurements/sampled-data-controller.md.

As T -> 0 with ``hold = "theta"`` the held voltage tends to V(t_k) and the state update to
the continuous law's ``advance``: that realisation reduces to the continuous law
(tests/test_sampled.py checks this limit). ``hold = "model"`` keeps the continuous law's trajectory (exactly, on the nominal model)
but not its feedback on the plant's state: as T -> 0 its attitude servo's gain grows as 1 / T^2.

Integration of the prediction: exponential Euler with ``substeps`` equal steps. Write the
closed-loop prediction as x' = M x + n(x), M its Jacobian at rest (precomputed once) and n the
nonlinear remainder (quadratic at rest: the Coriolis, m11(eta) terms of Eqs. 56-57 and the law's
matching terms). One step h is x <- e^{Mh} x + h phi1(Mh) n(x) with e^{Mh}, h phi1(Mh) from one
matrix exponential at initialisation. The linear part, which carries the fast pole, is integrated
exactly, so the linear analysis of :mod:`sasa.stability` is exact for this implementation; the
nonlinear remainder costs one law and one equations-of-motion evaluation per substep.

Delay compensation (``delay = 1``, for a Jacobi host that applies the output one period late):
before the prediction, the measured state is propagated over one period through the controller's
model under the voltage the plant holds meanwhile (the controller's previous sample), by the same
exponential scheme. Timing semantics of the stateful object (what the FMU does):

* :meth:`SampledController.sample` (doStep) takes the sample of the period from the current
  inputs: the states move to the end of its prediction, its voltage is remembered as held;
* :meth:`SampledController.output` (an output read) changes nothing: it returns the last sample
  while the inputs are those it was taken from, else a fresh prediction from the current inputs
  (before the first doStep; a host that reads after changing the inputs, e.g. a recorder, sees
  that without disturbing the loop).

So after doStep(t, h) the output is the sample of the inputs read at that doStep. Gauss-Seidel with
the plant first: those are y(t + h), and the plant holds the output over the next period; with the
controller first: y(t), held over [t, t + h]; both are the ideal sampled loop. Jacobi: the output
reaches the plant one period late, hence ``delay = 1``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from .control import ControlInputs, SasaController
from .dynamics import EquationsOfMotion
from .params import ParameterError


HOLDS = ("theta", "mean", "model")
"""The held voltage: "mean" the prediction's mean voltage; "theta" (the default) that mean
corrected (least squares over the driven patches) so that the controller's model under the held
voltage, from the measured state, ends the period at the prediction's attitude theta(t_k + T);
"model" the same with the prediction run from the controller's internal model state, carried
from sample to sample, instead of the measured state (see the module docstring)."""

@dataclass(frozen=True)
class SampledOutput:
    """One sample: V the voltage to hold, clipped to +-V_max [V], V_ls before clipping [V], tau the
    prediction's mean control signal (Eq. 67) [N], saturated (|V_ls| > V_max), theta_r_dot [rad/s], s_theta [rad/s] and
    lyapunov [J] of the law at the sample instant, eta_r [m], eta_r_dot [m/s] at the period's end;
    y_model the prediction's plant state at the period's end (the internal model's next state)."""

    V: np.ndarray
    V_ls: np.ndarray
    tau: np.ndarray
    saturated: bool
    theta_r_dot: float
    s_theta: float
    lyapunov: float
    eta_r: np.ndarray
    eta_r_dot: np.ndarray
    y_model: np.ndarray | None = None


def _fd_jacobian(f, n: int, steps: np.ndarray) -> np.ndarray:
    cols = []
    for j in range(n):
        e = np.zeros(n)
        e[j] = steps[j]
        cols.append((f(e) - f(-e)) / (2 * steps[j]))
    return np.array(cols).T


def _etd_matrices(M: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """(e^{Mh}, h phi1(Mh)) from one matrix exponential of [[M h, I h], [0, 0]]."""
    n = M.shape[0]
    big = np.zeros((2 * n, 2 * n))
    big[:n, :n] = M * h
    big[:n, n:] = np.eye(n) * h
    ex = expm(big)
    return ex[:n, :n], ex[:n, n:]


class SampledController:
    """The SASA law realised at sample period T [s] (see the module docstring).

    controller: the continuous law over the controller's own model (its gains, drive, V_max);
    period: T > 0 [s]; delay: 0 (the output is held from the instant the inputs were measured:
    Gauss-Seidel in either order) or 1 (held one period later: Jacobi); substeps: exponential
    Euler steps per period (>= 1).
    """

    def __init__(self, controller: SasaController, period: float, delay: int = 0,
                 substeps: int = 1, hold: str = "theta"):
        if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0):
            raise ParameterError("sample_period", period, "a finite value > 0 s")
        if delay not in (0, 1):
            raise ParameterError("sample_delay", delay, "0 or 1 samples")
        if hold not in HOLDS:
            raise ParameterError("hold", hold, f"one of {HOLDS}")
        if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise ParameterError("substeps", substeps, "an integer >= 1")
        self.law = controller
        self.period, self.delay, self.substeps = float(period), int(delay), int(substeps)
        m = controller.model
        self.eom = EquationsOfMotion(m)
        N, npat = m.n, m.n_patches
        self.N, self.np = N, npat
        ny = 2 * N + 2
        # closed-loop prediction state: [y (ny), eta_r_dot (N), eta_r (N), d (3), int V, int tau]
        self._sl = {"y": slice(0, ny), "e": slice(ny, ny + N), "r": slice(ny + N, ny + 2 * N),
                    "d": slice(ny + 2 * N, ny + 2 * N + 3),
                    "iV": slice(ny + 2 * N + 3, ny + 2 * N + 3 + npat),
                    "iT": slice(ny + 2 * N + 3 + npat, ny + 3 * N + 3 + npat)}
        self.nx = ny + 3 * N + 3 + npat
        scale = np.concatenate([[1e-3], np.full(N, 1e-5), [1e-1], np.full(N, 1e-3),
                                np.full(N, 1e-3), np.full(N, 1e-5), [1e-3, 1e-2, 1e-1],
                                np.ones(npat), np.ones(N)]) * 1e-6
        self.Mcl = _fd_jacobian(self._f_only, self.nx, scale)
        h = self.period / self.substeps
        self.E, self.P = _etd_matrices(self.Mcl, h)
        # open-loop propagation (delay compensation): [y, d, V held]
        self.nz = ny + 3 + npat
        zscale = np.concatenate([scale[:ny], scale[self._sl["d"]], np.full(npat, 1e-6)])
        self.Mol = _fd_jacobian(self._f_open, self.nz, zscale)
        self.Eo, self.Po = _etd_matrices(self.Mol, h)
        self.hold = hold
        c = np.zeros(ny)
        if hold in ("theta", "model"):     # both land theta
            c[0] = 1.0
        self._c = c
        self._cB_pinv = np.zeros(npat)
        drive = controller.drive
        if hold != "mean" and drive.any():
            Eo1, _ = _etd_matrices(self.Mol, self.period)
            Bd = Eo1[:ny, ny + 3:]                    # dy(T)/dV held, the model's zero-order hold
            cB = c @ Bd
            self._cB_pinv[drive] = cB[drive] / (cB[drive] @ cB[drive])   # (c Bd)^+ on the drive
        self.reset()

    # -- the continuous closed loop of the prediction -----------------------------------------
    def _inputs(self, x: np.ndarray) -> ControlInputs:
        N = self.N
        d = x[self._sl["d"]]
        return ControlInputs(float(x[0]), float(x[N + 1]), x[1:N + 1], x[N + 2:2 * N + 2],
                             float(d[0]), float(d[1]), float(d[2]))

    def _f(self, x: np.ndarray):
        """x' of the prediction: the controller's model under the unclipped law (Eqs. 56-58 with
        Eqs. 34-35, 66-67, 63-65), eta_r' = eta_r_dot, the desired attitude with held
        acceleration, and the integrals of V and tau."""
        s = self._sl
        out = self.law.law(self._inputs(x), x[s["e"]])
        dx = np.empty(self.nx)
        dx[s["y"]] = self.eom.rhs(0.0, x[s["y"]], out.V_ls)
        dx[s["e"]] = out.eta_r_ddot
        dx[s["r"]] = x[s["e"]]
        d = x[s["d"]]
        dx[s["d"]] = (d[1], d[2], 0.0)
        dx[s["iV"]] = out.V_ls
        dx[s["iT"]] = out.tau
        return dx, out

    def _f_open(self, z: np.ndarray):
        ny = 2 * self.N + 2
        d = z[ny:ny + 3]
        dz = np.zeros(self.nz)
        dz[:ny] = self.eom.rhs(0.0, z[:ny], z[ny + 3:])
        dz[ny:ny + 3] = (d[1], d[2], 0.0)
        return dz

    def _f_only(self, x: np.ndarray) -> np.ndarray:
        return self._f(x)[0]

    # -- one sample ------------------------------------------------------------------------------
    def predict(self, u: ControlInputs, eta_r_dot: np.ndarray, eta_r: np.ndarray,
                V_held: np.ndarray | None = None,
                y_model: np.ndarray | None = None, delay: int | None = None) -> SampledOutput:
        """The sample from measured inputs u and controller states (eta_r_dot, eta_r), without
        changing this object's state. V_held: the voltage the plant holds over the coming period
        (delay = 1 only; None at the first sample, which is applied at once). y_model: the
        internal model's plant state at the start of the period (hold = "model"; None at the
        first sample: the measured, delay-compensated state). delay: 0 or 1 for this sample
        (None: the object's ``delay``)."""
        N, ny, s = self.N, 2 * self.N + 2, self._sl
        delay = self.delay if delay is None else delay
        y = np.concatenate([[u.theta], u.eta, [u.theta_dot], u.eta_dot])
        d = np.array([u.theta_d, u.theta_d_dot, u.theta_d_ddot])
        if delay and V_held is not None:
            z = np.concatenate([y, d, V_held])
            for _ in range(self.substeps):
                z = self.Eo @ z + self.Po @ (self._f_open(z) - self.Mol @ z)
            y, d = z[:ny], z[ny:ny + 3]
        x = np.zeros(self.nx)
        x[s["y"]] = y if y_model is None or self.hold != "model" else y_model
        x[s["e"]], x[s["r"]], x[s["d"]] = eta_r_dot, eta_r, d
        first = None
        for _ in range(self.substeps):
            fx, out = self._f(x)
            if first is None:
                first = out
            x = self.E @ x + self.P @ (fx - self.Mcl @ x)
        T = self.period
        V_ls = x[s["iV"]] / T
        if self.hold != "mean":
            # land the functional c y of the held-voltage run (from the measured state) where the
            # prediction puts it
            z = np.concatenate([y, d, V_ls])
            for _ in range(self.substeps):
                z = self.Eo @ z + self.Po @ (self._f_open(z) - self.Mol @ z)
            miss = float(self._c @ (x[s["y"]] - z[:ny]))
            V_ls = V_ls + self._cB_pinv * miss
        Vmax = self.law.V_max
        return SampledOutput(V=np.minimum(np.maximum(V_ls, -Vmax), Vmax), V_ls=V_ls,
                             tau=x[s["iT"]] / T, saturated=bool(np.abs(V_ls).max() > Vmax),
                             theta_r_dot=first.theta_r_dot, s_theta=first.s_theta,
                             lyapunov=first.lyapunov, eta_r=x[s["r"]].copy(),
                             eta_r_dot=x[s["e"]].copy(), y_model=x[s["y"]].copy())

    # -- stateful use (FMU) ----------------------------------------------------------------------
    def reset(self) -> None:
        """States to 0, no held voltage, no internal model state, no sample taken."""
        self.eta_r = np.zeros(self.N)
        self.eta_r_dot = np.zeros(self.N)
        self.V_held: np.ndarray | None = None
        self.y_model: np.ndarray | None = None
        self.last: SampledOutput | None = None
        self._u_last: np.ndarray | None = None

    @staticmethod
    def _key(u: ControlInputs) -> np.ndarray:
        return np.concatenate([[u.theta, u.theta_dot], u.eta, u.eta_dot,
                               [u.theta_d, u.theta_d_dot, u.theta_d_ddot]])

    def sample(self, u: ControlInputs, delay: int | None = None) -> SampledOutput:
        """Take the sample of the period that starts (doStep): the prediction from inputs u and
        the states; the states move to its end and its voltage becomes the held one. With
        delay = 1 the first sample assumes the plant holds meanwhile what :meth:`output` gave
        before any sample (the uncompensated sample of u). delay: 0 or 1 for this sample (None:
        the object's ``delay``)."""
        delay = self.delay if delay is None else delay
        V_h = self.V_held
        if delay and V_h is None:
            V_h = self.predict(u, self.eta_r_dot, self.eta_r, None, self.y_model, delay=0).V
        out = self.predict(u, self.eta_r_dot, self.eta_r, V_h, self.y_model, delay=delay)
        self.eta_r, self.eta_r_dot, self.V_held = out.eta_r, out.eta_r_dot, out.V
        if self.hold == "model":
            self.y_model = out.y_model
        self.last, self._u_last = out, self._key(u)
        return out

    def output(self, u: ControlInputs, delay: int | None = None) -> SampledOutput:
        """The output for inputs u (an output read; no state changes): the last sample if u are
        its inputs, else a fresh prediction from u and the states (before the first sample, and
        for a host that reads the outputs after changing the inputs); delay as in :meth:`sample`."""
        if self.last is not None and np.array_equal(self._key(u), self._u_last):
            return self.last
        return self.predict(u, self.eta_r_dot, self.eta_r, self.V_held, self.y_model, delay=delay)

    def carry_state_from(self, other: "SampledController") -> None:
        """Take over the states of ``other`` (a realisation of the same law at another period):
        eta_r, eta_r_dot, the held voltage and the internal model; no last sample."""
        self.eta_r, self.eta_r_dot = other.eta_r.copy(), other.eta_r_dot.copy()
        self.V_held = None if other.V_held is None else other.V_held.copy()
        self.y_model = None if other.y_model is None else other.y_model.copy()
        self.last, self._u_last = None, None

    def get_state(self) -> np.ndarray:
        """[eta_r, eta_r_dot, has V_held, V_held, has last, last inputs (2N + 5), last eta_r,
        eta_r_dot, V, V_ls, tau, saturated, theta_r_dot, s_theta, lyapunov, has y_model,
        y_model (2N + 2)] as floats (FMU state)."""
        N, npat = self.N, self.np
        Vh = self.V_held if self.V_held is not None else np.full(npat, np.nan)
        p = self.last
        if p is None:
            tail = np.full(2 * N + 5 + 3 * N + 2 * npat + 4, np.nan)
        else:
            tail = np.concatenate([self._u_last, p.eta_r, p.eta_r_dot, p.V, p.V_ls, p.tau,
                                   [float(p.saturated), p.theta_r_dot, p.s_theta, p.lyapunov]])
        ym = self.y_model if self.y_model is not None else np.full(2 * N + 2, np.nan)
        return np.concatenate([self.eta_r, self.eta_r_dot, [float(self.V_held is not None)], Vh,
                               [float(p is not None)], tail,
                               [float(self.y_model is not None)], ym])

    def set_state(self, st: np.ndarray) -> None:
        N, npat = self.N, self.np
        st = np.asarray(st, dtype=float)
        self.eta_r, self.eta_r_dot = st[:N].copy(), st[N:2 * N].copy()
        k = 2 * N
        self.V_held = st[k + 1:k + 1 + npat].copy() if st[k] == 1.0 else None
        k += 1 + npat
        km = k + 1 + (2 * N + 5 + 3 * N + 2 * npat + 4)      # has y_model
        self.y_model = st[km + 1:km + 3 + 2 * N].copy() if st[km] == 1.0 else None
        if st[k] != 1.0:
            self.last, self._u_last = None, None
            return
        q = st[k + 1:]
        a = 0

        def take(m: int) -> np.ndarray:
            nonlocal a
            a += m
            return q[a - m:a].copy()
        self._u_last = take(2 * N + 5)
        r, e, V, Vls, tau = take(N), take(N), take(npat), take(npat), take(N)
        sat, trd, sth, lyap = take(4)
        self.last = SampledOutput(V=V, V_ls=Vls, tau=tau, saturated=bool(sat),
                                  theta_r_dot=float(trd), s_theta=float(sth), lyapunov=float(lyap),
                                  eta_r=r, eta_r_dot=e)
