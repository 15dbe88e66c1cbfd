"""The marker sensing chain: sasa.sensing and SasaMarkers.fmu.

Checks the estimate against the plant's own coordinates without noise, the noise statistics
against the least-squares covariance, Eq. 70, the difference/filter/latency semantics, and the
FMU's description, timing and rollback.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from sasa.params import ParameterError
from sasa.params import testbed as _testbed
from sasa.plant import Plant
from sasa.sensing import (MarkerEstimator, body_frame_deflection, eta_covariance,
                          inertial_marker_positions, lowpass_coefficient, marker_matrix)
from test_fmus import Fmu

L = 0.297
POS = np.array([0.05, 0.10, 0.15, 0.20, 0.25, 0.297])


def moving_galerkin_plant() -> Plant:
    """The testbed's Galerkin plant (marker masses included), set moving by patch voltages."""
    p = _testbed()
    plant = Plant(p, 4, "galerkin", marker_positions=POS)
    plant.reset(theta=2e-4, eta=[1e-4, -3e-5, 1e-5, -2e-6])
    for k in range(30):
        plant.do_step(np.array([80.0 * math.sin(0.7 * k), -40.0]), 0.01)
    return plant


def test_noise_free_marker_estimate_equals_the_galerkin_plants_eta_to_1e_12():
    plant = moving_galerkin_plant()
    est = MarkerEstimator(POS, 4, L)
    worst = 0.0
    for k in range(50):
        o = plant.outputs()
        e = est.sample(o["theta"], o["marker_deflection"])
        err = np.abs(e.eta - o["eta"]).max()
        worst = max(worst, err)
        assert e.theta == o["theta"]
        plant.do_step(np.array([60.0 * math.cos(0.3 * k), 10.0]), 0.01)
    print(f"max |eta_hat - eta| = {worst:.3e} m (|eta| ~ {np.abs(o['eta']).max():.3e} m)")
    assert worst < 1e-12


def test_eta_noise_statistics_match_the_least_squares_covariance_within_10_percent():
    sigma, sigma_theta, n = 2e-5, 3e-5, 20000
    est = MarkerEstimator(POS, 4, L, noise_std=sigma, theta_noise_std=sigma_theta, seed=7)
    xi_true = marker_matrix(POS, 4, L) @ np.array([1e-3, -2e-4, 5e-5, 1e-5])
    eta_true = np.array([1e-3, -2e-4, 5e-5, 1e-5])
    errs = np.array([est.sample(0.01, xi_true).eta - eta_true for _ in range(n)])
    th = np.array([est.measure(0.01, xi_true)[0] for _ in range(n)]) - 0.01
    cov = np.cov(errs.T)
    pred = eta_covariance(marker_matrix(POS, 4, L), sigma)
    ratio = np.diag(cov) / np.diag(pred)
    print("variance ratio measured / sigma^2 diag((H^T H)^-1):", np.round(ratio, 4))
    print("std of eta errors [m]:", np.sqrt(np.diag(cov)), "predicted:", np.sqrt(np.diag(pred)))
    print("mean error / predicted std:", errs.mean(0) / np.sqrt(np.diag(pred)))
    assert np.all(np.abs(ratio - 1) < 0.10)
    # the off-diagonal structure too: correlation matrices agree
    corr = cov / np.sqrt(np.outer(np.diag(cov), np.diag(cov)))
    pcorr = pred / np.sqrt(np.outer(np.diag(pred), np.diag(pred)))
    assert np.abs(corr - pcorr).max() < 0.05
    assert th.std() == pytest.approx(sigma_theta, rel=0.05)


def test_eq70_rotates_inertial_marker_positions_into_the_body_frame():
    theta, r = 0.3, 0.006
    xi = np.array([1e-3, -2e-3, 3e-3, 0.0, 4e-3, -1e-3])
    X, Y = inertial_marker_positions(theta, POS, xi, r)
    xb, xi_back = body_frame_deflection(theta, X, Y)
    assert np.allclose(xb, r + POS, rtol=0, atol=1e-15)
    assert np.allclose(xi_back, xi, rtol=0, atol=1e-15)
    est = MarkerEstimator(POS, 4, L)
    direct = est.sample(theta, xi).eta
    est.reset()
    assert np.allclose(est.sample_inertial(theta, X, Y).eta, direct, rtol=0, atol=1e-14)


def test_rates_are_backward_differences_and_the_filter_is_the_exact_first_order_lag():
    H = marker_matrix(POS, 4, L)
    e1 = np.array([1.0, 0.0, 0.0, 0.0]) * 1e-3
    raw = MarkerEstimator(POS, 4, L, sample_period=0.01)
    filt = MarkerEstimator(POS, 4, L, sample_period=0.01, cutoff=40.0)
    a = lowpass_coefficient(40.0, 0.01)
    assert a == pytest.approx(math.exp(-0.4))
    for n in range(6):   # theta and eta ramps: slope 0.5 rad/s and 0.2 m/s on eta[1]
        t = 0.01 * n
        r_out = raw.sample(0.5 * t, H @ (200.0 * t * e1))
        f_out = filt.sample(0.5 * t, H @ (200.0 * t * e1))
        if n == 0:
            assert r_out.theta_dot == 0.0
            continue
        assert r_out.theta_dot == pytest.approx(0.5, rel=1e-12)
        assert r_out.eta_dot[0] == pytest.approx(0.2, rel=1e-10)
        # filtered: y_n = (1 - a^n) u for a constant raw rate u from the first difference on
        assert f_out.theta_dot == pytest.approx((1 - a**n) * 0.5, rel=1e-12)


def test_latency_publishes_the_estimate_of_L_samples_ago():
    lag = MarkerEstimator(POS, 4, L, latency=2)
    now = MarkerEstimator(POS, 4, L)
    H = marker_matrix(POS, 4, L)
    history = []
    for n in range(8):
        xi = H @ np.array([1e-4 * n, 0, 0, 0])
        history.append(now.sample(1e-3 * n, xi))
        out = lag.sample(1e-3 * n, xi)
        ref = history[max(n - 2, 0)]
        assert out.theta == ref.theta and np.array_equal(out.eta, ref.eta)


def test_state_round_trip_reproduces_the_noise_sequence():
    est = MarkerEstimator(POS, 4, L, noise_std=1e-5, theta_noise_std=1e-5, seed=3, latency=1,
                      cutoff=40.0)
    xi = np.zeros(6)
    for _ in range(5):
        est.sample(0.0, xi)
    s = est.get_state()
    a = [est.sample(0.0, xi).vector() for _ in range(5)]
    est.set_state(s)
    b = [est.sample(0.0, xi).vector() for _ in range(5)]
    assert np.array_equal(np.array(a), np.array(b))


@pytest.mark.parametrize("bad", [dict(positions=[0.1, 0.1, 0.1, 0.1, 0.2, 0.2]),
                                 dict(positions=[0.1, 0.2, 0.3]), dict(sample_period=0.0),
                                 dict(noise_std=-1.0), dict(latency=-1), dict(cutoff=math.nan)])
def test_invalid_estimator_settings_are_rejected_with_the_parameter_named(bad):
    kw = dict(positions=POS, N=4, l=L)
    kw.update(bad)
    with pytest.raises(ParameterError) as e:
        MarkerEstimator(**kw)
    print(e.value)


# ---------------------------------------------------------------------------------------------
# SasaMarkers.fmu and SasaVoltage.fmu

@pytest.mark.parametrize("name", ["SasaMarkers", "SasaVoltage"])
def test_new_fmus_validate_and_every_real_has_a_unit_and_a_description(fmu_dir, name):
    path = str(fmu_dir / f"{name}.fmu")
    assert validate_fmu(path) == []
    md = read_model_description(path)
    defined = {u.name for u in md.unitDefinitions}
    assert all(v.description for v in md.modelVariables)
    assert all(v.unit in defined for v in md.modelVariables if v.type == "Real")


def test_markers_fmu_outputs_are_sampled_and_held_and_match_the_estimator(fmu_dir):
    f = Fmu(fmu_dir / "SasaMarkers.fmu", "m")
    f.init(0.0, noise_std=1e-5, theta_noise_std=1e-5, seed=5, cutoff=40.0, latency=1,
           sample_period=0.01)
    est = MarkerEstimator(POS, 4, L, noise_std=1e-5, theta_noise_std=1e-5, seed=5, cutoff=40.0,
                          latency=1)
    H = marker_matrix(POS, 4, L)
    names = ["theta", "theta_dot", "eta[1]", "eta[2]", "eta[3]", "eta[4]", "eta_dot[1]",
             "eta_dot[2]", "eta_dot[3]", "eta_dot[4]"]

    def set_inputs(t):
        xi = H @ np.array([1e-3 * math.sin(3 * t), 2e-4 * t, 0.0, 1e-5])
        f.slave.setReal([f.vr["theta_true"]] + [f.vr[f"marker_deflection[{k}]"] for k in range(1, 7)],
                        [0.1 * t] + xi.tolist())
        return 0.1 * t, xi

    ref = est.sample(*set_inputs(0.0)).vector()          # the start sample, taken from these inputs
    assert np.array_equal(f.get(*names), ref)
    t, h = 0.0, 0.0025                                     # four communication steps per sample
    for k in range(40):
        u = set_inputs(t + h)
        f.step(t, h)
        t = round(t + h, 12)
        if k % 4 == 3:                                     # a sample instant: t = n 0.01
            ref = est.sample(*u).vector()
        assert np.array_equal(f.get(*names), ref), (k, t)
    assert not f.errors()
    f.close()


def test_markers_fmu_rollback_and_serialised_state_reproduce_noisy_outputs(fmu_dir):
    f = Fmu(fmu_dir / "SasaMarkers.fmu", "m1")
    f.init(0.0, noise_std=1e-5, theta_noise_std=1e-5, seed=11, cutoff=40.0)
    names = ["theta", "theta_dot", "eta[1]", "eta[4]", "eta_dot[2]"]
    for k in range(5):
        f.step(0.01 * k, 0.01)
    state = f.slave.getFMUstate()
    data = f.slave.serializeFMUstate(state)
    a = []
    for k in range(5, 10):
        f.step(0.01 * k, 0.01)
        a.append(f.get(*names))
    f.slave.setFMUstate(state)
    b = []
    for k in range(5, 10):
        f.step(0.01 * k, 0.01)
        b.append(f.get(*names))
    g = Fmu(fmu_dir / "SasaMarkers.fmu", "m2")
    g.init(0.0, noise_std=1e-5, theta_noise_std=1e-5, seed=11, cutoff=40.0)
    g.slave.setFMUstate(g.slave.deSerializeFMUstate(data))
    c = []
    for k in range(5, 10):
        g.step(0.01 * k, 0.01)
        c.append(g.get(*names))
    f.slave.freeFMUstate(state)
    print("after rollback:", b[-1], "fresh instance from bytes:", c[-1])
    assert a == b == c
    assert len({tuple(x) for x in a}) == 5                 # the noise does change the outputs
    f.close()
    g.close()


def test_markers_fmu_rejects_too_few_distinct_marker_positions(fmu_dir):
    f = Fmu(fmu_dir / "SasaMarkers.fmu", "bad")
    from fmpy.fmi1 import FMICallException
    f.slave.setupExperiment(startTime=0.0)
    f.slave.enterInitializationMode()
    for k in range(1, 7):
        f.set_by_name(f"marker_position[{k}]", 0.1 if k < 4 else 0.2)
    with pytest.raises(FMICallException):
        f.slave.exitInitializationMode()
    print(f.errors())
    assert any("marker_position" in m for m in f.errors())
    f.slave.fmi2FreeInstance(f.slave.component)


def test_voltage_fmu_gives_steps_and_sines_in_volts(fmu_dir):
    f = Fmu(fmu_dir / "SasaVoltage.fmu", "v")
    f.init(0.0, profile=1, **{"amplitude[1]": 160.0, "amplitude[2]": -50.0}, frequency=0.5,
           start_time=0.2)
    assert f.get("V[1]", "V[2]") == [0.0, 0.0]
    f.step(0.0, 0.7)
    assert f.get("V[1]", "V[2]") == pytest.approx([160.0 * math.sin(math.pi * 0.5),
                                                   -50.0 * math.sin(math.pi * 0.5)], abs=1e-12)
    f.close()
    g = Fmu(fmu_dir / "SasaVoltage.fmu", "v2")
    g.init(0.0, profile=0, **{"amplitude[1]": 100.0})
    assert g.get("V[1]", "V[2]") == [100.0, 0.0]
    g.close()
