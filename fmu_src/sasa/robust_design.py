"""Design and linear analysis of the robust SASA law (:mod:`sasa.robust`) with python-control.

Cells. A cell is (plant, parameter case, latency) at a sample rate:

* plant: ``"G4"`` (Galerkin, 4 comparison functions), ``"FE-8"`` / ``"FE-16"`` (Hermite finite
  elements, 60 per beam, truncated to 8 / 16 clamped modes), linearised about rest with the
  rigid-body mode removed (:func:`plant_ss`);
* parameter case (:data:`PARAMETER_CASES`): the PLANT's parameters scaled (E_b, d31 or rho_b by
  0.8 or 1.2, or the corner E_b x1.15, d31 x0.8, rho_b x1.1), while the law keeps its own;
* latency: whole samples by which the voltage reaches the plant late, not told to the law.

The loop is broken at the law's signal u [V] (V_i = s_i u, :mod:`sasa.robust`): L = -K P with
P the zero-order-hold plant from u to (theta, y) with the latency, K the law's feedback part.
Its figures: the balanced disk margin (:func:`control.disk_margins`, skew 0; Seiler, Packard and
Gahinet, IEEE Control Systems 2020) and the first beam mode's closed-loop damping ratio against
the passive one. :func:`simulate` runs the sampled loop with the law itself (:class:`RobustLaw`,
saturation and anti-windup included), 1 urad of Gaussian attitude noise and the latency;
:func:`ring_down` releases the beam from its first mode (theta_d = 0) and measures the tip's
decay. :func:`controller_ss` is the law's linearisation with SasaController's inputs and
outputs, for loop analyses by signal name.

:func:`design` produces a :class:`RobustTuning` from the physical parameters at a sample rate:
it scales the loop to the design model's static gain and chooses the crossover, the roll-off
and (where the rate allows) the beam-damping gain that maximise the worst disk margin over its
own uncertainty set (the design model and the Galerkin-4 model with E_b, d31 and rho_b at
+-20 %, two corners of that box, and latency 0 or 1),
subject to a crossover that settles the weakest of those plants in time.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field, replace
from typing import Sequence

import control as ct  # python-control; NOT sasa.control (the paper's law)
import numpy as np

from .errors import SasaError
from .galerkin import comparison_functions, galerkin_model
from .model import StructuralModel
from .params import ParameterError, SasaParams, table1
from .plant import basis_change, plant_model
from .robust import DESIGN_MODELS, RobustLaw, RobustTuning, static_gains
from .robustness import (LATENCIES, PARAMETER_CASES, PLANTS, SLEW, TRACKING,  # the cells
                         perturbed_params)

__all__ = ["PLANTS", "PARAMETER_CASES", "LATENCIES", "DesignError", "plant_ss", "make_law",
           "law_ss", "controller_ss", "loop_transfer", "disk_margin", "first_mode_damping", "simulate",
           "CellResult", "evaluate_cell", "evaluate_grid", "worst", "design", "Design", "ring_down",
           "first_mode_state", "decay_time", "SLEW", "TRACKING", "RING_DOWN"]


class DesignError(SasaError, ValueError):
    """Physical parameters or a request the robust law cannot be designed for."""

    exit_status = 2


# ----------------------------------------------------------------------------------------------
# plant and law as python-control systems


def plant_ss(params: SasaParams, discretisation: str = "galerkin", N: int = 4,
             fem_modes: int = 8, fem_elements: int = 60) -> ct.StateSpace:
    """Continuous plant about rest with the rigid-body mode removed (no bearing friction, the
    loop starts at rest: theta = -2 C eta / J0 exactly). States (q, q_dot) in the model's own
    coordinates under the mass 2A - 4 C C^T / J0; inputs V1..Vp [V]; outputs ``theta`` [rad],
    ``eta1..N`` [m] and ``eta_dot1..N`` [m/s] (the Galerkin coordinates of N comparison
    functions, the plant FMU's outputs: the L2 fit of the deflection for a finite-element plant)
    and ``tip`` [m]."""
    model = plant_model(params, N, discretisation, fem_modes, fem_elements)
    if model.bearing_friction != 0:
        raise ParameterError("bearing_friction", model.bearing_friction, "0 (momentum conserved)")
    n, npat = model.n, model.n_patches
    if model.kind == "galerkin" and n == N:
        P = np.eye(N)
    else:
        gal = lambda x: comparison_functions(x, N, model.l)  # noqa: E731
        P = basis_change(model.deflection_basis, gal, model.info["edges"])
    twoA, twoC, twoE = 2.0 * model.A, 2.0 * model.C, 2.0 * model.E
    Minv = np.linalg.inv(twoA - np.outer(twoC, twoC) / model.J0)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ twoE, -model.mu * Minv @ twoE]])
    B = np.vstack([np.zeros((n, npat)), Minv @ model.input_matrix()])
    C = np.zeros((2 * N + 2, 2 * n))
    C[0, :n] = -twoC / model.J0
    C[1:1 + N, :n] = P
    C[1 + N:1 + 2 * N, n:] = P
    C[-1, :n] = model.tip_map()
    outs = (["theta"] + [f"eta{j}" for j in range(1, N + 1)]
            + [f"eta_dot{j}" for j in range(1, N + 1)] + ["tip"])
    return ct.ss(A, B, C, np.zeros((2 * N + 2, npat)), inputs=[f"V{i + 1}" for i in range(npat)],
                 outputs=outs, name=f"plant_{model.kind}")


def make_law(params: SasaParams, tuning: RobustTuning, drive: Sequence[bool] | None = None,
             design_model: str = "fem", design_modes: int = 8, design_elements: int = 60,
             N: int = 4) -> RobustLaw:
    """The :class:`RobustLaw` of ``params`` (the law's own physical parameters): static gains
    from the design model (``design_model`` "fem": ``design_modes`` clamped modes of
    ``design_elements`` elements; "galerkin": N comparison functions), the collocated rate from
    the Galerkin-N model's patch slopes (the coordinates the law measures)."""
    if design_model not in DESIGN_MODELS:
        raise ParameterError("design_model", design_model, f"one of {DESIGN_MODELS}")
    model = plant_model(params, N, design_model, design_modes, design_elements)
    drive = [True] * model.n_patches if drive is None else list(drive)
    gal = model if design_model == "galerkin" else galerkin_model(params, N)
    return RobustLaw(model, gal.Phi, tuning, drive, params.V_max)


def law_ss(law: RobustLaw, T: float) -> ct.StateSpace:
    """The unsaturated law at period T [s] as a discrete system: inputs ``theta`` [rad], ``y``
    [rad] (the driven patches' bending rotation), ``theta_d``, ``theta_d_dot``, ``theta_d_ddot``; output ``u`` [V]."""
    law.at_period(T)
    m = law.matrices()
    return ct.ss(m["A"], m["B"], m["C"], m["D"], T,
                 inputs=["theta", "y", "theta_d", "theta_d_dot", "theta_d_ddot"], outputs=["u"],
                 states=["r", "r_dot", "w1", "w2", "x", "d1", "d2", "d3", "d4"], name="robust_law")


def controller_ss(law: RobustLaw, T: float) -> ct.StateSpace:
    """The unsaturated law at period T [s] with SasaController's inputs and outputs: inputs
    ``theta``, ``theta_dot``, ``eta1..N``, ``eta_dot1..N``, ``theta_d``, ``theta_d_dot``,
    ``theta_d_ddot``; outputs ``V1..Vp`` [V] (the law reads theta, eta and the command)."""
    K = law_ss(law, T)
    N = law.slope_row.size
    M = np.zeros((5, 2 * N + 5))            # [theta, y, refs] = M @ SasaController's inputs
    M[0, 0] = 1.0
    M[1, 2:2 + N] = law.slope_row
    M[2:, 2 + 2 * N:] = np.eye(3)
    ins = (["theta", "theta_dot"] + [f"eta{j}" for j in range(1, N + 1)]
           + [f"eta_dot{j}" for j in range(1, N + 1)] + ["theta_d", "theta_d_dot", "theta_d_ddot"])
    s = law.signs[:, None]
    return ct.ss(K.A, K.B @ M, s @ K.C, s @ K.D @ M, T, inputs=ins,
                 outputs=[f"V{i + 1}" for i in range(law.signs.size)], states=K.state_labels,
                 name="robust_controller")


def _u_plant(law: RobustLaw, plant: ct.StateSpace) -> ct.StateSpace:
    """The continuous plant from u (V_i = s_i u) to (theta, y)."""
    eta = [i for i, o in enumerate(plant.output_labels) if o.startswith("eta") and
           not o.startswith("eta_dot")]
    Cy = np.vstack([plant.C[0], law.slope_row @ plant.C[eta]])
    return ct.ss(plant.A, plant.B @ law.signs[:, None], Cy, np.zeros((2, 1)),
                 inputs=["u"], outputs=["theta", "y"])


def _delayed(sys: ct.StateSpace, latency: int) -> ct.StateSpace:
    """A discrete system with ``latency`` samples of delay at its single input."""
    if latency == 0:
        return sys
    Ad = np.zeros((latency, latency))
    Ad[1:, :-1] = np.eye(latency - 1)
    Bd = np.zeros((latency, 1))
    Bd[0, 0] = 1.0
    Cd = np.zeros((1, latency))
    Cd[0, -1] = 1.0
    delay = ct.ss(Ad, Bd, Cd, np.zeros((1, 1)), sys.dt)
    return ct.series(delay, sys)


def loop_transfer(law: RobustLaw, plant: ct.StateSpace, T: float, latency: int) -> ct.StateSpace:
    """L broken at u (negative feedback): u -> zero-order-hold plant (with the latency) ->
    (theta, y) -> the law's feedback part with the sign turned."""
    if isinstance(latency, bool) or not isinstance(latency, int) or latency < 0:
        raise ParameterError("latency", latency, "an integer >= 0 samples")
    P = _delayed(ct.c2d(_u_plant(law, plant), T, method="zoh"), latency)
    K = law_ss(law, T)[["u"], ["theta", "y"]]
    L = ct.series(P, K)
    return ct.ss(L.A, L.B, -L.C, -L.D, T)


def _grid(L: ct.StateSpace, T: float, n: int = 600) -> np.ndarray:
    """Frequencies [rad/s] up to just below Nyquist, log-spaced, refined about every open-loop
    pole's (folded) frequency so that a lightly damped mode is resolved."""
    nyq = math.pi / T
    w = np.logspace(-3, math.log10(nyq * (1 - 1e-6)), n)
    p = ct.poles(L)
    p = p[np.abs(p) > 1e-12]
    wp = np.abs(np.angle(p)) / T
    sig = np.abs(np.log(np.abs(p))) / T
    extra = [np.clip(f + s * np.linspace(-4, 4, 17), 1e-3, nyq * (1 - 1e-6))
             for f, s in zip(wp, np.maximum(sig, 1e-4)) if f > 1e-3]
    return np.unique(np.concatenate([w] + extra))


def disk_margin(L: ct.StateSpace, T: float) -> float:
    """Balanced disk margin of the discrete SISO loop (0 if its closed loop is unstable)."""
    if np.max(np.abs(ct.poles(ct.feedback(L, 1)))) >= 1.0:
        return 0.0
    dm, _, _ = ct.disk_margins(L, _grid(L, T), skew=0.0)
    return float(dm)


def first_mode_damping(plant: ct.StateSpace, L: ct.StateSpace, T: float) -> tuple[float, float]:
    """(passive, closed-loop) damping ratio of the first beam mode: the passive pole of the
    continuous plant, and the closed-loop pole nearest its image e^{s T}, taken back to s with
    the frequency unwrapped to the passive mode's band."""
    wn, zeta, poles = ct.damp(plant, doprint=False)
    up = poles[np.imag(poles) > 0]
    s1 = up[np.argmin(np.abs(up))]
    zcl = ct.poles(ct.feedback(L, 1))
    zc = zcl[np.argmin(np.abs(zcl - np.exp(s1 * T)))]
    sigma = math.log(abs(zc)) / T
    ang = np.angle(zc) / T
    k = round((s1.imag - ang) / (2 * math.pi / T))
    wd = ang + k * 2 * math.pi / T
    return float(-s1.real / abs(s1)), float(-sigma / math.hypot(sigma, wd))


# ----------------------------------------------------------------------------------------------
# the sampled loop


def reference(scenario: dict, t: np.ndarray) -> np.ndarray:
    """(theta_d, theta_d_dot, theta_d_ddot) at times t [s], shape (3, len(t))."""
    a = scenario["amplitude"]
    if scenario["kind"] == "slew":
        return np.vstack([np.full_like(t, a), np.zeros_like(t), np.zeros_like(t)])
    w = 2 * math.pi * scenario["frequency"]
    return np.vstack([a * np.sin(w * t), a * w * np.cos(w * t), -a * w * w * np.sin(w * t)])


@dataclass
class Trace:
    """One run: t [s], theta [rad] (true), theta_d [rad], V (n_steps, patches) [V] applied,
    tip [m]."""

    t: np.ndarray
    theta: np.ndarray
    theta_d: np.ndarray
    V: np.ndarray
    tip: np.ndarray


def simulate(law: RobustLaw | None, plant: ct.StateSpace, T: float, scenario: dict,
             latency: int = 0, noise: float = 1e-6, seed: int = 0,
             theta_d: np.ndarray | None = None, x0: np.ndarray | None = None) -> Trace:
    """The sampled loop with the law itself: the plant held over T [s] (zero-order hold); at
    sample k the law sees theta(t_k) + N(0, noise^2) and eta(t_k); its clipped voltages
    reach the plant ``latency`` samples later. ``theta_d`` overrides the scenario's command
    (its rates are then taken as 0); ``x0`` is the plant's initial state (default rest);
    ``law`` None leaves the patches at 0 V (the passive beam)."""
    d = ct.c2d(plant, T, method="zoh")
    Ad, Bd, Cd = np.asarray(d.A), np.asarray(d.B), np.asarray(d.C)
    eta = [i for i, o in enumerate(plant.output_labels) if o.startswith("eta") and
           not o.startswith("eta_dot")]
    n_steps = int(round(scenario["duration"] / T)) + 1
    t = np.arange(n_steps) * T
    ref = reference(scenario, t)
    if theta_d is not None:
        ref = np.vstack([theta_d, np.zeros_like(t), np.zeros_like(t)])
    w = np.random.default_rng(seed).standard_normal(n_steps) * noise
    x = np.zeros(Ad.shape[0]) if x0 is None else np.asarray(x0, float).copy()
    queue = [np.zeros(plant.ninputs)] * latency
    theta, tip = np.empty(n_steps), np.empty(n_steps)
    V = np.empty((n_steps, plant.ninputs))
    if law is not None:
        law.reset()
        law.at_period(T)
    for k in range(n_steps):
        y = Cd @ x
        theta[k], tip[k] = y[0], y[-1]
        th_m, e = y[0] + w[k], y[eta]
        if law is None:
            v = np.zeros(plant.ninputs)
        else:
            v = law.output(th_m, e).V
            law.advance(th_m, e, ref[0, k], ref[1, k], ref[2, k])
        queue.append(v)
        va = queue.pop(0)
        V[k] = va
        x = Ad @ x + Bd @ va
    return Trace(t=t, theta=theta, theta_d=ref[0], V=V, tip=tip)


RING_DOWN = {"kind": "slew", "amplitude": 0.0, "duration": 10.0}


def first_mode_state(plant: ct.StateSpace, tip: float = 1e-4) -> np.ndarray:
    """The plant's state at rest in its first beam mode's shape with tip deflection ``tip`` [m]
    (the ring-down task's initial state)."""
    n = plant.nstates // 2
    K = -np.asarray(plant.A)[n:, :n]               # M^-1 2E
    w2, V = np.linalg.eig(K)
    q = np.real(V[:, np.argmin(np.real(w2))])
    x0 = np.zeros(plant.nstates)
    x0[:n] = q
    x0 *= tip / float(np.asarray(plant.C)[-1] @ x0)
    return x0


def decay_time(tr: Trace, fraction: float = 0.1) -> float:
    """Time [s] after which |tip| stays below ``fraction`` of its initial value (the envelope's
    fall to 10 %); inf if it never does within the run."""
    above = np.abs(tr.tip) > fraction * abs(tr.tip[0])
    if above[-1]:
        return math.inf
    return float(tr.t[np.nonzero(above)[0][-1] + 1])


def ring_down(law: RobustLaw | None, plant: ct.StateSpace, T: float, latency: int = 0,
              noise: float = 0.0) -> float:
    """The ring-down task: theta_d = 0, the beam released at rest from its first mode (tip
    0.1 mm); the tip's decay time [s] (:func:`decay_time`); ``law`` None: passive."""
    tr = simulate(law, plant, T, RING_DOWN, latency, noise, x0=first_mode_state(plant))
    return decay_time(tr)


def settling_time(tr: Trace, target: float, band: float = 0.02) -> float:
    """Time [s] after which |theta - target| <= band |target| to the end (inf if never)."""
    out = np.abs(tr.theta - target) > band * abs(target)
    if out[-1]:
        return math.inf
    return 0.0 if not out.any() else float(tr.t[np.nonzero(out)[0][-1] + 1])


def tracking_error(tr: Trace, from_time: float) -> float:
    """max |theta - theta_d| [rad] over t >= from_time."""
    m = tr.t >= from_time
    return float(np.max(np.abs(tr.theta[m] - tr.theta_d[m])))


@dataclass
class CellResult:
    """Figures of one cell: settling [s], tracking [rad], peak |V| [V] of both runs, disk
    margin, first-mode damping ratios, stable."""

    plant: str
    case: str
    latency: int
    rate: float
    settling: float
    tracking: float
    peak_V: float
    disk_margin: float
    zeta_passive: float
    zeta_closed: float
    stable: bool
    extra: dict = field(default_factory=dict)

    @property
    def damping_ratio(self) -> float:
        return self.zeta_closed / self.zeta_passive


_PLANT_CACHE: dict = {}


def cell_plant(plant: str, case: str, base: SasaParams | None = None) -> ct.StateSpace:
    """The continuous plant of a cell (cached for the Table 1 base)."""
    if plant not in PLANTS:
        raise ParameterError("plant", plant, f"one of {tuple(PLANTS)}")
    key = (plant, case) if base is None else None
    if key is not None and key in _PLANT_CACHE:
        return _PLANT_CACHE[key]
    sys = plant_ss(perturbed_params(case, base), **PLANTS[plant])
    if key is not None:
        _PLANT_CACHE[key] = sys
    return sys


def evaluate_cell(law: RobustLaw, plant: str, case: str, latency: int, rate: float,
                  base: SasaParams | None = None, runs: bool = True, noise: float = 1e-6,
                  seed: int = 0) -> CellResult:
    """The loop figures of one cell and, with ``runs``, the slew and tracking runs."""
    T = 1.0 / rate
    sys = cell_plant(plant, case, base)
    L = loop_transfer(law, sys, T, latency)
    dm = disk_margin(L, T)
    zp, zc = first_mode_damping(sys[["theta"], list(sys.input_labels)], L, T)
    settle = track = peak = math.nan
    if runs:
        tr_s = simulate(law, sys, T, SLEW, latency, noise, seed)
        tr_t = simulate(law, sys, T, TRACKING, latency, noise, seed + 1)
        settle = settling_time(tr_s, SLEW["amplitude"])
        track = tracking_error(tr_t, 0.5 * TRACKING["duration"])
        peak = float(max(np.max(np.abs(tr_s.V)), np.max(np.abs(tr_t.V))))
    return CellResult(plant, case, latency, rate, settle, track, peak, dm, zp, zc, dm > 0)


def evaluate_grid(law: RobustLaw, rate: float, plants: Sequence[str] = tuple(PLANTS),
                  cases: Sequence[str] = tuple(PARAMETER_CASES),
                  latencies: Sequence[int] = LATENCIES, **kw) -> list[CellResult]:
    """Every cell of plants x cases x latencies at one rate [Hz] (48 for the defaults)."""
    return [evaluate_cell(law, p, c, lat, rate, **kw)
            for p in plants for c in cases for lat in latencies]


def worst(results: Sequence[CellResult]) -> dict:
    """Worst figure over the cells, with its cell."""
    def pick(fn, largest=True):
        vals = [r for r in results if not math.isnan(fn(r))]
        if not vals:
            return {"value": math.nan, "cell": ""}
        r = (max if largest else min)(vals, key=fn)
        return {"value": fn(r), "cell": f"{r.plant} / {r.case} / latency {r.latency}"}
    return {"settling": pick(lambda r: r.settling), "tracking": pick(lambda r: r.tracking),
            "peak_V": pick(lambda r: r.peak_V),
            "disk_margin": pick(lambda r: r.disk_margin, largest=False),
            "damping_ratio": pick(lambda r: r.damping_ratio, largest=False),
            "all_stable": all(r.stable for r in results)}


# ----------------------------------------------------------------------------------------------
# the design


DESIGN_CASES: dict[str, dict[str, float]] = {
    "nominal": {}, "E_b x0.8": {"E_b": 0.8}, "E_b x1.2": {"E_b": 1.2},
    "d31 x0.8": {"d31": 0.8}, "d31 x1.2": {"d31": 1.2},
    "rho_b x0.8": {"rho_b": 0.8}, "rho_b x1.2": {"rho_b": 1.2},
    "soft heavy strong corner": {"E_b": 0.8, "d31": 1.2, "rho_b": 1.2},
    "corner": {"E_b": 1.15, "d31": 0.8, "rho_b": 1.1},
}
"""The design's own uncertainty set: multipliers of the law's parameters (with latency 0 and 1),
each on the design model and on the Galerkin-4 model of the same parameters. The two corners
are the robustness matrix's: the worst one its search finds for the baseline
(:func:`sasa.robustness.worst_corner`), whose lowest beam mode is 0.82 times the nominal one
while the actuator is 1.2 times as strong, and the corner of its linear cells."""

DAMPING_GRID = {"gain": (9.0, 12.0, 16.0), "phase": (1.4, 1.57), "centre": (0.95, 1.0)}
"""The beam-damping candidates: gains [V s/rad], phase leads [rad] and band-pass centres (times
the design model's first mode)."""

SETTLING_RATE = 4.8
"""Decay rate [rad/s] of the attitude error in the weakest plant of the uncertainty set
(2 % in ln(50) / 4.8 = 0.82 s after the reference model's transient)."""

POINTING_DISK_MARGIN = 0.8
"""The worst disk margin over the set that the pointing loop's bandwidth must keep."""

DAMPING_DISK_MARGIN = 0.6
"""The worst disk margin over the set that the beam damping must keep."""

DAMPING_RATE = 150.0
"""From this rate [Hz] on, the design adds the collocated beam damping."""

FEEDBACK_DELAY = 0.5
"""The feedback's reference delay [samples] below :data:`FEEDBACK_DELAY_RATE`: the mean of the
latencies of the set (0 and 1), so that a measurement one sample old and a fresh one leave
tracking errors of theta' T / 2 and -theta' T / 2 instead of theta' T and 0. It does not enter
the loop transfer (margins and damping stay as they are)."""

FEEDBACK_DELAY_RATE = 100.0
"""From this rate [Hz] on, the design leaves the feedback's reference undelayed. At 50 Hz a
sample of measurement age is theta' T = 2.5e-6 rad on the matrix's tracking task, a quarter of
its 1e-5 rad target; at 100 Hz it is half that, and the delay would move the anti-windup
recovery of the 100 Hz design (10 mrad held at V_max, then 1 mrad, latency 1) from 1.96 to
2.15 s, past its 2 s: the beam mode the saturated swing excites rings in a different phase."""


@dataclass
class Design:
    """A tuning with the figures the design computed on its own uncertainty set: worst disk
    margin, worst first-mode damping ratio (closed / passive), the static gains [rad/V], the
    holding voltage of 1 mrad [V] and the first beam mode [rad/s] of the design model."""

    tuning: RobustTuning
    rate: float
    disk_margin: float
    damping_ratio: float
    gains: np.ndarray
    holding_voltage: float
    first_mode: float


def _design_set(params: SasaParams, design_model: str, design_modes: int, design_elements: int,
                N: int) -> list[ct.StateSpace]:
    models = [{"discretisation": "galerkin", "N": N}]
    if design_model == "fem":
        models.insert(0, {"discretisation": "fem", "fem_modes": design_modes,
                          "fem_elements": design_elements, "N": N})
    return [plant_ss(perturbed_params(c, params), **kw)
            for kw in models for c in DESIGN_CASES.values()]


def _worst_on(law: RobustLaw, plants: Sequence[ct.StateSpace], T: float) -> tuple[float, float]:
    dms, zrs = [], []
    for P in plants:
        for lat in LATENCIES:
            L = loop_transfer(law, P, T, lat)
            dms.append(disk_margin(L, T))
            zp, zc = first_mode_damping(P[["theta"], list(P.input_labels)], L, T)
            zrs.append(zc / zp)
    return min(dms), min(zrs)


def design(params: SasaParams | None = None, rate: float = 100.0,
           drive: Sequence[bool] | None = None, design_model: str = "fem", design_modes: int = 8,
           design_elements: int = 60, N: int = 4) -> Design:
    """The tuning of the robust law for sample rate ``rate`` [Hz] from the physical parameters.

    * bandwidth: the error of the weakest plant of the uncertainty set (static gain x0.8)
      decays at :data:`SETTLING_RATE`, so bandwidth = SETTLING_RATE / 0.8; it is lowered in
      steps of 10 % while the worst disk margin over the set (python-control) is below
      :data:`POINTING_DISK_MARGIN`;
    * reference model at twice the bandwidth; roll-off at 0.3 of the first beam mode; below
      :data:`FEEDBACK_DELAY_RATE`, the feedback's reference delayed by :data:`FEEDBACK_DELAY`
      samples;
    * from :data:`DAMPING_RATE` on, the collocated damping: band-pass (damping ratio 1) near
      the design model's first mode, low-pass at 3 times its centre, and the gain, phase lead and
      centre of :data:`DAMPING_GRID` that maximise the worst first-mode damping ratio over the
      set with a worst disk margin >= :data:`DAMPING_DISK_MARGIN`.

    The set is :data:`DESIGN_CASES` on the design model and on the Galerkin-4 model, with latency
    0 and 1 sample.

    Raises :class:`DesignError` for parameters the law cannot be designed for (a zero static
    gain: zero actuator constant, no driven patch), and ParameterError for invalid ones.
    """
    params = table1() if params is None else params
    if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0):
        raise DesignError(f"rate = {rate!r}: allowed a finite sample rate > 0 Hz")
    if not (1.0 <= rate <= 1000.0):
        raise DesignError(f"rate = {rate!r} Hz: allowed 1 to 1000 Hz (host steps of 1 s to 1 ms)")
    model = plant_model(params, N, design_model, design_modes, design_elements)
    try:
        g = static_gains(model)
    except np.linalg.LinAlgError as e:
        raise DesignError(f"the design model's stiffness is singular ({e}): check E_b, E_p, t_b, "
                          "t_p") from None
    drive_ = [True] * model.n_patches if drive is None else list(drive)
    zero = [f"drive[{i + 1}]" for i, d in enumerate(drive_) if d and not
            (math.isfinite(g[i]) and abs(g[i]) > 0)]
    if not any(drive_):
        raise DesignError("drive: no driven patch (allowed: at least one drive[i] = true)")
    if zero:
        raise DesignError(f"zero static gain of {', '.join(zero)} (g = {g.tolist()} rad/V): the "
                          "actuator constant is zero; check d31, E_p, t_p and the patch spans")
    T = 1.0 / rate
    plants = _design_set(params, design_model, design_modes, design_elements, N)
    base = RobustTuning()
    law = make_law(params, base, drive_, design_model, design_modes, design_elements, N)
    w1 = law.first_mode
    tuning = replace(base, bandwidth=SETTLING_RATE / 0.8, reference_bandwidth=2 * SETTLING_RATE / 0.8,
                     rolloff=0.3 * w1,
                     feedback_delay=FEEDBACK_DELAY if rate < FEEDBACK_DELAY_RATE else 0.0)
    for _ in range(10):
        law = make_law(params, tuning, drive_, design_model, design_modes, design_elements, N)
        dm, zr = _worst_on(law, plants, T)
        if dm >= POINTING_DISK_MARGIN:
            break
        tuning = replace(tuning, bandwidth=0.9 * tuning.bandwidth,
                         reference_bandwidth=0.9 * tuning.reference_bandwidth)
    if rate >= DAMPING_RATE:
        best = None
        for lead, kd, centre in itertools.product(DAMPING_GRID["phase"], DAMPING_GRID["gain"],
                                                  DAMPING_GRID["centre"]):
            cand = replace(tuning, damping_gain=kd, damping_frequency=centre * w1,
                           damping_width=1.0, damping_phase=lead, damping_rolloff=3.0)
            law_c = make_law(params, cand, drive_, design_model, design_modes, design_elements, N)
            dm_c, zr_c = _worst_on(law_c, plants, T)
            if dm_c >= DAMPING_DISK_MARGIN and (best is None or zr_c > best[2]):
                best = (cand, dm_c, zr_c)
        if best is not None:
            tuning, dm, zr = best
    gu = float(np.sum(np.abs(g[np.asarray(drive_, bool)])))
    return Design(tuning=tuning, rate=float(rate), disk_margin=dm, damping_ratio=zr, gains=g,
                  holding_voltage=1e-3 / gu, first_mode=w1)

