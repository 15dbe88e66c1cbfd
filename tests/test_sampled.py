"""The sampled-data realisation of the SASA law: sasa.sampled and its exact linear
analysis in sasa.stability, checked against independent integrations and nonlinear simulation."""
from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sasa.control import ControlInputs, SasaController
from sasa.dynamics import EquationsOfMotion
from sasa.galerkin import galerkin_model
from sasa.params import ControlGains, ParameterError, table1
from sasa.plant import Plant
from sasa.sampled import SampledController
from sasa.stability import SasaStability

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scenarios" / "experiment"))
from generate import PAPER as EXPERIMENT  # noqa: E402

SIMULATION = {("cfg1", 1.0): 1, ("cfg1", 0.5): 1, ("cfg1", 0.0): 1, ("cfg2", 0.5): 2, ("cfg2", 0.0): 2}
CASES = ([(f"simulation cfg{c} delta {d:g}", ControlGains(3.0, 0.5, 0.5, d), c)
          for (_, d), c in SIMULATION.items()]
         + [(f"experiment {k} cfg{c} delta {d:g}", ControlGains(lam, kt, kx, d), c)
            for (k, c, d), (lam, kt, kx) in EXPERIMENT.items()])

P = table1()
MODEL = galerkin_model(P, 4)


def controller(gains: ControlGains = ControlGains(), config: int = 1) -> SasaController:
    return SasaController(MODEL, gains, (True, config == 2), P.V_max)


@pytest.mark.parametrize("hold", ["theta", "model"])
@pytest.mark.parametrize("name,gains,config", CASES, ids=[c[0] for c in CASES])
def test_spectral_radius_below_one_at_5_10_20_ms_for_every_paper_case(name, gains, config, hold):
    st = SasaStability(gains=gains, drive=(True, config == 2), sample_hold=hold)
    for T in (5e-3, 1e-2, 2e-2):
        rho = st.spectral_radius(T, "sampled-data")
        assert rho < 1.0, (name, T, rho)
        # the delay-compensating controller in a Jacobi host is the same loop
        rho_j = st.spectral_radius(T, "sampled-data-jacobi-compensated")
        assert abs(rho_j - rho) < 1e-9, (name, T, rho, rho_j)
    # the zero-order hold with the same gains diverges at 10 ms
    assert st.spectral_radius(1e-2, "gauss-seidel") > 2.0


def test_jacobi_without_compensation_is_unstable_at_5_ms():
    """One period of extra delay: the reason for sample_delay = 1 in a Jacobi host."""
    st = SasaStability(gains=ControlGains(3.0, 0.5, 0.5, 1.0))
    assert st.spectral_radius(5e-3, "sampled-data-jacobi") > 1.1


def _reference_prediction(ctrl: SasaController, u: ControlInputs, e0: np.ndarray, T: float):
    """Mean unclipped voltage and end eta_r_dot of the continuous law run on the controller's model
    over T, from an independent tight Radau integration (law + equations of motion)."""
    eom = EquationsOfMotion(ctrl.model)
    n = ctrl.model.n

    def f(t, z):
        y, e = z[:2 * n + 2], z[2 * n + 2:3 * n + 2]
        d = (u.theta_d + u.theta_d_dot * t + 0.5 * u.theta_d_ddot * t * t,
             u.theta_d_dot + u.theta_d_ddot * t, u.theta_d_ddot)
        out = ctrl.law(ControlInputs(y[0], y[n + 1], y[1:n + 1], y[n + 2:], *d), e)
        return np.concatenate([eom.rhs(t, y, out.V_ls), out.eta_r_ddot, out.V_ls])

    z0 = np.concatenate([[u.theta], u.eta, [u.theta_dot], u.eta_dot, e0, np.zeros(2)])
    sol = solve_ivp(f, (0.0, T), z0, method="Radau", rtol=1e-12, atol=1e-16)
    z = sol.y[:, -1]
    return z[-2:] / T, z[2 * n + 2:3 * n + 2]


# a state in the middle of a slew (from a 10 ms run at 0.3 s): large rates, 1e-5 m deflections
MID = ControlInputs(4.0e-4, 1.6e-3, np.array([2.1e-5, -3.0e-6, 8.0e-7, -1.0e-7]),
                    np.array([-4.0e-5, 6.0e-6, -1.5e-6, 2.0e-7]), 1e-3, 0.0, 0.0)


def test_prediction_agrees_with_an_accurate_integration_of_the_same_law():
    ctrl = controller(ControlGains(3.0, 0.5, 0.5, 0.5))
    e0 = np.array([1e-4, -2e-5, 3e-6, 0.0])
    V_ref, e_ref = _reference_prediction(ctrl, MID, e0, 0.01)
    errs = []
    for m in (1, 4):
        o = SampledController(ctrl, 0.01, substeps=m, hold="mean").predict(MID, e0, np.zeros(4))
        errs.append(abs(o.V_ls[0] - V_ref[0]) / abs(V_ref[0]))
        assert np.abs(o.eta_r_dot - e_ref).max() <= 1e-4 * np.abs(e_ref).max(), (m, o.eta_r_dot, e_ref)
    print("relative error of the mean voltage, 1 and 4 substeps:", errs)
    assert errs[0] < 1e-4 and errs[1] < errs[0]


def test_held_voltage_lands_the_models_attitude_on_the_prediction():
    """hold = "theta": the controller's model under the held voltage (independent Radau
    integration) ends the period at the prediction's theta(t_k + T)."""
    ctrl = controller(ControlGains(3.0, 0.5, 0.5, 1.0))
    e0 = np.array([1e-4, -2e-5, 3e-6, 0.0])
    T = 0.01
    eom = EquationsOfMotion(ctrl.model)
    n = 4
    y0 = np.concatenate([[MID.theta], MID.eta, [MID.theta_dot], MID.eta_dot])
    sc = SampledController(ctrl, T, substeps=4)
    o = sc.predict(MID, e0, np.zeros(4))

    def run(V):
        return solve_ivp(lambda t, y: eom.rhs(t, y, V), (0, T), y0, method="Radau", rtol=1e-12,
                         atol=1e-16).y[:, -1]

    # the prediction's end attitude, from the same law integrated accurately
    def f(t, z):
        y, e = z[:2 * n + 2], z[2 * n + 2:]
        out = ctrl.law(ControlInputs(y[0], y[n + 1], y[1:n + 1], y[n + 2:], 1e-3, 0.0, 0.0), e)
        return np.concatenate([eom.rhs(t, y, out.V_ls), out.eta_r_ddot])
    pred = solve_ivp(f, (0, T), np.concatenate([y0, e0]), method="Radau", rtol=1e-12,
                     atol=1e-16).y[:, -1]
    theta_held = run(o.V_ls)[0]
    theta_mean = run(SampledController(ctrl, T, substeps=4, hold="mean").predict(MID, e0, np.zeros(4)).V_ls)[0]
    step = abs(pred[0] - MID.theta)
    print("attitude miss over the period: theta hold", theta_held - pred[0], "mean hold",
          theta_mean - pred[0], "of a step", step)
    assert abs(theta_held - pred[0]) < 1e-4 * step
    assert abs(theta_mean - pred[0]) > 10 * abs(theta_held - pred[0])


@pytest.mark.parametrize("hold", ["theta", "mean"])
def test_period_to_zero_reduces_to_the_continuous_law(hold):
    ctrl = controller(ControlGains(3.0, 0.5, 0.5, 0.5))
    e0 = np.array([1e-4, -2e-5, 3e-6, 0.0])
    out = ctrl.law(MID, e0)
    # first order in T (measured: 1.5e-4 relative at 1e-6 s, 1.5e-5 at 1e-7 s for hold = "theta";
    # below ~1e-8 s the attitude-landing correction loses digits to round-off)
    err = {T: abs(SampledController(ctrl, T, hold=hold).predict(MID, e0, np.zeros(4)).V_ls[0]
                  - out.V_ls[0]) / abs(out.V_ls[0]) for T in (1e-6, 1e-7)}
    print(hold, err)
    assert err[1e-7] < 5e-5 and err[1e-7] < err[1e-6] / 5
    T = 1e-7
    o = SampledController(ctrl, T, hold=hold).predict(MID, e0, np.zeros(4))
    ctrl.reset()
    ctrl.eta_r_dot = e0.copy()
    ctrl.hold_inputs(MID.theta, MID.theta_dot, MID.eta, MID.eta_dot, MID.theta_d, MID.theta_d_dot,
                     MID.theta_d_ddot)
    ctrl.advance(T)
    de_zoh, de = ctrl.eta_r_dot - e0, o.eta_r_dot - e0
    # the prediction moves within the period at the fast pole (T |pole| = 3e-3 here)
    assert np.abs(de - de_zoh).max() < 3e-3 * np.abs(de_zoh).max(), (de, de_zoh)


def _sampled_loop(sc: SampledController, y0: np.ndarray, steps: int, theta_d=lambda t: (0.0, 0.0, 0.0)):
    """The ideal sampled loop (what a Gauss-Seidel host with the plant first runs), the plant
    being sasa.plant.Plant on the controller's parameters."""
    plant = Plant(P, 4)
    plant.y = y0.copy()
    n = 4
    ys, Vs = [y0.copy()], []
    sc.reset()
    for k in range(steps):
        y = plant.y
        u = ControlInputs(y[0], y[n + 1], y[1:n + 1], y[n + 2:], *theta_d(k * sc.period))
        o = sc.sample(u)
        plant.do_step(o.V, sc.period)
        ys.append(plant.y.copy())
        Vs.append(o.V)
    return np.array(ys), np.array(Vs)


@pytest.mark.parametrize("hold", ["theta", "model"])
def test_linear_analysis_predicts_the_nonlinear_sampled_loop(hold):
    """Phi^k x0 of sasa.stability against the nonlinear loop from a small initial state."""
    T = 0.01
    g = ControlGains(3.0, 0.5, 0.5, 0.5)
    st = SasaStability(gains=g, sample_hold=hold)
    Phi, _ = st.sampled_data_phi(T, "sampled-data")
    y0 = np.zeros(10)
    y0[0], y0[1], y0[5] = -1e-6, 2e-9, 1e-7      # theta [rad], eta_1 [m], theta_dot [rad/s]
    ys, _ = _sampled_loop(SampledController(controller(g), T, hold=hold), y0, 200)
    # state [y, eta_r_dot] (+ y_model for hold "model": the internal model starts at the first
    # measured state)
    x = np.concatenate([y0, np.zeros(4)] + ([y0] if hold == "model" else []))
    assert Phi.shape == (x.size, x.size)
    lin = [x[:10]]
    for _ in range(200):
        x = Phi @ x
        lin.append(x[:10])
    lin = np.array(lin)
    dev = np.abs(ys[:, 0] - lin[:, 0]).max() / np.abs(lin[:, 0]).max()
    print("max |theta_nonlinear - theta_linear| / max |theta|:", dev)
    assert dev < 1e-5


@pytest.mark.parametrize("hold", ["theta", "model"])
def test_state_round_trip_and_sample_semantics(hold):
    sc = SampledController(controller(), 0.01, hold=hold)
    peek = sc.output(MID)                 # before any sample: a fresh prediction, no state change
    assert not sc.eta_r_dot.any() and sc.last is None
    s0 = sc.get_state()
    a = sc.sample(MID)
    np.testing.assert_array_equal(a.V, peek.V)
    assert np.array_equal(sc.eta_r_dot, a.eta_r_dot) and np.array_equal(sc.V_held, a.V)
    assert sc.output(MID) is a            # the same inputs: the last sample
    other = dataclasses.replace(MID, theta=MID.theta + 1e-6)
    b = sc.output(other)                  # new inputs: a fresh prediction from the moved states
    assert b is not a and not np.array_equal(b.V, a.V)
    s1 = sc.get_state()
    sc.set_state(s0)
    assert sc.last is None and not sc.eta_r_dot.any() and sc.y_model is None
    sc.set_state(s1)
    np.testing.assert_array_equal(sc.get_state(), s1)
    np.testing.assert_array_equal(sc.output(MID).V, a.V)
    if hold == "model":      # the internal model is in the state: a restored copy samples alike
        assert sc.y_model is not None and np.array_equal(sc.y_model, a.y_model)
        again = SampledController(controller(), 0.01, hold=hold)
        again.set_state(s1)
        np.testing.assert_array_equal(again.sample(MID).V, sc.sample(MID).V)


@pytest.mark.parametrize("bad", [0.0, -0.01, math.nan, math.inf])
def test_bad_period_names_the_field(bad):
    with pytest.raises(ParameterError) as exc:
        SampledController(controller(), bad)
    assert "sample_period" in str(exc.value)


@pytest.mark.parametrize("hold", ["theta", "model"])
@pytest.mark.parametrize("d31_factor", [1.2, 0.8])
def test_controller_model_error_linear_analysis_agrees_with_the_nonlinear_loop(d31_factor, hold):
    """The controller's actuator constant off by +-20 % (its own model, the plant nominal):
    SasaStability(controller_params=...) gives the spectral radius; the nonlinear loop from a
    small initial state grows or decays accordingly, at that rate."""
    from dataclasses import replace
    T, g = 0.01, ControlGains(3.0, 0.5, 0.5, 1.0)
    cp = replace(P, d31=P.d31 * d31_factor)
    rho = SasaStability(gains=g, controller_params=cp, sample_hold=hold).spectral_radius(
        T, "sampled-data")
    ctrl = SasaController(galerkin_model(cp, 4), g, (True, False), 1e9)   # no clipping
    y0 = np.zeros(10)
    y0[0], y0[1] = -1e-10, 2e-12    # at rest: zero angular momentum, so no drift along it
    ys, Vs = _sampled_loop(SampledController(ctrl, T, hold=hold), y0, 60)
    # the dominant mode shows in the sample-to-sample change of the voltage after the transient
    # (with a model error the loop settles to a voltage that need not be 0)
    amp = np.abs(np.diff(Vs[:, 0]))
    rate = (amp[50:59].max() / amp[20:29].max()) ** (1 / 30)
    print(f"{hold}, d31 x {d31_factor}: rho {rho:.4f}, nonlinear per-sample rate of |V| {rate:.4f}")
    assert (rho > 1) == (rate > 1) and abs(rate - rho) < 5e-3


@pytest.mark.parametrize("delta", [1.0, 0.5])
def test_model_hold_puts_the_attitude_where_the_continuous_law_puts_it(delta):
    """hold = "model" on the controller's own model as the plant: theta at the samples is the
    continuous law's (an independent run of the continuous closed loop, sasa.simulate, rtol
    1e-10) on a 2 s slew at 10 ms, up to the prediction's one exponential-Euler step per
    period (measured 2.0e-10 rad for delta 1, 4.6e-11 for delta 0.5); hold = "theta" is off it
    by 1.6e-6 and 7.1e-7 rad."""
    from sasa.simulate import simulate_closed_loop
    T, g = 0.01, ControlGains(3.0, 0.5, 0.5, delta)
    ctrl = controller(g)
    ref = simulate_closed_loop(EquationsOfMotion(MODEL), ctrl, lambda t: (1e-3, 0.0, 0.0), 2.0,
                               t_eval=np.arange(201) * T)
    step = lambda t: (1e-3, 0.0, 0.0)   # noqa: E731
    dev = {}
    for hold in ("model", "theta"):
        ys, _ = _sampled_loop(SampledController(controller(g), T, hold=hold), np.zeros(10), 200, step)
        dev[hold] = np.abs(ys[:, 0] - ref.theta).max()
    print(f"delta {delta}: max |theta_sampled - theta_continuous| over 2 s: {dev}")
    assert dev["model"] < 1e-9 and dev["theta"] > 100 * dev["model"]
