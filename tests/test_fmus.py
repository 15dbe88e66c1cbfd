"""The built FMUs, loaded with FMPy's low-level FMU2Slave API.

The FMUs are built once per session (conftest.fmu_dir). Each test names the property it checks
and prints the numbers it compares when it fails.
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
import zipfile
from ctypes import byref
from pathlib import Path

import numpy as np
import pytest
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.validation import validate_fmu

from sasa.control import SasaController
from sasa.fmi.build import build_fmus
from sasa.fmi.registry import interface
from sasa.galerkin import galerkin_model
from sasa.params import ControlGains, table1
from sasa.plant import Plant
from sasa.trajectory import Trajectory

NAMES = ("SasaPlant", "SasaController", "SasaReference")
FMI2_ERROR = 3
_UNZIPPED: dict[Path, str] = {}


class Fmu:
    """One instance of a built FMU, with its log messages captured (loggingOn = true)."""

    def __init__(self, path: Path, instance_name: str = "inst"):
        path = Path(path)
        self.md = read_model_description(str(path))
        if path not in _UNZIPPED:
            _UNZIPPED[path] = extract(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.type = {v.name: v.type for v in self.md.modelVariables}
        self.messages: list[tuple[int, str, str]] = []

        def logger(env, name, status, category, message):
            self.messages.append((status, (category or b"").decode(), message.decode()))

        self._cb = fmi2CallbackFunctions()
        self._cb.logger = fmi2CallbackLoggerTYPE(logger)
        self._cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=_UNZIPPED[path],
                               modelIdentifier=self.md.coSimulation.modelIdentifier,
                               instanceName=instance_name)
        self.slave.instantiate(callbacks=self._cb, loggingOn=True)

    def set(self, **values) -> None:
        for name, value in values.items():
            self.set_by_name(name, value)

    def set_by_name(self, name: str, value) -> None:
        t, vr = self.type[name], [self.vr[name]]
        if t == "Real":
            self.slave.setReal(vr, [float(value)])
        elif t in ("Integer", "Enumeration"):   # FMI 2.0 sets an Enumeration as an Integer
            self.slave.setInteger(vr, [int(value)])
        else:
            self.slave.setBoolean(vr, [bool(value)])

    def init(self, start: float = 0.0, **params) -> "Fmu":
        self.slave.setupExperiment(startTime=start)
        self.slave.enterInitializationMode()
        for name, value in params.items():
            self.set_by_name(name, value)
        self.slave.exitInitializationMode()
        return self

    def get(self, *names) -> list[float]:
        return self.slave.getReal([self.vr[n] for n in names])

    def step(self, t: float, h: float) -> None:
        self.slave.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def errors(self) -> list[str]:
        return [m for s, _, m in self.messages if s >= 3]

    def close(self) -> None:
        self.slave.terminate()
        self.slave.fmi2FreeInstance(self.slave.component)  # keep the library loaded for others


def fmu(fmu_dir, name, instance="inst") -> Fmu:
    return Fmu(fmu_dir / f"{name}.fmu", instance)


PLANT_OUT = ["theta", "theta_dot", "eta[1]", "eta[2]", "eta[3]", "eta[4]", "eta_dot[1]",
             "eta_dot[2]", "eta_dot[3]", "eta_dot[4]", "tip_deflection", "root_strain",
             "angular_momentum"] + [f"marker_deflection[{k}]" for k in range(1, 7)]
CTRL_OUT = ["V[1]", "V[2]", "tau[1]", "tau[2]", "tau[3]", "tau[4]", "theta_r_dot", "s_theta",
            "lyapunov"]


# ---------------------------------------------------------------------------------------------
# modelDescription.xml

@pytest.mark.parametrize("name", NAMES)
def test_validation_report_is_empty(fmu_dir, name):
    problems = validate_fmu(str(fmu_dir / f"{name}.fmu"))
    assert problems == [], problems


@pytest.mark.parametrize("name", NAMES)
def test_every_variable_has_a_description_and_every_real_a_defined_unit(fmu_dir, name):
    md = read_model_description(str(fmu_dir / f"{name}.fmu"))
    defined = {u.name for u in md.unitDefinitions}
    no_desc = [v.name for v in md.modelVariables if not v.description]
    no_unit = [v.name for v in md.modelVariables if v.type == "Real" and v.unit not in defined]
    assert not no_desc, f"variables without a description: {no_desc}"
    assert not no_unit, f"Real variables without a defined unit: {no_unit}"
    assert all(v.type in ("Real", "Integer", "Boolean", "Enumeration") for v in md.modelVariables)


def test_variable_names_follow_the_interface_contract(fmu_dir):
    names = {n: [v.name for v in read_model_description(str(fmu_dir / f"{n}.fmu")).modelVariables]
             for n in NAMES}
    plant = set(names["SasaPlant"])
    contract = (["V[1]", "V[2]"] + PLANT_OUT +
                ["l", "w", "t_b", "t_p", "E_b", "E_p", "rho_b", "rho_p", "d31", "r", "J_theta", "mu",
                 "V_max", "patch_start[1]", "patch_end[2]", "marker_position[6]", "marker_mass[6]",
                 "m_b", "actuator_reading", "discretisation", "fem_modes", "fem_elements",
                 "bearing_friction", "theta_0", "theta_dot_0", "eta_0[4]", "eta_dot_0[4]"])
    assert set(contract) <= plant, sorted(set(contract) - plant)
    ctrl = set(names["SasaController"])
    contract = (["theta", "theta_dot", "eta[4]", "eta_dot[4]", "theta_d", "theta_d_dot",
                 "theta_d_ddot", "saturated", "lambda_theta", "K_theta", "K_xi", "delta", "V_max",
                 "drive[1]", "drive[2]", "E_b", "patch_end[2]", "marker_mass[6]"] + CTRL_OUT)
    assert set(contract) <= ctrl, sorted(set(contract) - ctrl)
    assert names["SasaReference"][:3] == ["theta_d", "theta_d_dot", "theta_d_ddot"]
    assert {"profile", "amplitude", "frequency", "start_time", "duration"} <= set(names["SasaReference"])
    # the value references are the positions in the interface descriptions
    for name in ("SasaPlant", "SasaController", "SasaReference"):
        assert names[name] == [v.name for v in interface(name)]


def test_model_structure_declares_controller_feedthrough_and_no_plant_feedthrough(fmu_dir):
    plant = read_model_description(str(fmu_dir / "SasaPlant.fmu"))
    assert all(u.dependencies == [] for u in plant.outputs)
    assert {u.variable.name for u in plant.initialUnknowns} == {
        v.name for v in plant.modelVariables if v.causality == "output"}
    ctrl = read_model_description(str(fmu_dir / "SasaController.fmu"))
    deps = {u.variable.name: {d.name for d in u.dependencies} for u in ctrl.outputs}
    inputs = {v.name for v in ctrl.modelVariables if v.causality == "input"}
    # the plant's echo sets the delay of the next sample, not the outputs of this one
    assert deps["V[1]"] == inputs - {"V_applied[1]", "V_applied[2]"}
    assert deps["theta_r_dot"] == {"theta", "theta_d", "theta_d_dot"}
    cs = ctrl.coSimulation
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate


def test_rebuild_is_byte_identical(fmu_dir, tmp_path):
    paths = build_fmus(tmp_path, quiet=True)
    assert [p.name for p in paths] == ["SasaPlant.fmu", "SasaController.fmu", "SasaReference.fmu",
                                       "SasaMarkers.fmu", "SasaVoltage.fmu",
                                       "SasaRobustController.fmu", "SasaIntegralController.fmu"]
    for p in paths:
        assert p.read_bytes() == (fmu_dir / p.name).read_bytes(), p.name
    with zipfile.ZipFile(paths[0]) as z:
        names = z.namelist()
    assert any(n.startswith("resources/sasa_fmu_") and n.endswith("/plant.py") for n in names)


def test_build_time_sizes_shape_the_variable_lists_and_coexist_with_the_default(fmu_dir, tmp_path):
    build_fmus(tmp_path, N=2, n=1, M=3, quiet=True)
    md = read_model_description(str(tmp_path / "SasaPlant.fmu"))
    names = [v.name for v in md.modelVariables]
    assert "eta[2]" in names and "eta[3]" not in names and "V[2]" not in names
    assert "marker_deflection[3]" in names and "marker_deflection[4]" not in names
    assert validate_fmu(str(tmp_path / "SasaPlant.fmu")) == []
    small = Fmu(tmp_path / "SasaPlant.fmu", "small").init()
    big = fmu(fmu_dir, "SasaPlant", "big").init()
    small.set(**{"V[1]": 100.0})
    big.set(**{"V[1]": 100.0})
    for k in range(10):
        small.step(k * 1e-3, 1e-3)
        big.step(k * 1e-3, 1e-3)
    ref = Plant(table1(patches=[table1().patches[0]]), N=2, marker_positions=[0.05, 0.10, 0.297])
    ref.reset()
    for k in range(10):
        ref.do_step(np.array([100.0]), 1e-3)
    assert small.get("theta")[0] == ref.outputs()["theta"]
    assert big.get("eta[4]")[0] != 0.0
    ctrl = Fmu(tmp_path / "SasaController.fmu", "small-ctrl").init()
    assert len(ctrl.get("V[1]", "tau[1]", "tau[2]")) == 3
    for f in (small, big, ctrl):
        f.close()


# ---------------------------------------------------------------------------------------------
# Reference

@pytest.mark.parametrize("profile,params", [
    (0, dict(amplitude=1e-3, frequency=0.02, start_time=0.0)),
    (0, dict(amplitude=2e-3, frequency=0.5, start_time=1.0)),
    (1, dict(amplitude=1e-3, start_time=0.5)),
    (2, dict(amplitude=1e-3, start_time=0.5, duration=2.0)),
])
def test_reference_outputs_are_the_trajectory_profile(fmu_dir, profile, params):
    ref = fmu(fmu_dir, "SasaReference").init(profile=profile, **params)
    traj = Trajectory(profile=profile, **params)
    h, got, want = 0.05, [], []
    got.append(ref.get("theta_d", "theta_d_dot", "theta_d_ddot"))
    want.append(traj(0.0))
    for k in range(80):
        ref.step(k * h, h)
        got.append(ref.get("theta_d", "theta_d_dot", "theta_d_ddot"))
        want.append(traj(k * h + h))
    np.testing.assert_array_equal(np.array(got), np.array(want))
    ref.close()


# ---------------------------------------------------------------------------------------------
# Plant

def test_plant_input_derivatives_ramp_the_voltages_like_v_rate(fmu_dir):
    """canInterpolateInputs: fmi2SetRealInputDerivatives(V[i], order 1) ramps V[i] over the step
    (the status shim writes it to V_rate[i]): bit-identical to setting V_rate, different from a
    hold; other orders and inputs without a rate input are refused with fmi2Error and a message."""
    from fmpy.fmi1 import FMICallException
    md = read_model_description(str(fmu_dir / "SasaPlant.fmu"))
    assert md.coSimulation.canInterpolateInputs
    a = fmu(fmu_dir, "SasaPlant", "derivatives").init()
    b = fmu(fmu_dir, "SasaPlant", "rates").init()
    c = fmu(fmu_dir, "SasaPlant", "held").init()
    for k in range(20):
        V, rate = 100.0 * math.sin(k), 2e3 * math.cos(k)
        for f in (a, b, c):
            f.set(**{"V[1]": V})
        a.slave.setRealInputDerivatives([a.vr["V[1]"]], [1], [rate])
        b.set(**{"V_rate[1]": rate})
        for f in (a, b, c):
            f.step(k * 1e-2, 1e-2)
    assert a.get(*PLANT_OUT) == b.get(*PLANT_OUT)
    assert a.get("theta") != c.get("theta")
    with pytest.raises(FMICallException) as exc:
        a.slave.setRealInputDerivatives([a.vr["V[1]"]], [2], [1.0])
    assert exc.value.status == 3
    assert any("order 2" in m and "allowed order 1" in m for m in a.errors()), a.messages
    with pytest.raises(FMICallException) as exc:
        a.slave.setRealInputDerivatives([a.vr["theta"]], [1], [1.0])
    assert exc.value.status == 3
    assert any("not an input that can be interpolated" in m for m in a.errors()), a.messages
    for f in (a, b, c):
        f.close()


def test_plant_fmu_reproduces_the_physics_core_bit_for_bit(fmu_dir):
    p = fmu(fmu_dir, "SasaPlant").init(theta_dot_0=1e-4, **{"eta_0[1]": 1e-4})
    markers = [v.start for v in interface("SasaPlant") if v.group == "marker_position"]
    ref = Plant(table1(), N=4, marker_positions=markers)
    ref.reset(0.0, 1e-4, [1e-4, 0, 0, 0], [0, 0, 0, 0])
    for k in range(20):
        V = np.array([100.0 * math.sin(k), -50.0])
        p.set(**{"V[1]": V[0], "V[2]": V[1]})
        p.step(k * 2e-3, 2e-3)
        ref.do_step(V, 2e-3)
    o = ref.outputs()
    want = [o["theta"], o["theta_dot"], *o["eta"], *o["eta_dot"], o["tip_deflection"],
            o["root_strain"], o["angular_momentum"], *o["marker_deflection"]]
    assert p.get(*PLANT_OUT) == [float(x) for x in want]
    p.close()


def _voltage(t_k: float) -> float:
    return 50.0 * math.sin(2.0 * math.pi * 3.0 * t_k)


def _run_plant_piecewise(p: Fmu, h: float, t_end: float = 1.0, interval: float = 0.01) -> float:
    """Step the plant at h with V = 50 sin(2 pi 3 t_k) held over each 10 ms interval [t_k, t_k+1)."""
    per = round(interval / h)
    n_int = round(t_end / interval)
    vr = [p.vr["V[1]"]]
    s = p.slave
    for k in range(n_int):
        s.setReal(vr, [_voltage(k * interval)])
        for j in range(per):
            s.doStep(k * interval + j * h, h)
    return p.get("theta")[0]


def test_plant_result_does_not_depend_on_the_communication_step(fmu_dir):
    """V constant over each 10 ms interval; theta(1 s) agrees within 1e-9 rad whether the
    plant is stepped at 1e-5, 1e-3 or 1e-2 s, and agrees with a tight monolithic integration."""
    from scipy.integrate import solve_ivp
    from sasa.dynamics import EquationsOfMotion

    thetas = {}
    for h in (1e-2, 1e-3, 1e-5):
        p = fmu(fmu_dir, "SasaPlant", f"h{h}").init()
        thetas[h] = _run_plant_piecewise(p, h)
        p.close()
    eom = EquationsOfMotion(galerkin_model(table1(), 4))
    y = np.zeros(10)
    for k in range(100):
        V = np.array([_voltage(k * 0.01), 0.0])
        sol = solve_ivp(lambda t, yy: eom.rhs(t, yy, V), (k * 0.01, (k + 1) * 0.01), y,
                        method="LSODA", rtol=1e-11, atol=1e-15)
        y = sol.y[:, -1]
    mono = float(y[0])
    print({h: f"{th:.15e}" for h, th in thetas.items()}, "monolithic", f"{mono:.15e}")
    spread = max(thetas.values()) - min(thetas.values())
    assert abs(thetas[1e-2]) > 1e-5  # the test is not trivially satisfied
    assert spread < 1e-9, f"theta(1 s) spread over communication steps {spread:.3e} rad"
    for h, th in thetas.items():
        assert abs(th - mono) < 1e-9, f"h = {h}: |theta - monolithic| = {abs(th - mono):.3e} rad"


def test_two_plant_instances_step_independently(fmu_dir):
    a = fmu(fmu_dir, "SasaPlant", "a").init()
    b = fmu(fmu_dir, "SasaPlant", "b").init(theta_0=0.1, J_theta=2e-6)
    alone = fmu(fmu_dir, "SasaPlant", "alone").init()
    for k in range(50):
        a.set(**{"V[1]": 100.0})
        b.set(**{"V[1]": -100.0, "V[2]": 30.0})
        alone.set(**{"V[1]": 100.0})
        a.step(k * 1e-3, 1e-3)
        b.step(k * 1e-3, 1e-3)
    for k in range(50):
        alone.step(k * 1e-3, 1e-3)
    assert a.get(*PLANT_OUT) == alone.get(*PLANT_OUT)
    assert b.get("theta")[0] != a.get("theta")[0]
    assert abs(b.get("theta")[0] - 0.1) < 0.01
    for f in (a, b, alone):
        f.close()


# ---------------------------------------------------------------------------------------------
# FMU state: rollback

def _record(f: Fmu, names, t0: float, n: int, h: float, inputs=None):
    out = []
    for k in range(n):
        if inputs:
            f.set(**inputs(k))
        f.step(t0 + k * h, h)
        out.append(f.get(*names))
    return out


@pytest.mark.parametrize("name,outputs,inputs", [
    ("SasaPlant", PLANT_OUT, lambda k: {"V[1]": 80.0 * math.cos(k), "V[2]": 10.0 * k}),
    ("SasaController", CTRL_OUT, lambda k: {"theta": 1e-4 * k, "theta_dot": 1e-5, "eta[1]": 1e-6 * k,
                                            "eta_dot[2]": -1e-6, "theta_d": 1e-3}),
    ("SasaReference", ["theta_d", "theta_d_dot", "theta_d_ddot"], None),
])
def test_rollback_gives_bit_identical_outputs(fmu_dir, name, outputs, inputs):
    f = fmu(fmu_dir, name, "rollback").init()
    _record(f, outputs, 0.0, 10, 1e-3, inputs)
    state = f.slave.getFMUstate()
    first = _record(f, outputs, 0.01, 10, 1e-3, inputs)
    f.slave.setFMUstate(state)
    again = _record(f, outputs, 0.01, 10, 1e-3, inputs)
    assert again == first
    # serialised: into another, freshly initialised instance
    data = f.slave.serializeFMUstate(state)
    g = fmu(fmu_dir, name, "restored").init()
    g.slave.setFMUstate(g.slave.deSerializeFMUstate(data))
    third = _record(g, outputs, 0.01, 10, 1e-3, inputs)
    assert third == first
    f.slave.freeFMUstate(state)
    f.close()
    g.close()


def test_rollback_restores_a_non_default_parameter_set(fmu_dir):
    f = fmu(fmu_dir, "SasaPlant", "src").init(J_theta=3e-6, theta_dot_0=1e-3)
    f.set(**{"V[1]": 100.0})
    _record(f, PLANT_OUT, 0.0, 5, 1e-3)
    data = f.slave.serializeFMUstate(f.slave.getFMUstate())
    first = _record(f, PLANT_OUT, 5e-3, 5, 1e-3)
    g = fmu(fmu_dir, "SasaPlant", "dst").init()          # default parameters
    g.slave.setFMUstate(g.slave.deSerializeFMUstate(data))
    assert _record(g, PLANT_OUT, 5e-3, 5, 1e-3) == first
    f.close()
    g.close()


# ---------------------------------------------------------------------------------------------
# Bad input

@pytest.mark.parametrize("name,param,value,words", [
    ("SasaPlant", "E_b", -1.0, ["E_b", "-1.0", "> 0"]),
    ("SasaPlant", "mu", float("nan"), ["mu", ">= 0"]),
    ("SasaPlant", "patch_end[1]", 0.5, ["patch_end[1]", "0.5", "l = 0.297"]),
    ("SasaPlant", "marker_position[3]", 0.4, ["marker_position[3]", "0.4", "l = 0.297"]),
    ("SasaPlant", "discretisation", 7, ["discretisation", "7", "0 (galerkin), 1 (fem)"]),
    ("SasaPlant", "patch_start[2]", 0.05, ["patch", "overlap"]),
    ("SasaController", "delta", 1.5, ["delta", "1.5", "[0, 1]"]),
    ("SasaController", "K_theta", 0.0, ["K_theta", "> 0"]),
    ("SasaController", "sample_period", float("nan"), ["sample_period", "nan", "a finite number"]),
    ("SasaController", "sample_delay", 3, ["sample_delay", "3", "0 (", "1 (", "2 ("]),
    # the design model, its mesh and the metric
    ("SasaController", "design_model", 2, ["design_model", "2", "0 (galerkin", "1 (fem"]),
    ("SasaController", "design_model", -1, ["design_model", "-1", "0 (galerkin", "1 (fem"]),
    ("SasaController", "design_elements", 1, ["design_elements", "1", ">= 2"]),
    ("SasaController", "metric", 3, ["metric", "3", "0 (euclidean", "1 (mass", "2 (pullback"]),
    ("SasaMarkers", "basis", 2, ["basis", "2", "0 (galerkin", "1 (fem"]),
    ("SasaMarkers", "design_elements", 0, ["design_elements", "0", ">= 2"]),
    ("SasaController", "sample_hold", 2, ["sample_hold", "2", "0 (", "1 ("]),
    ("SasaReference", "duration", 0.0, ["duration", "> 0"]),
    ("SasaReference", "profile", 3, ["profile", "0 (sine)"]),
    ("SasaRobustController", "bandwidth", 0.0, ["bandwidth", "0.0", "> 0"]),
    ("SasaRobustController", "damping_phase", 2.0, ["damping_phase", "2.0", "[-1.5708, 1.5708]"]),
    ("SasaRobustController", "d31", 0.0, ["d31", "0.0", "non-zero"]),
    ("SasaRobustController", "design_modes", 0, ["design_modes", "0", ">= 1"]),
    ("SasaRobustController", "design_modes", 200, ["design_modes", "200"]),
])
def test_invalid_parameter_is_an_error_naming_parameter_and_range_and_reset_recovers(
        fmu_dir, name, param, value, words):
    f = fmu(fmu_dir, name, "bad")
    with pytest.raises(FMICallException) as exc:
        f.init(**{param: value})
    # the status shim: exactly fmi2Error (pythonfmu alone would give fmi2Fatal)
    assert exc.value.status == FMI2_ERROR, exc.value
    errors = [m for m in f.errors() if "invalid parameter" in m]
    assert errors, f.messages
    assert all(w in errors[0] for w in words), errors[0]
    assert not any("Fatal" in m or s == 4 for s, _, m in f.messages), f.messages
    # in the error state: variables are still readable, doStep refuses (fmi2Error), reset works
    f.slave.getReal([f.vr[n] for n in f.vr if f.type[n] == "Real"])
    with pytest.raises(FMICallException) as exc:
        f.step(0.0, 1e-3)
    assert exc.value.status == FMI2_ERROR
    f.slave.reset()
    f.init()
    f.step(0.0, 1e-3)
    # every Real but an unconnected echo input (start NaN: "not connected") is finite
    assert all(math.isfinite(x) for x in f.slave.getReal([f.vr[n] for n in f.vr
                                                           if f.type[n] == "Real"
                                                           and not n.startswith("V_applied")
                                                           or name == "SasaPlant"]))
    f.close()


def test_nan_input_makes_do_step_fail_with_a_message_and_leaves_the_state_unchanged(fmu_dir):
    p = fmu(fmu_dir, "SasaPlant", "nan").init()
    p.set(**{"V[1]": 100.0})
    p.step(0.0, 1e-3)
    before = p.get(*PLANT_OUT)
    saved = p.slave.getFMUstate()
    for bad in (float("nan"), float("inf"), float("-inf")):
        p.messages.clear()
        p.set(**{"V[2]": bad})
        with pytest.raises(FMICallException) as exc:
            p.step(1e-3, 1e-3)
        assert exc.value.status == FMI2_ERROR, exc.value   # not fmi2Discard: the input is wrong
        assert any(f"non-finite input V[2] = {bad!r}" in m for m in p.errors()), p.messages
        assert p.get(*PLANT_OUT) == before                 # state unchanged, outputs readable
        # FMI 2.0 after fmi2Error: restore a state got before (canGetAndSetFMUstate) or reset
        p.slave.setFMUstate(saved)
    p.set(**{"V[2]": 0.0})
    p.step(1e-3, 1e-3)                      # usable again from the restored state
    assert p.get("theta")[0] != before[0]
    p.slave.freeFMUstate(saved)
    p.set(**{"V[2]": float("nan")})
    with pytest.raises(FMICallException):
        p.step(2e-3, 1e-3)
    p.slave.reset()                        # and after a reset
    p.init()
    assert p.get("theta")[0] == 0.0
    p.step(0.0, 1e-3)
    p.close()


def test_nan_controller_input_fails_the_step(fmu_dir):
    c = fmu(fmu_dir, "SasaController", "nan").init()
    c.set(theta=float("nan"))
    assert math.isnan(c.get("V[1]")[0])
    with pytest.raises(FMICallException) as exc:
        c.step(0.0, 1e-3)
    assert exc.value.status == FMI2_ERROR, exc.value
    assert any("non-finite input theta = nan" in m for m in c.errors()), c.messages
    c.slave.reset()
    c.init()
    c.set(theta=0.0)
    c.step(0.0, 1e-3)
    assert math.isfinite(c.get("V[1]")[0])
    c.close()


def test_bad_step_size_and_step_before_initialisation_are_errors(fmu_dir):
    p = fmu(fmu_dir, "SasaReference", "h")
    with pytest.raises(FMICallException) as exc:
        p.step(0.0, 1e-3)                  # never initialised
    assert exc.value.status == FMI2_ERROR and "before a successful initialisation" in p.errors()[-1]
    p.init()
    for h in (0.0, -1e-3, float("nan")):
        with pytest.raises(FMICallException) as exc:
            p.step(0.0, h)
        assert exc.value.status == FMI2_ERROR and "communication step size" in p.errors()[-1]
    p.close()


# the error/reset and error/free cycles run in a child process: a crash must not kill pytest
CYCLES = r"""
import math, sys
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

path, n = sys.argv[1], int(sys.argv[2])
md = read_model_description(path)
vr = {v.name: v.valueReference for v in md.modelVariables}
unzipped = extract(path)
messages = []
cb = fmi2CallbackFunctions()
cb.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, cat, msg: messages.append(status))
cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
statuses = []

def status(f, *args):
    try:
        f(*args)
        return 0
    except FMICallException as e:
        return e.status

def new(name, logging=True):
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="SasaPlant",
                  instanceName=name)
    s.instantiate(callbacks=cb, loggingOn=logging)
    return s

def bad_init(s):
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setReal([vr["mu"]], [-1.0])
    statuses.append(status(s.exitInitializationMode))

def good_init_nan_step(s):
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    s.setReal([vr["V[1]"]], [float("nan")])
    statuses.append(status(s.doStep, 0.0, 1e-3))

s = new("cycled")
for k in range(n):                      # error/reset cycles on one instance
    bad_init(s)
    s.reset()
    good_init_nan_step(s)
    s.reset()
s.terminate()
s.freeInstance()
for k in range(n):                      # error/free cycles, a new instance each time
    s = new(f"free{k}", logging=(k % 2 == 0))   # with logging off: the status, no message
    bad_init(s) if k % 3 else good_init_nan_step(s)
    s.freeInstance()
s = new("last")                         # still healthy
s.setupExperiment(startTime=0.0)
s.enterInitializationMode()
s.exitInitializationMode()
s.setReal([vr["V[1]"]], [100.0])
s.doStep(0.0, 1e-3)
assert math.isfinite(s.getReal([vr["theta"]])[0])
s.terminate()
s.freeInstance()
print("statuses", sorted(set(statuses)), len(statuses), "fatal messages", messages.count(4))
print("cycles done")
"""


def test_many_error_reset_and_error_free_cycles_in_one_process(fmu_dir, tmp_path):
    script = tmp_path / "cycles.py"
    script.write_text(CYCLES)
    p = subprocess.run([sys.executable, str(script), str(fmu_dir / "SasaPlant.fmu"), "50"],
                       capture_output=True, text=True, timeout=300,
                       env=dict(os.environ, OPENBLAS_NUM_THREADS="1"))
    print(p.stdout, p.stderr[-2000:])
    assert p.returncode == 0, (p.returncode, p.stderr[-2000:])
    assert "statuses [3] 150 fatal messages 0" in p.stdout and "cycles done" in p.stdout


def test_fmu_binary_is_the_status_shim_forwarding_to_pythonfmu(fmu_dir):
    import ctypes

    for name in NAMES:
        with zipfile.ZipFile(fmu_dir / f"{name}.fmu") as z:
            shim = z.read(f"binaries/linux64/{name}.so")
            target = z.read(f"binaries/linux64/{name}_pythonfmu.so")
        assert b"sasa_shim_report_status" in shim and b"sasa_shim_report_status" not in target
        assert b"fmi2DoStep" in shim and len(shim) < len(target)
    # the channel answers 0 (nothing recorded) outside a forwarded call
    Fmu(fmu_dir / "SasaReference.fmu", "channel").close()   # loads the shim in this process
    lib = ctypes.CDLL(str(Path(_UNZIPPED[fmu_dir / "SasaReference.fmu"]) / "binaries" / "linux64"
                          / "SasaReference.so"))
    assert lib.sasa_shim_version() == 2
    assert lib.sasa_shim_report_status(3) == 0


FALLBACK = r"""
import sys
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

path = sys.argv[1]
md = read_model_description(path)
vr = {v.name: v.valueReference for v in md.modelVariables}
s = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier="SasaPlant",
              instanceName="fallback")
s.instantiate(loggingOn=True)
s.setupExperiment(startTime=0.0)
s.enterInitializationMode()
s.setReal([vr["mu"]], [-1.0])
try:
    s.exitInitializationMode()
except FMICallException as e:
    print("exit", e.status)
s.reset()
s.setupExperiment(startTime=0.0)
s.enterInitializationMode()
s.exitInitializationMode()
s.setReal([vr["V[1]"]], [float("nan")])
try:
    s.doStep(0.0, 1e-3)
except FMICallException as e:
    print("step", e.status)
s.reset()
s.freeInstance()
print("done")
"""


def test_without_a_c_compiler_the_fmu_is_built_without_the_shim_and_errors_are_fatal_or_discard(
        tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    build_fmus(tmp_path / "fmus", quiet=True)
    assert "without the status shim" in capsys.readouterr().err
    fmu_path = tmp_path / "fmus" / "SasaPlant.fmu"
    with zipfile.ZipFile(fmu_path) as z:
        names = z.namelist()
        assert "binaries/linux64/SasaPlant.so" in names
        assert not any(n.endswith("_pythonfmu.so") for n in names)
        assert b"sasa_shim_report_status" not in z.read("binaries/linux64/SasaPlant.so")
    assert validate_fmu(str(fmu_path)) == []
    script = tmp_path / "fallback.py"
    script.write_text(FALLBACK)
    p = subprocess.run([sys.executable, str(script), str(fmu_path)], capture_output=True,
                       text=True, timeout=300, env=dict(os.environ, OPENBLAS_NUM_THREADS="1"))
    print(p.stdout, p.stderr[-2000:])
    # pythonfmu's own statuses (module doc of sasa.fmi.shells): fmi2Fatal, then fmi2Discard
    ours = [line for line in p.stdout.splitlines() if line.startswith(("exit", "step", "done"))]
    assert p.returncode == 0 and ours == ["exit 4", "step 2", "done"], (p.stdout, p.stderr[-2000:])


# ---------------------------------------------------------------------------------------------
# Controller semantics

def test_controller_is_direct_feedthrough_and_holds_inputs_over_its_step(fmu_dir):
    """Outputs follow the inputs at once (no doStep needed); doStep advances eta_r over [t, t+h]
    with the inputs held, exactly as SasaController.advance does."""
    c = fmu(fmu_dir, "SasaController", "ft").init(sample_period=0.0)     # the continuous law
    ref = SasaController(galerkin_model(table1(), 4), ControlGains(), [True, False], 200.0)
    names = ["theta", "theta_dot", "eta[1]", "eta[2]", "eta[3]", "eta[4]", "eta_dot[1]",
             "eta_dot[2]", "eta_dot[3]", "eta_dot[4]", "theta_d", "theta_d_dot", "theta_d_ddot"]
    rng = np.random.default_rng(1)
    for k in range(5):
        u = rng.normal(size=13) * np.r_[1e-4, 1e-4, [1e-6] * 8, 1e-3, 1e-4, 1e-5]
        c.set(**dict(zip(names, u)))
        got = c.get(*CTRL_OUT)                   # before doStep: already the law at these inputs
        o = ref.compute(u[0], u[1], u[2:6], u[6:10], u[10], u[11], u[12])
        want = [*o.V, *o.tau, o.theta_r_dot, o.s_theta, o.lyapunov]
        assert got == [float(x) for x in want], (got, want)
        assert bool(c.slave.getBoolean([c.vr["saturated"]])[0]) == o.saturated
        c.step(k * 1e-2, 1e-2)
        ref.advance(1e-2)
    o = ref.compute(u[0], u[1], u[2:6], u[6:10], u[10], u[11], u[12])  # new states, same inputs
    assert c.get(*CTRL_OUT) == [float(x) for x in [*o.V, *o.tau, o.theta_r_dot, o.s_theta, o.lyapunov]]
    c.close()


def test_controller_drives_only_the_selected_patches(fmu_dir):
    c1 = fmu(fmu_dir, "SasaController", "cfg1").init()
    c2 = fmu(fmu_dir, "SasaController", "cfg2").init(**{"drive[2]": True})
    for c in (c1, c2):
        c.set(theta_d=1e-3, theta_d_dot=1e-4)
    assert c1.get("V[2]")[0] == 0.0 and c1.get("V[1]")[0] != 0.0
    assert c2.get("V[2]")[0] != 0.0
    c1.close()
    c2.close()


def test_all_three_fmus_run_a_closed_loop_in_one_process(fmu_dir):
    """Reference -> controller -> plant, exchanging at 1e-4 s for 0.02 s (V clipped at +-200 V)."""
    ref = fmu(fmu_dir, "SasaReference", "ref").init(profile=1)
    ctrl = fmu(fmu_dir, "SasaController", "ctrl").init()
    plant = fmu(fmu_dir, "SasaPlant", "plant").init()
    meas = ["theta", "theta_dot"] + [f"eta[{j}]" for j in range(1, 5)] + \
           [f"eta_dot[{j}]" for j in range(1, 5)]
    h = 1e-4
    for k in range(200):
        t = k * h
        y = plant.get(*meas)
        r = ref.get("theta_d", "theta_d_dot", "theta_d_ddot")
        ctrl.set(**dict(zip(meas, y)), theta_d=r[0], theta_d_dot=r[1], theta_d_ddot=r[2])
        V = ctrl.get("V[1]", "V[2]")
        plant.set(**{"V[1]": V[0], "V[2]": V[1]})
        for f in (ref, ctrl, plant):
            f.step(t, h)
    th = plant.get("theta")[0]
    assert math.isfinite(th) and th != 0.0
    assert abs(ctrl.get("V[1]")[0]) <= 200.0
    assert any(m.startswith("sasa_fmu_") for m in sys.modules)  # the FMUs run their embedded copy
    for f in (ref, ctrl, plant):
        f.close()


def test_fem_discretisation_is_selectable_and_outputs_galerkin_coordinates(fmu_dir):
    from sasa.plant import Plant as _Plant
    p = fmu(fmu_dir, "SasaPlant", "fem").init(discretisation=1, fem_modes=6, fem_elements=30,
                                              **{"eta_0[1]": 1e-4})
    markers = [v.start for v in interface("SasaPlant") if v.group == "marker_position"]
    ref = _Plant(table1(), N=4, discretisation="fem", fem_modes=6, fem_elements=30,
                 marker_positions=markers)
    ref.reset(0.0, 0.0, [1e-4, 0, 0, 0], None)
    p.set(**{"V[1]": 100.0})
    for k in range(20):
        p.step(k * 1e-3, 1e-3)
        ref.do_step(np.array([100.0, 0.0]), 1e-3)
    o = ref.outputs()
    assert p.get("theta", "eta[1]", "tip_deflection") == [o["theta"], float(o["eta"][0]),
                                                         o["tip_deflection"]]
    p.close()


def test_fixed_parameters_cannot_change_after_initialisation(fmu_dir):
    p = fmu(fmu_dir, "SasaPlant", "fixed").init()
    p.set(E_b=1.0)
    assert p.slave.getReal([p.vr["E_b"]]) == [68.9e9]
    assert any("E_b (parameter) cannot be set now" in m for s, _, m in p.messages if s == 1)
    p.close()
