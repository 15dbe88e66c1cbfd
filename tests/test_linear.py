"""The linear models of sasa.linear against the nonlinear plant, and their loop figures against
an independent frequency sweep."""
from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest

from sasa import linear as lin
from sasa.baseline import BaselineGains, IntegralBaseline
from sasa.control import SasaController
from sasa.galerkin import galerkin_model
from sasa import params as sasa_params
from sasa.params import ControlGains, ParameterError, table1
from sasa.plant import Plant


def _nonlinear_step(params, discretisation, V, dt, n_steps, **kw):
    """theta, tip and Galerkin eta_1 of the nonlinear numpy plant (sasa.plant.Plant, ETDRK4) for a
    voltage step V held from rest, sampled every dt."""
    plant = Plant(params, N=4, discretisation=discretisation, **kw)
    plant.reset()
    out = []
    for _ in range(n_steps):
        plant.do_step(np.asarray(V, float), dt)
        o = plant.outputs()
        out.append([o["theta"], o["tip_deflection"], o["eta"][0]])
    return np.array(out)


@pytest.mark.parametrize("discretisation, params, kw", [
    ("galerkin", table1(), {}),
    ("fem", table1(), {"fem_modes": 8}),
    ("fem", sasa_params.testbed(), {"fem_modes": 16}),
])
def test_linearised_plant_matches_the_nonlinear_plant_for_a_small_step(discretisation, params, kw):
    """A 1 V step on patch 1 (then on both patches, 0.5 s, 1 ms samples): the zero-order-hold
    discretisation of plant_ss gives the nonlinear plant's theta, tip deflection and eta_1 to
    1e-3 of each signal's peak."""
    dt, n = 1e-3, 500
    for V in ([1.0, 0.0], [1.0, 1.0]):
        ref = _nonlinear_step(params, discretisation, V, dt, n, **kw)
        sys = lin.plant_ss(params, discretisation, N=4, **kw)
        d = ct.c2d(sys[["theta", "tip", "eta1"], list(sys.input_labels)], dt, method="zoh")
        x = np.zeros(d.nstates)
        got = []
        for _ in range(n):
            x = d.A @ x + d.B @ np.asarray(V)
            got.append(d.C @ x)
        got = np.array(got)
        for j, name in enumerate(("theta", "tip", "eta1")):
            scale = np.max(np.abs(ref[:, j]))
            assert scale > 0
            err = np.max(np.abs(got[:, j] - ref[:, j])) / scale
            assert err < 1e-3, (discretisation, V, name, err)


def test_rigid_body_free_form_equals_the_full_plant_from_rest():
    """Without bearing friction and from rest, theta = -2 C eta / J0: the two forms have the same
    transfer from V1 to theta and tip at every frequency (checked on a grid)."""
    p = table1()
    full = lin.plant_ss(p, "fem", fem_modes=8)
    red = lin.plant_ss(p, "fem", fem_modes=8, rigid_body=False)
    w = np.logspace(0, 4, 60)
    for out in ("theta", "tip"):
        a = lin.frequency_response_siso(full[out, "V1"], w)
        b = lin.frequency_response_siso(red[out, "V1"], w)
        np.testing.assert_allclose(a, b, rtol=1e-6)


def test_static_attitude_per_volt_is_the_holding_voltage_of_the_model_page():
    """docs/model.md section 11: holding 1 mrad with patch 1 needs -32.608 V on FE-8 and
    -26.333 V on Galerkin-4."""
    p = table1()
    for disc, kw, V_hold in (("fem", {"fem_modes": 8}, -32.608), ("galerkin", {}, -26.333)):
        sys = lin.plant_ss(p, disc, rigid_body=False, **kw)
        g = float(lin.static_gain(sys["theta", "V1"])[0, 0])
        assert 1e-3 / g == pytest.approx(V_hold, abs=2e-3)


def test_baseline_state_space_is_the_sampled_law_without_saturation():
    """integral_baseline_ss(dt) run on a random input sequence equals IntegralBaseline.step."""
    dt = 0.01
    law = IntegralBaseline(BaselineGains(V_max=1e9), dt, drive=(True, False))
    K = lin.integral_baseline_ss(dt=dt, drive=(True, False))
    rng = np.random.default_rng(1)
    u = rng.normal(scale=1e-3, size=(200, 2))
    x = np.zeros(K.nstates)
    for theta_d, theta in u:
        y = K.C @ x + K.D @ np.array([theta_d, theta])
        x = K.A @ x + K.B @ np.array([theta_d, theta])
        v = law.step(theta_d, theta)
        np.testing.assert_allclose(y, law.voltages(v), rtol=1e-12, atol=1e-15)


def test_sasa_law_linearisation_matches_the_controller_for_small_errors():
    """The paper's law at rest with a small error (1 urad, small eta) against sasa.control's
    nonlinear law: the voltages agree to 1e-4 relative."""
    p = table1()
    model = galerkin_model(p, 4)
    gains = ControlGains()
    ctl = SasaController(model, gains, [True, False], V_max=1e9)
    K = lin.sasa_law_ss(model, gains, [True, False])
    rng = np.random.default_rng(3)
    eta, eta_dot = rng.normal(scale=1e-8, size=4), rng.normal(scale=1e-7, size=4)
    theta, theta_dot, theta_d = 1e-6, -2e-6, 0.0
    ctl.hold_inputs(theta, theta_dot, eta, eta_dot, theta_d, 0.0, 0.0)
    out = ctl.law(ctl.held_inputs, ctl.eta_r_dot)
    u = np.concatenate([[theta, theta_dot], eta, eta_dot, [theta_d, 0.0, 0.0]])
    V = K.D @ u
    np.testing.assert_allclose(V, out.V, rtol=1e-4, atol=1e-9 * np.max(np.abs(out.V)))


def test_baseline_margins_on_galerkin4_against_an_independent_sweep():
    """The integral baseline's loop on Galerkin-4 at 100 Hz: control.disk_margins and
    control.stability_margins against a numpy sweep of the discrete loop (z = e^{jwT}, solving
    (zI - A) x = B at each frequency), the classical margins read off the same sweep."""
    dt = 0.01
    sys = lin.plant_ss(table1(), rigid_body=False)
    P = sys[["theta"], ["V1"]]
    for latency in (0, 1):
        L = lin.baseline_loop(P, dt, latency)
        m = lin.loop_margins(L)
        w = np.linspace(1e-3, math.pi / dt * (1 - 1e-9), 50001)
        alpha = lin.disk_margin_grid(L, w)
        assert m["disk_margin"] == pytest.approx(alpha, rel=2e-3)
        Lw = lin.frequency_response_siso(L, w)
        # phase margin: the phase of L from -180 deg at each unit-gain crossing (the rigid-body
        # crossover and those at the first beam mode, where |L| peaks above 1), the smallest
        ks = np.nonzero(np.diff(np.sign(np.abs(Lw) - 1.0)))[0]
        assert len(ks) >= 1
        pms = [(180.0 + math.degrees(np.angle(Lw[k])) + 180.0) % 360.0 - 180.0 for k in ks]
        pm = min(pms, key=abs)
        assert m["phase_margin"] == pytest.approx(pm, abs=0.05)
        # gain margin: 1 / |L| where L crosses the negative real axis (phase -180 deg)
        im = np.imag(Lw)
        cross = [j for j in np.nonzero(np.diff(np.sign(im)))[0] if np.real(Lw[j]) < 0]
        gm = min(1.0 / abs(Lw[j]) for j in cross)
        assert m["gain_margin"] == pytest.approx(gm, rel=2e-3)
        assert m["stability_margin"] == pytest.approx(np.min(np.abs(1.0 + Lw)), rel=2e-3)
        assert 0.0 < m["disk_margin"] < 2.0


def test_bad_requests_name_the_field():
    with pytest.raises(ParameterError, match="discretisation"):
        lin.plant_ss(table1(), "spline")
    with pytest.raises(ParameterError, match="latency"):
        lin.discretise(lin.plant_ss(table1()), 0.01, latency=-1)
    with pytest.raises(ParameterError, match="ki"):
        lin.integral_baseline_ss(ki=0.0)
