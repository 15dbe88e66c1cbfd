"""The design model in the FMUs: SasaController's design model and metric, SasaMarkers' basis.

Checks the FMUs against physics objects built here without the FMU parameter reader (the FE
model from sasa.fem, the metric from sasa.control), the Eq. 71 fit onto the finite-element modes
against a plant's own modal state, the defaults against the paper's law, and one closed loop of
the FMU path (sasa run's master) against the same loop written with the physics objects.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from sasa.beam import beam_layout
from sasa.control import SasaController, pullback_metric
from sasa.fem import fem_model, modal_truncation
from sasa.galerkin import galerkin_model, quadrature_edges
from sasa.params import ControlGains, table1
from sasa.plant import Plant
from sasa.sensing import MarkerEstimator, marker_matrix
from test_fmus import CTRL_OUT, fmu

ROOT = Path(__file__).resolve().parents[1]
POS = np.array([0.05, 0.10, 0.15, 0.20, 0.25, 0.297])
IN_NAMES = ["theta", "theta_dot", "eta[1]", "eta[2]", "eta[3]", "eta[4]", "eta_dot[1]",
            "eta_dot[2]", "eta_dot[3]", "eta_dot[4]", "theta_d", "theta_d_dot", "theta_d_ddot"]


def fe_design(p=None, K: int = 4):
    """K clamped modes of 60 Hermite elements: the controller's fem design model."""
    return modal_truncation(fem_model(p or table1(), 60), K)


def pullback(model, p=None):
    p = p or table1()
    return pullback_metric(model, galerkin_model(p, 4), quadrature_edges(beam_layout(p)))


def _inputs(rng) -> np.ndarray:
    return rng.normal(size=13) * np.r_[1e-4, 1e-4, [1e-6] * 8, 1e-3, 1e-4, 1e-5]


# ---------------------------------------------------------------------------------------------
# the marker fit onto the finite-element basis (physics)

def test_marker_fit_onto_the_fe_modes_recovers_a_modal_plants_state_to_1e_12():
    """A 4-mode FE plant's deflection lies in the span of its modes: Eq. 71 onto those modes
    (6 markers) gives back the plant's own modal coordinates, which the Galerkin fit does not."""
    p = table1()
    plant = Plant(p, 4, "fem", fem_modes=4, marker_positions=POS)
    for _ in range(20):
        plant.do_step(np.array([150.0, -80.0]), 1e-3)
    q = plant.y[1:5]
    assert np.abs(q).max() > 1e-6
    est = MarkerEstimator(POS, 4, p.l, basis=fe_design(p).deflection_basis)
    got = est.sample(plant.y[0], plant.outputs()["marker_deflection"]).eta
    assert np.max(np.abs(got - q)) <= 1e-12 * np.abs(q).max(), (got, q)
    gal = MarkerEstimator(POS, 4, p.l).sample(0.0, plant.outputs()["marker_deflection"]).eta
    assert np.max(np.abs(gal - q)) > 1e-2 * np.abs(q).max()        # other coordinates


def test_marker_matrix_default_is_the_comparison_functions_and_a_basis_is_checked():
    from sasa.galerkin import comparison_functions
    assert np.array_equal(marker_matrix(POS, 4, 0.297), comparison_functions(POS, 4, 0.297))
    with pytest.raises(ValueError, match="expected"):
        marker_matrix(POS, 3, 0.297, fe_design().deflection_basis)     # 4 columns, not 3


# ---------------------------------------------------------------------------------------------
# the FMUs against the physics objects

def test_controller_fmu_defaults_are_the_papers_law_bit_for_bit(fmu_dir):
    """design_model = 0 and metric = 0, set explicitly, give the same numbers as the defaults and
    as SasaController on the Galerkin-4 model with the Euclidean metric."""
    c = fmu(fmu_dir, "SasaController", "dflt").init(design_model=0, metric=0, design_elements=60)
    ref = SasaController(galerkin_model(table1(), 4), ControlGains(), [True, False], 200.0)
    u = _inputs(np.random.default_rng(3))
    c.set(**dict(zip(IN_NAMES, u)))
    o = ref.compute(u[0], u[1], u[2:6], u[6:10], u[10], u[11], u[12])
    assert c.get(*CTRL_OUT) == [float(x) for x in [*o.V, *o.tau, o.theta_r_dot, o.s_theta, o.lyapunov]]
    c.close()


@pytest.mark.parametrize("design_model,metric", [(0, 1), (0, 2), (1, 0), (1, 1), (1, 2)])
def test_controller_fmu_design_model_and_metric_match_the_physics_law(fmu_dir, design_model, metric):
    p = table1()
    model = galerkin_model(p, 4) if design_model == 0 else fe_design(p)
    W = ("euclidean", "mass", pullback(model, p))[metric]
    ref = SasaController(model, ControlGains(delta=0.5), [True, False], 200.0, metric=W)
    c = fmu(fmu_dir, "SasaController", f"d{design_model}m{metric}").init(
        design_model=design_model, metric=metric, delta=0.5, sample_period=0.0)   # the law
    rng = np.random.default_rng(7)
    for k in range(3):
        u = _inputs(rng)
        c.set(**dict(zip(IN_NAMES, u)))
        o = ref.compute(u[0], u[1], u[2:6], u[6:10], u[10], u[11], u[12])
        want = np.array([*o.V, *o.tau, o.theta_r_dot, o.s_theta, o.lyapunov])
        got = np.array(c.get(*CTRL_OUT))
        assert np.allclose(got, want, rtol=1e-12, atol=1e-14 * np.abs(want).max()), (got, want)
        c.step(k * 1e-3, 1e-3)
        ref.advance(1e-3)
    c.close()


def test_markers_fmu_fits_onto_the_controllers_fe_modes(fmu_dir):
    p = table1()
    m = fmu(fmu_dir, "SasaMarkers", "fe").init(basis=1, sample_period=1e-3)
    est = MarkerEstimator(POS, 4, p.l, sample_period=1e-3, basis=fe_design(p).deflection_basis)
    xi = np.array([1.0, 3.2, 6.1, 9.4, 13.0, 16.1]) * 1e-5
    m.set(theta_true=1e-4, **{f"marker_deflection[{k + 1}]": x for k, x in enumerate(xi)})
    want = est.sample(1e-4, xi)
    got = np.array(m.get("eta[1]", "eta[2]", "eta[3]", "eta[4]"))
    assert np.allclose(got, want.eta, rtol=1e-12, atol=0.0), (got, want.eta)
    m.close()


# ---------------------------------------------------------------------------------------------
# one closed loop: the FMU path against the physics objects

def _physics_loop(stop: float, h: float, delta: float, N: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Seidel order reference, plant, markers, controller at h [s], with the physics objects:
    the Galerkin-N plant, SasaMarkers' Eq. 71 onto the FE-N modes (sampled every step, difference
    rates), the FE-N controller with the pullback metric. Returns theta and V[1] at every step."""
    from sasa.fmi.interface import default_marker_positions
    p = table1()
    pos = POS if N == 4 else np.array(default_marker_positions(N, p.l))
    design = fe_design(p, N)
    ctl = SasaController(design, ControlGains(delta=delta), [True, False], 200.0,
                         metric=pullback(design, p))
    plant = Plant(p, N, "galerkin", marker_positions=pos)
    plant.reset()
    est = MarkerEstimator(pos, N, p.l, sample_period=h, basis=design.deflection_basis)
    e = est.sample(0.0, plant.outputs()["marker_deflection"])
    V = ctl.compute(e.theta, e.theta_dot, e.eta, e.eta_dot, 1e-3, 0.0, 0.0).V
    theta, V1 = [plant.y[0]], [V[0]]
    for _ in range(int(round(stop / h))):
        plant.do_step(V, h)
        o = plant.outputs()
        e = est.sample(o["theta"], o["marker_deflection"])
        ctl.hold_inputs(e.theta, e.theta_dot, e.eta, e.eta_dot, 1e-3, 0.0, 0.0)
        ctl.advance(h)
        V = ctl.law(ctl.held_inputs, ctl.eta_r_dot).V
        theta.append(o["theta"])
        V1.append(V[0])
    return np.array(theta), np.array(V1)


@pytest.fixture(scope="module")
def fmu_dir_n8(tmp_path_factory) -> Path:
    """The pythonfmu FMUs at N = 8, M = 8 (the FE-8 design model: scenarios/converged, build/n8)."""
    from sasa.fmi.build import build_fmus
    out = tmp_path_factory.mktemp("fmus_n8")
    build_fmus(out, N=8, M=8, quiet=True)
    return out


@pytest.mark.parametrize("N", [4, 8])
def test_fmu_loop_of_the_fe_design_with_the_pullback_metric_matches_the_physics_loop(
        request, tmp_path, N):
    """scenarios/converged/galerkin{N}plant_fem{N}_pullback_delta0.5.toml over its first 0.05 s
    (1000 steps of 5e-5 s) through the master and the FMUs, against the same loop written with
    the physics objects (no FMU parameter reader), to round-off."""
    from sasa.cosim.master import run_scenario
    from sasa.cosim.scenario import load_scenario
    path = ROOT / "scenarios" / "converged" / f"galerkin{N}plant_fem{N}_pullback_delta0.5.toml"
    if N == 4:
        sc = load_scenario(path, build_dir=request.getfixturevalue("fmu_dir"))
    else:       # the file names ../../build/n8/*.fmu: point it at this session's N = 8 build
        d = request.getfixturevalue("fmu_dir_n8")
        copy = tmp_path / path.name
        copy.write_text(path.read_text().replace("../../build/n8/", f"{d}/"))
        sc = load_scenario(copy)
    stop, h = 0.05, 5e-5
    sc = dataclasses.replace(sc, stop=stop, n_steps=1000, record=["plant.theta", "controller.V[1]"],
                             record_every=1)
    res = run_scenario(sc, progress=False)
    assert res.ok, res
    cols = list(res.columns)
    data = np.asarray(res.data)
    theta_fmu, V_fmu = data[:, cols.index("plant.theta")], data[:, cols.index("controller.V[1]")]
    theta, V1 = _physics_loop(stop, h, 0.5, N)
    assert theta_fmu.shape == theta.shape
    assert np.abs(V1).max() > 1.0 and np.abs(theta).max() > 1e-6      # the law acts
    # measured: 7e-13 / 3e-12 relative in theta, 3e-12 / 1.3e-11 in V[1] for N = 4 / 8
    # (round-off, grown over 1000 steps by the loop)
    assert np.max(np.abs(theta_fmu - theta)) <= 1e-10 * np.abs(theta).max()
    assert np.max(np.abs(V_fmu - V1)) <= 1e-8 * np.abs(V1).max()


def test_converged_scenarios_are_generate_pys_output_and_validate(fmu_dir, fmu_dir_n8, tmp_path):
    """scenarios/converged/*.toml are what generate.py writes, and each validates against the FMUs
    of its build (N = 4: the default build; N = 8: an N = 8, M = 8 build like build/n8)."""
    import importlib.util

    from sasa.cosim.scenario import load_scenario
    folder = ROOT / "scenarios" / "converged"
    spec = importlib.util.spec_from_file_location("converged_generate", folder / "generate.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    cases = gen.CASES + gen.CASES_N8
    assert {gen.file_name(*c) for c in cases} == {f.name for f in folder.glob("*.toml")}
    for case in cases:
        path = folder / gen.file_name(*case)
        text = gen.scenario_text(*case)
        assert path.read_text() == text, path.name
        if case in gen.CASES_N8:
            path = tmp_path / path.name
            path.write_text(text.replace("../../build/n8/", f"{fmu_dir_n8}/"))
        sc = load_scenario(path, build_dir=fmu_dir)
        ctrl = sc.instances["controller"].parameters
        assert ctrl["design_model"] == (1 if case[1].startswith("fem") else 0)
        assert ctrl["metric"] == gen.METRIC_CODES[case[2]]


def test_reference_refuses_the_fe_design_and_stability_notes_it(fmu_dir):
    """The monolithic reference feeds the plant's Galerkin state to the controller: a fem design
    model is refused by name; `sasa stability` analyses the paper's law and says so."""
    from sasa.study.reference import monolithic_reference
    from sasa.cosim.scenario import load_scenario
    from sasa.study.stability_cli import setup_from_scenario
    path = ROOT / "scenarios" / "converged" / "galerkin4plant_fem4_pullback_delta0.5.toml"
    with pytest.raises(ValueError, match="design_model 'fem'"):
        monolithic_reference(load_scenario(path, build_dir=fmu_dir), np.array([0.0, 0.01]))
    notes = setup_from_scenario(path, build_dir=fmu_dir)["notes"]
    assert any("design_model = 1, metric = 2 are not modelled" in n for n in notes), notes
    paper = setup_from_scenario(ROOT / "scenarios" / "converged" /
                                "galerkin4plant_galerkin4_euclidean_delta0.5.toml", build_dir=fmu_dir)
    assert not any("design_model" in n for n in paper["notes"]), paper["notes"]
