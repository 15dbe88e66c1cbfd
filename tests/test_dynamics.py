"""Invariants of the equations of motion (Eq. 30, energy) and the plant's internal integrator."""
import functools

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sasa.dynamics import EquationsOfMotion, angular_momentum, energy
from sasa.fem import fem_model, modal_truncation, static_deflection
from sasa.galerkin import galerkin_model
from sasa.params import table1
from sasa.plant import Plant
from sasa.stepper import PlantStepper


def spinning_bent_state(n, seed=0):
    rng = np.random.default_rng(seed)
    return np.concatenate([[0.0], 5e-5 * rng.standard_normal(n), [0.2], 2e-3 * rng.standard_normal(n)])


def integrate(model, y0, T, n_out, V=None):
    """DOP853 (rtol 1e-12, atol 1e-16) over [0, T] s; the states at n_out equally spaced times
    (solve_ivp's t_eval: a step's interpolant is made only where an output time falls, not on
    each of the tens of thousands of steps as dense_output does, at 3 more evaluations a step)."""
    eom = EquationsOfMotion(model)
    V = np.zeros(model.n_patches) if V is None else V
    sol = solve_ivp(lambda t, y: eom.rhs(t, y, V), (0, T), y0, method="DOP853", rtol=1e-12,
                    atol=1e-16, t_eval=np.linspace(0, T, n_out))
    assert sol.success
    return sol.y.T


@pytest.mark.parametrize("kind", ["galerkin", "fem-modal"])
def test_angular_momentum_is_conserved_without_input(kind):
    p = table1()
    model = galerkin_model(p, 4) if kind == "galerkin" else modal_truncation(fem_model(p, 40), 6)
    y0 = spinning_bent_state(model.n)
    z = np.array([angular_momentum(model, y) for y in integrate(model, y0, 5.0, 201)])
    drift = np.abs(z - z[0]).max() / abs(z[0])
    print(f"{kind}: z1(0) = {z[0]:.6e} kg m2/s, max relative drift over 5 s = {drift:.2e}")
    assert drift < 1e-9


def test_energy_is_conserved_without_damping_or_input():
    model = galerkin_model(table1(mu=0.0), 4)
    y0 = spinning_bent_state(model.n, seed=1)
    e = np.array([energy(model, y) for y in integrate(model, y0, 5.0, 201)])
    drift = np.abs(e - e[0]).max() / e[0]
    print(f"energy(0) = {e[0]:.6e} J, max relative drift = {drift:.2e}")
    assert drift < 1e-8


def test_kelvin_voigt_damping_dissipates_energy():
    model = galerkin_model(table1(), 4)
    e = np.array([energy(model, y) for y in integrate(model, spinning_bent_state(model.n, seed=2), 1.0, 101)])
    assert np.all(np.diff(e) <= 1e-12 * e[0])


def test_bus_angle_at_rest_under_constant_voltage_follows_from_zero_momentum():
    """Static check: V on patch 1, free bus. At rest the beam takes the clamped static shape and,
    with z1 = 0 from rest, J0 theta + 2 C eta = 0 (the eta-quadratic inertia term is O(eta^2))."""
    p = table1(mu=2e-3)             # more damping only to settle fast; statics do not depend on mu
    fe = fem_model(p, 40)
    model = modal_truncation(fe, 8)
    V = np.array([100.0, 0.0])
    eta_s = static_deflection(fe, V)
    theta_s = -2 * fe.C @ eta_s / fe.J0
    st = PlantStepper(model, 1e-3)
    y = np.zeros(2 * model.n + 2)
    for _ in range(400):
        y = st.step(y, V, 0.01)
    q = y[1:model.n + 1]
    U = model.info["U"]
    print(f"theta at rest {y[0]:.9e} rad, from z1 = 0: {theta_s:.9e} rad; "
          f"tip {model.tip_map() @ q:.6e} m vs static {fe.tip_map() @ eta_s:.6e} m")
    assert y[0] == pytest.approx(theta_s, rel=2e-3)
    assert model.tip_map() @ q == pytest.approx(fe.tip_map() @ eta_s, rel=2e-3)


def _held_voltages() -> np.ndarray:
    """100 held voltage pairs [V], one per 10 ms: 50 sin(2 pi 3 t) on patch 1, -0.3 times it on 2."""
    Vk = 50 * np.sin(2 * np.pi * 3 * 0.01 * np.arange(100))
    return np.stack([Vk, -0.3 * Vk], 1)


@functools.lru_cache(maxsize=None)
def _held_voltage_reference() -> np.ndarray:
    """The state after 1 s under _held_voltages() by DOP853 (rtol 1e-13), 10 ms interval by
    interval; computed once per process for the three step sizes compared with it."""
    model = galerkin_model(table1(), 4)
    eom = EquationsOfMotion(model)
    V = _held_voltages()
    y_ref = np.zeros(10)
    for k in range(100):
        y_ref = solve_ivp(lambda t, y: eom.rhs(t, y, V[k]), (0, 0.01), y_ref, method="DOP853",
                          rtol=1e-13, atol=1e-18).y[:, -1]
    return y_ref


@pytest.mark.xdist_group("test_dynamics_held_voltage_reference")   # one process: one reference
@pytest.mark.parametrize("h", [1e-4, 1e-3, 1e-2])
def test_stepper_matches_tight_reference_for_held_voltages(h):
    """ETDRK4 with the linear part exact: theta after 1 s within 1e-9 rad of a DOP853 solution."""
    model = galerkin_model(table1(), 4)
    V = _held_voltages()
    y_ref = _held_voltage_reference()
    st = PlantStepper(model, 1e-3)
    y = np.zeros(10)
    per = int(round(0.01 / h))
    for k in range(100):
        for _ in range(per):
            y = st.step(y, V[k], h)
    print(f"h = {h}: theta {y[0]:.12e}, error {y[0] - y_ref[0]:.2e} rad")
    assert abs(y[0] - y_ref[0]) < 1e-9


def test_plant_outputs_of_fem_plant_are_galerkin_projection():
    p = table1()
    plant = Plant(p, N=4, discretisation="fem", fem_modes=8, fem_elements=40)
    eta0 = np.array([1e-5, -2e-6, 5e-7, 1e-7])
    plant.reset(eta=eta0)
    out = plant.outputs()
    # the FE modes represent a Galerkin field closely: the round trip is within 1% of the largest amplitude
    assert np.abs(out["eta"] - eta0).max() < 1e-2 * np.abs(eta0).max()
    x = np.array([0.1, 0.2, p.l])
    from sasa.galerkin import comparison_functions
    assert np.allclose(plant.model.deflection_basis(x) @ plant.y[1:plant.model.n + 1],
                       comparison_functions(x, 4, p.l) @ eta0, rtol=2e-2, atol=1e-8)


def test_clamped_plant_settles_to_cantilever_static_deflection():
    """Bus held (cantilever): under a constant patch voltage the FE plant settles to E eta = Phi c V."""
    p = table1(mu=1e-2)                  # strong damping only to settle quickly
    plant = Plant(p, N=4, discretisation="fem", fem_modes=8, fem_elements=40, clamped=True)
    plant.reset()
    for _ in range(300):
        plant.do_step(np.array([100.0, 0.0]), 0.01)
    fe = fem_model(p, 40, clamped=True)
    tip_static = fe.tip_map() @ static_deflection(fe, np.array([100.0, 0.0]))
    modal = plant.model   # 8 modes: its own static tip differs from the full FE one by truncation
    tip_modal = modal.tip_map() @ np.linalg.solve(modal.E, modal.Phi @ (modal.c * np.array([100.0, 0.0])))
    out = plant.outputs()
    print(f"tip {out['tip_deflection']:.9e} m, 8-mode static {tip_modal:.9e} m, full FE static {tip_static:.9e} m")
    assert out["theta"] == 0.0 and out["theta_dot"] == 0.0
    assert out["tip_deflection"] == pytest.approx(tip_modal, rel=1e-6)
    assert out["tip_deflection"] == pytest.approx(tip_static, rel=1e-3)
