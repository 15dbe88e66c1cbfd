"""Monolithic closed-loop simulation: the reference that co-simulation results are checked against.

Plant + SASA controller in one scipy ``solve_ivp`` integration at tight tolerances, either with the
continuous controller (its states eta_r, eta_r_dot integrated with the plant) or with the
controller sampled at period T_s with zero-order hold (the controller evaluated at t_k, its output
held over [t_k, t_k + T_s], its states advanced exactly as the controller FMU does).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from scipy.integrate import solve_ivp

from .control import ControlInputs, SasaController
from .dynamics import EquationsOfMotion, split_state
from .errors import InvalidValue, ToolFailure

Trajectory = Callable[[float], tuple[float, float, float]]
"""t [s] -> (theta_d [rad], theta_d_dot [rad/s], theta_d_ddot [rad/s^2])."""


@dataclass
class ClosedLoopResult:
    """Samples of a closed-loop run: t [s], plant state y (rows = times), theta_d [rad], V [V] and
    controller states; ``wall`` is the wall time [s], ``nfev`` the right-hand-side evaluations."""

    t: np.ndarray
    y: np.ndarray
    theta_d: np.ndarray
    V: np.ndarray
    eta_r_dot: np.ndarray
    saturated: np.ndarray
    wall: float = 0.0
    nfev: int = 0
    info: dict = field(default_factory=dict)

    @property
    def theta(self) -> np.ndarray:
        return self.y[:, 0]

    @property
    def error(self) -> np.ndarray:
        """theta - theta_d [rad]."""
        return self.y[:, 0] - self.theta_d


def _measure(y: np.ndarray, n: int, P: np.ndarray, traj: Trajectory, t: float) -> ControlInputs:
    th, q, thd, qd = split_state(y, n)
    d, dd, ddd = traj(t)
    return ControlInputs(float(th), float(thd), P @ q, P @ qd, d, dd, ddd)


def simulate_closed_loop(eom: EquationsOfMotion, controller: SasaController, trajectory: Trajectory,
                         t_final: float, y0: np.ndarray | None = None,
                         sample_period: float | None = None, to_galerkin: np.ndarray | None = None,
                         t_eval: np.ndarray | None = None, rtol: float = 1e-10,
                         atol: float = 1e-14, method: str | None = None,
                         sampled=None, jacobian: str = "analytic") -> ClosedLoopResult:
    """Run plant ``eom`` under ``controller`` tracking ``trajectory`` from 0 to t_final [s].

    sample_period None: continuous controller. Otherwise zero-order hold at that period [s].
    sampled: a :class:`sasa.sampled.SampledController` over ``controller`` (its period is the
    sample period; sample_period must be None or equal): the sampled-data realisation, the plant
    holding each sample's mean voltage over the period that follows its measurement (delay 0).
    to_galerkin maps plant coordinates to the controller's (identity for a Galerkin plant).
    t_eval: output times (default: 1001 points, or the sampling instants for a sampled run).
    method: the solve_ivp method (the loop is stiff: a pole near -K_theta l / m_s); None: LSODA
    for the continuous controller with the analytic Jacobian, else Radau. Radau at rtol 1e-10
    agrees with Radau at rtol 1e-12 within 2e-14 rad on the 10 s slew (delta 0.5); LSODA with
    finite differences stalls (2e6 evaluations) once the delta = 1 error reaches round-off, with
    the analytic Jacobian it does not (7-10 times less CPU than Radau with finite differences on
    the paper slews, within 1e-9 rad of it on every paper scenario:
    docs/measurements/monolithic-reference.md).
    jacobian (continuous controller, free bus): "analytic", the closed loop's right-hand side and
    exact Jacobian of :class:`sasa.closedloop.ClosedLoopODE`; "numerical", the law composed with
    the plant's right-hand side call by call and the integrator's finite-difference Jacobian (the
    former reference). A clamped plant always takes "numerical".
    """
    if jacobian not in ("analytic", "numerical"):
        raise InvalidValue(f"jacobian = {jacobian!r}: allowed 'analytic' or 'numerical'")
    n = eom.n
    N = controller.model.n
    P = np.eye(n) if to_galerkin is None else to_galerkin
    y0 = np.zeros(2 * n + 2) if y0 is None else np.asarray(y0, dtype=float)
    controller.reset()
    if sampled is not None:
        if sampled.delay != 0:
            raise InvalidValue(f"sampled.delay = {sampled.delay!r}: needs a host that applies V one period "
                               "late (allowed: 0)")
        if sample_period is not None and sample_period != sampled.period:
            raise InvalidValue(f"sample_period = {sample_period!r} differs from sampled.period "
                               f"(allowed: None or {sampled.period!r})")
        sample_period = sampled.period
        sampled.reset()
    t0 = time.perf_counter()
    if sample_period is None:
        if t_eval is None:
            t_eval = np.linspace(0.0, t_final, 1001)
        z0 = np.concatenate([y0, np.zeros(2 * N)])
        analytic = jacobian == "analytic" and not eom.model.clamped
        method = method or ("LSODA" if analytic else "Radau")
        if analytic:
            from .closedloop import ClosedLoopODE
            ode = ClosedLoopODE(eom, controller, trajectory, to_galerkin)
            jac = ode.jacobian if method in ("Radau", "BDF", "LSODA") else None
            sol = solve_ivp(ode.compiled_rhs() or ode.rhs, (0.0, t_final), z0, method=method,
                            rtol=rtol, atol=atol, t_eval=t_eval, jac=jac)
        else:
            def f(t, z):
                y, erd = z[:2 * n + 2], z[2 * n + 2 + N:]
                out = controller.law(_measure(y, n, P, trajectory, t), erd)
                return np.concatenate([eom.rhs(t, y, out.V), erd, out.eta_r_ddot])
            sol = solve_ivp(f, (0.0, t_final), z0, method=method, rtol=rtol, atol=atol,
                            t_eval=t_eval)
        if not sol.success:
            raise ToolFailure(f"monolithic reference failed: {sol.message}")
        Z = sol.y.T
        Y = Z[:, :2 * n + 2]
        outs = [controller.law(_measure(Y[i], n, P, trajectory, t), Z[i, 2 * n + 2 + N:])
                for i, t in enumerate(sol.t)]
        res = ClosedLoopResult(t=sol.t, y=Y, theta_d=np.array([trajectory(t)[0] for t in sol.t]),
                               V=np.array([o.V for o in outs]), eta_r_dot=Z[:, 2 * n + 2 + N:],
                               saturated=np.array([o.saturated for o in outs]), nfev=sol.nfev)
    else:
        method = method or "Radau"
        if not sample_period > 0:
            raise InvalidValue(f"sample_period = {sample_period!r}: allowed > 0")
        steps = int(round(t_final / sample_period))
        ts = np.arange(steps + 1) * sample_period
        Y = np.empty((steps + 1, 2 * n + 2))
        Vs = np.empty((steps + 1, controller.model.n_patches))
        ER = np.empty((steps + 1, N))
        sat = np.zeros(steps + 1, dtype=bool)
        y, nfev = y0.copy(), 0
        for k in range(steps + 1):
            u = _measure(y, n, P, trajectory, ts[k])
            if sampled is not None:
                er = sampled.eta_r_dot          # the state the sample starts from
                out = sampled.sample(u)
            else:
                out = controller.compute(u.theta, u.theta_dot, u.eta, u.eta_dot, u.theta_d,
                                         u.theta_d_dot, u.theta_d_ddot)
                er = controller.eta_r_dot
            Y[k], Vs[k], ER[k], sat[k] = y, out.V, er, out.saturated
            if k == steps:
                break
            V = out.V
            sol = solve_ivp(lambda t, x: eom.rhs(t, x, V), (ts[k], ts[k + 1]), y, method=method,
                            rtol=rtol, atol=atol)
            if not sol.success:
                raise ToolFailure(f"monolithic reference failed at t = {ts[k]}: {sol.message}")
            nfev += sol.nfev
            y = sol.y[:, -1]
            if sampled is None:
                controller.advance(sample_period)
        res = ClosedLoopResult(t=ts, y=Y, theta_d=np.array([trajectory(t)[0] for t in ts]), V=Vs,
                               eta_r_dot=ER, saturated=sat, nfev=nfev)
        if t_eval is not None:
            res.info["t_eval_ignored"] = True
    res.wall = time.perf_counter() - t0
    return res
