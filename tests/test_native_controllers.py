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
