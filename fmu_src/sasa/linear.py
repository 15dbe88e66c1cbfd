"""Linear models of the SASA plant and of its controllers as python-control systems.

Everything here is linearised about rest (eta = 0, q_dot = 0, zero tracking error), where the
plant's nonlinear terms (Coriolis, m11(eta), docs/model.md section 4) are quadratic, so these
models are exact to first order. All systems are :class:`control.StateSpace` objects of the
python-control package (imported as ``ct``; the paper's law is :mod:`sasa.control`, imported
by name below), with named inputs, outputs and states.

Plant (:func:`plant_ss`): inputs the patch voltages ``V1 .. Vp`` [V]; outputs ``theta`` [rad],
``theta_dot`` [rad/s], the Galerkin coordinates ``eta1 .. etaN`` [m] and ``eta_dot1 .. eta_dotN``
[m/s] (for a finite-element plant the L2 projection of its deflection field on N comparison
functions, as :class:`sasa.plant.Plant` outputs them) and ``tip`` [m] (tip deflection).

Rigid-body mode. The voltages act on the beams only (internal moments), so the total angular
momentum z1 = J0 theta_dot + 2 C eta_dot (Eq. 30 at rest) and its integral J0 theta + 2 C eta
are not changed by V: the linearised plant has a double eigenvalue at 0 that V cannot reach.
``rigid_body=False`` removes it: for a plant that starts with zero momentum and zero momentum
angle (e.g. at rest) and has no bearing friction, theta = -2 C eta / J0 exactly, and the state
is (eta, eta_dot) under the effective mass 2A - 4 C C^T / J0. This minimal form is what loop
analyses (margins, damping) use.

Controllers: the integral baseline (:func:`integral_baseline_ss`, :mod:`sasa.baseline`) and the
paper's law linearised about the zero-error rest point (:func:`sasa_law_ss`).

Loop figures (:func:`loop_margins`): the classical margins of python-control's
:func:`control.stability_margins` and the balanced (skew 0) disk margin of
:func:`control.disk_margins`,

    alpha_max = 1 / max_w |S(e^{jwT}) - 1/2| = 2 / max_w |S - T|,  S = 1 / (1 + L), T = L / (1 + L),

for the loop L broken at the plant input with the negative-feedback convention (u = -L-path).
The loop stays stable for every simultaneous gain and phase change f of the loop in the disk
{(1 + d/2) / (1 - d/2): |d| < alpha_max}: gains in
[(2 - alpha)/(2 + alpha), (2 + alpha)/(2 - alpha)]
at zero phase, phases up to 2 atan(alpha/2) at unit gain (Seiler, Packard and Gahinet, "An
introduction to disk margins", IEEE Control Systems 2020). :func:`disk_margin_grid` evaluates
the same formula with numpy on a
frequency grid (no python-control), as an independent check.
"""
from __future__ import annotations

import math
from typing import Sequence

import control as ct  # python-control; NOT sasa.control (the paper's law)
import numpy as np

from .control import allocation_matrix
from .errors import SasaError
from .galerkin import comparison_functions
from .model import StructuralModel
from .params import ControlGains, ParameterError, SasaParams, validate_n_functions
from .plant import DISCRETISATIONS, basis_change, plant_model


class LinearModelError(SasaError, ValueError):
    """A linear model that does not exist for the request (names the field and what is allowed)."""

    exit_status = 2


# ----------------------------------------------------------------------------------------------
# plant


def galerkin_output_map(model: StructuralModel, N: int) -> np.ndarray:
    """Matrix (N, n) from the model's coordinates to the Galerkin coordinates of N comparison
    functions: the identity for a Galerkin model of N functions, else the L2 least-squares fit of
    the deflection field (:func:`sasa.plant.basis_change`, the plant's own output map)."""
    N = validate_n_functions(N)
    if model.kind == "galerkin" and model.n == N:
        return np.eye(N)
    gal = lambda x: comparison_functions(x, N, model.l)  # noqa: E731
    edges = model.info.get("edges", np.linspace(0.0, model.l, 41))
    return basis_change(model.deflection_basis, gal, edges)


def _voltage_names(n_patches: int) -> list[str]:
    return [f"V{i}" for i in range(1, n_patches + 1)]


def _output_names(N: int) -> list[str]:
    return (["theta", "theta_dot"] + [f"eta{j}" for j in range(1, N + 1)]
            + [f"eta_dot{j}" for j in range(1, N + 1)] + ["tip"])


def model_ss(model: StructuralModel, N: int = 4, rigid_body: bool = True) -> ct.StateSpace:
    """Continuous linear plant of a structural model about rest (see the module docstring).

    States [theta, eta, theta_dot, eta_dot] (model coordinates), or [eta, eta_dot] with
    ``rigid_body=False`` (needs no bearing friction). Inputs V1..Vp [V]; outputs theta [rad],
    theta_dot [rad/s], eta1..etaN [m], eta_dot1..eta_dotN [m/s] (Galerkin, N functions), tip [m].
    """
    if model.clamped:
        raise LinearModelError("model.clamped = True: allowed a free bus (the plant of a loop)")
    n, npat = model.n, model.n_patches
    P = galerkin_output_map(model, N)
    tip = model.tip_map()
    G = model.input_matrix()                      # 2 Phi diag(c), (n, p)
    twoE, twoA, twoC = 2.0 * model.E, 2.0 * model.A, 2.0 * model.C
    names = _output_names(N)
    if rigid_body:
        M = np.zeros((n + 1, n + 1))
        M[0, 0], M[0, 1:], M[1:, 0], M[1:, 1:] = model.J0, twoC, twoC, twoA
        K = np.zeros((n + 1, n + 1))
        K[1:, 1:] = twoE
        D = model.mu * K
        D[0, 0] = model.bearing_friction
        Gq = np.vstack([np.zeros((1, npat)), G])
        Minv = np.linalg.inv(M)
        m = n + 1
        A = np.block([[np.zeros((m, m)), np.eye(m)], [-Minv @ K, -Minv @ D]])
        B = np.vstack([np.zeros((m, npat)), Minv @ Gq])
        C = np.zeros((len(names), 2 * m))
        C[0, 0] = C[1, m] = 1.0
        C[2:2 + N, 1:m] = P
        C[2 + N:2 + 2 * N, m + 1:] = P
        C[-1, 1:m] = tip
        states = ["theta"] + [f"q{j}" for j in range(1, n + 1)] + ["theta_dot"] + \
            [f"q_dot{j}" for j in range(1, n + 1)]
    else:
        if model.bearing_friction != 0:
            raise LinearModelError(
                f"rigid_body = False with bearing_friction = {model.bearing_friction}: "
                "allowed only "
                "bearing_friction = 0 (the momentum is then conserved)")
        Meff = twoA - np.outer(twoC, twoC) / model.J0
        Minv = np.linalg.inv(Meff)
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ twoE, -model.mu * Minv @ twoE]])
        B = np.vstack([np.zeros((n, npat)), Minv @ G])
        th = -twoC / model.J0                      # theta = -2 C eta / J0
        C = np.zeros((len(names), 2 * n))
        C[0, :n] = th
        C[1, n:] = th
        C[2:2 + N, :n] = P
        C[2 + N:2 + 2 * N, n:] = P
        C[-1, :n] = tip
        states = [f"q{j}" for j in range(1, n + 1)] + [f"q_dot{j}" for j in range(1, n + 1)]
    return ct.ss(A, B, C, np.zeros((len(names), npat)), inputs=_voltage_names(npat),
                 outputs=names, states=states, name=f"plant_{model.kind}")


def plant_ss(params: SasaParams, discretisation: str = "galerkin", N: int = 4,
             fem_modes: int = 8, fem_elements: int = 60, rigid_body: bool = True) -> ct.StateSpace:
    """Continuous linear plant of ``params`` about rest (:func:`model_ss` of
    :func:`sasa.plant.plant_model`): Galerkin with N functions, or finite elements
    (``fem_elements``) truncated to ``fem_modes`` clamped modes."""
    if discretisation not in DISCRETISATIONS:
        raise ParameterError("discretisation", discretisation, f"one of {DISCRETISATIONS}")
    model = plant_model(params, N, discretisation, fem_modes, fem_elements)
    return model_ss(model, N, rigid_body)


def common_voltage(sys: ct.StateSpace, output: str | Sequence[str] = "theta",
                   weights: Sequence[float] | None = None) -> ct.StateSpace:
    """The plant with one input ``V`` [V] applied to every patch times ``weights`` (default all 1:
    the same voltage on every patch), restricted to ``output``."""
    ins = [n for n in sys.input_labels]
    w = np.ones(len(ins)) if weights is None else np.asarray(weights, float)
    if w.shape != (len(ins),):
        raise ParameterError("weights", list(w), f"{len(ins)} values, one per patch")
    outs = [output] if isinstance(output, str) else list(output)
    sub = sys[outs, ins]
    return ct.ss(sub.A, sub.B @ w[:, None], sub.C, sub.D @ w[:, None], inputs=["V"],
                 outputs=outs, states=sub.state_labels, name=sys.name)


def static_gain(sys: ct.StateSpace) -> np.ndarray:
    """Static gain of a stable (or rigid-body-free) system, -C A^-1 B + D, solved without the
    singular rigid-body block: for a system built with ``rigid_body=False`` this is exact."""
    return -sys.C @ np.linalg.solve(sys.A, sys.B) + sys.D


def voltage_to_theta_gain(params: SasaParams, discretisation: str = "galerkin", N: int = 4,
                          fem_modes: int = 8, fem_elements: int = 60) -> float:
    """Static attitude per volt on every patch [rad/V]: theta = -2 C eta_s / J0 with
    2E eta_s = 2 Phi diag(c) V (the bus turns against the beams' static deflection)."""
    sys = common_voltage(plant_ss(params, discretisation, N, fem_modes, fem_elements,
                                  rigid_body=False))
    return float(static_gain(sys)[0, 0])


def passive_modes(sys: ct.StateSpace, k: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Natural frequencies [rad/s] and damping ratios of the flexible modes of a continuous
    plant (poles with Im > 0, lowest first; python-control's :func:`control.damp`)."""
    wn, zeta, poles = ct.damp(sys, doprint=False)
    sel = np.imag(poles) > 0
    order = np.argsort(wn[sel])
    w, z = wn[sel][order], zeta[sel][order]
    return (w[:k], z[:k]) if k else (w, z)


# ----------------------------------------------------------------------------------------------
# controllers


def integral_baseline_ss(ki: float = 1e5, prefilter: float = 40.0, polarity: float = -1.0,
                         dt: float | None = None, drive: Sequence[bool] = (True, False)
                         ) -> ct.StateSpace:
    """The integral baseline law (continuous, or discrete at sample period ``dt`` [s]).

    Inputs ``theta_d`` [rad] (command), ``theta`` [rad] (measured); outputs V1..Vp [V], one per
    entry of ``drive``: the law's voltage on the driven patches, 0 on the others (default: patch
    1 only, SasaController's default). Continuous: f' = a (theta_d - f) (prefilter, a =
    ``prefilter`` [rad/s]), x' = ki (f - theta), V = polarity x; ``ki`` [V/(rad s)]. ``polarity``
    (+-1) is the sign of the plant's static attitude per volt (:func:`voltage_to_theta_gain`; -1
    for the Table 1 set: a positive voltage bends the beams so that the bus turns negative).

    Discrete (what :class:`sasa.baseline.IntegralBaseline` runs without saturation and without
    feedforward): the prefilter is the exact zero-order-hold discretisation (f_{k+1} = p f_k +
    (1 - p) theta_d_k, p = e^{-a dt}), the integrator includes the current error,
    u_k = x_k + ki dt (f_k - theta_k), x_{k+1} = u_k, V_k = polarity u_k.
    """
    for name, v in (("ki", ki), ("prefilter", prefilter)):
        if not (math.isfinite(v) and v > 0):
            raise ParameterError(name, v, "a finite value > 0")
    if polarity not in (-1.0, 1.0, -1, 1):
        raise ParameterError("polarity", polarity, "+1 or -1")
    mask = np.asarray(drive, bool)
    if mask.ndim != 1 or not mask.any():
        raise ParameterError("drive", list(drive), "one boolean per patch, at least one true")
    outs = _voltage_names(len(mask))
    one = mask.astype(float)[:, None]
    if dt is None:
        A = np.array([[-prefilter, 0.0], [ki, 0.0]])
        B = np.array([[prefilter, 0.0], [0.0, -ki]])
        C = polarity * np.hstack([np.zeros_like(one), one])
        D = np.zeros((len(mask), 2))
        return ct.ss(A, B, C, D, inputs=["theta_d", "theta"], outputs=outs,
                     states=["f", "x"], name="integral_baseline")
    if not (math.isfinite(dt) and dt > 0):
        raise ParameterError("dt", dt, "a finite sample period > 0 s")
    p = math.exp(-prefilter * dt)
    k = ki * dt
    A = np.array([[p, 0.0], [k, 1.0]])
    B = np.array([[1.0 - p, 0.0], [0.0, -k]])
    C = polarity * np.hstack([k * one, one])       # V_k = polarity (x_k + k (f_k - theta_k))
    D = polarity * np.hstack([np.zeros_like(one), -k * one])
    return ct.ss(A, B, C, D, dt, inputs=["theta_d", "theta"], outputs=outs,
                 states=["f", "x"], name="integral_baseline")


def sasa_law_ss(model: StructuralModel, gains: ControlGains, drive: Sequence[bool] | None = None,
                dt: float | None = None) -> ct.StateSpace:
    """The paper's law (Eqs. 34-37, 66-67, 63-65) linearised about the zero-error rest point.

    ``model`` is the controller's own Galerkin model; ``drive`` the driven patches (default all).
    Inputs: ``theta``, ``theta_dot``, ``eta1..etaN``, ``eta_dot1..eta_dotN`` (measured, Galerkin),
    ``theta_d``, ``theta_d_dot``, ``theta_d_ddot``; outputs V1..Vp [V] (unclipped); state
    eta_r_dot [m/s] (eta_r is not read by the law and is left out). At rest m11 = J0 and
    c11 = c12 = c21 = 0, so with s_theta = theta_dot - theta_d_dot + lambda (theta - theta_d),
    theta_r_ddot = theta_d_ddot - lambda (theta_dot - theta_d_dot) and
    a = K_theta l s_theta - J0 theta_r_ddot:

        eta_r_dot' = (2C)^+ a,
        tau = 2C theta_r_ddot + 2A (2C)^+ a + delta 2E (eta + mu eta_dot)
              - K_xi D_f (eta_dot - eta_r_dot),
        V = Pi tau  (Pi: the least-squares allocation of :func:`sasa.control.allocation_matrix`).

    Discrete at ``dt``: the exact update with the inputs held over the period (what
    :meth:`sasa.control.SasaController.advance` does at rest) and the law evaluated at the start
    of the period.
    """
    N = model.n
    drive = np.ones(model.n_patches, bool) if drive is None else np.asarray(drive, bool)
    if drive.shape != (model.n_patches,):
        raise ParameterError("drive", drive.tolist(), f"{model.n_patches} booleans, one per patch")
    lam, Kth, Kxi, dl = gains.lambda_theta, gains.K_theta, gains.K_xi, gains.delta
    twoC = 2.0 * model.C
    Cp = twoC / (twoC @ twoC)
    twoA, twoE = 2.0 * model.A, 2.0 * model.E
    Pi = allocation_matrix(model, drive)
    # input vector u = [theta, theta_dot, eta (N), eta_dot (N), theta_d, theta_d_dot, theta_d_ddot]
    nu = 2 * N + 5
    i_th, i_thd, i_eta, i_etad = 0, 1, slice(2, 2 + N), slice(2 + N, 2 + 2 * N)
    i_d, i_dd, i_ddd = 2 + 2 * N, 3 + 2 * N, 4 + 2 * N
    s = np.zeros(nu)                     # s_theta
    s[i_thd], s[i_dd], s[i_th], s[i_d] = 1.0, -1.0, lam, -lam
    r = np.zeros(nu)                     # theta_r_ddot
    r[i_ddd], r[i_thd], r[i_dd] = 1.0, -lam, lam
    a = Kth * model.l * s - model.J0 * r
    T = np.outer(twoC, r) + np.outer(twoA @ Cp, a)      # tau per input, (N, nu)
    T[:, i_eta] += dl * twoE
    T[:, i_etad] += dl * model.mu * twoE - Kxi * model.D_f
    Bc = np.outer(Cp, a)                                # eta_r_dot' per input
    Cc = Pi @ (Kxi * model.D_f)                         # V per eta_r_dot
    Dc = Pi @ T
    ins = ["theta", "theta_dot"] + [f"eta{j}" for j in range(1, N + 1)] + \
        [f"eta_dot{j}" for j in range(1, N + 1)] + ["theta_d", "theta_d_dot", "theta_d_ddot"]
    outs = _voltage_names(model.n_patches)
    states = [f"eta_r_dot{j}" for j in range(1, N + 1)]
    if dt is None:
        return ct.ss(np.zeros((N, N)), Bc, Cc, Dc, inputs=ins, outputs=outs, states=states,
                     name="sasa_law")
    if not (math.isfinite(dt) and dt > 0):
        raise ParameterError("dt", dt, "a finite sample period > 0 s")
    return ct.ss(np.eye(N), dt * Bc, Cc, Dc, dt, inputs=ins, outputs=outs, states=states,
                 name="sasa_law")


# ----------------------------------------------------------------------------------------------
# loops


def discretise(sys: ct.StateSpace, dt: float, latency: int = 0) -> ct.StateSpace:
    """Zero-order-hold discretisation at ``dt`` [s] (:func:`control.c2d`) with ``latency``
    whole samples of input delay (the voltage reaches the plant that many periods late)."""
    if isinstance(latency, bool) or not isinstance(latency, int) or latency < 0:
        raise ParameterError("latency", latency, "an integer >= 0 samples")
    d = ct.c2d(sys, dt, method="zoh")
    if latency == 0:
        return d
    m = sys.ninputs
    nz = m * latency                    # delay line z_1 .. z_latency, each m long
    Ad = np.zeros((nz, nz))
    Ad[m:, :-m] = np.eye(nz - m)         # z_{i+1}(k+1) = z_i(k)
    Bd = np.zeros((nz, m))
    Bd[:m] = np.eye(m)                   # z_1(k+1) = u(k)
    Cd = np.zeros((m, nz))
    Cd[:, -m:] = np.eye(m)               # the plant holds z_latency(k) = u(k - latency)
    delay = ct.ss(Ad, Bd, Cd, np.zeros((m, m)), dt, inputs=list(sys.input_labels),
                  outputs=[f"{n}_delayed" for n in sys.input_labels])
    out = ct.series(delay, d)
    return ct.ss(out.A, out.B, out.C, out.D, dt, inputs=list(sys.input_labels),
                 outputs=list(sys.output_labels), name=sys.name)


def frequency_grid(dt: float | None, lo: float = 1e-3, hi: float = 1e5, n: int = 4000,
                   poles: Sequence[complex] = ()) -> np.ndarray:
    """Log-spaced frequencies [rad/s] up to ``hi`` (continuous) or to just below Nyquist pi/dt,
    refined near each lightly damped pole in ``poles`` (s-plane, or z-plane when ``dt`` is set):
    201 points within 20 half-power bandwidths of its frequency. A peak of |S| that is narrower
    than the log spacing is otherwise missed (a disk margin of the baseline on Galerkin-4 came out
    3 % high on 4000 log points alone)."""
    top = hi if dt is None else math.pi / dt * (1.0 - 1e-9)
    grids = [np.logspace(math.log10(lo), math.log10(top), n)]
    for p in np.asarray(poles, complex):
        s = p if dt is None else np.log(p) / dt if p != 0 else -np.inf
        w0, sigma = abs(s.imag), -s.real
        if not (np.isfinite(w0) and w0 > lo and math.isfinite(sigma) and 0 <= sigma < 0.2 * w0):
            continue
        half = 20.0 * max(sigma, 1e-6 * w0)
        grids.append(np.linspace(max(lo, w0 - half), min(top, w0 + half), 201))
    return np.unique(np.concatenate(grids))


def loop_margins(L: ct.StateSpace, omega: np.ndarray | None = None) -> dict:
    """Margins of a SISO loop L (negative feedback): gain margin [1], phase margin [deg],
    stability margin min |1 + L| [1] and their frequencies [rad/s] from
    :func:`control.stability_margins` of L's frequency response on the grid; the balanced disk
    margin
    alpha (:func:`control.disk_margins`, skew 0, on ``omega``, default :func:`frequency_grid`
    refined at the open- and closed-loop poles) with its disk gain margin [dB] and disk phase
    margin [deg]. The disk margin is meaningful for a stable closed loop only."""
    if not L.issiso():
        raise LinearModelError(f"loop with {L.ninputs} inputs, {L.noutputs} outputs: allowed SISO")
    dt = None if not L.isdtime() else float(L.dt)
    if omega is None:
        w = frequency_grid(dt, poles=np.concatenate([ct.poles(L), closed_loop_poles(L)]))
    else:
        w = np.asarray(omega, float)
    # on the frequency response: python-control 0.10.2's state-space path falls back to its own
    # grid for these lightly damped discrete loops and reported unit-gain crossings where
    # |L| < 0.44 (the baseline on Galerkin-4 at 100 Hz: phase margin 4.1 deg for 89.7, stability
    # margin 0.92 for 0.57; tests/test_linear.py checks the figures against a numpy sweep)
    gm, pm, sm, wpc, wgc, wms = ct.stability_margins(ct.frd(L, w), returnall=False)
    dm, dgm, dpm = ct.disk_margins(L, w, skew=0.0)
    return {"gain_margin": float(gm), "phase_margin": float(pm), "stability_margin": float(sm),
            "w_phase_crossover": float(wpc), "w_gain_crossover": float(wgc),
            "disk_margin": float(dm), "disk_gain_margin_db": float(dgm),
            "disk_phase_margin": float(dpm)}


def frequency_response_siso(L: ct.StateSpace, omega: np.ndarray) -> np.ndarray:
    """L at s = j omega (continuous) or z = e^{j omega dt} (discrete), by solving
    (sI - A) x = B with numpy at each frequency (no python-control frequency code)."""
    A, B, C, D = (np.asarray(X, float) for X in (L.A, L.B, L.C, L.D))
    n = A.shape[0]
    dt = L.dt if L.isdtime() and L.dt not in (True, None) else None
    s = np.exp(1j * omega * dt) if dt else 1j * omega
    out = np.empty(len(omega), complex)
    I = np.eye(n)
    for k, sk in enumerate(s):
        out[k] = (C @ np.linalg.solve(sk * I - A, B))[0, 0] + D[0, 0]
    return out


def disk_margin_grid(L: ct.StateSpace, omega: np.ndarray) -> float:
    """Balanced disk margin alpha = 2 / max |S - T| = 1 / max |S - 1/2| on a grid, with numpy
    (S = 1/(1 + L), T = L/(1 + L)); an independent check of :func:`loop_margins`."""
    Lw = frequency_response_siso(L, omega)
    S = 1.0 / (1.0 + Lw)
    T = Lw / (1.0 + Lw)
    return float(2.0 / np.max(np.abs(S - T)))


def feedback_loop(plant: ct.StateSpace, feedback: ct.StateSpace, dt: float,
                  latency: int = 0) -> ct.StateSpace:
    """The discrete SISO loop L broken at the plant input, negative-feedback convention
    (closed loop 1 / (1 + L)): ``plant`` continuous, one input (a voltage [V]) and the outputs
    ``feedback`` reads, discretised with zero-order hold at ``dt`` [s] and ``latency`` samples of
    input delay (:func:`discretise`), then ``feedback`` (discrete at ``dt``, from those outputs to
    the voltage) with its sign turned: u = -L u."""
    P = discretise(plant, dt, latency)
    K = feedback[:, list(plant.output_labels)]
    if K.ninputs != P.noutputs or K.noutputs != 1 or P.ninputs != 1:
        raise LinearModelError(f"loop of a {P.ninputs}-input plant and a {K.noutputs}-output "
                               "feedback: allowed one voltage input and one voltage output")
    L = ct.series(P, K)
    return ct.ss(L.A, L.B, -L.C, -L.D, dt)


def baseline_loop(plant: ct.StateSpace, dt: float, latency: int = 0, ki: float = 1e5,
                  polarity: float = -1.0) -> ct.StateSpace:
    """The integral baseline's loop (:func:`integral_baseline_ss` at ``dt``, its theta input)
    around a one-voltage plant whose output ``theta`` [rad] it reads (:func:`feedback_loop`)."""
    K = integral_baseline_ss(ki, 40.0, polarity, dt, drive=(True,))
    return feedback_loop(plant[["theta"], :], K[["V1"], ["theta"]], dt, latency)


def closed_loop_poles(L: ct.StateSpace) -> np.ndarray:
    """Poles of the negative-feedback loop 1/(1 + L) (:func:`control.feedback`)."""
    return ct.poles(ct.feedback(L, 1))


def to_continuous_poles(poles: np.ndarray, dt: float | None) -> np.ndarray:
    """Equivalent continuous poles s = log(z) / dt of discrete poles (identity if ``dt`` is
    None)."""
    poles = np.asarray(poles, complex)
    return poles if dt is None else np.log(poles) / dt
