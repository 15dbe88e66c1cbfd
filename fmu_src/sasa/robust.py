"""The robust SASA attitude law: a sampled integral loop on theta with a reference model,
model-based feedforward, roll-off, anti-windup and collocated beam damping (numpy and scipy only).

The law is built from the controller's own physical parameters (its design model) and a few
tuning figures (:class:`RobustTuning`, produced by :func:`sasa.robust_design.design`). It runs at
the sample period T [s] of the host's step (:meth:`RobustLaw.at_period`).

Design model (docs/model.md sections 3-4). About rest, with no external torque, the total angular
momentum and its integral J0 theta + 2 C eta stay 0, and at quasi-static equilibrium
2 E eta = 2 Phi diag(c) V (Eq. 63). So the bus turns by the static gain

    g_i = -(2 C / J0) (2 E)^-1 (2 Phi diag(c))_i      [rad/V]   (patch i)

and the plant from the voltages to theta is a static gain plus the lightly damped beam modes
(no rigid-body double integrator: the patches exert internal moments only). The law drives the
patches with one signal u [V]: V_i = s_i u with s_i = sign(g_i) on the driven patches (equal
magnitudes, which minimise the peak voltage for a given attitude), 0 on the others, so that
theta = g_u u statically with g_u = sum_driven |g_i| > 0.

At sample k, from theta_d, theta_d_dot, theta_d_ddot, theta and eta:

* reference model (critically damped, w_r = ``reference_bandwidth``):
  r'' = theta_d'' + 2 w_r (theta_d' - r') + w_r^2 (theta_d - r), integrated exactly over the
  period with theta_d taken as the quadratic theta_d + theta_d' t + theta_d'' t^2 / 2 (so r
  tracks a smooth command exactly once its transient has gone, and a step is smoothed);
* feedforward: u_ff = ``feedforward`` (r + L r') / g_u, L = ``lead_samples`` T (the hold's
  half sample and the latency a host may add);
* feedback: e = r - D r' - theta, D = ``feedback_delay`` T (the reference delayed to the
  measurement's mean age over the latencies the law may meet: a measurement a sample old
  beside a fresh command reads as an error of theta' T without it), through the roll-off
  F(s) = w_f^2 / (s^2 + 2 zeta_f w_f s + w_f^2) (w_f = ``rolloff``, zeta_f =
  ``rolloff_damping``; Tustin, prewarped at w_f) into the integrator x: u_fb = x + k_i T e_f,
  x <- x + k_i T e_f, with k_i = ``bandwidth`` / g_u [V/(rad s)] (the loop's crossover is
  ``bandwidth`` on the design model);
* beam damping: u_d = -``damping_gain`` H(s) s y, with y = sum_i s_i (psi'(l2i) - psi'(l1i))^T
  eta [rad] the driven patches' bending rotation in the measured coordinates, so that s y is
  the rate collocated with the patch moments (the power the patches put in is
  sum_i V_i 2 c_i Phi_i^T eta_dot, so -s y dissipates beam energy). The law differentiates the
  rotation itself, through the band-pass: it reads eta, not eta_dot, so a host's rate estimate
  (a marker chain's low-passed differences) does not delay it. H(s) s =
  2 zeta_b w_b s (s cos phi - w_b sin phi) / (s^2 + 2 zeta_b w_b s + w_b^2), where H is
  e^{j phi} at w_b (w_b = ``damping_frequency``, 0: the design model's first beam mode;
  zeta_b = ``damping_width``; phi = ``damping_phase``, a phase lead for the hold and latency),
  then the low-pass m^2 w_b^2 / (s^2 + 1.4 m w_b s + m^2 w_b^2) that keeps the higher beam
  modes out (m = ``damping_rolloff``, 0: none); Tustin, prewarped at w_b;
* u = u_ff + u_fb + u_d, V_i = clip(s_i u, -V_max, V_max).

Anti-windup: while |u| > V_max the integrator does not integrate an error that drives u further
into saturation (conditional integration), and |x| <= V_max always.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Sequence

import numpy as np
import scipy.linalg

from .model import StructuralModel
from .params import ParameterError

__all__ = ["RobustTuning", "RobustOutput", "RobustLaw", "static_gains", "DESIGN_MODELS"]

DESIGN_MODELS = ("galerkin", "fem")
"""Design models of the static gains: N comparison functions, or clamped FE modes."""


@dataclass(frozen=True)
class RobustTuning:
    """Tuning of the robust law (see the module docstring).

    bandwidth [rad/s]: crossover of the integral loop on the design model (> 0);
    reference_bandwidth [rad/s]: reference model w_r (> 0);
    rolloff [rad/s]: roll-off w_f (0: none);
    rolloff_damping [1]: roll-off damping ratio zeta_f (> 0);
    feedforward [1]: weight of the model feedforward (0: none, 1: the design model's inverse);
    lead_samples [1]: feedforward lead in samples (>= 0);
    damping_gain [V s/rad]: collocated beam-damping gain (0: none, >= 0);
    damping_frequency [rad/s]: centre w_b of the damping band-pass (0: the first beam mode of
    the design model);
    damping_width [1]: its damping ratio zeta_b (> 0);
    damping_phase [rad]: its phase at w_b, phi (a lead, in [-pi/2, pi/2]);
    damping_rolloff [1]: the damping low-pass at this multiple of w_b (0: none);
    feedback_delay [1]: delay of the reference the feedback compares theta with, in samples
    (>= 0; 0.5 is the mean of a latency of 0 or 1 sample).
    """

    bandwidth: float = 6.0
    reference_bandwidth: float = 12.0
    rolloff: float = 40.0
    rolloff_damping: float = 0.7
    feedforward: float = 1.0
    lead_samples: float = 1.0
    damping_gain: float = 0.0
    damping_frequency: float = 0.0
    damping_width: float = 0.5
    damping_phase: float = 0.0
    damping_rolloff: float = 0.0
    feedback_delay: float = 0.0

    RANGES = {"bandwidth": (0.0, True), "reference_bandwidth": (0.0, True),
              "rolloff": (0.0, False), "rolloff_damping": (0.0, True),
              "feedforward": (None, False), "lead_samples": (0.0, False),
              "damping_gain": (0.0, False), "damping_frequency": (0.0, False),
              "damping_width": (0.0, True), "damping_phase": (-math.pi / 2, False),
              "damping_rolloff": (0.0, False), "feedback_delay": (0.0, False)}

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            lo, open_ = self.RANGES[f.name]
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ParameterError(f.name, v, _range_text(lo, open_))
            if lo is not None and (v < lo or (open_ and v == lo)):
                raise ParameterError(f.name, v, _range_text(lo, open_))
        if self.damping_phase > math.pi / 2:
            raise ParameterError("damping_phase", self.damping_phase, "[-pi/2, pi/2] rad")

    def as_dict(self) -> dict[str, float]:
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}


def _range_text(lo, open_) -> str:
    if lo is None:
        return "a finite number"
    return f"finite, {'>' if open_ else '>='} {lo:g}"


def static_gains(model: StructuralModel) -> np.ndarray:
    """Static bus attitude per volt of each patch [rad/V] with the bus free and no momentum:
    theta = -(2 C / J0) (2 E)^-1 2 Phi diag(c) V (module docstring)."""
    if model.clamped:
        raise ParameterError("clamped", True, "a free bus")
    return -(2.0 * model.C / model.J0) @ np.linalg.solve(2.0 * model.E, model.input_matrix())


@dataclass(frozen=True)
class RobustOutput:
    """One evaluation: V [V] (clipped), u [V] (before clipping), u_ff, u_fb, u_d [V], saturated."""

    V: np.ndarray
    u: float
    u_ff: float
    u_fb: float
    u_d: float
    saturated: bool


class RobustLaw:
    """The law of the module docstring for one design model, tuning and driven-patch set.

    ``model`` gives the static gains (any basis); ``slopes`` (N, n_patches) maps the measured
    eta [m] to the patches' slope differences, psi'(l2i) - psi'(l1i) of the measured
    coordinates (the Phi of their Galerkin model). States: reference (r [rad], r' [rad/s]),
    roll-off (2), integrator x [V].
    """

    def __init__(self, model: StructuralModel, slopes: np.ndarray, tuning: RobustTuning,
                 drive: Sequence[bool], V_max: float):
        drive = np.asarray(drive, bool)
        if drive.shape != (model.n_patches,):
            raise ParameterError("drive", drive.tolist(), f"{model.n_patches} booleans")
        if not drive.any():
            raise ParameterError("drive", drive.tolist(), "at least one driven patch")
        if not (math.isfinite(V_max) and V_max > 0):
            raise ParameterError("V_max", V_max, "finite, > 0 V")
        g = static_gains(model)
        bad = [i for i in np.nonzero(drive)[0] if not (math.isfinite(g[i]) and g[i] != 0.0)]
        if bad:
            raise ParameterError(f"drive[{bad[0] + 1}]", True,
                                 f"a patch with a non-zero static gain (g = {g[bad[0]]!r} rad/V: "
                                 "check d31, the patch span and the actuator constant)")
        self.model, self.tuning, self.drive, self.V_max = model, tuning, drive, float(V_max)
        self.gains = g
        self.signs = np.where(drive, np.sign(g), 0.0)
        self.g_u = float(np.sum(np.abs(g[drive])))
        self.ki = tuning.bandwidth / self.g_u
        slopes = np.asarray(slopes, float)
        if slopes.ndim != 2 or slopes.shape[1] != model.n_patches:
            raise ParameterError("slopes", slopes.shape, f"(N, {model.n_patches})")
        self.slope_row = slopes @ self.signs         # y = slope_row @ eta [rad]
        self.first_mode = first_mode_frequency(model)
        self.w_b = tuning.damping_frequency or self.first_mode
        self.period: float | None = None
        self.reset()

    # -- discretisation at the host's period ------------------------------------------------
    def at_period(self, T: float) -> None:
        """Discretise the law at sample period T [s] (kept when T is unchanged)."""
        if not (isinstance(T, (int, float)) and math.isfinite(T) and T > 0):
            raise ParameterError("sample period", T, "a finite value > 0 s")
        if self.period is not None and T == self.period:
            return
        t = self.tuning
        wr = t.reference_bandwidth
        # reference model, forced by q(tau) = q0 + q1 tau + q2 tau^2/2 (module docstring)
        Ar = np.array([[0.0, 1.0], [-wr * wr, -2.0 * wr]])
        aug = np.zeros((5, 5))
        aug[:2, :2] = Ar
        aug[1, 2] = 1.0
        aug[2, 3] = 1.0
        aug[3, 4] = 1.0
        E = scipy.linalg.expm(aug * T)
        self._Ar, self._Gr = E[:2, :2], E[:2, 2:]   # z+ = Ar z + Gr (q0, q1, q2)
        if t.rolloff > 0:
            wf, zf = t.rolloff, t.rolloff_damping
            A = np.array([[0.0, 1.0], [-wf * wf, -2.0 * zf * wf]])
            B = np.array([[0.0], [wf * wf]])
            C = np.array([[1.0, 0.0]])
            wp = min(wf, 0.99 * math.pi / T)          # prewarp at w_f (below Nyquist)
            alpha = wp / math.tan(wp * T / 2.0)
            Ad, Bd, Cd, Dd = _tustin(A, B, C, np.zeros((1, 1)), alpha)
            self._Af, self._Bf, self._Cf, self._Df = Ad, Bd[:, 0], Cd[0], float(Dd[0, 0])
        else:
            self._Af, self._Bf = np.zeros((2, 2)), np.zeros(2)
            self._Cf, self._Df = np.zeros(2), 1.0
        wb, zb, ph = self.w_b, t.damping_width, t.damping_phase
        A = np.zeros((4, 4))
        A[:2, :2] = [[0.0, 1.0], [-wb * wb, -2.0 * zb * wb]]
        B = np.array([[0.0], [1.0], [0.0], [0.0]])
        # H(s) s on y: states (q, q') of q'' = y - 2 zeta_b w_b q' - w_b^2 q, output
        # 2 zeta_b w_b (q'' cos phi - w_b q' sin phi) = Cbp (q, q') + Dbp y
        k = 2.0 * zb * wb
        Cbp = k * np.array([-wb * wb * math.cos(ph),
                            -wb * math.sin(ph) - 2.0 * zb * wb * math.cos(ph)])
        Dbp = k * math.cos(ph)
        C = np.zeros((1, 4))
        D = np.zeros((1, 1))
        if t.damping_rolloff > 0:           # band-pass output into the low-pass
            wl = t.damping_rolloff * wb
            A[2:, 2:] = [[0.0, 1.0], [-wl * wl, -1.4 * wl]]
            A[3, :2] = wl * wl * Cbp
            B[3, 0] = wl * wl * Dbp
            C[0, 2] = 1.0
        else:                                # d3, d4 unused: kept at rest (stable, decoupled)
            A[2:, 2:] = -wb * np.eye(2)
            C[0, :2] = Cbp
            D[0, 0] = Dbp
        wp = min(wb, 0.99 * math.pi / T)
        Ad, Bd, Cd, Dd = _tustin(A, B, C, D, wp / math.tan(wp * T / 2.0))
        self._Ad, self._Bd, self._Cd, self._Dd = Ad, Bd[:, 0], Cd[0], float(Dd[0, 0])
        self.period = float(T)

    def reset(self) -> None:
        """Every state 0 (rest, no command)."""
        self.z = np.zeros(2)       # r, r'
        self.w = np.zeros(2)       # roll-off
        self.x = 0.0               # integrator [V]
        self.d = np.zeros(4)       # damping filter

    # -- the law ----------------------------------------------------------------------------
    def _terms(self, theta: float, eta: np.ndarray) -> tuple[float, float, float, float]:
        """(u_ff, e_f, u_fb, u_d) at the current states and inputs."""
        t = self.tuning
        T = self.period
        r, rd = self.z
        u_ff = t.feedforward * (r + t.lead_samples * T * rd) / self.g_u
        e_f = float(self._Cf @ self.w) + self._Df * (r - t.feedback_delay * T * rd - theta)
        u_fb = self.x + self.ki * T * e_f
        y = float(self.slope_row @ eta)
        u_d = -t.damping_gain * (float(self._Cd @ self.d) + self._Dd * y)
        return u_ff, e_f, u_fb, u_d

    def output(self, theta: float, eta: np.ndarray) -> RobustOutput:
        """The voltages at the current states and inputs (needs :meth:`at_period`)."""
        if self.period is None:
            raise ParameterError("sample period", None, "set by at_period before the law runs")
        u_ff, _, u_fb, u_d = self._terms(theta, eta)
        u = u_ff + u_fb + u_d
        V_ls = self.signs * u
        V = np.clip(V_ls, -self.V_max, self.V_max)
        return RobustOutput(V=V, u=u, u_ff=u_ff, u_fb=u_fb, u_d=u_d,
                            saturated=bool(abs(u) > self.V_max))

    def advance(self, theta: float, eta: np.ndarray, theta_d: float, theta_d_dot: float,
                theta_d_ddot: float) -> None:
        """Advance every state over one period with these inputs (the sample's)."""
        if self.period is None:
            raise ParameterError("sample period", None, "set by at_period before the law runs")
        wr = self.tuning.reference_bandwidth
        u_ff, e_f, u_fb, u_d = self._terms(theta, eta)
        u = u_ff + u_fb + u_d
        dx = self.ki * self.period * e_f
        if not (abs(u) > self.V_max and dx * u > 0):       # conditional integration
            self.x = min(max(self.x + dx, -self.V_max), self.V_max)
        # forcing of the reference model: q = theta_d'' + 2 wr theta_d' + wr^2 theta_d along the
        # quadratic extrapolation of theta_d
        q0 = theta_d_ddot + 2.0 * wr * theta_d_dot + wr * wr * theta_d
        q1 = 2.0 * wr * theta_d_ddot + wr * wr * theta_d_dot
        q2 = wr * wr * theta_d_ddot
        D = self.tuning.feedback_delay * self.period
        self.w = self._Af @ self.w + self._Bf * (self.z[0] - D * self.z[1] - theta)
        self.d = self._Ad @ self.d + self._Bd * float(self.slope_row @ eta)
        self.z = self._Ar @ self.z + self._Gr @ np.array([q0, q1, q2])

    def get_state(self) -> np.ndarray:
        return np.concatenate([self.z, self.w, [self.x], self.d])

    def set_state(self, s: np.ndarray) -> None:
        s = np.asarray(s, float)
        self.z, self.w, self.x = s[:2].copy(), s[2:4].copy(), float(s[4])
        self.d = s[5:9].copy()

    # -- linear form ------------------------------------------------------------------------
    def matrices(self) -> dict[str, np.ndarray]:
        """The unsaturated law at the current period as (A, B, C, D): states [r, r', w1, w2, x,
        d1..d4] (:meth:`get_state`), inputs [theta, y, theta_d, theta_d_dot, theta_d_ddot] (y the
        driven patches' bending rotation, module docstring), output u [V]; V = signs u."""
        if self.period is None:
            raise ParameterError("sample period", None, "set by at_period before the law runs")
        t, T, wr = self.tuning, self.period, self.tuning.reference_bandwidth
        A = np.zeros((9, 9))
        B = np.zeros((9, 5))
        Q = np.array([[wr * wr, 2.0 * wr, 1.0], [0.0, wr * wr, 2.0 * wr], [0.0, 0.0, wr * wr]])
        A[:2, :2] = self._Ar
        B[:2, 2:] = self._Gr @ Q
        A[2:4, 2:4] = self._Af
        A[2:4, 0] = self._Bf
        A[2:4, 1] = -t.feedback_delay * T * self._Bf
        B[2:4, 0] = -self._Bf
        A[5:9, 5:9] = self._Ad
        B[5:9, 1] = self._Bd
        kT = self.ki * T
        ef_state = np.zeros(9)              # e_f = Cf w + Df (r - D r' - theta)
        ef_state[2:4] = self._Cf
        ef_state[0] = self._Df
        ef_state[1] = -self._Df * t.feedback_delay * T
        ef_in = np.zeros(5)
        ef_in[0] = -self._Df
        A[4] = kT * ef_state
        A[4, 4] += 1.0
        B[4] = kT * ef_in
        C = kT * ef_state
        C[4] += 1.0
        C[0] += t.feedforward / self.g_u
        C[1] += t.feedforward * t.lead_samples * T / self.g_u
        C[5:9] = -t.damping_gain * self._Cd
        D = kT * ef_in
        D[1] = -t.damping_gain * self._Dd
        return {"A": A, "B": B, "C": C[None, :], "D": D[None, :]}


def _tustin(A, B, C, D, alpha):
    """Bilinear discretisation s = alpha (z - 1)/(z + 1) (alpha = 2/T, or w / tan(w T/2)
    prewarped at w): H_d(z) = D + C (s I - A)^-1 B with x_{k+1} = Ad x_k + Bd u_k,
    y_k = Cd x_k + Dd u_k."""
    I = np.eye(A.shape[0])
    Minv = np.linalg.inv(alpha * I - A)
    Ad = Minv @ (alpha * I + A)
    Bd = 2.0 * alpha * Minv @ Minv @ B
    Cd = C
    Dd = D + C @ Minv @ B
    return Ad, Bd, Cd, Dd


def first_mode_frequency(model: StructuralModel) -> float:
    """The first beam mode's natural frequency [rad/s] with the bus free (rigid-body mode
    removed: mass 2A - 4 C C^T / J0, stiffness 2E)."""
    Meff = 2.0 * model.A - np.outer(2.0 * model.C, 2.0 * model.C) / model.J0
    w2 = scipy.linalg.eigh(2.0 * model.E, Meff, eigvals_only=True)
    return float(math.sqrt(w2[0]))
