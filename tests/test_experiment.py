"""Testbed emulation: the open-loop scenarios against the physics core's statics, bearing
friction end to end, and the closed-loop marker chain against a plain-Python loop of the same
physics objects.

The open-loop checks raise the Kelvin-Voigt constant mu (stated per test) so that the beam
settles within the scenario's 4 s: statics do not depend on mu.
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from sasa.beam import actuator_constant, bending_rigidity_composite
from sasa.control import SasaController
from sasa.cosim.master import run_scenario
from sasa.cosim.scenario import load_scenario
from sasa.fem import fem_model, static_deflection
from sasa.galerkin import galerkin_model
from sasa.params import ControlGains, Patch, table1
from sasa.params import testbed as _testbed
from sasa.plant import Plant, plant_model
from sasa.sensing import MarkerEstimator

ROOT = Path(__file__).resolve().parents[1]
OPENLOOP = ROOT / "scenarios" / "openloop"
TESTBED = ROOT / "scenarios" / "testbed"


def load(path: Path, build_dir: Path, stop: float | None = None, **plant_params):
    sc = load_scenario(path, build_dir=build_dir)
    sc.instances["plant"].parameters.update(plant_params)
    if stop is not None:
        n = round((stop - sc.start) / sc.step)
        sc = dataclasses.replace(sc, stop=sc.start + n * sc.step, n_steps=n)
    return sc


def cantilever_params():
    """The Sec. V.A cantilever as the scenario sets it (patch 2: a 1 mm undriven sliver at the tip)."""
    return table1(l=0.244, patches=(Patch(0.009, 0.009 + 0.07244), Patch(0.243, 0.244)))


def test_cantilever_fe_static_tip_equals_the_closed_form_solution_of_EI_xi2_equals_Mb():
    """EI xi'' = c V on the patch, 0 elsewhere (clamped root, free tip): the tip deflection is
    c V / EI_t ((l - a)^2 - (l - b)^2) / 2. Hermite cubics with nodes at the patch ends are exact."""
    p = cantilever_params()
    a, b = p.patches[0].start, p.patches[0].end
    closed = actuator_constant(p) / bending_rigidity_composite(p) * ((p.l - a) ** 2 - (p.l - b) ** 2) / 2
    fe = fem_model(p, 60, clamped=True)
    tip = fe.tip_map() @ static_deflection(fe, np.array([1.0, 0.0]))
    print(f"tip per volt: FE {tip:.12e} m/V, closed form {closed:.12e} m/V")
    assert tip == pytest.approx(closed, rel=1e-10)


def test_cantilever_scenario_tip_per_volt_equals_the_closed_form_static_value(fmu_dir):
    # mu = 5e-3 s (Table 1: 1e-4) so the 4 s step settles; 30 modes so that modal truncation of
    # the static response is below 1e-5
    sc = load(OPENLOOP / "cantilever_step_100V.toml", fmu_dir, mu=5e-3, fem_modes=30)
    r = run_scenario(sc, progress=False)
    assert r.ok, r.error
    assert np.all(r.column("plant.theta") == 0.0)          # clamped: the bus never moves
    p = cantilever_params()
    a, b = p.patches[0].start, p.patches[0].end
    closed = actuator_constant(p) / bending_rigidity_composite(p) * ((p.l - a) ** 2 - (p.l - b) ** 2) / 2
    tip = r.column("plant.tip_deflection")[-1] / 100.0
    print(f"cantilever: co-simulated tip per volt {tip:.9e} m/V, closed form {closed:.9e} m/V "
          f"(ratio {tip / closed:.7f})")
    assert tip == pytest.approx(closed, rel=2e-5)


@pytest.mark.parametrize("name,volts", [("bus_step_100V", 100.0), ("bus_step_160V", 160.0)])
def test_bus_step_rotation_per_volt_equals_the_static_gain_of_the_physics_core(fmu_dir, name, volts):
    """theta_s = -2 C eta_s / J0, E eta_s = Phi c V (zero angular momentum from rest), for the
    model the plant integrates (testbed, 8 FE modes); mu = 5e-3 s to settle within 4 s."""
    sc = load(OPENLOOP / f"{name}.toml", fmu_dir, mu=5e-3)
    r = run_scenario(sc, progress=False)
    assert r.ok, r.error
    p = _testbed(mu=5e-3)
    model = plant_model(p, 4, "fem", 8, 60)
    eta_s = np.linalg.solve(model.E, model.Phi @ (model.c * np.array([1.0, 0.0])))
    gain = -2 * model.C @ eta_s / model.J0
    fe = fem_model(p, 60)
    gain_full = -2 * fe.C @ static_deflection(fe, np.array([1.0, 0.0])) / fe.J0
    theta = r.column("plant.theta")
    got = theta[-1] / volts
    print(f"{name}: co-simulated {got:.9e} rad/V, static gain of the 8-mode model {gain:.9e} rad/V, "
          f"of the full FE model {gain_full:.9e} rad/V; theta(4 s) = {theta[-1]:.6e} rad")
    assert got == pytest.approx(gain, rel=1e-4)
    assert got == pytest.approx(gain_full, rel=3e-3)


def test_bearing_friction_end_to_end_momentum_equals_minus_b_theta_and_the_bus_creeps_back(fmu_dir):
    """From rest, d z1/dt = -b theta_dot, so z1(t) = -b theta(t) along the co-simulation."""
    sc = load(OPENLOOP / "bus_step_100V_friction.toml", fmu_dir)
    b = sc.instances["plant"].parameters["bearing_friction"]
    assert b > 0
    r = run_scenario(sc, progress=False)
    assert r.ok, r.error
    theta, z1 = r.column("plant.theta"), r.column("plant.angular_momentum")
    resid = np.abs(z1 + b * theta).max()
    print(f"max |z1 + b theta| = {resid:.3e} kg m2/s (b max|theta| = {b * np.abs(theta).max():.3e}); "
          f"theta peak {theta[np.argmax(np.abs(theta))]:.4e} rad, at 40 s {theta[-1]:.4e} rad")
    # the identity holds to the plant's integration error: 6.5e-4 relative with its 1 ms ETDRK4
    # substeps, 1.4e-7 with 0.25 ms (measured with sasa.plant.Plant, max_substep)
    assert resid < 2e-3 * b * np.abs(theta).max()
    assert abs(theta[-1]) < 0.1 * np.abs(theta).max()
    # without friction z1 is conserved (after the first step, whose integration error sets it at
    # 5e-10) and the rotation does not decay
    sc0 = load(OPENLOOP / "bus_step_100V_friction.toml", fmu_dir, stop=10.0, bearing_friction=0.0)
    r0 = run_scenario(sc0, progress=False)
    z0 = r0.column("plant.angular_momentum")[1:]
    print(f"without friction: z1 in [{z0.min():.6e}, {z0.max():.6e}]")
    assert np.ptp(z0) < 1e-12
    assert abs(r0.column("plant.theta")[-1]) > 0.5 * np.abs(theta).max()


def _python_loop(plant: Plant, est: MarkerEstimator, ctl: SasaController, theta_d: float, n: int,
                Ts: float):
    """The Gauss-Seidel exchange of the scenario (plant, markers, controller), without FMI."""
    o = plant.outputs()
    e = est.sample(o["theta"], o["marker_deflection"])
    V = ctl.compute(e.theta, e.theta_dot, e.eta, e.eta_dot, theta_d, 0.0, 0.0).V
    out = [(o["theta"], V[0], e.eta.copy())]
    for _ in range(n):
        plant.do_step(V, Ts)
        o = plant.outputs()
        e = est.sample(o["theta"], o["marker_deflection"])
        ctl.compute(e.theta, e.theta_dot, e.eta, e.eta_dot, theta_d, 0.0, 0.0)
        ctl.advance(Ts)                               # states advanced with the inputs at t_k+1
        V = ctl.law(ctl._last, ctl.eta_r_dot).V
        out.append((o["theta"], V[0], e.eta.copy()))
    return out


@pytest.mark.parametrize("plant_kind", ["galerkin", "fem"])
def test_closed_loop_testbed_scenario_equals_the_same_loop_of_physics_objects(fmu_dir, plant_kind):
    sc = load(TESTBED / f"slew_noise_{plant_kind}.toml", fmu_dir, stop=2.0)
    sc = dataclasses.replace(sc, record_every=1)
    r = run_scenario(sc, progress=False)
    assert r.ok, r.error
    mk = sc.instances["markers"].parameters
    p = _testbed()
    plant = Plant(p, 4, plant_kind)
    plant.reset()
    est = MarkerEstimator(plant.marker_positions, 4, p.l, mk["sample_period"], mk["noise_std"],
                          mk["theta_noise_std"], mk["seed"], mk["latency"], mk["cutoff"])
    c = sc.instances["controller"].parameters
    ctl = SasaController(galerkin_model(p, 4), ControlGains(c["lambda_theta"], c["K_theta"],
                                                            c["K_xi"], c["delta"]), [True, False], 200.0)
    ref = _python_loop(plant, est, ctl, 1e-3, sc.n_steps, sc.step)
    theta_ref = np.array([x[0] for x in ref])
    V_ref = np.array([x[1] for x in ref])
    theta, V = r.column("plant.theta"), r.column("controller.V[1]")
    d_th = np.abs(theta - theta_ref).max()
    d_V = np.abs(V - V_ref).max()
    print(f"{plant_kind}: max |theta_cosim - theta_loop| = {d_th:.3e} rad (|theta| <= "
          f"{np.abs(theta_ref).max():.3e}), max |V diff| = {d_V:.3e} V (|V| <= {np.abs(V_ref).max():.3g})")
    # not bit-identical: the scenario's patch ends (0.0834, ...) differ from testbed()'s computed
    # sums (0.011 + 0.0724) in the last bit
    assert d_th <= 1e-8 * np.abs(theta_ref).max()
    assert d_V <= 1e-8 * np.abs(V_ref).max()


def test_noise_free_markers_fmu_reproduces_the_galerkin_plant_fmus_eta_to_1e_12(fmu_dir):
    sc = load(TESTBED / "slew_galerkin.toml", fmu_dir, stop=1.0)
    sc = dataclasses.replace(sc, record_every=1,
                             record=list(sc.record) + [f"markers.eta[{j}]" for j in range(1, 5)]
                             if "markers.eta[1]" not in sc.record else sc.record)
    r = run_scenario(sc, progress=False)
    assert r.ok, r.error
    worst = max(np.abs(r.column(f"markers.eta[{j}]") - r.column(f"plant.eta[{j}]")).max()
                for j in range(1, 5))
    scale = max(np.abs(r.column(f"plant.eta[{j}]")).max() for j in range(1, 5))
    print(f"max |markers.eta - plant.eta| = {worst:.3e} m (|eta| up to {scale:.3e} m)")
    assert scale > 1e-6 and worst < 1e-12


def test_report_pairs_truth_and_design_runs_per_case_and_names_the_degradation():
    from sasa.study.report import model_comparison, render_report

    def summ(case, plant, err, status="completed", sat=False):
        return {"scenario": f"{case}_{plant}", "status": status, "kind": "slew", "_dir": case + plant,
                "tags": {"case": case, "plant": plant},
                "metrics": {"max_abs_error_last_half": err, "rms_error": err, "saturated": sat,
                            "peak_abs_voltage": {"controller.V[1]": 10.0}}}
    rows = {r["case"]: r for r in model_comparison([
        summ("a", "galerkin", 1e-5), summ("a", "fem", 1e-4), summ("b", "galerkin", 1e-5),
        summ("b", "fem", 1.2e-5), summ("c", "galerkin", 1e-5), summ("c", "fem", None, "failed")])}
    assert rows["a"]["verdict"].startswith("degrades (10 x")
    assert rows["b"]["verdict"].startswith("comparable")
    assert rows["c"]["verdict"] == "degrades (truth run failed)"
    text = render_report([summ("a", "galerkin", 1e-5), summ("a", "fem", 1e-4)])
    assert "## Truth plant (finite elements) against design plant" in text
