"""Desired attitude profiles (sasa.trajectory): values, derivatives, continuity, validation."""
from __future__ import annotations

import math

import numpy as np
import pytest

from sasa.params import ParameterError
from sasa.trajectory import PROFILES, Trajectory, sine, smooth, step


def _numeric_derivative(f, t, h=1e-5):
    return (f(t + h) - f(t - h)) / (2 * h)


@pytest.mark.parametrize("traj", [
    Trajectory("sine", amplitude=1e-3, frequency=0.02),
    Trajectory("sine", amplitude=2e-3, frequency=0.7, start_time=0.3),
    Trajectory("smooth", amplitude=1e-3, start_time=0.5, duration=2.0),
])
def test_rates_are_the_derivatives_of_the_profile(traj):
    t = np.linspace(0.6, 2.4, 37)
    th, thd, thdd = traj(t)
    d1 = _numeric_derivative(lambda s: traj(s)[0], t)
    d2 = _numeric_derivative(lambda s: traj(s)[1], t)
    scale = np.max(np.abs(thd)) + 1e-30
    assert np.max(np.abs(d1 - thd)) < 1e-6 * scale, np.max(np.abs(d1 - thd))
    scale = np.max(np.abs(thdd)) + 1e-30
    assert np.max(np.abs(d2 - thdd)) < 1e-5 * scale, np.max(np.abs(d2 - thdd))


def test_paper_tracking_profile_values():
    th, thd, thdd = sine(12.5, 1e-3, 0.02)          # a quarter period: the crest
    assert th == pytest.approx(1e-3, rel=1e-12)
    assert abs(thd) < 1e-15
    assert thdd == pytest.approx(-1e-3 * (2 * math.pi * 0.02) ** 2, rel=1e-12)
    assert sine(-1.0, 1e-3, 0.02) == (0.0, 0.0, 0.0)


def test_step_jumps_at_start_time_with_zero_rates():
    assert step(0.999, 1e-3, 1.0) == (0.0, 0.0, 0.0)
    assert step(1.0, 1e-3, 1.0) == (1e-3, 0.0, 0.0)
    th, thd, thdd = step(np.array([0.0, 2.0]), 1e-3, 1.0)
    assert th.tolist() == [0.0, 1e-3] and not thd.any() and not thdd.any()


def test_smooth_slew_is_rest_to_rest_with_continuous_acceleration():
    A, t0, T = 1e-3, 1.0, 4.0
    for t, want in ((t0 - 1.0, 0.0), (t0, 0.0), (t0 + T / 2, A / 2), (t0 + T, A), (t0 + T + 1, A)):
        assert smooth(t, A, t0, T)[0] == pytest.approx(want, abs=1e-18), t
    for t in (t0, t0 + T):   # rates and acceleration vanish at both ends: continuous everywhere
        for eps in (-1e-9, 1e-9):
            _, thd, thdd = smooth(t + eps, A, t0, T)
            assert abs(thd) < 1e-15 and abs(thdd) < 1e-12, (t, eps, thd, thdd)
    t = np.linspace(t0, t0 + T, 401)
    th, thd, _ = smooth(t, A, t0, T)
    assert np.all(np.diff(th) >= 0) and np.all(thd >= 0)   # monotone, no overshoot
    assert thd.max() == pytest.approx(A / T * 35 / 16, rel=1e-12)  # peak rate of the septic


def test_scalar_and_array_evaluation_agree():
    for traj in (Trajectory("sine", 1e-3, 0.3, 0.2), Trajectory("step", 1e-3, start_time=0.2),
                 Trajectory("smooth", 1e-3, start_time=0.2, duration=1.0)):
        t = np.linspace(0.0, 2.0, 21)
        arr = np.array(traj(t)).T
        sca = np.array([traj(float(s)) for s in t])
        np.testing.assert_allclose(arr, sca, rtol=1e-14, atol=1e-20)


def test_profiles_by_code_and_name():
    assert PROFILES == ("sine", "step", "smooth")
    assert Trajectory(profile=2).profile == "smooth" and Trajectory("step").code == 1


@pytest.mark.parametrize("kwargs,field", [
    (dict(profile=3), "profile"), (dict(profile="ramp"), "profile"),
    (dict(duration=0.0), "duration"), (dict(frequency=-1.0), "frequency"),
    (dict(amplitude=float("nan")), "amplitude"), (dict(start_time=float("inf")), "start_time"),
])
def test_invalid_profiles_name_the_field(kwargs, field):
    with pytest.raises(ParameterError) as e:
        Trajectory(**kwargs)
    assert e.value.field == field
