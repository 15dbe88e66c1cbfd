"""SASA control law (Eqs. 34-35, 63-67) and its closed loop with the continuous controller."""
import functools
import warnings

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sasa.control import ControlInputs, SasaController, allocate_voltages, sliding_decay_rates
from sasa.dynamics import EquationsOfMotion, mass_matrix
from sasa.galerkin import galerkin_model
from sasa.params import ControlGains, ParameterError, table1
from sasa.simulate import simulate_closed_loop

MODEL = galerkin_model(table1(), 4)
W = 2 * np.pi * 0.02


def sine(t):
    return 1e-3 * np.sin(W * t), 1e-3 * W * np.cos(W * t), -1e-3 * W**2 * np.sin(W * t)


def step(t):
    return 1e-3, 0.0, 0.0


def some_inputs(seed=0):
    rng = np.random.default_rng(seed)
    return ControlInputs(2e-4, 1e-3, 1e-6 * rng.standard_normal(4), 1e-5 * rng.standard_normal(4),
                         1e-3, 2e-4, -1e-5)


def test_reference_beam_acceleration_is_minimum_norm_solution_of_eq66():
    ctl = SasaController(MODEL, ControlGains(), [True, False], 200.0)
    u, erd = some_inputs(), 1e-6 * np.ones(4)
    acc = ctl.reference_beam_acceleration(u, erd)
    m = MODEL
    thr_d = u.theta_d_dot - 3.0 * (u.theta - u.theta_d)
    thr_dd = u.theta_d_ddot - 3.0 * (u.theta_dot - u.theta_d_dot)
    S = m.A - m.B
    m11 = m.J0 + 2 * u.eta @ S @ u.eta
    c11, c12 = 2 * u.eta_dot @ S @ u.eta, 2 * u.theta_dot * S @ u.eta
    rhs = 0.5 * m.l * (u.theta_dot - thr_d) - m11 * thr_dd - c11 * thr_d
    assert 2 * m.C @ acc + c12 @ erd == pytest.approx(rhs, rel=1e-12)
    # minimum norm: no component in the null space of the row 2C
    lsq = np.linalg.lstsq((2 * m.C)[None, :], np.array([rhs - c12 @ erd]), rcond=None)[0]
    assert np.allclose(acc, lsq, rtol=1e-12)


def test_allocation_is_least_squares_and_reports_clipping():
    tau = np.array([0.3, -0.2, 1.0, -2.0])
    H = MODEL.input_matrix()
    V, V_ls, sat = allocate_voltages(MODEL, tau, np.array([True, True]), 200.0)
    assert np.allclose(V_ls, np.linalg.lstsq(H, tau, rcond=None)[0]) and not sat
    V1, _, _ = allocate_voltages(MODEL, tau, np.array([True, False]), 200.0)
    assert V1[1] == 0.0 and V1[0] == pytest.approx(np.linalg.lstsq(H[:, :1], tau, rcond=None)[0][0])
    Vc, Vl, sat = allocate_voltages(MODEL, 1e3 * tau, np.array([True, True]), 200.0)
    assert sat and np.all(np.abs(Vc) <= 200.0) and np.abs(Vl).max() > 200.0


def test_controller_refuses_bad_drive_and_saturation():
    with pytest.raises(ParameterError, match="drive"):
        SasaController(MODEL, ControlGains(), [True], 200.0)
    with pytest.raises(ParameterError, match="V_max"):
        SasaController(MODEL, ControlGains(), [True, False], 0.0)


def test_advance_is_exact_for_held_inputs():
    ctl = SasaController(MODEL, ControlGains(), [True, True], 200.0)
    u = ControlInputs(2e-4, 0.4, 1e-4 * np.ones(4), 1e-3 * np.ones(4), 1e-3, 0.0, 0.0)  # large c12
    ctl.compute(u.theta, u.theta_dot, u.eta, u.eta_dot, u.theta_d, u.theta_d_dot, u.theta_d_ddot)
    x0 = np.concatenate([np.zeros(4), 1e-4 * np.arange(1, 5)])
    ctl.eta_r, ctl.eta_r_dot = x0[:4].copy(), x0[4:].copy()
    f = lambda t, x: np.concatenate([x[4:], ctl.reference_beam_acceleration(u, x[4:])])  # noqa: E731
    ref = solve_ivp(f, (0, 0.05), x0, method="DOP853", rtol=1e-13, atol=1e-20).y[:, -1]
    ctl.advance(0.05)
    assert np.allclose(np.concatenate([ctl.eta_r, ctl.eta_r_dot]), ref, rtol=1e-10, atol=1e-16)


def test_state_round_trip():
    ctl = SasaController(MODEL, ControlGains(), [True, False], 200.0)
    u = some_inputs()
    ctl.compute(u.theta, u.theta_dot, u.eta, u.eta_dot, u.theta_d, u.theta_d_dot, u.theta_d_ddot)
    ctl.advance(1e-3)
    s = ctl.get_state()
    a = ctl.law(u, ctl.eta_r_dot).V
    ctl.reset()
    ctl.set_state(s)
    ctl.advance(1e-3)
    other = SasaController(MODEL, ControlGains(), [True, False], 200.0)
    other.set_state(s)
    other.advance(1e-3)
    assert np.array_equal(ctl.get_state(), other.get_state())
    assert np.array_equal(a, SasaController(MODEL, ControlGains(), [True, False], 200.0).law(u, s[4:8]).V)


@functools.lru_cache(maxsize=None)
def run(delta, traj, T, drive=(True, False), n_out=2001, **gains):
    """The closed loop of MODEL under the paper gains with ``delta``, computed once per process
    for each set of arguments (several tests look at the same runs; none changes a result)."""
    g = ControlGains(**{"lambda_theta": 3.0, "K_theta": 0.5, "K_xi": 0.5, "delta": delta, **gains})
    ctl = SasaController(MODEL, g, list(drive), 200.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return simulate_closed_loop(EquationsOfMotion(MODEL), ctl, traj, T,
                                    t_eval=np.linspace(0, T, n_out)), ctl


FOUR_PATCHES = table1(patches=((0.011, 0.08144), (0.08614, 0.15858), (0.16, 0.22), (0.225, 0.29)))


def test_full_cancellation_with_fully_realised_force_converges_at_rate_lambda():
    """delta = 1 and tau fully realised (4 driven patches for 4 Galerkin functions, so the
    allocation is exact): the paper's Lyapunov function V_L = (1/2) q_s^T M q_s is non-increasing,
    and theta - theta_d converges exponentially, at least at min(lambda_theta, slowest sliding rate):
    the sliding variables decay with the eigenvalues of (K_s, M), here slower than lambda_theta."""
    model = galerkin_model(FOUR_PATCHES, 4)
    ctl = SasaController(model, ControlGains(3.0, 0.5, 0.5, 1.0), [True] * 4, 1e4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = simulate_closed_loop(EquationsOfMotion(model), ctl, step, 3.0, t_eval=np.linspace(0, 3, 601))
    kappa = sliding_decay_rates(model, ctl.gains)
    bound = min(3.0, kappa[0])
    e = np.abs(res.error)
    envelope = e * np.exp(bound * res.t)
    print(f"sliding rates {kappa} 1/s; |e| e^(rate t) at t = 0, 0.5, 1, 2, 3 s:", envelope[[0, 100, 200, 400, 600]])
    assert np.all(envelope <= e[0] * (1 + 1e-6))
    assert -np.log(e[600] / e[200]) / 2.0 > bound
    VL = np.array([ctl.law(_inputs(res, i, step), res.eta_r_dot[i]).lyapunov for i in range(len(res.t))])
    assert np.all(np.diff(VL) <= 1e-9 * VL[0])


def test_full_cancellation_with_one_patch_converges_close_to_rate_lambda():
    """Configuration 1: only the realisable part of tau reaches the beam, so the theorem's rate is
    approached, not met: measured decay rate of |theta - theta_d| over 1-3 s within 2% of lambda."""
    res, ctl = run(1.0, step, 3.0, n_out=601)
    e = np.abs(res.error)
    rate = -np.log(e[600] / e[200]) / 2.0
    print(f"decay rate over 1-3 s: {rate:.4f} 1/s (lambda_theta = 3)")
    assert 0.98 * 3.0 < rate < 3.0


def _inputs(res, i, traj):
    y = res.y[i]
    d = traj(res.t[i])
    return ControlInputs(y[0], y[5], y[1:5], y[6:], *d)


@pytest.mark.parametrize("delta,drive", [(1.0, (True, False)), (0.5, (True, False)), (0.0, (True, False)),
                                         (0.5, (True, True)), (0.0, (True, True))])
def test_paper_slews_are_stable_within_actuator_limits(delta, drive):
    res, _ = run(delta, step, 10.0, drive=drive, n_out=501)
    print(f"slew delta={delta} drive={drive}: final error {res.error[-1]:.2e} rad, peak |V| {np.abs(res.V).max():.1f} V")
    assert np.abs(res.V).max() <= 200.0 and not res.saturated.any()
    assert abs(res.error[-1]) < 0.05 * 1e-3


@pytest.mark.xdist_group("test_control_tracking_runs")   # shares run()'s results with the next test
@pytest.mark.parametrize("delta,drive", [(1.0, (True, False)), (0.5, (True, False)), (0.0, (True, False)),
                                         (0.5, (True, True)), (0.0, (True, True))])
def test_paper_tracking_is_stable_within_actuator_limits(delta, drive):
    res, _ = run(delta, sine, 12.0, drive=drive, n_out=601)
    late = np.abs(res.error[res.t > 6.0]).max()
    print(f"tracking delta={delta} drive={drive}: max |error| over 6-12 s {late:.2e} rad, peak |V| {np.abs(res.V).max(0)} V")
    assert np.abs(res.V).max() <= 200.0 and not res.saturated.any()
    assert late < 0.5e-3   # bounded error, well below the 1 mrad amplitude (delta < 1: bounded, not zero)


@pytest.mark.xdist_group("test_control_tracking_runs")
def test_tracking_error_shrinks_as_delta_approaches_one():
    errs = [np.abs(run(d, sine, 12.0, drive=(True, False), n_out=601)[0].error[300:]).max()
            for d in (0.0, 0.5, 1.0)]
    print("max tracking error over 6-12 s for delta = 0, 0.5, 1:", errs)
    assert errs[0] > errs[1] > errs[2]


def test_sampled_controller_reference_converges_to_continuous_as_period_shrinks():
    cont, _ = run(0.5, step, 0.2, n_out=201)
    ctl = SasaController(MODEL, ControlGains(3.0, 0.5, 0.5, 0.5), [True, False], 200.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        zoh = simulate_closed_loop(EquationsOfMotion(MODEL), ctl, step, 0.2, sample_period=1e-5)
    err = np.abs(np.interp(cont.t, zoh.t, zoh.theta) - cont.theta).max()
    print(f"ZOH at 10 us vs continuous, max theta difference over 0.2 s: {err:.2e} rad")
    assert err < 1e-6


# -- the metric of Eq. 66 and Eqs. 63-65 under a change of coordinates (docs/model.md section 11) --

def _in_basis(u: ControlInputs, Tinv: np.ndarray) -> ControlInputs:
    """The same physical state in coordinates eta' = T^-1 eta."""
    return ControlInputs(u.theta, u.theta_dot, Tinv @ u.eta, Tinv @ u.eta_dot, u.theta_d,
                         u.theta_d_dot, u.theta_d_ddot)


def _two_bases():
    """Galerkin-4 and the same space in its clamped modal coordinates (eta = U q, built by
    sasa.fem.modal_truncation), and a controller state eta_r_dot expressed in both."""
    from sasa.fem import modal_truncation
    modal = modal_truncation(MODEL, 4)
    U = modal.info["U"]
    return modal, U, np.linalg.inv(U)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_mass_metric_is_invariant_under_change_of_basis(seed):
    modal, U, Uinv = _two_bases()
    g = ControlGains(delta=0.5)
    drive = [True, True]
    u = some_inputs(seed)
    er = 1e-5 * np.random.default_rng(seed + 10).standard_normal(4)
    a = SasaController(MODEL, g, drive, 1e9, metric="mass").law(u, er)
    b = SasaController(modal, g, drive, 1e9, metric="mass").law(_in_basis(u, Uinv), Uinv @ er)
    scale = np.abs(a.V_ls).max()
    assert scale > 1e-3
    np.testing.assert_allclose(b.V_ls, a.V_ls, rtol=0, atol=1e-9 * scale)
    # eta_r_ddot is a vector (eta = U q), tau a covector (tau_q = U^T tau)
    np.testing.assert_allclose(U @ b.eta_r_ddot, a.eta_r_ddot, rtol=0,
                               atol=1e-9 * np.abs(a.eta_r_ddot).max())
    np.testing.assert_allclose(b.tau, U.T @ a.tau, rtol=0, atol=1e-9 * np.abs(U.T @ a.tau).max())
    assert b.lyapunov == pytest.approx(a.lyapunov, rel=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_paper_metric_depends_on_the_basis(seed):
    modal, U, Uinv = _two_bases()
    g = ControlGains(delta=0.5)
    drive = [True, True]
    u = some_inputs(seed)
    er = 1e-5 * np.random.default_rng(seed + 10).standard_normal(4)
    a = SasaController(MODEL, g, drive, 1e9).law(u, er)
    b = SasaController(modal, g, drive, 1e9).law(_in_basis(u, Uinv), Uinv @ er)
    # the Euclidean minimum-norm Eq. 66 and least squares 63-65 give other voltages for one state
    assert np.abs(b.V_ls - a.V_ls).max() > 1e-2 * np.abs(a.V_ls).max()
    # yet both satisfy the scalar Eq. 66: 2C eta_r_ddot is the same number
    assert float(2 * modal.C @ b.eta_r_ddot) == pytest.approx(float(2 * MODEL.C @ a.eta_r_ddot),
                                                              rel=1e-9)


def test_pullback_metric_carries_the_paper_law_to_another_basis():
    """The Galerkin-4 Euclidean metric pulled back to the modal coordinates (by an L2 fit of the
    deflection, not by U) gives the paper's Galerkin-4 voltages for the same state."""
    from sasa.control import pullback_metric
    modal, U, Uinv = _two_bases()
    g = ControlGains(delta=1.0)
    W = pullback_metric(modal, MODEL, MODEL.info["edges"], regularisation=0.0)
    np.testing.assert_allclose(W, U.T @ U, rtol=1e-8, atol=1e-8 * np.abs(U.T @ U).max())
    for drive in ([True, False], [True, True]):
        u = some_inputs(3)
        er = 1e-5 * np.ones(4)
        a = SasaController(MODEL, g, drive, 1e9).law(u, er)
        b = SasaController(modal, g, drive, 1e9, metric=W).law(_in_basis(u, Uinv), Uinv @ er)
        np.testing.assert_allclose(b.V_ls, a.V_ls, rtol=1e-7, atol=0)


def test_euclidean_metric_is_the_default_bit_for_bit():
    u = some_inputs(4)
    er = 1e-5 * np.ones(4)
    a = SasaController(MODEL, ControlGains(), [True, False], 200.0).law(u, er)
    b = SasaController(MODEL, ControlGains(), [True, False], 200.0, metric="euclidean").law(u, er)
    assert np.array_equal(a.V_ls, b.V_ls) and np.array_equal(a.eta_r_ddot, b.eta_r_ddot)


def test_metric_rejects_what_is_not_a_metric():
    with pytest.raises(ParameterError):
        SasaController(MODEL, ControlGains(), [True, False], 200.0, metric="l2")
    with pytest.raises(ParameterError):
        SasaController(MODEL, ControlGains(), [True, False], 200.0, metric=-np.eye(4))
    with pytest.raises(ParameterError):
        SasaController(MODEL, ControlGains(), [True, False], 200.0, metric=np.eye(3))
