"""Robustness cells: an attitude law against plants it was not tuned on, in linear sampled analysis.

A cell is (plant, parameter case, latency, rate):

* plant: ``"G4"`` (Galerkin, 4 comparison functions), ``"FE-8"`` / ``"FE-16"`` (Hermite finite
  elements, 60 elements, truncated to 8 / 16 clamped modes), linearised about rest
  (:func:`sasa.linear.plant_ss`, rigid-body mode removed: the loop starts at rest);
* parameter case (:data:`PARAMETER_CASES`): the PLANT's Table 1 parameters scaled (E_b, d31 or
  rho_b by 0.8 or 1.2, or the corner E_b x1.15, d31 x0.8, rho_b x1.1) while the controller keeps
  what it assumed (the nominal set); every derived quantity (rigidities, masses, actuator
  constant) follows from the scaled parameters;
* latency: whole samples by which the voltage reaches the plant late, not told to the law;
* rate: the sample rate [Hz]; the plant is discretised exactly with zero-order hold.

:func:`simulate` runs the sampled loop with numpy: the law's voltage clipped to +-V_max (a
nonlinearity), white Gaussian attitude noise (1 urad by default, fixed seed) on the measured
theta. :func:`evaluate_cell` runs the slew (0 -> 1 mrad, 10 s) and the tracking
(1e-3 sin(2 pi 0.02 t), 100 s) scenarios and measures the 2 % settling time, the largest tracking
error over the last half, the peak |V|, the balanced disk margin of the unsaturated loop
(:func:`sasa.linear.loop_margins`) and the first flexible mode's damping ratio, closed loop
against passive.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable, Protocol, Sequence

import control as ct  # python-control; NOT sasa.control (the paper's law)
import numpy as np

from . import linear as lin
from .params import ParameterError, SasaParams, table1

PLANTS: dict[str, dict] = {
    "G4": {"discretisation": "galerkin", "N": 4},
    "FE-8": {"discretisation": "fem", "fem_modes": 8, "fem_elements": 60},
    "FE-16": {"discretisation": "fem", "fem_modes": 16, "fem_elements": 60},
}
"""The plants of a robustness grid, as keyword arguments of :func:`sasa.linear.plant_ss`."""

PARAMETER_CASES: dict[str, dict[str, float]] = {
    "nominal": {},
    "E_b x0.8": {"E_b": 0.8}, "E_b x1.2": {"E_b": 1.2},
    "d31 x0.8": {"d31": 0.8}, "d31 x1.2": {"d31": 1.2},
    "rho_b x0.8": {"rho_b": 0.8}, "rho_b x1.2": {"rho_b": 1.2},
    "corner": {"E_b": 1.15, "d31": 0.8, "rho_b": 1.1},
}
"""Parameter cases: multipliers of the plant's parameters (the controller keeps the nominal)."""

LATENCIES = (0, 1)

SLEW = {"kind": "slew", "amplitude": 1e-3, "duration": 10.0}
TRACKING = {"kind": "tracking", "amplitude": 1e-3, "frequency": 0.02, "duration": 100.0}


def perturbed_params(case: str | dict[str, float], base: SasaParams | None = None) -> SasaParams:
    """``base`` (default Table 1) with the multipliers of ``case`` applied to its fields."""
    base = table1() if base is None else base
    if isinstance(case, str) and case not in PARAMETER_CASES:
        raise ParameterError("case", case, f"one of {tuple(PARAMETER_CASES)}")
    mult = PARAMETER_CASES[case] if isinstance(case, str) else dict(case)
    for name in mult:
        if not hasattr(base, name):
            raise ParameterError("case", name, "fields of SasaParams")
    return replace(base, **{k: getattr(base, k) * v for k, v in mult.items()})


def cell_plant(plant: str, case: str | dict[str, float], base: SasaParams | None = None,
               output: Sequence[str] = ("theta",), drive: Sequence[bool] = (True, False)
               ) -> ct.StateSpace:
    """Continuous rigid-body-free plant of a cell: one input ``V`` [V] on the patches of
    ``drive`` (default patch 1, SasaController's default), outputs ``output``."""
    if plant not in PLANTS:
        raise ParameterError("plant", plant, f"one of {tuple(PLANTS)}")
    sys = lin.plant_ss(perturbed_params(case, base), rigid_body=False, **PLANTS[plant])
    return lin.common_voltage(sys, list(output), np.asarray(drive, float))


def reference(scenario: dict, t: np.ndarray) -> np.ndarray:
    """(theta_d, theta_d_dot, theta_d_ddot) at times t [s]: rows of shape (3, len(t))."""
    a = scenario["amplitude"]
    if scenario["kind"] == "slew":     # a step at ``start`` [s] (default 0)
        return np.vstack([np.where(t >= scenario.get("start", 0.0) - 1e-12, a, 0.0),
                          np.zeros_like(t), np.zeros_like(t)])
    if scenario["kind"] == "tracking":
        w = 2 * math.pi * scenario["frequency"]
        return np.vstack([a * np.sin(w * t), a * w * np.cos(w * t), -a * w * w * np.sin(w * t)])
    raise ParameterError("scenario.kind", scenario["kind"], "'slew' or 'tracking'")


class SampledLaw(Protocol):
    """A discrete attitude law: ``reset()``, ``step(ref, y) -> V`` with ref = (theta_d,
    theta_d_dot, theta_d_ddot) and y the measured outputs named by ``measurements``; V the common
    voltage on every patch [V] (unclipped: the loop clips), ``feedback_ss(dt)`` its linear
    map from the measurements to V as a discrete :class:`control.StateSpace`."""

    measurements: tuple[str, ...]

    def reset(self) -> None: ...
    def step(self, ref: np.ndarray, y: np.ndarray) -> float: ...
    def feedback_ss(self) -> ct.StateSpace: ...


@dataclass
class Trace:
    """One simulated run: t [s], theta [rad] (true), theta_d [rad], V [V] (applied, clipped)."""

    t: np.ndarray
    theta: np.ndarray
    theta_d: np.ndarray
    V: np.ndarray


def simulate(law: SampledLaw, plant: ct.StateSpace, dt: float, scenario: dict, latency: int = 0,
             V_max: float = 200.0, noise: float = 1e-6, seed: int = 0) -> Trace:
    """The sampled loop, plain numpy: plant ``plant`` (continuous, one voltage input, outputs
    including ``law.measurements`` and ``theta``) held by zero-order hold over dt [s]; at sample
    k the law sees the outputs y(t_k) with N(0, noise^2) added to theta [rad]; its voltage,
    clipped to +-V_max, reaches the plant ``latency`` samples later."""
    d = ct.c2d(plant, dt, method="zoh")
    Ad, Bd, Cd = np.asarray(d.A), np.asarray(d.B), np.asarray(d.C)
    labels = list(plant.output_labels)
    i_th = labels.index("theta")
    sel = [labels.index(m) for m in law.measurements]
    if plant.ninputs != 1:
        raise ParameterError("plant.ninputs", plant.ninputs, "1 (cell_plant: one voltage)")
    b = Bd[:, 0]
    n_steps = int(round(scenario["duration"] / dt)) + 1
    t = np.arange(n_steps) * dt
    ref = reference(scenario, t)
    rng = np.random.default_rng(seed)
    w = rng.standard_normal(n_steps) * noise
    x = np.zeros(Ad.shape[0])
    queue = [0.0] * latency
    theta = np.empty(n_steps)
    V = np.empty(n_steps)
    law.reset()
    for k in range(n_steps):
        y = Cd @ x
        theta[k] = y[i_th]
        ym = y[sel].copy()
        ym[[j for j, s in enumerate(sel) if s == i_th]] += w[k]
        v = min(max(law.step(ref[:, k], ym), -V_max), V_max)
        queue.append(v)
        v_applied = queue.pop(0)
        V[k] = v_applied
        x = Ad @ x + b * v_applied
    return Trace(t=t, theta=theta, theta_d=ref[0], V=V)


def settling_time(tr: Trace, target: float, band: float = 0.02) -> float:
    """Time [s] after which |theta - target| <= band |target| for the rest of the run (inf if
    the last sample is outside)."""
    out = np.abs(tr.theta - target) > band * abs(target)
    if out[-1]:
        return math.inf
    if not out.any():
        return 0.0
    return float(tr.t[np.nonzero(out)[0][-1] + 1])


def tracking_error(tr: Trace, from_time: float) -> float:
    """max |theta - theta_d| [rad] over t >= from_time."""
    m = tr.t >= from_time
    return float(np.max(np.abs(tr.theta[m] - tr.theta_d[m])))


def loop_transfer(law: SampledLaw, plant: ct.StateSpace, dt: float, latency: int) -> ct.StateSpace:
    """The discrete loop L broken at the plant input (negative feedback: the plant's input is
    -L times its own): the common-voltage plant with ``latency`` samples of delay, then the law's
    feedback from the measurements to V with the sign turned."""
    return lin.feedback_loop(plant[list(law.measurements), :], law.feedback_ss(), dt, latency)


def first_mode_damping(plant: ct.StateSpace, L: ct.StateSpace, dt: float) -> tuple[float, float]:
    """(passive, closed-loop) damping ratio of the first flexible mode: the passive pole of the
    continuous plant, and the closed-loop pole of the discrete loop nearest its image
    z = e^{s dt}, taken back to s by the logarithm with the frequency unwrapped to the passive
    mode's Nyquist band (exact when the mode lies above Nyquist, too)."""
    poles = ct.poles(plant)
    up = poles[np.imag(poles) > 0]
    s1 = up[np.argmin(np.abs(up))]
    w1 = abs(s1)
    zeta_p = -s1.real / w1
    zcl = ct.poles(ct.feedback(L, 1))
    z1 = np.exp(s1 * dt)
    zc = zcl[np.argmin(np.abs(zcl - z1))]
    sigma = math.log(abs(zc)) / dt
    ang = np.angle(zc) / dt
    k = round((s1.imag - ang) / (2 * math.pi / dt))
    wd = ang + k * 2 * math.pi / dt
    return float(zeta_p), float(-sigma / math.hypot(sigma, wd))


@dataclass
class CellResult:
    """Figures of one cell (see the module docstring); units s, rad, V, 1."""

    plant: str
    case: str
    latency: int
    rate: float
    settling: float
    tracking: float
    peak_V_slew: float
    peak_V_tracking: float
    disk_margin: float
    zeta_passive: float
    zeta_closed: float
    stable: bool
    extra: dict = field(default_factory=dict)

    @property
    def peak_V(self) -> float:
        return max(self.peak_V_slew, self.peak_V_tracking)


def evaluate_cell(make_law: Callable[[float], SampledLaw], plant: str, case: str, latency: int,
                  rate: float, base: SasaParams | None = None, V_max: float = 200.0,
                  noise: float = 1e-6, seed: int = 0,
                  scenarios: tuple[dict, dict] = (SLEW, TRACKING),
                  make_tracking_law: Callable[[float], SampledLaw] | None = None) -> CellResult:
    """Run both scenarios and the linear loop analysis of one cell; ``make_law(dt)`` builds the
    law for sample period dt [s], ``make_tracking_law`` (default the same) the one that tracks
    (the baseline tracks with a static feedforward that it does not use on the slew; its loop,
    which the margins measure, is the same)."""
    dt = 1.0 / rate
    law = make_law(dt)
    track_law = (make_tracking_law or make_law)(dt)
    outs = ("theta",) + tuple(m for m in law.measurements if m != "theta")
    sys = cell_plant(plant, case, base, outs)
    L = loop_transfer(law, sys, dt, latency)
    stable = bool(np.all(np.abs(ct.poles(ct.feedback(L, 1))) < 1.0))
    slew, track = scenarios
    tr_s = simulate(law, sys, dt, slew, latency, V_max, noise, seed)
    tr_t = simulate(track_law, sys, dt, track, latency, V_max, noise, seed + 1)
    dm = lin.loop_margins(L)["disk_margin"] if stable else 0.0
    zp, zc = first_mode_damping(sys[["theta"], list(sys.input_labels)], L, dt)
    return CellResult(plant=plant, case=case, latency=latency, rate=rate,
                      settling=settling_time(tr_s, slew["amplitude"]),
                      tracking=tracking_error(tr_t, 0.5 * track["duration"]),
                      peak_V_slew=float(np.max(np.abs(tr_s.V))),
                      peak_V_tracking=float(np.max(np.abs(tr_t.V))),
                      disk_margin=dm, zeta_passive=zp, zeta_closed=zc, stable=stable)


def evaluate_grid(make_law: Callable[[float], SampledLaw], rate: float,
                  plants: Sequence[str] = tuple(PLANTS),
                  cases: Sequence[str] = tuple(PARAMETER_CASES),
                  latencies: Sequence[int] = LATENCIES, **kw) -> list[CellResult]:
    """Every cell of plants x cases x latencies at one rate [Hz] (48 for the defaults)."""
    return [evaluate_cell(make_law, p, c, lat, rate, **kw)
            for p in plants for c in cases for lat in latencies]


def worst(results: Sequence[CellResult]) -> dict:
    """The worst figure over cells and the cell it comes from: settling, tracking, peak V
    (largest), disk margin and closed/passive damping ratio (smallest)."""
    def pick(key, fn, largest=True):
        r = (max if largest else min)(results, key=fn)
        return {"value": fn(r), "cell": f"{r.plant} / {r.case} / latency {r.latency}"}
    return {
        "settling": pick("settling", lambda r: r.settling),
        "tracking": pick("tracking", lambda r: r.tracking),
        "peak_V": pick("peak_V", lambda r: r.peak_V),
        "disk_margin": pick("disk_margin", lambda r: r.disk_margin, largest=False),
        "damping_ratio": pick("damping", lambda r: r.zeta_closed / r.zeta_passive, largest=False),
        "all_stable": all(r.stable for r in results),
    }


def baseline_feedforward(base: SasaParams | None = None) -> float:
    """The baseline's tracking feedforward [V/rad]: the inverse static attitude per volt on
    patch 1 of the converged beam (FE-8) of ``base`` (Table 1: -32608 V/rad, the holding voltage
    of docs/model.md section 11 per radian)."""
    sys = lin.plant_ss(table1() if base is None else base, rigid_body=False, **PLANTS["FE-8"])
    return 1.0 / float(lin.static_gain(sys[["theta"], ["V1"]])[0, 0])


def baseline_cells(rate: float, **kw) -> list[CellResult]:
    """The integral baseline (:class:`sasa.baseline.IntegralBaseline`, ki 1e5 V/(rad s), 40 rad/s
    prefilter) over the cells of :func:`evaluate_grid` at ``rate`` [Hz]: the slew without
    feedforward, the tracking with :func:`baseline_feedforward`."""
    from .baseline import BaselineGains
    ff = baseline_feedforward()
    return evaluate_grid(lambda dt: BaselineLaw(BaselineGains(), dt), rate,
                         make_tracking_law=lambda dt: BaselineLaw(BaselineGains(ff_gain=ff), dt),
                         **kw)


def passes(r: CellResult, settle: float = 2.0, track: float = 2e-5, V_max: float = 200.0) -> bool:
    """The matrix's pass rule on a linear cell: stable, the slew settles within ``settle`` [s],
    tracking max |e| over the last half <= ``track`` [rad], |V| below ``V_max`` [V] (not
    clipped)."""
    return bool(r.stable and r.settling <= settle and r.tracking <= track and r.peak_V < V_max)


class BaselineLaw:
    """:class:`sasa.baseline.IntegralBaseline` as a :class:`SampledLaw` (measures theta)."""

    measurements = ("theta",)

    def __init__(self, gains, dt: float):
        from .baseline import IntegralBaseline
        self.impl = IntegralBaseline(gains, dt, (True,))
        self.gains, self.dt = gains, dt

    def reset(self) -> None:
        self.impl.reset()

    def step(self, ref: np.ndarray, y: np.ndarray) -> float:
        return self.impl.step(float(ref[0]), float(y[0]))

    def feedback_ss(self) -> ct.StateSpace:
        g = self.gains
        K = lin.integral_baseline_ss(g.ki, g.prefilter, g.polarity, self.dt, (True,))
        return K[["V1"], ["theta"]]


BOX = {"E_b": (0.8, 1.2), "d31": (0.8, 1.2), "rho_b": (0.8, 1.2)}
"""The model-error box the worst corner is searched in (multipliers of the plant's parameters)."""


def worst_corner(rate: float = 100.0, plant: str = "FE-8", latencies: Sequence[int] = LATENCIES,
                 base: SasaParams | None = None, maxiter: int = 40) -> dict[str, float]:
    """The point of :data:`BOX` where the integral baseline's linearised loop is weakest: the
    smallest balanced disk margin over ``latencies`` (an unstable loop scores minus its spectral
    radius), searched as robust-control practice does rather than read off a grid: the 8 corners
    and the centre, then a bounded Nelder-Mead (scipy.optimize.minimize) from the weakest of them.
    Returns the multipliers, rounded to 1e-3."""
    from scipy.optimize import minimize

    from .baseline import BaselineGains
    names = tuple(BOX)
    lo = np.array([BOX[n][0] for n in names])
    hi = np.array([BOX[n][1] for n in names])
    dt = 1.0 / rate
    law = BaselineLaw(BaselineGains(), dt)

    def score(x: np.ndarray) -> float:
        x = np.clip(x, lo, hi)
        sys = cell_plant(plant, dict(zip(names, x)), base)
        worst = math.inf
        for lat in latencies:
            L = loop_transfer(law, sys, dt, lat)
            rho = float(np.max(np.abs(ct.poles(ct.feedback(L, 1)))))
            s = lin.loop_margins(L)["disk_margin"] if rho < 1.0 else -rho
            worst = min(worst, s)
        return worst

    starts = [np.array(c, float) for c in
              np.array(np.meshgrid(*zip(lo, hi), indexing="ij")).reshape(len(names), -1).T]
    starts.append(0.5 * (lo + hi))
    scores = [score(x) for x in starts]
    x0 = starts[int(np.argmin(scores))]
    res = minimize(score, x0, method="Nelder-Mead", bounds=list(zip(lo, hi)),
                   options={"maxiter": maxiter, "xatol": 1e-3, "fatol": 1e-4})
    x = np.clip(res.x, lo, hi) if res.fun <= min(scores) else x0
    return {n: round(float(v), 3) for n, v in zip(names, x)}
