"""The native (C) SasaIntegralController and SasaRobustController: against their numpy laws
(sasa.baseline, sasa.robust), the pythonfmu FMUs in a closed-loop slew, FMI 3.0 against FMI 2.0,
their error cases and FMU-state rollback."""
from __future__ import annotations

import copy
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("fmpy")
from fmpy.fmi1 import FMICallException  # noqa: E402

from test_native_fmus import Fmu  # noqa: E402

pytestmark = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                                reason="no C compiler")

ROOT = Path(__file__).resolve().parents[1]
CTRL_INPUTS = (["theta", "theta_dot"] + [f"eta[{j}]" for j in range(1, 5)]
               + [f"eta_dot[{j}]" for j in range(1, 5)] + ["theta_d", "theta_d_dot", "theta_d_ddot"])


def _fmu(native_dir: Path, component: str, tmp_path: Path, name: str = "inst", **kw) -> Fmu:
    return Fmu(native_dir / f"{component}.fmu", tmp_path, name=name, **kw)


def _errors(f: Fmu) -> list[str]:
    return [m for st, m in f.messages if st == 3]


# ---------------------------------------------------------------------------------------------
# closed loop: the robustness matrix's cell (FE-8 plant, state feedback, 100 Hz) through the
# master, pythonfmu against native, and the native controller against the pythonfmu one on the
# same native plant
def _cell_doc(row: str, task: str = "slew", latency: int = 0, controller: dict | None = None):
    from sasa.study import matrix as mx
    cell = mx.Cell(row, "FE-8", "nominal", "state", latency, 100.0, task)
    return cell, mx.cell_doc(cell, controller if controller is not None else mx.ROWS[row])


def _run(cell, doc, build_dir: Path):
    from sasa.cosim.master import run_scenario
    from sasa.cosim.scenario import load_scenario_doc
    from sasa.study import matrix as mx
    sc = load_scenario_doc(doc, mx.SCENARIO_DIR / f"{cell.name}.toml", build_dir=build_dir)
    r = run_scenario(sc, progress=False)
    assert r.ok, r.error
    return r


def _closed_loop(native_dir, fmu_dir, cell, doc, component):
    """(pythonfmu, native, native plant with the pythonfmu controller, native FMI 3.0) runs."""
    py = _run(cell, doc, fmu_dir)
    nat = _run(cell, doc, native_dir)
    mixed_doc = copy.deepcopy(doc)
    mixed_doc["instances"]["controller"]["fmu"] = str(fmu_dir / f"{component}.fmu")
    mixed = _run(cell, mixed_doc, native_dir)
    nat3 = _run(cell, doc, native_dir / "fmi3")
    return py, nat, mixed, nat3


def _check_closed_loop(py, nat, mixed, nat3, bound: float, moved: float):
    assert np.array_equal(py.column("time"), nat.column("time"))
    dev = np.max(np.abs(py.column("plant.theta") - nat.column("plant.theta")))
    print(f"max |theta_native - theta_pythonfmu| = {dev:.3e} rad")
    assert dev <= bound
    assert np.max(np.abs(nat.column("plant.theta"))) > moved
    # the same native plant: the native controller is the pythonfmu one, bit for bit
    assert mixed.columns == nat.columns
    for c in nat.columns:
        assert np.array_equal(mixed.column(c), nat.column(c)), c
    assert nat3.columns == nat.columns
    for c in nat.columns:
        assert np.array_equal(nat3.column(c), nat.column(c)), c


@pytest.mark.parametrize("task,latency", [("slew", 0), ("tracking", 1)])
def test_integral_closed_loop_agrees_with_pythonfmu(native_dir, fmu_dir, task, latency):
    """The baseline row's slew (Gauss-Seidel) and 100 s tracking with its feedforward (Jacobi):
    native FMUs against pythonfmu ones. Measured max |dtheta| 8.4e-14 rad (slew) and 1.2e-14 rad
    (tracking), all of it from the two FE plants' eigensolvers: on the same native plant the
    native controller gives the pythonfmu controller's run bit for bit."""
    cell, doc = _cell_doc("baseline", task, latency)
    runs = _closed_loop(native_dir, fmu_dir, cell, doc, "SasaIntegralController")
    _check_closed_loop(*runs, bound=1e-12, moved=9e-4)


def test_integral_matches_the_numpy_law(native_dir, tmp_path):
    """Random inputs, saturation and the feedforward's back-calculation against
    sasa.baseline.IntegralBaseline: outputs before and after each step bit-identical."""
    from sasa.baseline import BaselineGains, IntegralBaseline
    params = {"ki": 3e5, "prefilter": 25.0, "ff_gain": -3e4, "V_max": 150.0,
              "sample_period": 0.004, "drive[2]": True}
    f = _fmu(native_dir, "SasaIntegralController", tmp_path, params=params)
    law = IntegralBaseline(BaselineGains(ki=3e5, prefilter=25.0, polarity=-1.0, V_max=150.0,
                                         ff_gain=-3e4), 0.004, (True, True))
    rng = np.random.default_rng(11)
    vrs = [f.vr["theta_d"], f.vr["theta"]]
    saturated = 0
    for k in range(300):
        thd, th = rng.normal(0.0, 4e-3, 2)
        f.slave.setReal(vrs, [thd, th])
        f0, x0 = law.f, law.x
        V = law.step(thd, th)
        law.f, law.x = f0, x0
        assert f.get(["V[1]", "V[2]"]) == [V, V]
        assert f.slave.getBoolean([f.vr["saturated"]])[0] == (abs(V) >= 150.0)
        f.slave.doStep(0.004 * k, 0.004)
        assert law.step(thd, th) == V
        assert f.get(["V[1]", "V[2]"]) == [V, V]           # the held sample
        saturated += abs(V) >= 150.0
    assert 10 < saturated < 290
    f.free()


# ---------------------------------------------------------------------------------------------
# errors and FMU state
@pytest.mark.parametrize("name,value,text", [
    ("ki", -1.0, "invalid parameter ki = -1: allowed finite, > 0 V/(rad.s)"),
    ("sample_period", 0.0, "invalid parameter sample_period = 0: allowed finite, > 0 s"),
    ("polarity", 2, "invalid parameter polarity = 2: allowed one of -1, 1"),
    ("drive[1]", False, "invalid parameter drive = [False, False]: allowed one boolean per patch, "
                        "at least one true"),
])
def test_integral_invalid_parameter(native_dir, tmp_path, name, value, text):
    f = _fmu(native_dir, "SasaIntegralController", tmp_path, name=name, init=False)
    f.slave.setupExperiment(startTime=0.0)
    f.slave.enterInitializationMode()
    f.set(name, value)
    with pytest.raises(FMICallException) as e:
        f.slave.exitInitializationMode()
    assert e.value.status == 3
    assert any(text in m for m in _errors(f)), f.messages
    f.slave.reset()                       # a valid initialisation after reset works
    f.initialise({})
    f.slave.doStep(0.0, 0.01)
    f.free()


def test_integral_nonfinite_input_and_step_mismatch(native_dir, tmp_path):
    """NaN theta: NaN voltages at a read, doStep an error naming the input, state unchanged; a
    step other than sample_period is an error naming both."""
    f = _fmu(native_dir, "SasaIntegralController", tmp_path, name="nan")
    f.set("theta_d", 1e-3)
    f.slave.doStep(0.0, 0.01)
    before = f.get(["V[1]", "V[2]"])
    f.set("theta", math.nan)
    assert all(math.isnan(x) for x in f.get(["V[1]"]))
    with pytest.raises(FMICallException) as e:
        f.slave.doStep(0.01, 0.01)
    assert e.value.status == 3
    assert any("non-finite input theta = nan" in m for m in _errors(f)), f.messages
    f.set("theta", 0.0)
    assert f.get(["V[1]", "V[2]"]) == before
    with pytest.raises(FMICallException) as e:
        f.slave.doStep(0.01, 0.02)
    assert e.value.status == 3
    assert any("communication step 0.02 s differs from sample_period = 0.01 s" in m
               for m in _errors(f)), f.messages
    assert f.get(["V[1]", "V[2]"]) == before
    f.slave.doStep(0.01, 0.01)
    assert f.get(["V[1]", "V[2]"]) != before
    f.free()


def _rollback(f: Fmu, inputs: list[np.ndarray], h: float, outputs: list[str]):
    """Step through inputs, save the state after two steps, replay after get/set and
    serialize/deserialize: the same bits; fmi2Reset and the same initialisation: the first run."""
    vrs = [f.vr[n] for n in CTRL_INPUTS]

    def step(k):
        f.slave.setReal(vrs, inputs[k].tolist())
        before = f.get(outputs)
        f.slave.doStep(h * k, h)
        return before + f.get(outputs)

    first = [step(0), step(1)]
    s = f.slave.getFMUstate()
    ser = f.slave.serializeFMUstate(s)
    at_state = f.get(outputs)
    after = [step(2), step(3)]
    step(4)
    for restore in ("state", "serialized"):
        f.slave.setFMUstate(s if restore == "state" else f.slave.deSerializeFMUstate(ser))
        assert f.get(outputs) == at_state, restore
        assert [step(2), step(3)] == after, restore
    f.slave.freeFMUstate(s)
    return first


def _random_inputs(rng, n: int) -> list[np.ndarray]:
    scale = np.array([1e-3, 1e-2] + [1e-5] * 4 + [1e-4] * 4 + [1e-3, 1e-3, 1e-3])
    return [rng.standard_normal(len(CTRL_INPUTS)) * scale for _ in range(n)]


def test_integral_fmu_state_rollback_and_reset(native_dir, tmp_path):
    params = {"ki": 2e5, "sample_period": 0.01}
    f = _fmu(native_dir, "SasaIntegralController", tmp_path, name="rb", params=params)
    inputs = _random_inputs(np.random.default_rng(5), 6)
    first = _rollback(f, inputs, 0.01, ["V[1]", "V[2]"])
    f.slave.reset()
    f.initialise(params)
    vrs = [f.vr[n] for n in CTRL_INPUTS]
    again = []
    for k in range(2):
        f.slave.setReal(vrs, inputs[k].tolist())
        before = f.get(["V[1]", "V[2]"])
        f.slave.doStep(0.01 * k, 0.01)
        again.append(before + f.get(["V[1]", "V[2]"]))
    assert again == first
    f.free()


# ---------------------------------------------------------------------------------------------
# SasaRobustController
ROBUST = {"fmu": "SasaRobustController", "sampled": False, "parameters": {}}
DAMPED = {"damping_gain": 4.0, "damping_rolloff": 3.0, "damping_phase": 0.3, "feedback_delay": 0.5}
"""A tuning with every path of the law: roll-off, the damping band-pass at the design model's
first mode (damping_frequency = 0) and its low-pass, the feedback's delayed reference."""
ROBUST_OUTPUTS = ["V[1]", "V[2]", "u", "theta_ref"]


@pytest.mark.parametrize("task,latency,params", [
    ("slew", 0, {}), ("tracking", 1, {}), ("slew", 0, {**DAMPED, "design_model": 0}),
    ("ringdown", 1, DAMPED)])
def test_robust_closed_loop_agrees_with_pythonfmu(native_dir, fmu_dir, task, latency, params):
    """The robust law in the matrix's FE-8 cell (Gauss-Seidel and Jacobi): native FMUs against
    pythonfmu ones, and the native controller against the pythonfmu one on the same native
    plant. Measured max |dtheta| (default tuning, fem design model): slew 1.1e-14 rad, and
    8.4e-14 rad between the two controllers on one plant (the static gains and first mode of
    two eigensolvers, LU against LAPACK in the Tustin inverses)."""
    cell, doc = _cell_doc("baseline", task, latency, {**ROBUST, "parameters": params})
    py, nat, mixed, nat3 = _closed_loop(native_dir, fmu_dir, cell, doc, "SasaRobustController")
    assert np.array_equal(py.column("time"), nat.column("time"))
    for other, what in ((py, "pythonfmu FMUs"), (mixed, "pythonfmu controller, native plant")):
        dev = np.max(np.abs(other.column("plant.theta") - nat.column("plant.theta")))
        print(f"{task}, {params}: max |dtheta| native - {what} = {dev:.3e} rad")
        assert dev <= 1e-12
    if task == "ringdown":
        assert np.max(np.abs(nat.column("plant.tip_deflection"))) > 5e-5
    else:
        assert np.max(np.abs(nat.column("plant.theta"))) > 9e-4
    assert nat3.columns == nat.columns
    for c in nat.columns:
        assert np.array_equal(nat3.column(c), nat.column(c)), c


def _binary(native_dir: Path, component: str, tmp_path: Path):
    import ctypes
    import zipfile
    with zipfile.ZipFile(native_dir / f"{component}.fmu") as z:
        z.extract(f"binaries/linux64/{component}.so", tmp_path)
    return ctypes.CDLL(str(tmp_path / "binaries" / "linux64" / f"{component}.so"))


def _p(a: np.ndarray):
    import ctypes
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


@pytest.mark.parametrize("tuning", [{}, DAMPED, {"rolloff": 0.0, "damping_frequency": 300.0}])
def test_robust_discretisation_matches_scipy(native_dir, tmp_path, tuning):
    """sasa_robust_discretise (the reference model's exponential, sasa_expm_ah2009, and the
    prewarped Tustin filters) against RobustLaw.at_period (scipy.linalg.expm, numpy inverses)
    from 0.1 ms to 0.1 s (the 0.1 s roll-off prewarped below Nyquist): every matrix within 3e-14
    of its largest entry. Measured at most 4.2e-16 but with the damping low-pass, 1.3e-14 (its
    alpha I - A, entries up to (3 w_b)^2, is inverted by LU here, by LAPACK there, and its input
    carries the band-pass's feedthrough times (3 w_b)^2)."""
    import ctypes
    from sasa.fmi import registry
    from sasa.fmi.reader import robust_controller
    lib = _binary(native_dir, "SasaRobustController", tmp_path)
    lib.sasa_robust_discretise.argtypes = [ctypes.c_double] * 8 + [ctypes.POINTER(ctypes.c_double)]
    law = robust_controller(registry.component_values("SasaRobustController", tuning), 4)
    t = law.tuning
    worst = 0.0
    for T in (1e-4, 1e-3, 0.01, 0.02, 0.1):
        law.at_period(T)
        out = np.zeros(44)
        assert lib.sasa_robust_discretise(t.reference_bandwidth, t.rolloff, t.rolloff_damping,
                                          law.w_b, t.damping_width, t.damping_phase,
                                          t.damping_rolloff, T, _p(out)) == 0
        k = 0
        for name in ("Ar", "Gr", "Af", "Bf", "Cf", "Df", "Ad", "Bd", "Cd", "Dd"):
            want = np.atleast_1d(np.asarray(getattr(law, f"_{name}"), float)).ravel()
            got = out[k:k + want.size]
            k += want.size
            rel = np.max(np.abs(got - want)) / max(np.max(np.abs(want)), 1e-300)
            worst = max(worst, rel)
            assert rel <= 3e-14, (T, name, got, want)
    print(f"largest relative difference {worst:.2g}")


def test_expm_and_tustin_match_scipy(native_dir, tmp_path):
    """The binary's sasa_expm_ah2009 against scipy.linalg.expm on the 5 x 5 augmented reference
    matrix (wr T from 1e-3 to 50) and sasa_tustin against sasa.robust._tustin on random stable
    4 x 4 systems."""
    import ctypes
    import scipy.linalg
    from sasa.robust import _tustin
    lib = _binary(native_dir, "SasaRobustController", tmp_path)
    for wrT in (1e-3, 0.12, 1.0, 7.5, 50.0):
        aug = np.zeros((5, 5))
        aug[:2, :2] = [[0.0, 1.0], [-wrT * wrT, -2.0 * wrT]]
        aug[1, 2] = aug[2, 3] = aug[3, 4] = 1.0
        E = np.zeros((5, 5))
        assert lib.sasa_expm_ah2009(5, _p(np.ascontiguousarray(aug)), _p(E)) == 0
        want = scipy.linalg.expm(aug)
        assert np.max(np.abs(E - want)) <= 8 * np.finfo(float).eps * np.max(np.abs(want)), wrT
    lib.sasa_tustin.argtypes = [ctypes.c_int] + [ctypes.POINTER(ctypes.c_double)] * 3 + [
        ctypes.c_double] + [ctypes.POINTER(ctypes.c_double)] * 3
    rng = np.random.default_rng(2)
    for _ in range(20):
        A = rng.standard_normal((4, 4)) * 30.0
        A -= (np.max(np.real(np.linalg.eigvals(A))) + 1.0) * np.eye(4)
        B, C = rng.standard_normal((4, 1)), rng.standard_normal((1, 4))
        alpha = 2.0 / 10.0 ** rng.uniform(-4, -1)
        Ad, Bd, Dd = np.zeros((4, 4)), np.zeros(4), np.zeros(1)
        assert lib.sasa_tustin(4, _p(np.ascontiguousarray(A)), _p(B.ravel().copy()),
                               _p(C.ravel().copy()), alpha, _p(Ad), _p(Bd), _p(Dd)) == 0
        wAd, wBd, _, wDd = _tustin(A, B, C, np.zeros((1, 1)), alpha)
        for got, want in ((Ad, wAd), (Bd, wBd[:, 0]), (Dd, wDd[0])):
            assert np.max(np.abs(got - want)) <= 1e-13 * np.max(np.abs(want))


def _robust_inputs(rng) -> np.ndarray:
    scale = np.array([1e-3, 1e-2] + [1e-5] * 4 + [1e-3] * 4 + [1e-3, 1e-3, 1e-2])
    return rng.standard_normal(len(CTRL_INPUTS)) * scale


@pytest.mark.parametrize("params,bound", [
    ({**DAMPED, "design_model": 0}, 1e-13), ({}, 2e-9), (DAMPED, 2e-9),
    ({**DAMPED, "design_modes": 5, "design_elements": 30, "drive[2]": False, "V_max": 20.0}, 1e-10)])
def test_robust_matches_the_numpy_law(native_dir, tmp_path, params, bound):
    """Random inputs through the FMU and sasa.robust.RobustLaw (the reader's), the step changing
    from 10 ms to 5 ms and back (the law rediscretised at each): V and u before and after every
    step within ``bound`` of their scale, theta_ref within 1e-12; the saturated case clips and
    holds the integrator. Measured: 1.6e-14 with the Galerkin design model; with the
    finite-element one 2.0e-10 (default), 4.3e-10 (damped) and 7.7e-12 (5 modes of 30
    elements): the static gains from the modal stiffness U^T E U, whose round-off the fine
    mesh's ill-conditioned E amplifies, of two eigensolvers (eigen.c here, LAPACK there;
    tests/test_native_fem.py)."""
    from sasa.fmi import registry
    from sasa.fmi.reader import robust_controller
    f = _fmu(native_dir, "SasaRobustController", tmp_path, name="law", params=params)
    law = robust_controller(registry.component_values("SasaRobustController", params), 4)
    law.at_period(0.01)
    vrs = [f.vr[n] for n in CTRL_INPUTS]
    rng = np.random.default_rng(3)
    t, sat = 0.0, 0
    held = None                 # the first step, with nothing held, takes the inputs then
    for k in range(120):
        h = 0.005 if 40 <= k < 80 else 0.01
        u = _robust_inputs(rng)
        f.slave.setReal(vrs, u.tolist())
        theta, eta = u[0], u[2:6]
        for stage in ("before", "after"):
            out = law.output(theta, eta)
            want = [*out.V, out.u, law.z[0]]
            got = f.get(ROBUST_OUTPUTS)
            scale = max(np.max(np.abs(want[:3])), 1.0)
            assert np.all(np.abs(np.array(got[:3]) - want[:3]) <= bound * scale), (k, stage, got, want)
            assert abs(got[3] - want[3]) <= 1e-12 * max(abs(want[3]), 1e-3), (k, stage)
            assert f.slave.getBoolean([f.vr["saturated"]])[0] == out.saturated
            sat += out.saturated
            if stage == "before":
                f.slave.doStep(t, h)
                law.at_period(h)
                now = (theta, eta, *u[10:13])
                law.advance(*(now if held is None else held))  # the sample held since the last step
                held = now
                t += h
    if params.get("V_max"):
        assert sat > 10
    f.free()


@pytest.mark.parametrize("name,value,text", [
    ("bandwidth", 0.0, "invalid parameter bandwidth = 0: allowed finite, > 0 rad/s"),
    ("damping_phase", 2.0, "invalid parameter damping_phase = 2: allowed"),
    ("first_period", -0.01, "invalid parameter first_period = -0.01: allowed finite, > 0 s"),
    ("feedback_delay", -0.5, "invalid parameter feedback_delay = -0.5: allowed finite, >= 0"),
    ("patch_end[1]", 0.5, "invalid parameter patch_end[1] = 0.5: allowed <= l = 0.297 m"),
    ("design_modes", 40, "invalid parameter design_modes = 40: allowed an integer with 1 <= "
                         "design_modes <= 32 in the native SasaRobustController"),
    ("drive[1]", False, None),
])
def test_robust_invalid_parameter(native_dir, tmp_path, name, value, text):
    f = _fmu(native_dir, "SasaRobustController", tmp_path, name=name.replace("[", "_"), init=False)
    f.slave.setupExperiment(startTime=0.0)
    f.slave.enterInitializationMode()
    f.set(name, value)
    if name == "drive[1]":
        f.set("drive[2]", False)
        text = "invalid parameter drive = [False, False]: allowed at least one driven patch"
    with pytest.raises(FMICallException) as e:
        f.slave.exitInitializationMode()
    assert e.value.status == 3
    assert any(text in m for m in _errors(f)), f.messages
    with pytest.raises(FMICallException):
        f.slave.doStep(0.0, 0.01)
    f.slave.reset()
    f.initialise({})
    f.slave.doStep(0.0, 0.01)
    f.free()


def test_robust_design_modes_beyond_the_mesh_names_the_range(native_dir, fmu_dir, tmp_path):
    """design_modes above the coordinates of the mesh: the native and pythonfmu FMUs both refuse
    it naming design_modes and the mesh's count."""
    msgs = []
    for d in (native_dir, fmu_dir):
        f = _fmu(d, "SasaRobustController", tmp_path, name=f"k{len(msgs)}", init=False)
        f.slave.setupExperiment(startTime=0.0)
        f.slave.enterInitializationMode()
        f.set("design_modes", 20)
        f.set("design_elements", 4)
        with pytest.raises(FMICallException) as e:
            f.slave.exitInitializationMode()
        assert e.value.status == 3
        msgs.append(" ".join(_errors(f)))
        f.free()
    for m in msgs:
        assert "invalid parameter design_modes = 20: allowed an integer with 1 <= K <= " in m, msgs
    n = [m.split("1 <= K <= ")[1].split()[0].rstrip(":,") for m in msgs]
    assert n[0] == n[1], msgs


def test_robust_nonfinite_input(native_dir, tmp_path):
    """NaN eta_dot[2]: an error-logged NaN V and u at a read (as the pythonfmu shell), doStep an
    error naming it, the state unchanged."""
    f = _fmu(native_dir, "SasaRobustController", tmp_path, name="nan")
    f.set("theta_d", 1e-3)
    f.set("theta_d_dot", 1e-2)
    f.slave.doStep(0.0, 0.01)
    before = f.get(ROBUST_OUTPUTS)
    f.set("eta_dot[2]", math.nan)
    got = f.get(ROBUST_OUTPUTS)
    assert all(math.isnan(x) for x in got[:3])
    assert any("non-finite inputs eta_dot[2]: outputs set to NaN" in m for m in _errors(f)), \
        f.messages
    with pytest.raises(FMICallException) as e:
        f.slave.doStep(0.01, 0.01)
    assert e.value.status == 3
    assert any("non-finite input eta_dot[2] = nan" in m for m in _errors(f)), f.messages
    f.set("eta_dot[2]", 0.0)
    assert f.get(ROBUST_OUTPUTS) == before
    f.free()


def test_robust_fmu_state_rollback_and_reset(native_dir, tmp_path):
    """get/set/serialize FMU state, the law discretised at 10 ms in the state and rolled back
    across a step of 5 ms; fmi2Reset and the same initialisation give the first run again."""
    params = dict(DAMPED)
    f = _fmu(native_dir, "SasaRobustController", tmp_path, name="rb", params=params)
    inputs = _random_inputs(np.random.default_rng(9), 6)
    first = _rollback(f, inputs, 0.01, ROBUST_OUTPUTS)
    f.slave.reset()
    f.initialise(params)
    vrs = [f.vr[n] for n in CTRL_INPUTS]
    again = []
    for k in range(2):
        f.slave.setReal(vrs, inputs[k].tolist())
        before = f.get(ROBUST_OUTPUTS)
        f.slave.doStep(0.01 * k, 0.01)
        again.append(before + f.get(ROBUST_OUTPUTS))
    assert again == first
    # a rollback over a change of step: the restored state's period is its own
    s = f.slave.getFMUstate()
    f.slave.doStep(0.02, 0.01)
    at10 = f.get(ROBUST_OUTPUTS)
    f.slave.setFMUstate(s)
    f.slave.doStep(0.02, 0.005)
    f.slave.setFMUstate(s)
    f.slave.doStep(0.02, 0.01)
    assert f.get(ROBUST_OUTPUTS) == at10
    f.slave.freeFMUstate(s)
    f.free()
