"""Sampled-data stability analysis (sasa.stability): a hand-computable loop, the structural
invariants, the one-step matrix against the physics objects the FMUs wrap, and the predicted
bound against co-simulation through the built FMUs and the master (V_max lifted to 1e6 V: a clip
turns an unstable loop into a bounded chatter between the limits)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sasa.study.loops import closed_loop, toml_array
from sasa.params import ControlGains
from sasa.stability import (SasaStability, closed_loop_matrix, first_order_loop, reduced_spectrum,
                            stable_intervals, zoh)


# -- a first-order loop -----------------------------------------------------------------------

@pytest.mark.parametrize("T", [0.01, 0.1, 0.3, 0.6])
def test_first_order_loop_spectral_radius_matches_hand_formula(T):
    """x' = -a x + b u, u = -k x sampled with ZOH: x_{k+1} = (e^{-aT} - (1 - e^{-aT}) b k / a) x_k;
    with Jacobi's extra step of delay z^2 - e^{-aT} z + (1 - e^{-aT}) b k / a = 0."""
    a, b, k = 2.0, 3.0, 5.0
    lp = first_order_loop(a, b, k)
    e = math.exp(-a * T)
    gs = abs(e - (1 - e) * b * k / a)
    jac = max(abs(np.roots([1.0, -e, (1 - e) * b * k / a])))
    print(f"T = {T}: GS {lp.spectral_radius(T, 'gauss-seidel'):.15f} vs {gs:.15f}; "
          f"Jacobi {lp.spectral_radius(T, 'jacobi'):.15f} vs {jac:.15f}")
    assert lp.spectral_radius(T, "gauss-seidel") == pytest.approx(gs, rel=1e-12)
    assert lp.spectral_radius(T, "sampled") == pytest.approx(gs, rel=1e-12)
    assert lp.spectral_radius(T, "jacobi") == pytest.approx(jac, rel=1e-12)


def test_first_order_loop_largest_stable_period_is_the_hand_bound():
    """|e^{-aT} - (1 - e^{-aT}) b k / a| = 1 at e^{-aT} = (bk - a) / (bk + a)."""
    a, b, k = 2.0, 3.0, 5.0
    lp = first_order_loop(a, b, k)
    T_hand = -math.log((b * k - a) / (b * k + a)) / a
    iv = stable_intervals(lambda T: lp.spectral_radius(T, "gauss-seidel"), 1e-4, 10.0, rtol=1e-9)
    print(f"T_max: analysis {iv[0][1]:.9f} s, hand {T_hand:.9f} s")
    assert iv[0][0] == 1e-4 and iv[0][1] == pytest.approx(T_hand, rel=1e-8)


# -- invariants ---------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def paper():
    return SasaStability()   # Table 1, lambda 3, K_theta = K_xi = 0.5, delta 1, patch 1


def test_structural_invariants_are_momentum_its_integral_and_fixed_reference_directions(paper):
    lp = paper.loop()
    m = paper.model
    n = m.n
    z1 = np.concatenate([np.zeros(n + 1), [m.J0], 2 * m.C])        # Eq. 30 at rest
    z1_int = np.concatenate([[m.J0], 2 * m.C, np.zeros(n + 1)])     # J0 theta + 2 C eta
    W = lp.W
    assert W.shape[0] == 2
    for w in (z1, z1_int):   # each analytic functional lies in the span of the rows found
        c = np.linalg.lstsq(W.T, w, rcond=None)[0]
        assert np.linalg.norm(W.T @ c - w) < 1e-9 * np.linalg.norm(w)
    T = 1e-4
    sp = lp.spectrum(T, "gauss-seidel")
    Winv = lp.invariants(T, "gauss-seidel")
    P = Winv[2:, 2 * n + 2:]                     # controller invariants: N - 1 directions _|_ C
    print(f"invariant eigenvalues {sp.invariant}, residual {sp.residual:.2e}")
    assert P.shape[0] == n - 1
    assert np.abs(P @ m.C).max() < 1e-9 * np.abs(P).max() * np.abs(m.C).max()
    assert np.allclose(sp.invariant, 1.0, atol=1e-6)
    assert sp.residual < 1e-10
    assert sp.eigenvalues.size == 3 * n + 2 - (2 + n - 1)


# -- the analysis mirrors the FMUs' physics --------------------------------------------------

def test_one_step_matrix_matches_the_plant_stepper_and_controller_gauss_seidel_map():
    """Phi(T) of the analysis against central differences of the actual Gauss-Seidel exchange
    (plant first) built from the objects the FMUs wrap: sasa.plant.Plant's ETDRK4 stepper and
    SasaController.compute/advance, about rest."""
    from sasa.control import SasaController
    from sasa.plant import Plant

    g = ControlGains(1.5, 0.017, 0.017, 1.0)
    st = SasaStability(gains=g)
    T = 1e-3
    plant = Plant(st.params, N=4)
    ctl = SasaController(st.model, g, (True, False), 1e6)
    n = 4
    ny = 2 * n + 2

    def gs_map(x):
        y, e = x[:ny], x[ny:]
        ctl.reset()
        ctl.eta_r_dot = e.copy()
        V = ctl.law(_inputs(y, n), e).V_ls
        y1 = plant.stepper.step(y, V, T)
        ctl.compute(*_args(y1, n))         # the controller's inputs are the plant outputs at t_k+1
        ctl.advance(T)
        return np.concatenate([y1, ctl.eta_r_dot])

    x0 = np.zeros(ny + n)
    scale = np.concatenate([[1e-3], np.full(n, 1e-5), [1e-1], np.full(n, 1e-3), np.full(n, 1e-3)])
    J = np.array([(gs_map(x0 + h * e) - gs_map(x0 - h * e)) / (2 * h)
                  for h, e in zip(1e-6 * scale, np.eye(ny + n))]).T
    Phi = st.loop().phi(T, "gauss-seidel")
    err = np.abs(J - Phi).max(axis=0) / np.maximum(np.abs(Phi).max(axis=0), 1e-300)
    rho_fd = reduced_spectrum(J, st.loop().invariants(T, "gauss-seidel")).rho
    print(f"max column-relative difference {err.max():.2e}; rho analysis {st.spectral_radius(T):.12f}, "
          f"rho of the physics map {rho_fd:.12f}")
    assert err.max() < 1e-6
    assert rho_fd == pytest.approx(st.spectral_radius(T), abs=1e-7)


def _inputs(y, n):
    from sasa.control import ControlInputs
    return ControlInputs(float(y[0]), float(y[n + 1]), y[1:n + 1], y[n + 2:], 0.0, 0.0, 0.0)


def _args(y, n):
    return float(y[0]), float(y[n + 1]), y[1:n + 1], y[n + 2:], 0.0, 0.0, 0.0


def test_paper_gains_bound_matches_the_measured_gauss_seidel_limit(paper):
    """docs/sampling.md: Gauss-Seidel (plant first) with the paper gains is stable at 7.5e-5 s and unstable
    from 8e-5 s; Jacobi's extra delay halves the bound; 100 Hz is far outside."""
    gs = paper.largest_stable_period("gauss-seidel")
    jac = paper.largest_stable_period("jacobi")
    print(f"T_max: Gauss-Seidel {gs:.4e} s, Jacobi {jac:.4e} s, rho(0.01 s) = {paper.spectral_radius(0.01):.3f}")
    assert 7.5e-5 < gs < 8e-5
    assert 0.4 * gs < jac < 0.6 * gs
    assert paper.spectral_radius(0.01) > 2


# -- the bound against co-simulation through the FMUs ------------------------------------------

SCENARIO = """\
{connections}
[simulation]
stop = 10.0
step = {step!r}
algorithm = "{algorithm}"
order = ["reference", "plant", "controller"]
[output]
every = 10
record = ["plant.theta", "reference.theta_d", "controller.V"]
[instances.reference]
fmu = "{fmus}/SasaReference.fmu"
[instances.reference.parameters]
profile = 0
amplitude = 1e-3
frequency = 0.02
[instances.plant]
fmu = "{fmus}/SasaPlant.fmu"
[instances.plant.parameters]
V_max = 1e6
[instances.controller]
fmu = "{fmus}/SasaController.fmu"
[instances.controller.parameters]
lambda_theta = {g.lambda_theta!r}
K_theta = {g.K_theta!r}
K_xi = {g.K_xi!r}
delta = {g.delta!r}
V_max = 1e6
sample_period = 0.0   # the continuous law, held over each step (the zero-order hold analysed)
[bounds]
"plant.theta" = [-0.05, 0.05]
"""

# gains whose first stability bound is a few milliseconds, so that 10 s are a few thousand steps
CASES = {"gauss-seidel": ControlGains(1.5, 0.017, 0.017, 1.0),
         "jacobi": ControlGains(1.5, 0.003, 0.003, 1.0)}


@pytest.fixture(scope="module")
def bounds():
    return {alg: SasaStability(gains=g).largest_stable_period(alg) for alg, g in CASES.items()}


@pytest.mark.parametrize("algorithm", list(CASES))
@pytest.mark.parametrize("factor", [0.9, 1.1])
def test_cosimulation_is_bounded_inside_and_diverges_outside_the_predicted_bound(
        fmu_dir, tmp_path, bounds, algorithm, factor):
    from sasa.cosim.master import run_scenario
    from sasa.cosim.scenario import load_scenario

    T_max = bounds[algorithm]
    n = math.ceil(10.0 / (factor * T_max)) if factor < 1 else math.floor(10.0 / (factor * T_max))
    step = 10.0 / n
    rho = SasaStability(gains=CASES[algorithm]).spectral_radius(step, algorithm)
    p = tmp_path / "loop.toml"
    p.write_text(SCENARIO.format(step=step, algorithm=algorithm, fmus=fmu_dir, g=CASES[algorithm],
                                 connections=toml_array(closed_loop())))
    r = run_scenario(load_scenario(p), progress=False)
    th = r.column("plant.theta")
    err = np.abs(th - r.column("reference.theta_d"))
    print(f"{algorithm}: T_max {T_max:.5e} s, step {step:.5e} s ({factor} T_max, rho {rho:.6f}): "
          f"{r.status} after {r.steps} steps (t = {r.steps * step:.3f} s), max |theta - theta_d| = "
          f"{err.max():.3e} rad, peak |V| = {np.abs(r.column('controller.V[1]')).max():.3e} V")
    if factor < 1:
        assert rho < 1
        assert r.ok, r.error
        assert err.max() < 2e-3                     # bounded: within 2 mrad of the 1 mrad sine
        assert err[-100:].max() <= 2 * err[: len(err) // 2].max() + 1e-9   # not growing
    else:
        assert rho > 1
        assert (not r.ok and "bound exceeded" in r.error) or err.max() > 1e-2


# -- the experiment-rate scenarios ---------------------------------------------------------------

EXPERIMENT = sorted((Path(__file__).resolve().parents[1] / "scenarios" / "experiment").glob("*.toml"))


def test_experiment_scenarios_are_stable_at_100_hz_and_the_paper_experiment_gains_are_not(fmu_dir):
    """scenarios/experiment: the paper's experiment gains with the sampled-data controller at
    0.01 s, analysed as such by the CLI setup; the same gains under the continuous law's
    zero-order hold are unstable."""
    from sasa.study.stability_cli import setup_from_scenario

    assert len(EXPERIMENT) == 20
    for p in EXPERIMENT:
        s = setup_from_scenario(p, build_dir=fmu_dir)
        assert s["hold"] == "theta"        # behind the marker chain too: the measured-state hold
        st = SasaStability(params=s["params"], gains=s["gains"], drive=s["drive"],
                           sample_hold=s["hold"])
        rho = st.spectral_radius(s["period"], s["scheme"])
        rho_zoh = st.spectral_radius(s["period"], "gauss-seidel")
        print(f"{p.stem}: period {s['period']} s, {s['gains']}: rho {rho:.6f}; zero-order hold {rho_zoh:.3f}")
        assert s["period"] == 0.01 and s["scheme"] == "sampled-data"
        assert rho < 1 < rho_zoh


def test_cli_setup_picks_the_sampled_data_scheme_by_algorithm_and_delay(tmp_path, fmu_dir):
    from sasa.study.stability_cli import setup_from_scenario

    base = (Path(__file__).resolve().parents[1] / "scenarios" / "sampled" / "slewing_cfg1_delta1.toml").read_text()
    jac = base.replace('algorithm = "gauss-seidel"', 'algorithm = "jacobi"')
    assert "\nsample_delay = 2 " in jac      # read from the plant's echo, which is connected
    (tmp_path / "j0.toml").write_text(jac.replace("\nsample_delay = 2 ", "\nsample_delay = 0 "))
    (tmp_path / "j1.toml").write_text(jac.replace("\nsample_delay = 2 ", "\nsample_delay = 1 "))
    (tmp_path / "j2.toml").write_text(jac)
    assert setup_from_scenario(tmp_path / "j0.toml", build_dir=fmu_dir)["scheme"] == "sampled-data-jacobi"
    assert (setup_from_scenario(tmp_path / "j2.toml", build_dir=fmu_dir)["scheme"]
            == "sampled-data-jacobi-compensated")
    assert (setup_from_scenario(tmp_path / "j1.toml", build_dir=fmu_dir)["scheme"]
            == "sampled-data-jacobi-compensated")
    # scenarios/sampled select the internal model's hold, which the analysis then carries
    assert setup_from_scenario(tmp_path / "j1.toml", build_dir=fmu_dir)["hold"] == "model"


def test_experiment_slew_runs_bounded_through_the_fmus(fmu_dir):
    import dataclasses

    from sasa.cosim.master import run_scenario
    from sasa.cosim.scenario import load_scenario

    sc = load_scenario(EXPERIMENT[[p.stem for p in EXPERIMENT].index("slewing_cfg1_delta1")], build_dir=fmu_dir)
    r = run_scenario(sc, progress=False)
    assert r.ok, r.error
    e = r.column("plant.theta") - r.column("reference.theta_d")
    print(f"slewing_cfg1_delta1 at 100 Hz: {r.status}, |e| {abs(e[0]):.3e} -> {abs(e[-1]):.3e} rad, "
          f"peak V {r.peaks}")
    assert abs(e[-1]) < abs(e[0])              # the bus moves toward the command
    assert max(v for k, v in r.peaks.items() if k.startswith("controller.V")) < 200.0


def test_report_stability_table_agrees_with_its_curve():
    """The main job's stability table (T_max) and its plotted curve (rho at each period) tell the
    same story for every coupling of the chart, the sampled-data realisation included: rho < 1 at
    every plotted period up to T_max, and rho >= 1 just beyond a finite T_max."""
    from sasa.study.mainjob import stability_curves

    periods = np.geomspace(1e-5, 5e-2, 41)
    schemes = {"gauss-seidel": "GS", "jacobi": "Jacobi", "sampled-data": "sampled-data"}
    curves = stability_curves(periods, schemes)
    assert set(curves) == set(schemes)
    from sasa.params import ControlGains
    from sasa.stability import SasaStability
    st = SasaStability(gains=ControlGains(lambda_theta=3.0, K_theta=0.5, K_xi=0.5, delta=0.5))
    for scheme, c in curves.items():
        rho = np.array(c["rho"])
        T_max = c["T_max"]
        print(f"{scheme}: T_max {T_max:.4g} s, rho(1e-5) {rho[0]:.9f}, max rho <= T_max "
              f"{rho[periods <= T_max].max() if (periods <= T_max).any() else float('nan'):.6f}")
        assert (rho[0] < 1) == (T_max > 0), (scheme, rho[0], T_max)
        assert np.all(rho[periods <= T_max] < 1), scheme
        if 0 < T_max < periods[-1]:
            assert st.spectral_radius(T_max * 1.001, scheme) >= 1 - 1e-9, scheme
    # the sampled-data loop is stable over the whole chart (its curve is below 1 everywhere)
    assert np.all(np.array(curves["sampled-data"]["rho"]) < 1)
    assert curves["sampled-data"]["T_max"] >= periods[-1]
