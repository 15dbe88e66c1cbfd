"""SasaRobustController (sasa.robust, sasa.robust_design): its interface against SasaController's,
the linear-analysis targets over the cells at 100 and 50 Hz, anti-windup, bad parameters, and a
scenario that the paper's law fails and the robust controller passes."""
from __future__ import annotations

import math
import control as ct
import numpy as np
import pytest

from sasa import robust_design as rd
from sasa.fmi.registry import interface
from sasa.params import ParameterError, table1
from sasa.robust import RobustLaw, RobustTuning
from sasa.plant import plant_model

RATES = (100.0, 50.0)


@pytest.fixture(scope="module")
def law() -> RobustLaw:
    """The default tuning on Table 1 (the FMU's defaults)."""
    return rd.make_law(table1(), RobustTuning())


# ---------------------------------------------------------------------------------------------
# interface


def _io(name):
    """Inputs and voltage outputs, but SasaController's optional echo input V_applied (the
    plant's held voltage, sample_delay = 2), which the robust controller does without."""
    return [(v.name, v.unit, v.causality, v.variability, v.type, v.depends_on)
            for v in interface(name) if (v.causality == "input" and v.group != "V_applied")
            or v.group == "V" or v.name == "saturated"]


def test_inputs_and_voltage_outputs_equal_sasacontroller():
    robust, paper = _io("SasaRobustController"), _io("SasaController")
    assert robust == paper
    assert [r[0] for r in robust if r[2] == "input"] == (
        ["theta", "theta_dot"] + [f"eta[{j}]" for j in range(1, 5)]
        + [f"eta_dot[{j}]" for j in range(1, 5)] + ["theta_d", "theta_d_dot", "theta_d_ddot"])


def test_physical_parameters_are_sasacontrollers():
    from sasa.fmi.interface import model_parameters
    names = {v.name for v in interface("SasaRobustController") if v.causality == "parameter"}
    paper = {v.name for v in model_parameters(2, 6)} | {"drive[1]", "drive[2]"}
    assert paper <= names
    assert {v.name for v in interface("SasaController") if v.causality == "parameter"} & names \
        >= paper


def test_built_fmus_have_the_same_inputs_and_outputs(fmu_dir):
    from fmpy import read_model_description
    def io(path):
        md = read_model_description(str(path))
        return [(v.name, v.unit, v.causality, v.type) for v in md.modelVariables
                if (v.causality == "input" and not v.name.startswith("V_applied["))
                or v.name.startswith("V[") or v.name == "saturated"]
    assert io(fmu_dir / "SasaRobustController.fmu") == io(fmu_dir / "SasaController.fmu")


# ---------------------------------------------------------------------------------------------
# the law and its linear form


def test_static_gain_against_the_plant_step(law):
    """theta per volt of the design model against the linear plant's own static response
    (python-control dcgain of the rigid-body-free FE-8 plant)."""
    P = rd.plant_ss(table1(), "fem", fem_modes=8)
    dc = np.asarray(ct.dcgain(P[["theta"], ["V1", "V2"]])).ravel()
    assert np.allclose(law.gains, dc, rtol=1e-9)
    # the FE holding voltage of 1 mrad on patch 1 alone (docs/model.md section 11): 32.6 V
    assert abs(1e-3 / dc[0]) == pytest.approx(32.608, abs=5e-3)


def test_linear_form_equals_the_law(law):
    """law_ss (the matrices) against the law's own output/advance on a random input sequence."""
    T = 0.01
    K = rd.law_ss(law, T)
    rng = np.random.default_rng(3)
    n = 200
    theta = 1e-4 * rng.standard_normal(n)
    ed = 1e-3 * rng.standard_normal((n, 4))
    ref = 1e-4 * rng.standard_normal((n, 3))
    y = ed @ law.slope_row
    law.reset()
    law.at_period(T)
    u_law = []
    for k in range(n):
        u_law.append(law.output(theta[k], ed[k]).u)
        law.advance(theta[k], ed[k], *ref[k])
    U = np.column_stack([theta, y, ref])
    resp = ct.forced_response(K, T=np.arange(n) * T, U=U.T)
    assert np.allclose(resp.outputs, u_law, rtol=1e-9, atol=1e-12 * np.max(np.abs(u_law)))


def _static_tracking_error(delay: float, stale: int, T: float = 0.02) -> float:
    """Max |theta - theta_d| over the last half of 100 s of 1e-3 sin(2 pi 0.02 t) on the design
    model's static gain (theta_{k+1} = g_u u_k), the law reading a measurement ``stale``
    samples old beside a fresh command."""
    law = rd.make_law(table1(), RobustTuning(feedback_delay=delay))
    law.reset()
    law.at_period(T)
    w, A = 2 * math.pi * 0.02, 1e-3
    n = int(round(100.0 / T))
    theta = np.zeros(n + 1)
    eta = np.zeros(4)
    err = []
    for k in range(n):
        t = k * T
        ref = (A * math.sin(w * t), A * w * math.cos(w * t), -A * w * w * math.sin(w * t))
        meas = theta[max(k - stale, 0)]
        u = law.output(meas, eta).u
        law.advance(meas, eta, *ref)
        theta[k + 1] = law.g_u * u
        if t >= 50.0:
            err.append(abs(theta[k] - ref[0]))
    return max(err)


def test_feedback_delay_centres_the_tracking_error_over_the_latencies():
    """With the command fresh and the measurement 0 or 1 sample old, the integrator holds the
    measured theta on r - D r': the error is -D theta' or (T - D) theta' (to the loop's finite
    gain at 0.02 Hz, about 1/48). D = T/2 halves the worst one of D = 0 (theta' T, 2.5e-6 rad
    at 50 Hz)."""
    T, rate = 0.02, 1e-3 * 2 * math.pi * 0.02       # theta' amplitude [rad/s]
    for delay, stale, expect in ((0.0, 0, 0.0), (0.0, 1, T), (0.5, 0, T / 2), (0.5, 1, T / 2)):
        got = _static_tracking_error(delay, stale, T)
        assert got == pytest.approx(expect * rate, abs=0.05 * T * rate), (delay, stale)


def test_controller_ss_has_sasacontrollers_inputs_and_closes_the_same_loop(law):
    """controller_ss (SasaController's inputs, V1..V2) closed around the plant by name gives the
    closed-loop poles of loop_transfer."""
    T = 0.01
    K = rd.controller_ss(law, T)
    assert list(K.input_labels)[:2] == ["theta", "theta_dot"] and K.noutputs == 2
    P = rd.cell_plant("FE-8", "corner")
    Pd = ct.c2d(P, T, method="zoh")
    Pd = ct.ss(Pd.A, Pd.B, Pd.C, Pd.D, T, inputs=list(P.input_labels),
               outputs=list(P.output_labels))
    Kfb = K[["V1", "V2"], ["theta"] + [f"eta{j}" for j in range(1, 5)]]
    cl = ct.feedback(Pd[["theta"] + [f"eta{j}" for j in range(1, 5)], ["V1", "V2"]], -Kfb)
    p1 = np.sort_complex(ct.poles(cl))
    p2 = np.sort_complex(ct.poles(ct.feedback(rd.loop_transfer(law, P, T, 0), 1)))
    big = lambda p: np.sort_complex(p[np.abs(p) > 1e-6])  # noqa: E731
    assert np.allclose(np.abs(big(p1)), np.abs(big(p2)), atol=1e-7)


@pytest.mark.parametrize("rate", RATES)
def test_disk_margin_in_every_cell(law, rate):
    res = rd.evaluate_grid(law, rate, runs=False)
    assert len(res) == 48
    dm = [r.disk_margin for r in res]
    print(f"{rate} Hz: disk margin {min(dm):.3f} .. {max(dm):.3f}")
    assert min(dm) >= 0.8


def test_disk_margin_against_the_sensitivity_peak(law):
    """python-control's disk margin against 1 / max |S - 1/2| from the loop's own frequency
    response on a dense grid (Seiler, Packard and Gahinet 2020, balanced disk)."""
    T = 0.01
    L = rd.loop_transfer(law, rd.cell_plant("G4", "d31 x1.2"), T, 1)
    w = np.linspace(1e-3, math.pi / T * 0.999999, 200001)
    H = L(np.exp(1j * w * T))
    alpha = 1.0 / np.max(np.abs(1.0 / (1.0 + H) - 0.5))
    assert rd.disk_margin(L, T) == pytest.approx(alpha, rel=2e-3)


# the cells where each figure is worst (every cell: `python -m sasa.robust_design --rate R`)
WORST = [("FE-16", "d31 x0.8", 0), ("FE-16", "d31 x0.8", 1), ("FE-8", "corner", 0),
         ("G4", "d31 x1.2", 0), ("G4", "d31 x1.2", 1)]


@pytest.mark.parametrize("rate", RATES)
def test_slew_tracking_and_voltage_in_the_worst_cells(law, rate):
    for plant, case, lat in WORST:
        r = rd.evaluate_cell(law, plant, case, lat, rate)
        print(f"{rate} Hz {plant} {case} latency {lat}: settling {r.settling:.2f} s, tracking "
              f"{r.tracking:.2e} rad, peak {r.peak_V:.1f} V, disk margin {r.disk_margin:.3f}")
        assert r.settling <= 0.8
        assert r.tracking <= 1e-5
        assert r.peak_V <= 30.0


def test_anti_windup(law):
    """10 mrad (about 224 V on both patches, beyond V_max) for 5 s, then 1 mrad: the voltage
    holds at V_max, the integrator does not wind up, and the loop settles within 2 s."""
    T = 0.01
    P = rd.cell_plant("FE-8", "nominal")
    n_hold = int(round(5.0 / T))
    cmd = np.r_[np.full(n_hold, 1e-2), np.full(int(round(5.0 / T)) + 1, 1e-3)]
    sc = {"kind": "slew", "amplitude": 1e-3, "duration": (len(cmd) - 1) * T}
    assert 1e-2 / law.g_u > law.V_max
    tr = rd.simulate(law, P, T, sc, latency=1, theta_d=cmd)
    hold = (tr.t >= 1.0) & (tr.t < 5.0)
    assert np.all(np.abs(tr.V[hold]) == law.V_max)
    after = tr.t >= 5.0
    out = np.abs(tr.theta - 1e-3) > 2e-5
    last_out = tr.t[np.nonzero(out & after)[0][-1]]
    print(f"settles {last_out - 5.0 + T:.2f} s after the return to 1 mrad")
    assert last_out - 5.0 + T <= 2.0
    # without the conditional integration the same loop winds up and takes far longer
    class Windup(RobustLaw):
        def advance(self, theta, eta, *ref):
            _, e_f, _, _ = self._terms(theta, eta)
            x = self.x + self.ki * self.period * e_f
            super().advance(theta, eta, *ref)
            self.x = x
    wl = Windup(law.model, plant_model(table1(), 4).Phi, law.tuning, law.drive, law.V_max)
    tr2 = rd.simulate(wl, P, T, sc, latency=1, theta_d=cmd)
    out2 = np.abs(tr2.theta - 1e-3) > 2e-5
    assert tr2.t[np.nonzero(out2)[0][-1]] - 5.0 > 2.0


# ---------------------------------------------------------------------------------------------
# bad parameters


def test_zero_actuator_constant_is_refused():
    with pytest.raises(ParameterError, match="d31"):
        rd.make_law(table1(d31=0.0), RobustTuning())


def test_bad_tuning_names_the_field():
    with pytest.raises(ParameterError, match="bandwidth"):
        RobustTuning(bandwidth=0.0)
    with pytest.raises(ParameterError, match="damping_phase"):
        RobustTuning(damping_phase=2.0)


# ---------------------------------------------------------------------------------------------
# through the FMUs


def _slew_doc(controller: dict, stop: float = 4.0, step: float = 0.01) -> dict:
    """Slew 0 -> 1 mrad on the finite-element (8 modes) plant, Gauss-Seidel at ``step``, the
    plant state fed to the controller (a cell of the robustness matrix)."""
    return {
        "description": "slew 0 -> 1 mrad, FE-8 plant, plant state, Gauss-Seidel",
        "connections": [
            "reference.theta_d -> controller.theta_d",
            "reference.theta_d_dot -> controller.theta_d_dot",
            "reference.theta_d_ddot -> controller.theta_d_ddot",
            "plant.theta -> controller.theta", "plant.theta_dot -> controller.theta_dot",
            "plant.eta -> controller.eta", "plant.eta_dot -> controller.eta_dot",
            "controller.V -> plant.V"],
        "simulation": {"start": 0.0, "stop": stop, "step": step, "algorithm": "gauss-seidel",
                       "order": ["reference", "plant", "controller"]},
        "instances": {
            "reference": {"fmu": "SasaReference", "parameters": {"profile": 1, "amplitude": 1e-3}},
            "plant": {"fmu": "SasaPlant", "parameters": {"discretisation": 1, "fem_modes": 8,
                                                         "fem_elements": 60}},
            "controller": controller},
    }


def _run(doc, build_dir):
    from sasa.cosim.master import run_scenario
    from sasa.cosim.scenario import load_scenario_doc
    r = run_scenario(load_scenario_doc(doc, build_dir / "robust.toml", build_dir=build_dir),
                     progress=False)
    assert r.ok, r.error
    t, theta = r.column("time"), r.column("plant.theta")
    V = np.abs(np.column_stack([r.column("controller.V[1]"), r.column("controller.V[2]")]))
    out = np.nonzero(np.abs(theta - 1e-3) > 2e-5)[0]
    settle = math.inf if out.size and out[-1] == len(t) - 1 else (
        0.0 if not out.size else float(t[out[-1] + 1]))
    return settle, float(theta[-1]), float(V.max())


def test_a_matrix_cell_the_paper_law_fails_and_the_robust_controller_passes(fmu_dir):
    """FE-8 plant at 100 Hz: the paper's law in its sampled-data realisation with the
    experiment's slew gains stays near 4 % of the slew; the robust controller settles within
    2 s (the matrix's pass) at under 30 V."""
    paper = {"fmu": "SasaController", "parameters": {
        "lambda_theta": 1.0, "K_theta": 0.25, "K_xi": 0.5, "delta": 1.0, "drive[1]": True,
        "drive[2]": False, "sample_period": 0.01}}
    s_p, th_p, V_p = _run(_slew_doc(paper), fmu_dir)
    s_r, th_r, V_r = _run(_slew_doc({"fmu": "SasaRobustController"}), fmu_dir)
    print(f"paper law: settling {s_p} s, theta(4 s) {th_p:.3e} rad, peak {V_p:.1f} V; robust: "
          f"settling {s_r} s, theta(4 s) {th_r:.3e} rad, peak {V_r:.1f} V")
    assert not s_p <= 2.0
    assert abs(th_p - 1e-3) > 0.5e-3
    assert s_r <= 2.0 and V_r <= 30.0
    # the same parameters under Jacobi (one more sample of latency, not told)
    doc = _slew_doc({"fmu": "SasaRobustController"})
    doc["simulation"]["algorithm"] = "jacobi"
    del doc["simulation"]["order"]
    s_j, _, V_j = _run(doc, fmu_dir)
    print(f"robust, Jacobi: settling {s_j} s, peak {V_j:.1f} V")
    assert s_j <= 2.0 and V_j <= 30.0


def test_fmu_follows_the_host_step_and_matches_the_law(fmu_dir):
    """The FMU at 50 Hz (its first_period left at 0.01 s) against the law run in numpy on the
    FMU's recorded inputs: the same voltages to round-off. Gauss-Seidel with the plant first sets
    the controller's inputs at t_k+1 before its doStep(t_k, h): the step advances the law with
    the sample of t_k it held, and the output at t_k+1 is the law at the inputs of t_k+1, as
    sasa.robust_design models the loop (no latency)."""
    from sasa.cosim.master import run_scenario
    from sasa.cosim.scenario import load_scenario_doc
    doc = _slew_doc({"fmu": "SasaRobustController"}, stop=1.0, step=0.02)
    r = run_scenario(load_scenario_doc(doc, fmu_dir / "robust.toml", build_dir=fmu_dir),
                     progress=False)
    assert r.ok, r.error
    law = rd.make_law(table1(), RobustTuning())
    law.at_period(0.02)
    col = r.column
    theta, ed = col("plant.theta"), np.column_stack([col(f"plant.eta[{j}]")
                                                     for j in range(1, 5)])
    ref = [col(f"reference.{n}") for n in ("theta_d", "theta_d_dot", "theta_d_ddot")]
    V = [law.output(theta[0], ed[0]).V[0]]
    held = None                 # the first step, with nothing held, takes the inputs then
    for k in range(1, len(theta)):
        now = (theta[k], ed[k], ref[0][k], ref[1][k], ref[2][k])
        law.advance(*(now if held is None else held))
        held = now
        V.append(law.output(theta[k], ed[k]).V[0])
    got = col("controller.V[1]")
    assert np.max(np.abs(got)) > 20.0
    assert np.allclose(got, V, rtol=0, atol=1e-9)


def test_fmi3_fmu_runs_the_slew(tmp_path_factory):
    from sasa.fmi.build import build_fmus
    out = tmp_path_factory.mktemp("fmi3")
    build_fmus(out, fmi_version=3, quiet=True)
    s, th, V = _run(_slew_doc({"fmu": "SasaRobustController"}, stop=2.0), out)
    assert s <= 1.0 and V <= 30.0


# ---------------------------------------------------------------------------------------------
# the design and the beam damping at high rates


@pytest.mark.parametrize("rate", [200.0, pytest.param(1000.0, marks=pytest.mark.slow)])
def test_designed_damping_in_every_cell(rate):
    """``design`` at 200 and 1000 Hz: the first beam mode's closed-loop damping ratio is at
    least 3 times the passive one in each of the 48 cells, with disk margin >= 0.5, latency
    untold (the cells are not the design's set: G4 and FE-16 plants, the corner)."""
    d = rd.design(table1(), rate)
    assert d.tuning.damping_gain > 0
    law = rd.make_law(table1(), d.tuning)
    res = rd.evaluate_grid(law, rate, runs=False)
    w = rd.worst(res)
    print(f"{rate} Hz: {d.tuning}; worst disk margin {w['disk_margin']}, worst damping ratio "
          f"{w['damping_ratio']}")
    assert w["all_stable"]
    assert w["disk_margin"]["value"] >= 0.5
    assert w["damping_ratio"]["value"] >= 3.0
    # the robustness matrix's searched corner (soft, heavy beam, strong actuator) as well
    from sasa.study.matrix_axes import SEARCHED_CORNER
    for plant in ("G4", "FE-8", "FE-16"):
        P = rd.plant_ss(rd.perturbed_params(SEARCHED_CORNER, table1()), **rd.PLANTS[plant])
        for lat in rd.LATENCIES:
            L = rd.loop_transfer(law, P, 1.0 / rate, lat)
            zp, zc = rd.first_mode_damping(P[["theta"], list(P.input_labels)], L, 1.0 / rate)
            dm = rd.disk_margin(L, 1.0 / rate)
            print(f"  searched corner, {plant}, latency {lat}: disk margin {dm:.3f}, "
                  f"damping {zc / zp:.2f} x passive")
            assert dm >= 0.5 and zc / zp >= 3.0, (plant, lat)


def test_design_at_100_hz_is_the_default_tuning_and_leaves_the_beam_alone():
    d = rd.design(table1(), 100.0)
    t = RobustTuning()
    assert d.tuning.damping_gain == 0.0
    assert d.tuning.feedback_delay == t.feedback_delay == 0.0
    assert rd.design(table1(), 50.0).tuning.feedback_delay == 0.5
    assert d.tuning.bandwidth == pytest.approx(t.bandwidth)
    assert d.tuning.reference_bandwidth == pytest.approx(t.reference_bandwidth)
    assert d.tuning.rolloff == pytest.approx(0.3 * d.first_mode)
    assert abs(d.tuning.rolloff - t.rolloff) < 1.0
    assert d.disk_margin >= 0.9
    assert d.holding_voltage == pytest.approx(1e-3 / np.sum(np.abs(d.gains)))


def test_sasa_design_command(tmp_path, capsys):
    import tomllib
    from sasa.cli import main
    out = tmp_path / "ctl.toml"
    assert main(["design", "--rate", "50", "--set", "E_b=7.2e10", "--out", str(out)]) == 0
    doc = tomllib.loads(out.read_text())
    p = doc["instances"]["controller"]["parameters"]
    assert doc["instances"]["controller"]["fmu"] == "SasaRobustController"
    assert p["E_b"] == 7.2e10 and p["first_period"] == 0.02 and p["bandwidth"] > 0
    assert set(RobustTuning().as_dict()) <= set(p)
    # the written parameters are SasaRobustController's
    from sasa.fmi.registry import component_values
    component_values("SasaRobustController", p)


@pytest.mark.parametrize("sets,words", [
    (["d31=0"], ["d31", "non-zero"]),
    (["drive[1]=false", "drive[2]=false"], ["drive", "no driven patch"]),
    (["E_b=-1"], ["E_b", "> 0"]),
    (["nonsense=1"], ["nonsense", "not a parameter"]),
])
def test_sasa_design_refuses_parameters_it_cannot_design_for(sets, words, capsys):
    from sasa.cli import main
    argv = ["design", "--rate", "100"]
    for s in sets:
        argv += ["--set", s]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert all(w in err for w in words), err
