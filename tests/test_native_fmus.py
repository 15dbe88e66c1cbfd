"""Native (C) FMUs: interface, standards, semantics, and agreement with the numpy
physics and the pythonfmu FMUs."""
from __future__ import annotations

import dataclasses
import math
import os
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy import read_model_description  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

from sasa.fmi import cbuild  # noqa: E402

pytestmark = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                                reason="no C compiler")


class Fmu:
    """An FMU instance through FMPy's low-level API, with messages collected."""

    def __init__(self, path: Path, tmp: Path, name: str = "inst", params: dict | None = None,
                 start: float = 0.0, init: bool = True):
        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.type = {v.name: v.type for v in self.md.modelVariables}
        if path.is_dir():
            unzip = path
        else:
            unzip = tmp / f"{path.stem}_{name}"
            if not unzip.exists():
                fmpy.extract(str(path), str(unzip))
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=str(unzip),
                               modelIdentifier=self.md.coSimulation.modelIdentifier,
                               instanceName=name)
        import fmpy.fmi2 as f2
        self.messages: list[tuple[int, str]] = []
        self._log = f2.fmi2CallbackLoggerTYPE(
            lambda env, inst, status, cat, msg: self.messages.append((status, msg.decode())))
        self._cb = f2.fmi2CallbackFunctions()
        self._cb.logger = self._log
        self._cb.allocateMemory = f2.defaultCallbacks.allocateMemory
        self._cb.freeMemory = f2.defaultCallbacks.freeMemory
        self.slave.instantiate(loggingOn=True, callbacks=self._cb)
        if init:
            self.initialise(params or {}, start)

    def set(self, name, value):
        t = self.type[name]
        if t == "Real":
            self.slave.setReal([self.vr[name]], [float(value)])
        elif t in ("Integer", "Enumeration"):   # FMI 2.0 sets an Enumeration as an Integer
            self.slave.setInteger([self.vr[name]], [int(value)])
        else:
            self.slave.setBoolean([self.vr[name]], [bool(value)])

    def initialise(self, params: dict, start: float = 0.0):
        self.slave.setupExperiment(startTime=start)
        self.slave.enterInitializationMode()
        for k, v in params.items():
            self.set(k, v)
        self.slave.exitInitializationMode()

    def get(self, names):
        return self.slave.getReal([self.vr[n] for n in names])

    def free(self):
        self.slave.terminate()
        self.slave.freeInstance()


def _native(native_dir: Path, component: str) -> Path:
    return native_dir / f"{component}.fmu"


# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("component", cbuild.NATIVE_COMPONENTS)
def test_validate_and_interface(native_dir, component):
    """fmpy validate is clean, and the variables are the interface description's."""
    from fmpy.validation import validate_fmu
    path = _native(native_dir, component)
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    iface = cbuild.interface(component)
    assert [v.name for v in md.modelVariables] == [s.name for s in iface]
    for vr, (v, spec) in enumerate(zip(md.modelVariables, iface)):
        assert v.valueReference == vr
        want_type = "Enumeration" if spec.items is not None else spec.type
        assert (v.causality, v.variability, v.type) == (spec.causality, spec.variability, want_type)
        if spec.items is not None:   # the integer codes: an <Enumeration> with the interface's items
            assert v.declaredType.name == spec.declared_type
            assert [(i.name, int(i.value)) for i in v.declaredType.items] == list(
                zip(spec.items, spec.range.choices))
        assert v.description == spec.description
        assert v.unit == spec.unit
        if spec.causality != "output":
            start = {"Real": float, "Integer": int,
                     "Boolean": lambda x: x in ("true", "1")}[spec.type](v.start)
            assert start == spec.start or (math.isnan(start) and math.isnan(spec.start))
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    src = md.buildConfigurations[0].sourceFileSets[0].sourceFiles
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
    assert all(f"sources/{f}" in names for f in src)
    assert not any(n.startswith("sources/fmi") and n.endswith("Functions.h") for n in names)


@pytest.mark.parametrize("component", cbuild.NATIVE_COMPONENTS)
def test_binary_depends_on_libm_only(native_dir, component, tmp_path):
    with zipfile.ZipFile(_native(native_dir, component)) as z:
        z.extract(f"binaries/linux64/{component}.so", tmp_path)
    so = tmp_path / "binaries" / "linux64" / f"{component}.so"
    out = subprocess.run(["ldd", str(so)], capture_output=True, text=True, check=True).stdout
    libs = {line.split()[0] for line in out.splitlines() if line.strip()}
    assert "python" not in out
    assert {lib for lib in libs if not lib.startswith(("linux-vdso", "/lib64/ld-linux"))} == \
        {"libm.so.6", "libc.so.6"}, out
    syms = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True,
                          check=True).stdout
    for fn in ("fmi2Instantiate", "fmi2DoStep", "fmi2SetRealInputDerivatives",
               "fmi2GetFMUstate", "fmi2DeSerializeFMUstate", "fmi2GetDerivatives"):
        assert f" T {fn}\n" in syms


# ---------------------------------------------------------------------------------------------
def _trajectory_outputs(profile, amplitude, frequency, start_time, duration, times):
    from sasa.trajectory import Trajectory
    tr = Trajectory(profile=profile, amplitude=amplitude, frequency=frequency,
                    start_time=start_time, duration=duration)
    return [tr(float(t)) for t in times]


@pytest.mark.parametrize("profile", [0, 1, 2])
def test_reference_bit_identical_to_trajectory(native_dir, tmp_path, profile):
    params = dict(profile=profile, amplitude=2e-3, frequency=0.3, start_time=0.4, duration=2.5)
    f = Fmu(_native(native_dir, "SasaReference"), tmp_path, params=params)
    h, t = 0.0137, 0.0
    times, got = [0.0], [tuple(f.get(["theta_d", "theta_d_dot", "theta_d_ddot"]))]
    for _ in range(300):
        f.slave.doStep(t, h)
        t += h
        times.append(t)
        got.append(tuple(f.get(["theta_d", "theta_d_dot", "theta_d_ddot"])))
    f.free()
    want = _trajectory_outputs(profile, 2e-3, 0.3, 0.4, 2.5, times)
    assert got == [tuple(float(x) for x in w) for w in want]
    assert any(g[0] != 0.0 for g in got) and got[0] == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("profile", [0, 1])
def test_voltage_bit_identical_to_the_shell_formula(native_dir, tmp_path, profile):
    params = {"profile": profile, "amplitude[1]": 120.0, "amplitude[2]": -35.5, "frequency": 0.7,
              "start_time": 0.25}
    f = Fmu(_native(native_dir, "SasaVoltage"), tmp_path, params=params)
    h, t = 0.01, 0.0
    for _ in range(200):
        f.slave.doStep(t, h)
        t += h
        got = f.get(["V[1]", "V[2]"])
        amp = np.array([120.0, -35.5])
        if t < 0.25:
            want = [0.0, 0.0]
        elif profile == 0:
            want = amp.tolist()
        else:   # sasa.fmi.shells.VoltageLogic._evaluate
            want = (amp * math.sin(2.0 * math.pi * 0.7 * (t - 0.25))).tolist()
        assert got == want
    f.free()


# ---------------------------------------------------------------------------------------------
def test_invalid_parameter_error_names_range(native_dir, tmp_path):
    f = Fmu(_native(native_dir, "SasaReference"), tmp_path, init=False)
    f.slave.setupExperiment(startTime=0.0)
    f.slave.enterInitializationMode()
    f.set("duration", -1.0)
    with pytest.raises(FMICallException) as e:
        f.slave.exitInitializationMode()
    assert e.value.status == 3   # fmi2Error
    with pytest.raises(FMICallException) as e:   # not initialised: doStep is an error
        f.slave.doStep(0.0, 0.1)
    assert e.value.status == 3
    f.slave.reset()                               # and reset + a valid initialisation work
    f.initialise({"profile": 1, "amplitude": 0.5})
    f.slave.doStep(0.0, 0.1)
    assert f.get(["theta_d"]) == [0.5]
    f.free()


def test_invalid_parameter_message(native_dir, tmp_path):
    """The logged message names the parameter and its range (run in a subprocess to capture the
    FMPy logger output)."""
    code = f"""
import fmpy
from fmpy.fmi2 import FMU2Slave
from fmpy import read_model_description
p = {str(_native(native_dir, 'SasaReference'))!r}
md = read_model_description(p)
d = fmpy.extract(p)
s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier='SasaReference', instanceName='r1')
s.instantiate(loggingOn=True)
s.setupExperiment(startTime=0.0)
s.enterInitializationMode()
s.setInteger([3], [7])
try:
    s.exitInitializationMode()
except Exception as e:
    print('STATUS', e.status)
s.freeInstance()
"""
    import sys
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    out = r.stdout + r.stderr
    assert "STATUS 3" in out
    assert "invalid parameter profile = 7: allowed one of 0 (sine), 1 (step), 2 (smooth" in out


def test_fmu_state_rollback_and_serialize_bit_identical(native_dir, tmp_path):
    f = Fmu(_native(native_dir, "SasaReference"), tmp_path, params={"profile": 0, "frequency": 1.3})
    names = ["theta_d", "theta_d_dot", "theta_d_ddot"]
    f.slave.doStep(0.0, 0.1)
    s = f.slave.getFMUstate()
    ser = f.slave.serializeFMUstate(s)
    f.slave.doStep(0.1, 0.1)
    after = f.get(names)
    f.slave.doStep(0.2, 0.3)
    f.slave.setFMUstate(s)
    f.slave.doStep(0.1, 0.1)
    assert f.get(names) == after
    s2 = f.slave.deSerializeFMUstate(ser)
    f.slave.setFMUstate(s2)
    f.slave.doStep(0.1, 0.1)
    assert f.get(names) == after
    f.slave.freeFMUstate(s)
    f.slave.freeFMUstate(s2)
    f.free()


def test_many_instances_are_independent(native_dir, tmp_path):
    fs = [Fmu(_native(native_dir, "SasaReference"), tmp_path, name="i",
              params={"profile": 1, "amplitude": float(k)}) for k in range(5)]
    for f in fs:
        f.slave.doStep(0.0, 0.1)
    assert [f.get(["theta_d"])[0] for f in fs] == [0.0, 1.0, 2.0, 3.0, 4.0]
    for f in fs:
        f.free()


@pytest.mark.parametrize("component", ["SasaReference"])
def test_compiled_from_sources_gives_the_same_results(native_dir, tmp_path, component):
    """Remove binaries/, let FMPy compile sources/ (no preprocessor definitions), compare."""
    import os
    import sys
    os.environ["PATH"] = str(Path(sys.executable).parent) + os.pathsep + os.environ["PATH"]  # pip's cmake
    if shutil.which("cmake") is None:
        pytest.skip("no cmake")
    src = _native(native_dir, component)
    stripped = tmp_path / f"{component}_from_sources"
    fmpy.extract(str(src), str(stripped))
    shutil.rmtree(stripped / "binaries")
    md = read_model_description(str(stripped))
    assert md.buildConfigurations[0].sourceFileSets[0].preprocessorDefinitions == []
    from fmpy.build import build_platform_binary
    build_platform_binary(stripped)
    assert (stripped / "binaries" / "linux64" / f"{component}.so").exists()
    params = {"profile": 2, "amplitude": 1e-3, "duration": 3.0}
    res = []
    for path in (src, stripped):
        f = Fmu(path, tmp_path, name=f"c{len(res)}", params=params)
        out = []
        t = 0.0
        for _ in range(100):
            f.slave.doStep(t, 0.05)
            t += 0.05
            out.append(f.get(["theta_d", "theta_d_dot", "theta_d_ddot"]))
        f.free()
        res.append(out)
    assert res[0] == res[1]


# ---------------------------------------------------------------------------------------------
# SasaPlant
PLANT_OUTPUTS = (["theta", "theta_dot"] + [f"eta[{j}]" for j in range(1, 5)]
                 + [f"eta_dot[{j}]" for j in range(1, 5)] + ["tip_deflection"]
                 + [f"marker_deflection[{k}]" for k in range(1, 7)] + ["root_strain",
                                                                       "angular_momentum"])


def _galerkin_from_binary(native_dir, tmp_path, params, N=4):
    """The C Galerkin matrices (sasa_galerkin in the plant's binary) for SasaParams params."""
    import ctypes as C
    with zipfile.ZipFile(_native(native_dir, "SasaPlant")) as z:
        z.extract("binaries/linux64/SasaPlant.so", tmp_path)
    lib = C.CDLL(str(tmp_path / "binaries" / "linux64" / "SasaPlant.so"))
    MP, MM = 16, 64
    names = "l w t_b t_p E_b E_p rho_b rho_p d31 r J_theta mu V_max".split()

    class P(C.Structure):
        _fields_ = [(k, C.c_double) for k in names] + [
            ("n_patch", C.c_int), ("patch_start", C.c_double * MP), ("patch_end", C.c_double * MP),
            ("n_mass", C.c_int), ("mass_pos", C.c_double * MM), ("mass", C.c_double * MM),
            ("m_b_override", C.c_double), ("literal", C.c_int), ("bearing_friction", C.c_double)]
    DP = C.POINTER(C.c_double)

    class G(C.Structure):
        _fields_ = ([("N", C.c_int), ("n_patch", C.c_int)]
                    + [(k, DP) for k in "A B D_f E C Phi c".split()] + [("J0", C.c_double)])
    p = P()
    for k in names + ["bearing_friction"]:
        setattr(p, k, getattr(params, k))
    p.n_patch = len(params.patches)
    for i, q in enumerate(params.patches):
        p.patch_start[i], p.patch_end[i] = q.start, q.end
    p.n_mass = len(params.point_masses)
    for i, q in enumerate(params.point_masses):
        p.mass_pos[i], p.mass[i] = q.position, q.mass
    p.m_b_override = params.m_b_override or 0.0
    p.literal = params.actuator == "literal"
    n = p.n_patch
    arrs = {k: np.zeros(s) for k, s in dict(A=N * N, B=N * N, D_f=N * N, E=N * N, C=N,
                                             Phi=N * n, c=n).items()}
    g = G(N=N, n_patch=n, **{k: a.ctypes.data_as(DP) for k, a in arrs.items()})
    assert lib.sasa_galerkin(C.byref(p), C.byref(g)) == 0
    return arrs, g.J0


@pytest.mark.parametrize("preset", ["table1", "testbed", "literal"])
def test_plant_galerkin_matrices_match_numpy(native_dir, tmp_path, preset):
    """The C assembly (comparison functions, Gauss-Legendre quadrature, centrifugal tension,
    point masses) reproduces sasa.galerkin.galerkin_model to round-off."""
    from sasa.galerkin import galerkin_model
    from sasa.params import table1, testbed
    params = {"table1": table1(), "testbed": testbed(),
              "literal": table1(actuator="literal", r=0.02, bearing_friction=1e-7)}[preset]
    model = galerkin_model(params, 4)
    arrs, J0 = _galerkin_from_binary(native_dir, tmp_path, params)
    for k in ("A", "B", "D_f", "E", "C", "Phi", "c"):
        ref = getattr(model, k).reshape(-1)
        assert np.max(np.abs(arrs[k] - ref)) <= 1e-14 * np.max(np.abs(ref)), k
    assert abs(J0 - model.J0) <= 1e-14 * model.J0


def _plant(native_dir, tmp_path, params=None, name="p"):
    return Fmu(_native(native_dir, "SasaPlant"), tmp_path, name=name, params=params or {})


@pytest.mark.parametrize("h,ramp,clamped", [(0.01, False, False), (5e-5, False, False),
                                            (0.01, True, False), (0.003, False, True)])
def test_plant_matches_numpy_plant(native_dir, tmp_path, h, ramp, clamped):
    """Open loop against sasa.plant.Plant (numpy + stepper kernel). The open-loop attitude is
    ill-conditioned: perturbing A and C by 2 ulps moves theta by 6e-12 rad after 2 s at 10 ms
    (measured with the numpy plant alone), so theta is compared to 1e-10 rad here; the closed-loop
    agreement is tested below."""
    from sasa.params import table1
    from sasa.plant import Plant
    f = _plant(native_dir, tmp_path, {"eta_0[1]": 1e-5, "theta_dot_0": 1e-4, "clamped": clamped},
               name=f"p{h}{ramp}{clamped}")
    p = Plant(table1(), 4, clamped=clamped)
    p.reset(0.0, 1e-4, [1e-5, 0, 0, 0], None)
    t = 0.0
    for _ in range(int(round(1.0 / h))):
        V = np.array([100.0 * math.sin(3.0 * t), -40.0])
        R = np.array([300.0 * math.cos(3.0 * t), 5.0]) if ramp else None
        f.slave.setReal([f.vr["V[1]"], f.vr["V[2]"]], V.tolist())
        if ramp:
            f.slave.setRealInputDerivatives([f.vr["V[1]"], f.vr["V[2]"]], [1, 1], R.tolist())
        f.slave.doStep(t, h)
        p.do_step(V, h, R)
        t += h
    got = np.array(f.get(PLANT_OUTPUTS))
    want = p.output_vector()
    f.free()
    assert abs(got[0] - want[0]) <= 1e-10
    scale = np.maximum(np.abs(want), 1e-12)
    assert np.all(np.abs(got - want) <= 1e-6 * scale), np.abs(got - want) / scale
    if clamped:
        assert got[0] == want[0] == 0.0     # theta held (theta_dot keeps its start value, as in numpy)


def test_plant_nonfinite_input_and_rollback(native_dir, tmp_path):
    f = _plant(native_dir, tmp_path, {"eta_0[2]": 2e-6})
    vV = [f.vr["V[1]"], f.vr["V[2]"]]
    f.slave.setReal(vV, [50.0, 0.0])
    f.slave.doStep(0.0, 0.01)
    state = f.slave.getFMUstate()
    ser = f.slave.serializeFMUstate(state)
    before = f.get(PLANT_OUTPUTS)
    f.slave.setReal(vV, [float("nan"), 0.0])
    with pytest.raises(FMICallException) as e:
        f.slave.doStep(0.01, 0.01)
    assert e.value.status == 3
    assert f.get(PLANT_OUTPUTS) == before
    assert any("non-finite input V[1]" in m for _, m in f.messages)
    f.slave.setReal(vV, [50.0, -20.0])
    f.slave.doStep(0.01, 0.01)
    f.slave.doStep(0.02, 0.0137)
    after = f.get(PLANT_OUTPUTS)
    f.slave.setFMUstate(state)
    assert f.get(PLANT_OUTPUTS) == before
    f.slave.setReal(vV, [50.0, -20.0])
    f.slave.doStep(0.01, 0.01)
    f.slave.doStep(0.02, 0.0137)
    assert f.get(PLANT_OUTPUTS) == after            # bit-identical rollback
    s2 = f.slave.deSerializeFMUstate(ser)
    g = _plant(native_dir, tmp_path, name="other")  # another instance, restored from the bytes
    g.slave.setFMUstate(s2)
    g.slave.setReal(vV, [50.0, -20.0])
    g.slave.doStep(0.01, 0.01)
    g.slave.doStep(0.02, 0.0137)
    assert g.get(PLANT_OUTPUTS) == after
    for s in (state, s2):
        f.slave.freeFMUstate(s)
    f.free()
    g.free()


@pytest.mark.parametrize("name,value,text", [
    ("patch_end[1]", 0.5, "invalid parameter patch_end[1] = 0.5: allowed <= l = 0.297 m"),
    ("patch_start[2]", 0.05, "allowed no overlap with patches[1]"),
    ("J_theta", 0.0, "invalid parameter J_theta = 0: allowed finite, > 0 kg.m2"),
    ("marker_position[3]", 0.4, "invalid parameter marker_position[3] = 0.4"),
    ("d31", 0.0, "d31 = 0.0: allowed a finite non-zero value"),
])
def test_plant_invalid_parameter(native_dir, tmp_path, name, value, text):
    f = Fmu(_native(native_dir, "SasaPlant"), tmp_path, name="bad", init=False)
    f.slave.setupExperiment(startTime=0.0)
    f.slave.enterInitializationMode()
    f.set(name, value)
    with pytest.raises(FMICallException) as e:
        f.slave.exitInitializationMode()
    assert e.value.status == 3
    assert any(text in m for _, m in f.messages), f.messages
    f.slave.reset()
    f.initialise({})
    f.slave.doStep(0.0, 0.01)
    f.free()


def test_plant_reset_restarts(native_dir, tmp_path):
    f = _plant(native_dir, tmp_path, {"theta_dot_0": 1e-3})
    f.slave.doStep(0.0, 0.1)
    first = f.get(PLANT_OUTPUTS)
    f.slave.reset()
    f.initialise({"theta_dot_0": 1e-3})
    f.slave.doStep(0.0, 0.1)
    assert f.get(PLANT_OUTPUTS) == first
    f.free()


# ---------------------------------------------------------------------------------------------
# SasaController
CTRL_INPUTS = (["theta", "theta_dot"] + [f"eta[{j}]" for j in range(1, 5)]
               + [f"eta_dot[{j}]" for j in range(1, 5)] + ["theta_d", "theta_d_dot", "theta_d_ddot"])
CTRL_OUTPUTS = (["V[1]", "V[2]"] + [f"tau[{j}]" for j in range(1, 5)]
                + ["theta_r_dot", "s_theta", "lyapunov"])


@pytest.mark.parametrize("drive,delta,metric", [((True, False), 0.5, 0), ((True, True), 0.0, 0),
                                                ((False, True), 1.0, 0), ((True, False), 0.5, 1),
                                                ((True, True), 1.0, 1)])
def test_controller_matches_numpy_law(native_dir, tmp_path, drive, delta, metric):
    """Law (Eqs. 34-35, 66-67), allocation and clipping (63-65) and the exact advance of eta_r
    against sasa.control.SasaController over a sequence of inputs; metric 1: the
    mass-weighted Eq. 66 and allocation."""
    from sasa.control import SasaController
    from sasa.galerkin import galerkin_model
    from sasa.params import ControlGains, table1
    params = {"delta": delta, "drive[1]": drive[0], "drive[2]": drive[1], "lambda_theta": 2.0,
              "V_max": 150.0, "metric": metric, "sample_period": 0.0}     # the continuous law
    f = Fmu(_native(native_dir, "SasaController"), tmp_path, name=f"c{drive}{delta}{metric}",
            params=params)
    ctl = SasaController(galerkin_model(table1(), 4), ControlGains(2.0, 0.5, 0.5, delta),
                         list(drive), 150.0, metric=("euclidean", "mass")[metric])
    rng = np.random.default_rng(3)
    t, h = 0.0, 0.002
    saturated_seen = False
    for k in range(300):
        u = np.concatenate([[1e-3 * math.sin(t), 2e-3 * math.cos(t)], 3e-5 * rng.standard_normal(4),
                            1e-3 * rng.standard_normal(4), [1e-3, 0.0, 0.0]])
        if k % 50 == 49:
            u[1] = 0.5     # a large rate error: the voltages clip
        f.slave.setReal([f.vr[n] for n in CTRL_INPUTS], u.tolist())
        got = np.array(f.get(CTRL_OUTPUTS))
        sat = f.slave.getBoolean([f.vr["saturated"]])[0]
        out = ctl.compute(u[0], u[1], u[2:6], u[6:10], u[10], u[11], u[12])
        want = np.concatenate([out.V, out.tau, [out.theta_r_dot, out.s_theta, out.lyapunov]])
        scale = np.maximum(np.abs(want), 1e-14)
        assert np.all(np.abs(got - want) <= 1e-9 * scale), (k, got, want)
        assert bool(sat) == out.saturated
        saturated_seen |= out.saturated
        f.slave.doStep(t, h)
        ctl.advance(h)
        t += h
    assert saturated_seen
    f.free()


def test_controller_feedthrough_and_nonfinite(native_dir, tmp_path):
    f = Fmu(_native(native_dir, "SasaController"), tmp_path, name="ft")
    vr = f.vr
    f.slave.setReal([vr["theta_d"]], [1e-3])
    v1 = f.get(["V[1]"])[0]
    assert v1 != 0.0                       # direct feedthrough
    f.slave.setReal([vr["theta"]], [float("nan")])
    assert math.isnan(f.get(["V[1]"])[0])
    with pytest.raises(FMICallException) as e:
        f.slave.doStep(0.0, 1e-3)
    assert e.value.status == 3
    f.slave.setReal([vr["theta"]], [0.0])
    assert f.get(["V[1]"])[0] == v1        # state unchanged by the rejected step
    f.free()


# ---------------------------------------------------------------------------------------------
# Closed loop against the pythonfmu FMUs (the master, both algorithms)
ROOT = Path(__file__).resolve().parents[1]


def _run(scenario: str, build_dir: Path, horizon: float):
    import dataclasses
    from sasa.cosim.master import Cosimulation
    from sasa.cosim.scenario import load_scenario
    sc = load_scenario(ROOT / "scenarios" / scenario, build_dir=build_dir)
    n = round(horizon / sc.step)
    sc = dataclasses.replace(sc, stop=sc.start + n * sc.step, n_steps=n)
    r = Cosimulation(sc, progress=False).run()
    assert r.ok, r.error
    assert all(str(i.fmu).startswith(str(build_dir)) for i in sc.instances.values()) \
        if isinstance(sc.instances, dict) else True
    return r


def test_gauss_seidel_paper_slew_agrees_with_pythonfmu(native_dir, fmu_dir):
    """Paper slew (configuration 1, delta 0.5) at 5e-5 s, Gauss-Seidel, first 3 s: theta within
    1e-12 rad of the pythonfmu FMUs. Measured over the whole 10 s slew
    (benchmarks/agreement_native.py, docs/measurements/native-vs-pythonfmu-agreement.md):
    1.2e-13 rad; 1.57e-11 without the plant's momentum projection and its Al-Mohy-Higham matrix
    exponential (1.5e-12 over 2 s, 4.1e-12 over 4 s)."""
    a = _run("paper/slewing_cfg1_delta0.5.toml", fmu_dir, 3.0)
    b = _run("paper/slewing_cfg1_delta0.5.toml", native_dir, 3.0)
    assert np.array_equal(a.column("time"), b.column("time"))
    assert np.max(np.abs(a.column("plant.theta") - b.column("plant.theta"))) <= 1e-12
    assert np.max(np.abs(a.column("plant.theta"))) > 8e-4     # the slew moved the bus


def _run_implicit(build_dir: Path, horizon: float, **options):
    import tomllib
    path = ROOT / "scenarios" / "stiff" / "tracking_cfg1_delta0.5.toml"
    doc = tomllib.loads(path.read_text())
    doc["simulation"]["stop"] = horizon
    doc["simulation"]["options"] = {**doc["simulation"].get("options", {}), **options}
    return _run_doc(doc, build_dir, path)


@pytest.mark.parametrize("tol,bound", [(None, 1e-12), (1e-6, 1e-9)])
def test_implicit_master_tracking_agrees_with_pythonfmu(native_dir, fmu_dir, tol, bound):
    """Implicit master (voltage ramps through fmi2SetRealInputDerivatives, adaptive substeps,
    FMU-state rollback), 10 ms macro step, first 10 s of the stiff tracking scenario, whose
    coupling is solved to 1e-10 V: the two kinds agree to 1e-12 rad (measured 7.1e-14; 4.2e-12
    before the plant's momentum projection). At the master's default tolerance 1e-6 V each kind
    stops its Newton iteration at a different iterate, 2.0e-10 rad apart (bound 1e-9)."""
    opts = {} if tol is None else {"tol": tol}
    a, b = _run_implicit(fmu_dir, 10.0, **opts), _run_implicit(native_dir, 10.0, **opts)
    assert np.array_equal(a.column("time"), b.column("time"))
    assert np.max(np.abs(a.column("plant.theta") - b.column("plant.theta"))) <= bound
    assert np.max(np.abs(a.column("plant.theta"))) > 5e-4


# ---------------------------------------------------------------------------------------------
# Other importers, with no Python in the FMUs: the C host (no LD_PRELOAD, no PYTHONPATH), libcosim
INTEROP = ROOT / "scenarios" / "interop" / "slew_100hz_jacobi.toml"
INTEROP_NAMES = ["plant.theta", "plant.theta_dot", "plant.tip_deflection", "controller.V[1]",
                 "reference.theta_d"]


@pytest.fixture(scope="module")
def native_master_run(native_dir):
    from sasa.cosim.master import run_scenario
    from sasa.cosim.scenario import load_scenario
    sc = load_scenario(INTEROP, build_dir=native_dir)
    r = run_scenario(sc, progress=False)
    assert r.ok, r.error
    return sc, r


def test_c_host_runs_native_fmus_without_python(native_master_run, tmp_path):
    from sasa.interop.chost import build_host, write_plan
    from sasa.cosim.results import read_csv
    sc, r = native_master_run
    exe = build_host(tmp_path / "sasa_host")
    plan = write_plan(sc, tmp_path / "work")
    env = {"PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1"}     # no LD_PRELOAD, no PYTHONPATH
    out = tmp_path / "c_host.csv"
    p = subprocess.run([str(exe), str(plan), str(out)], capture_output=True, text=True, env=env,
                       timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    columns, data = read_csv(out)
    assert columns == r.columns
    for name in INTEROP_NAMES:
        k = columns.index(name)
        assert np.array_equal(data[:, k], r.column(name)), name     # bit-equal to the master


def test_libcosim_runs_native_fmus(native_master_run, native_dir, tmp_path):
    pytest.importorskip("libcosimpy")
    import sys
    from sasa.cosim.results import read_csv
    sc, r = native_master_run
    out = tmp_path / "libcosim.csv"
    env = {"PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1"}
    p = subprocess.run([sys.executable, "-m", "sasa.interop.libcosim", str(INTEROP), "--build-dir",
                        str(native_dir), "-o", str(out)], capture_output=True, text=True, env=env,
                       timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    columns, data = read_csv(out)
    k = columns.index("plant.theta")
    # libcosim's time points k * 1e7 ns differ from k * 0.01 s in the last bit (test_interop.py);
    # it initialises inside its first step: row 0 is not compared
    assert np.max(np.abs(data[1:, k] - r.column("plant.theta")[1:])) < 1e-12


# ecospy (the Ecos engine; PyPI wheel; needs libtbb12 and executable bits on its bundled programs)
_ECOS_SCRIPT = '''
import sys, numpy as np
from ecospy import EcosSimulation, EcosSimulationStructure
from sasa.cosim.scenario import load_scenario
from sasa.interop.compat import integer_coded_copy
sc = load_scenario(sys.argv[1], build_dir=sys.argv[2])
ss = EcosSimulationStructure()
params = {}
for name, inst in sc.instances.items():
    # Ecos ignores FMI 2.0 Enumerations (reference.profile): the integer-coded copy
    ss.add_model(name, str(integer_coded_copy(inst.fmu)))
    params.update({f"{name}::{k}": v for k, v in inst.parameters.items()})
for c in sc.connections:
    ss.make_real_connection(f"{c.src}::{c.src_var}", f"{c.dst}::{c.dst_var}")
ss.add_parameter_set("initial", params)
sim = EcosSimulation(step_size=sc.step, structure=ss)
sim.init(parameter_set="initial")
th = [sim.get_real("plant::theta")]
for k in range(sc.n_steps):
    sim.step()
    th.append(sim.get_real("plant::theta"))
sim.terminate()
np.save(sys.argv[3], np.array(th))
'''


def _ecos_binaries():
    ecospy = pytest.importorskip("ecospy")
    d = Path(ecospy.__file__).parent / "binaries"
    import ctypes.util
    if ctypes.util.find_library("tbb") is None and not Path("/lib/x86_64-linux-gnu/libtbb.so.12").exists():
        pytest.skip("ecospy needs libtbb12 (apt-get install -y libtbb12)")
    for exe in ("ecos", "proxyfmu"):
        p = d / exe
        if p.exists() and not os.access(p, os.X_OK):
            p.chmod(0o755)
    return d


def test_ecospy_api_runs_native_fmus(native_master_run, native_dir, tmp_path):
    """Ecos through ecospy's Python API (its own FMI import, fmi4c), in a child process with no
    PYTHONPATH to the FMUs: theta within 1e-12 rad of the master (measured 1.1e-13)."""
    import sys
    _ecos_binaries()
    sc, r = native_master_run
    script = tmp_path / "ecos_run.py"
    script.write_text(_ECOS_SCRIPT)
    out = tmp_path / "theta.npy"
    p = subprocess.run([sys.executable, str(script), str(INTEROP), str(native_dir), str(out)],
                       capture_output=True, text=True, timeout=300,
                       env={"PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1"})
    assert p.returncode == 0, p.stderr[-3000:]
    theta = np.load(out)
    assert theta.shape == r.column("plant.theta").shape
    assert np.max(np.abs(theta - r.column("plant.theta"))) < 1e-12


def test_ecos_command_runs_native_fmus(native_dir, tmp_path):
    """The `ecos` command-line host (which segfaults on pythonfmu FMUs without a preloaded
    libpython) runs an SSP package of the native FMUs to the end and writes its CSV. (It does
    not apply the package's inline ParameterBindings, so the values are not compared. Its SSP
    parser knows no ssv:Enumeration: the package is exported with --integer-codes.)"""
    import sys
    d = _ecos_binaries()
    ssp = tmp_path / "slew.ssp"
    p = subprocess.run([sys.executable, "-m", "sasa.cli", "export-ssp", str(INTEROP), "--build-dir",
                        str(native_dir), "-o", str(ssp), "--integer-codes"], capture_output=True,
                       text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    p = subprocess.run([str(d / "ecos"), "simulate", "--path", str(ssp), "--stepSize", "0.01",
                        "--stopTime", "10", "-l", "err"], capture_output=True, text=True,
                       timeout=300, cwd=tmp_path, env={"PATH": "/usr/bin:/bin"})
    assert p.returncode == 0, (p.returncode, p.stderr[-2000:])
    rows = (tmp_path / "slew.csv").read_text().splitlines()
    assert len(rows) == 1002 and "plant::theta[REAL]" in rows[0]


# ---------------------------------------------------------------------------------------------
# SasaMarkers
@pytest.mark.parametrize("latency,cutoff,h", [(0, 0.0, 0.01), (3, 40.0, 0.01), (1, 10.0, 0.004)])
def test_markers_match_numpy_estimator(native_dir, tmp_path, latency, cutoff, h):
    """Eq. 71 least squares, difference rates, low-pass and latency against
    sasa.sensing.MarkerEstimator with the shell's sampling rule (samples at t0 + k T_s)."""
    from sasa.fmi.interface import default_marker_positions
    from sasa.sensing import MarkerEstimator
    f = Fmu(_native(native_dir, "SasaMarkers"), tmp_path, name=f"m{latency}{cutoff}{h}",
            params={"latency": latency, "cutoff": cutoff})
    pos = default_marker_positions(6, 0.297)
    est = MarkerEstimator(pos, 4, 0.297, sample_period=0.01, latency=latency, cutoff=cutoff)
    names = ["theta", "theta_dot"] + [f"eta[{j}]" for j in range(1, 5)] + \
            [f"eta_dot[{j}]" for j in range(1, 5)]
    ins = ["theta_true"] + [f"marker_deflection[{k}]" for k in range(1, 7)]
    rng = np.random.default_rng(1)
    t = 0.0
    u = np.concatenate([[1e-3], 1e-4 * rng.standard_normal(6)])
    f.slave.setReal([f.vr[n] for n in ins], u.tolist())
    est.reset()
    want = est.sample(u[0], u[1:]).vector()
    assert np.allclose(f.get(names), want, rtol=1e-12, atol=1e-18)
    for _ in range(200):
        u = np.concatenate([[1e-3 * math.cos(3 * t)], 1e-4 * rng.standard_normal(6)])
        f.slave.setReal([f.vr[n] for n in ins], u.tolist())
        f.slave.doStep(t, h)
        while est.n_samples * 0.01 <= t + h + 1e-9 * 0.01:
            want = est.sample(u[0], u[1:]).vector()
        t += h
        got = np.array(f.get(names))
        assert np.allclose(got, want, rtol=1e-11, atol=1e-15), (got, want)
    f.free()


def test_markers_noise_is_fixed_at_build(native_dir, tmp_path):
    f = Fmu(_native(native_dir, "SasaMarkers"), tmp_path, name="noise", init=False)
    f.slave.enterInitializationMode()
    with pytest.raises(FMICallException) as e:
        f.set("noise_std", 1e-5)
    assert e.value.status == 3
    assert any("fixed at build" in m and "sasa build" in m for _, m in f.messages)
    f.free()


@pytest.mark.parametrize("component,name,value,words", [
    ("SasaController", "design_model", 1, ["design_model = 1 (fem)", "fixed at build", "sasa build"]),
    ("SasaController", "metric", 2, ["metric = 2 (pullback)", "fixed at build", "sasa build"]),
    ("SasaMarkers", "basis", 1, ["basis = 1 (fem)", "fixed at build", "sasa build"]),
])
def test_design_model_metric_and_basis_are_fixed_at_build(native_dir, tmp_path, component, name,
                                                          value, words):
    """What the native FMUs cannot compute (the FE eigen-analysis, the pullback metric)
    is refused with fmi2Error and a message naming `sasa build`, as the native plant's
    discretisation = fem; the instance stays the paper's Galerkin/Euclidean one."""
    f = Fmu(_native(native_dir, component), tmp_path, name=f"fixed_{name}", init=False)
    f.slave.setupExperiment(startTime=0.0)
    f.slave.enterInitializationMode()
    with pytest.raises(FMICallException) as e:
        f.set(name, value)
    assert e.value.status == 3
    msgs = [m for _, m in f.messages]
    assert any(all(w in m for w in words) for m in msgs), msgs
    f.set(name, 0)                        # the default is accepted
    f.slave.exitInitializationMode()
    f.slave.doStep(0.0, 0.01)
    f.free()


@pytest.mark.parametrize("component,name,value", [("SasaController", "metric", 3),
                                                   ("SasaController", "design_model", 2),
                                                   ("SasaMarkers", "basis", 2)])
def test_new_codes_out_of_range_are_an_error_naming_the_range(native_dir, tmp_path, component,
                                                              name, value):
    f = Fmu(_native(native_dir, component), tmp_path, name=f"range_{name}", init=False)
    f.slave.setupExperiment(startTime=0.0)
    f.slave.enterInitializationMode()
    f.set(name, value)
    with pytest.raises(FMICallException) as e:
        f.slave.exitInitializationMode()
    assert e.value.status == 3
    msgs = [m for _, m in f.messages]
    assert any(f"invalid parameter {name} = {value}" in m and "0 (euclidean" in m
               if name == "metric" else f"invalid parameter {name} = {value}" in m
               and "1 (fem" in m for m in msgs), msgs
    f.free()


# ---------------------------------------------------------------------------------------------
# FMI 3.0: the same model files over fmi3_layer.c
@pytest.mark.parametrize("component", cbuild.NATIVE_COMPONENTS)
def test_fmi3_validate_interface_and_binary(native_dir, component, tmp_path):
    from fmpy.validation import validate_fmu
    from sasa.fmi.interface import fmi3_variables
    path = native_dir / "fmi3" / f"{component}.fmu"
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    vars3 = fmi3_variables(cbuild.interface(component))
    assert [v.name for v in md.modelVariables] == [v.name for v in vars3] + ["time"]
    assert [v.valueReference for v in md.modelVariables] == list(range(len(vars3) + 1))
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
        z.extract(f"binaries/x86_64-linux/{component}.so", tmp_path)
    assert "sources/buildDescription.xml" in names
    out = subprocess.run(["ldd", str(tmp_path / "binaries" / "x86_64-linux" / f"{component}.so")],
                         capture_output=True, text=True, check=True).stdout
    assert "python" not in out and "libm.so.6" in out


@pytest.mark.parametrize("scenario,horizon", [("paper/slewing_cfg1_delta0.5.toml", 0.2),
                                              ("stiff/tracking_cfg1_delta0.5.toml", 3.0)])
def test_fmi3_bit_identical_to_fmi2(native_dir, scenario, horizon):
    """The master with the native FMI 3.0 FMUs and with the native FMI 2.0 FMUs: every recorded
    column bit-identical (Gauss-Seidel at 5e-5 s, and the implicit master)."""
    a = _run(scenario, native_dir, horizon)
    b = _run(scenario, native_dir / "fmi3", horizon)
    assert a.columns == b.columns
    for c in a.columns:
        assert np.array_equal(a.column(c), b.column(c)), c


def test_fmi3_compiled_from_build_description(native_dir, tmp_path):
    """Remove binaries/, FMPy builds the FMI 3.0 plant from sources/buildDescription.xml,
    results bit-identical to the shipped binary."""
    import sys
    from fmpy import simulate_fmu
    os.environ["PATH"] = str(Path(sys.executable).parent) + os.pathsep + os.environ["PATH"]
    if shutil.which("cmake") is None:
        pytest.skip("no cmake")
    src = native_dir / "fmi3" / "SasaPlant.fmu"
    d = tmp_path / "plant3"
    fmpy.extract(str(src), str(d))
    shutil.rmtree(d / "binaries")
    from fmpy.build import build_platform_binary
    build_platform_binary(d)
    kw = dict(stop_time=0.5, output_interval=0.01, start_values={"eta_0": [1e-5, 0, 0, 0]},
              output=["theta", "tip_deflection"])
    r1 = simulate_fmu(str(src), **kw)
    r2 = simulate_fmu(str(d), **kw)
    assert np.array_equal(r1["tip_deflection"], r2["tip_deflection"])
    assert np.max(np.abs(r1["tip_deflection"])) > 1e-6


# ---------------------------------------------------------------------------------------------
# valgrind memcheck over the FMI 2.0 lifecycle (tests/native/lifecycle.c)
_LIFECYCLE = {   # a Real input (or None), a Real parameter and an invalid value of it
    "SasaReference": (None, "duration", -1.0),
    "SasaVoltage": (None, "frequency", -1.0),
    "SasaPlant": ("V[1]", "patch_end[1]", 0.5),
    "SasaController": ("theta", "K_theta", 0.0),
    "SasaMarkers": ("theta_true", "sample_period", 0.0),
    "SasaIntegralController": ("theta", "ki", 0.0),
    "SasaRobustController": ("theta", "bandwidth", 0.0),
}


@pytest.mark.serial
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="no valgrind")
@pytest.mark.parametrize("component", cbuild.NATIVE_COMPONENTS)
def test_valgrind_lifecycle(native_dir, tmp_path, component):
    exe = tmp_path / "lifecycle"
    subprocess.run([*cbuild.compiler(), "-O1", "-g", "-std=c99", "-D_GNU_SOURCE",
                    "-I", str(cbuild.fmi_headers()), str(ROOT / "tests" / "native" / "lifecycle.c"),
                    "-ldl", "-lm", "-o", str(exe)], check=True)
    d = tmp_path / component
    fmpy.extract(str(_native(native_dir, component)), str(d))
    md = read_model_description(str(d))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    inp, par, bad = _LIFECYCLE[component]
    p = subprocess.run(["valgrind", "--error-exitcode=9", "--leak-check=full",
                        "--errors-for-leak-kinds=definite", str(exe),
                        str(d / "binaries" / "linux64" / f"{component}.so"), md.guid,
                        str(vr[inp] if inp else -1), str(vr[par]), repr(bad)],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-4000:]
    assert "lifecycle ok" in p.stdout
    assert "ERROR SUMMARY: 0 errors" in p.stderr


def test_crosscheck_accepts_native_fmus(native_dir, native_master_run, tmp_path):
    """`sasa crosscheck` with the native FMUs: the package re-simulates from its files alone
    (FMPy) to the same references, and the plant reference equals the master's closed loop."""
    from sasa.cli import main
    from sasa.interop.crosscheck import read_cc_csv, simulate_from_files
    _, r = native_master_run
    assert main(["crosscheck", "--out", str(tmp_path), "--build-dir", str(native_dir),
                 "--scenario", str(INTEROP)]) == 0
    dirs = sorted((tmp_path / "fmus" / "2.0" / "cs" / "linux64" / "sasa").glob("*/*"))
    assert [d.name for d in dirs] == ["SasaController", "SasaPlant", "SasaReference"]
    for d in dirs:
        names, ref = read_cc_csv(d / f"{d.name}_ref.csv")
        again_names, again = simulate_from_files(d)
        assert again_names == names and np.array_equal(again, ref)
    names, ref = read_cc_csv(dirs[1] / "SasaPlant_ref.csv")
    assert np.max(np.abs(ref[:, names.index("theta")] - r.column("plant.theta"))) < 1e-12


def test_other_sizes_plant_matches_numpy(tmp_path):
    """Built with N = 3, n = 3, M = 4 (sizes fixed at build, as for the pythonfmu FMUs)."""
    from sasa.fmi.interface import default_marker_positions, default_patches
    from sasa.params import Patch, table1
    from sasa.plant import Plant
    path = cbuild.build_native_fmu("SasaPlant", tmp_path / "sizes", N=3, n=3, M=4)
    f = Fmu(path, tmp_path, name="sizes", params={"eta_0[1]": 1e-5})
    pat = default_patches(3, 0.297)
    p = Plant(table1(patches=tuple(Patch(a, b) for a, b in pat)), 3,
              marker_positions=default_marker_positions(4, 0.297))
    p.reset(0.0, 0.0, [1e-5, 0.0, 0.0], None)
    t = 0.0
    for _ in range(100):
        V = [30.0 * math.sin(5.0 * t), -10.0, 20.0]
        f.slave.setReal([f.vr[f"V[{i}]"] for i in (1, 2, 3)], V)
        f.slave.doStep(t, 0.01)
        p.do_step(np.array(V), 0.01)
        t += 0.01
    names = (["theta", "theta_dot"] + [f"eta[{j}]" for j in (1, 2, 3)] + [f"eta_dot[{j}]" for j in (1, 2, 3)]
             + ["tip_deflection"] + [f"marker_deflection[{k}]" for k in (1, 2, 3, 4)]
             + ["root_strain", "angular_momentum"])
    got, want = np.array(f.get(names)), p.output_vector()
    f.free()
    assert abs(got[0] - want[0]) <= 1e-10
    assert np.all(np.abs(got[:-1] - want[:-1]) <= 1e-6 * np.maximum(np.abs(want[:-1]), 1e-12))
    # z1 stays near 0 (no external torque): its terms m11 theta_dot ~ 2e-6 cancel
    assert abs(got[-1] - want[-1]) <= 1e-12


def test_no_markers_is_refused():
    with pytest.raises(cbuild.NativeBuildError, match="M >= 1"):
        cbuild.build_native_fmu("SasaPlant", Path("/nonexistent"), N=4, n=2, M=0)


_LIFECYCLE3_OUT = {"SasaReference": "theta_d", "SasaVoltage": "V", "SasaPlant": "theta",
                   "SasaController": "V", "SasaMarkers": "eta", "SasaIntegralController": "V",
                   "SasaRobustController": "V"}


@pytest.mark.serial
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="no valgrind")
@pytest.mark.parametrize("component", cbuild.NATIVE_COMPONENTS)
def test_valgrind_lifecycle_fmi3(native_dir, tmp_path, component):
    from sasa.fmi.interface import fmi3_variables
    exe = tmp_path / "lifecycle3"
    subprocess.run([*cbuild.compiler(), "-O1", "-g", "-std=c99", "-D_GNU_SOURCE",
                    "-I", str(cbuild.fmi_headers()), str(ROOT / "tests" / "native" / "lifecycle3.c"),
                    "-ldl", "-lm", "-o", str(exe)], check=True)
    d = tmp_path / component
    fmpy.extract(str(native_dir / "fmi3" / f"{component}.fmu"), str(d))
    md = read_model_description(str(d))
    vars3 = fmi3_variables(cbuild.interface(component))
    vr3 = {v.name: (k, len(v.positions)) for k, v in enumerate(vars3)}
    inp, par, bad = _LIFECYCLE[component]
    if component == "SasaPlant":    # a scalar parameter (patch_end is an array in FMI 3.0)
        par, bad = "J_theta", 0.0
    inp = inp.split("[")[0] if inp else None
    in_vr, in_n = vr3[inp] if inp else (-1, 0)
    out_vr, out_n = vr3[_LIFECYCLE3_OUT[component]]
    p = subprocess.run(["valgrind", "--error-exitcode=9", "--leak-check=full",
                        "--errors-for-leak-kinds=definite", str(exe),
                        str(d / "binaries" / "x86_64-linux" / f"{component}.so"),
                        md.instantiationToken, str(in_vr), str(in_n), str(vr3[par][0]),
                        repr(bad), str(out_vr), str(out_n)],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-4000:]
    assert "lifecycle ok" in p.stdout
    assert "ERROR SUMMARY: 0 errors" in p.stderr


@pytest.mark.parametrize("etd2,ramp", [(0, False), (0, True), (1, False), (1, True)])
def test_column_stored_kernel_bit_identical_to_stepper_kernel(native_dir, tmp_path, etd2, ramp):
    """plant_kernel.c (matrices stored by columns, the native plant's loop) against
    stepper_kernel.c (the pythonfmu plant's loop), both in the plant's binary: random terms and
    step matrices, bit-identical states."""
    import ctypes as C
    from sasa.stepper_kernel import PlantTerms, StepMatrices
    with zipfile.ZipFile(_native(native_dir, "SasaPlant")) as z:
        z.extract("binaries/linux64/SasaPlant.so", tmp_path)
    lib = C.CDLL(str(tmp_path / "binaries" / "linux64" / "SasaPlant.so"))
    n, p, m = 4, 2, 10
    rng = np.random.default_rng(7 + etd2 + 2 * ramp)
    P = lambda a: a.ctypes.data_as(C.POINTER(C.c_double))   # noqa: E731
    arrays = {"S": rng.standard_normal((n, n)), "Minv_t": rng.standard_normal(n + 1),
              "Minv_e": rng.standard_normal((n + 1, n)), "w": rng.standard_normal(n + 1),
              "lin_row": rng.standard_normal(m), "Bacc": rng.standard_normal((n + 1, p)),
              "bw": rng.standard_normal(p),
              # a generator of its own: rng's later draws make step matrices whose 7 substeps
              # stay bounded, as drawn before the projection's terms were added
              "twoC": np.random.default_rng(99).standard_normal(n)}
    arrays = {k: np.ascontiguousarray(v * 0.1) for k, v in arrays.items()}
    terms = PlantTerms(n=n, p=p, clamped=0, J0=2.0, b=0.05,     # the momentum projection too
                       **{k: P(v) for k, v in arrays.items()})
    names = ("E", "E2", "Q2", "F1", "F2", "F3", "P1", "P2")
    mats = {k: np.ascontiguousarray(0.3 * rng.standard_normal((m, m))) for k in names}
    mats_t = {k: np.ascontiguousarray(v.T) for k, v in mats.items()}
    rows = StepMatrices(**{k: P(v) for k, v in mats.items()})
    cols = StepMatrices(**{k: P(v) for k, v in mats_t.items()})
    V, R = np.array([3.0, -1.5]), np.array([20.0, 7.0])
    y0 = 1e-3 * rng.standard_normal(m)
    ya, yb = y0.copy(), y0.copy()
    rate = P(R) if ramp else None
    assert lib.sasa_plant_substeps(C.byref(terms), C.byref(rows), 7, etd2, C.c_double(1e-3), P(V),
                                   rate, P(ya)) == 0
    assert lib.sasa_plant_substeps_t(C.byref(terms), C.byref(cols), 7, etd2, C.c_double(1e-3),
                                     P(V), rate, P(yb)) == 0
    assert not np.array_equal(ya, y0)
    assert np.array_equal(ya, yb)


@pytest.mark.parametrize("h,ramp,clamped", [(0.01, True, False), (5e-5, False, False),
                                            (0.003, False, True)])
def test_plant_sse2_copy_bit_identical_to_shipped_binary(native_dir, tmp_path, h, ramp, clamped):
    """The plant compiled with -DSASA_NO_AVX2 (only plant_kernel.c's own copy of the substeps)
    against the shipped binary (its AVX2 copy, plant_kernel_avx2.c, on a CPU with AVX2): the
    same outputs bit for bit (ETDRK4 with a voltage ramp, ETD2RK, clamped)."""
    sse2 = tmp_path / "sse2"
    fmpy.extract(str(_native(native_dir, "SasaPlant")), str(sse2))
    src = sse2 / "sources"
    c_files = sorted(p.name for p in src.glob("*.c"))
    subprocess.run([*cbuild.compiler(), *cbuild.CFLAGS, "-DSASA_NO_AVX2", "-shared", "-fPIC",
                    "-std=gnu99", "-I", str(src), "-I", str(cbuild.fmi_headers()),
                    *[str(src / f) for f in c_files], "-o",
                    str(sse2 / "binaries" / "linux64" / "SasaPlant.so"), "-lm"], check=True)
    runs = []
    for path in (_native(native_dir, "SasaPlant"), sse2):
        f = Fmu(path, tmp_path, name=f"x{len(runs)}",
                params={"eta_0[1]": 1e-5, "theta_dot_0": 1e-4, "clamped": clamped})
        out, t = [], 0.0
        for _ in range(200):
            f.slave.setReal([f.vr["V[1]"], f.vr["V[2]"]], [100.0 * math.sin(3.0 * t), -40.0])
            if ramp:
                f.slave.setRealInputDerivatives([f.vr["V[1]"], f.vr["V[2]"]], [1, 1],
                                                [300.0 * math.cos(3.0 * t), 5.0])
            f.slave.doStep(t, h)
            t += h
            out.append(f.get(PLANT_OUTPUTS))
        f.free()
        runs.append(np.array(out))
    assert np.all(np.isfinite(runs[0])) and np.any(runs[0] != runs[0][0])
    assert runs[0].tobytes() == runs[1].tobytes()


def test_native_rebuild_is_byte_identical(native_dir, tmp_path):
    paths = cbuild.build_native_fmus(tmp_path, quiet=True)
    assert len(paths) == 2 * len(cbuild.NATIVE_COMPONENTS)
    for p in paths:
        rel = p.relative_to(tmp_path)
        assert p.read_bytes() == (native_dir / rel).read_bytes(), rel


# ---------------------------------------------------------------------------------------------
# The sampled-data realisation in the native SasaController (sample_period > 0, sasa.sampled)
SAMPLED_GAINS = {"lambda_theta": 3.0, "K_theta": 0.5, "K_xi": 0.5, "delta": 0.5,
                 "drive[1]": True, "drive[2]": False, "V_max": 200.0}
SAMPLED_SLEW = ROOT / "scenarios" / "sampled" / "slewing_cfg1_delta0.5.toml"


def _sampled_inputs(k: int, rng) -> np.ndarray:
    return np.concatenate([[1e-3 * math.sin(0.1 * k), 2e-3 * math.cos(0.1 * k)],
                           3e-5 * rng.standard_normal(4), 1e-3 * rng.standard_normal(4),
                           [1e-3, 1e-4, 0.0]])


def _sampled_outputs(f) -> list:
    return f.get(CTRL_OUTPUTS) + [f.slave.getBoolean([f.vr["saturated"]])[0]]


@pytest.mark.parametrize("delay,hold", [(0, 0), (1, 0), (0, 1), (1, 1)])
def test_sampled_controller_matches_sampled_py(native_dir, tmp_path, delay, hold):
    """Output reads and doSteps of the native sampled controller against sasa.sampled.
    SampledController: an output read before the doStep (a fresh prediction from the inputs),
    the doStep (the sample), the read after it (the sample), a read after changing the inputs
    (a fresh prediction, nothing changed) and back. Agreement per output relative to its largest
    value over the run: measured 1.1e-13 .. 2.4e-12 with sample_hold = 0 (hold = "theta"), and
    3.2e-12 .. 9.9e-12 (delay 0), 6.8e-12 .. 2.4e-11 (delay 1) with sample_hold = 1 (hold =
    "model"), whose internal model carries the round-off from sample to sample where the
    measured-state prediction restarts each sample.
    Not bit-identical: numpy's inverse of M(0) (condition 1.4e7), its BLAS sums and scipy's expm
    differ in round-off, and a 1-ulp change of M(0)^-1 alone moves the Python sample's outputs
    by up to 9e-11 relative to themselves."""
    from sasa.control import ControlInputs, SasaController
    from sasa.galerkin import galerkin_model
    from sasa.params import ControlGains, table1
    from sasa.sampled import SampledController
    params = dict(SAMPLED_GAINS, sample_period=0.01, sample_delay=delay, sample_hold=hold)
    f = Fmu(_native(native_dir, "SasaController"), tmp_path, name=f"smp{delay}{hold}", params=params)
    assert f.messages == []
    sc = SampledController(SasaController(galerkin_model(table1(), 4), ControlGains(3.0, 0.5, 0.5, 0.5),
                                          [True, False], 200.0), 0.01, delay,
                          hold=("theta", "model")[hold])
    rng = np.random.default_rng(1)
    got, want, sat_seen = [], [], False

    def record(o):
        g = _sampled_outputs(f)
        got.append(g[:-1])
        want.append(np.concatenate([o.V, o.tau, [o.theta_r_dot, o.s_theta, o.lyapunov]]))
        assert bool(g[-1]) == o.saturated
        return o.saturated

    for k in range(60):
        u = _sampled_inputs(k, rng)
        if k % 20 == 19:
            u[1] = 0.05           # a large rate error: the held voltage clips
        ci = ControlInputs(u[0], u[1], u[2:6], u[6:10], u[10], u[11], u[12])
        f.slave.setReal([f.vr[n] for n in CTRL_INPUTS], u.tolist())
        sat_seen |= record(sc.output(ci))
        f.slave.doStep(0.01 * k, 0.01)
        sat_seen |= record(sc.sample(ci))
        if k % 7 == 3:            # a recorder reading after changing an input
            f.set("theta", u[0] + 1e-4)
            record(sc.output(dataclasses.replace(ci, theta=u[0] + 1e-4)))
            f.set("theta", u[0])
            record(sc.output(ci))
    got, want = np.array(got), np.array(want)
    err = np.abs(got - want).max(axis=0) / np.maximum(np.abs(want).max(axis=0), 1e-300)
    print(f"sample_delay {delay}, sample_hold {hold}: per-output relative difference {err}")
    assert np.all(want[:, 1] == 0.0) and np.all(got[:, 1] == 0.0)    # patch 2 undriven
    assert np.all(err[[0] + list(range(2, 9))] <= (1e-11, 5e-11)[hold]), err
    assert sat_seen
    f.free()


def _run_doc(doc: dict, build_dir: Path, path: Path | None = None):
    """Run a scenario document (read from ``path``, default the sampled slew) with the FMUs of
    build_dir."""
    from sasa.cosim.master import run_scenario
    from sasa.cosim.scenario import load_scenario_doc
    sc = load_scenario_doc(doc, path or SAMPLED_SLEW, build_dir=build_dir)
    assert all(str(i.fmu).startswith(str(build_dir)) for i in sc.instances.values())
    r = run_scenario(sc, progress=False)
    assert r.ok, r.error
    return r


def _sampled_slew_doc(**changes) -> dict:
    import tomllib
    doc = tomllib.loads(SAMPLED_SLEW.read_text())
    for k, v in changes.items():
        if k == "algorithm":
            doc["simulation"][k] = v
            doc["simulation"].pop("order", None)
        else:
            doc["instances"]["controller"]["parameters"][k] = v
    return doc


@pytest.mark.parametrize("algorithm,delay", [("gauss-seidel", 0), ("jacobi", 1)])
def test_sampled_closed_loop_agrees_with_pythonfmu(native_dir, fmu_dir, algorithm, delay):
    """The 10 s paper slew at 10 ms (configuration 1, delta 0.5, scenarios/sampled), native plant
    and controller against the pythonfmu plant and controller: Gauss-Seidel with the plant first
    (sample_delay 0), and Jacobi with sample_delay 1, the scenario's sample_hold = 1 (the
    internal model). Measured max |dtheta| 1.5e-12 rad (Gauss-Seidel) and 1.2e-12 rad (Jacobi)
    (with sample_hold = 0: 9.2e-12 and 1.1e-11 rad); bound 1e-10 rad."""
    doc = _sampled_slew_doc(algorithm=algorithm, sample_delay=delay)
    a, b = _run_doc(doc, fmu_dir), _run_doc(doc, native_dir)
    assert np.array_equal(a.column("time"), b.column("time"))
    assert a.column("time")[-1] == pytest.approx(10.0)
    dev = np.max(np.abs(a.column("plant.theta") - b.column("plant.theta")))
    print(f"{algorithm}, sample_delay {delay}: max |theta_native - theta_pythonfmu| = {dev:.3e} rad")
    assert dev <= 1e-10
    assert np.max(np.abs(a.column("plant.theta"))) > 9e-4       # the slew reached 1 mrad


def test_sampled_fmu_state_rollback_and_reset_bit_identical(native_dir, tmp_path):
    """get/set/serialize FMU state with sample_period > 0 (the sample, its inputs, the held
    voltage and the states are captured): replaying a step after a rollback gives the same bits;
    fmi2Reset and the same initialisation give the first run's outputs again."""
    params = dict(SAMPLED_GAINS, sample_period=0.01, sample_delay=1)
    f = Fmu(_native(native_dir, "SasaController"), tmp_path, name="smprb", params=params)
    rng = np.random.default_rng(7)
    us = [_sampled_inputs(k, rng) for k in range(6)]
    vrs = [f.vr[n] for n in CTRL_INPUTS]

    def step(k):
        f.slave.setReal(vrs, us[k].tolist())
        before = _sampled_outputs(f)
        f.slave.doStep(0.01 * k, 0.01)
        return before + _sampled_outputs(f)

    first = [step(0), step(1)]
    s = f.slave.getFMUstate()
    ser = f.slave.serializeFMUstate(s)
    at_state = _sampled_outputs(f)
    after = [step(2), step(3)]
    step(4)
    for restore in ("state", "serialized"):
        f.slave.setFMUstate(s if restore == "state" else f.slave.deSerializeFMUstate(ser))
        assert _sampled_outputs(f) == at_state, restore
        assert [step(2), step(3)] == after, restore
    f.slave.freeFMUstate(s)
    f.slave.reset()
    f.initialise(params)
    assert [step(0), step(1)] == first
    f.free()


def test_sampled_step_other_than_sample_period_is_an_error(native_dir, tmp_path):
    f = Fmu(_native(native_dir, "SasaController"), tmp_path, name="smpstep",
            params=dict(SAMPLED_GAINS, sample_period=0.01))
    f.set("theta_d", 1e-3)
    before = f.get(CTRL_OUTPUTS)
    with pytest.raises(FMICallException) as e:
        f.slave.doStep(0.0, 0.02)
    assert e.value.status == 3
    assert any(st == 3 and "communication step 0.02 s differs from sample_period = 0.01 s" in m
               for st, m in f.messages), f.messages
    assert f.get(CTRL_OUTPUTS) == before                   # state unchanged
    f.slave.doStep(0.0, 0.01 * (1 + 1e-12))               # within 1e-9 T: accepted
    f.free()


def test_sampled_fmi3_bit_identical_to_fmi2(native_dir):
    """The sampled slew (Gauss-Seidel) and its Jacobi run with sample_delay 1 through the native
    FMI 3.0 and FMI 2.0 FMUs: every recorded column bit-identical."""
    for doc in (_sampled_slew_doc(), _sampled_slew_doc(algorithm="jacobi", sample_delay=1)):
        a, b = _run_doc(doc, native_dir), _run_doc(doc, native_dir / "fmi3")
        assert a.columns == b.columns
        for c in a.columns:
            assert np.array_equal(a.column(c), b.column(c)), c


INTEROP_SAMPLED = ROOT / "scenarios" / "interop" / "slew_100hz_sampled_jacobi.toml"


@pytest.mark.serial
def test_c_host_runs_native_sampled_controller(native_dir, tmp_path):
    """No Python: the C host runs the native FMUs on the 100 Hz Jacobi slew with the sampled-data
    controller (sample_delay 1), bit-equal to the sasa master; under valgrind memcheck when
    valgrind is installed (0 errors, no definite leaks)."""
    from sasa.interop.chost import build_host, write_plan
    from sasa.cosim.master import run_scenario
    from sasa.cosim.results import read_csv
    from sasa.cosim.scenario import load_scenario
    sc = load_scenario(INTEROP_SAMPLED, build_dir=native_dir)
    assert sc.instances["controller"].parameters["sample_period"] == 0.01
    r = run_scenario(sc, progress=False)
    assert r.ok, r.error
    exe = build_host(tmp_path / "sasa_host")
    plan = write_plan(sc, tmp_path / "work")
    out = tmp_path / "c_host.csv"
    env = {"PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1"}     # no LD_PRELOAD, no PYTHONPATH
    vg = shutil.which("valgrind")
    cmd = ([vg, "--error-exitcode=9", "--leak-check=full", "--errors-for-leak-kinds=definite"]
           if vg else []) + [str(exe), str(plan), str(out)]
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    if vg:
        assert "ERROR SUMMARY: 0 errors" in p.stderr
    columns, data = read_csv(out)
    assert columns == r.columns
    for name in INTEROP_NAMES:
        k = columns.index(name)
        assert np.array_equal(data[:, k], r.column(name)), name


@pytest.mark.parametrize("scenario,horizon", [("paper/tracking_cfg1_delta0.5.toml", 1.0),
                                              ("interop/slew_100hz_jacobi.toml", None)])
def test_compiled_loop_bit_identical_to_python_loop(native_dir, scenario, horizon):
    """The master's compiled Gauss-Seidel/Jacobi loop (sasa.cosim.fixedstep) with the native
    FMUs: every recorded value, the peaks and the step counts bit-identical to the Python loop
    (Gauss-Seidel paper tracking at 5e-5 s for 1 s; the 100 Hz Jacobi slew)."""
    from sasa.cosim import fixedstep
    from sasa.cosim.master import Cosimulation
    from sasa.cosim.scenario import load_scenario
    if fixedstep.load() is None:
        pytest.skip("the compiled loop did not build")
    sc = load_scenario(ROOT / "scenarios" / scenario, build_dir=native_dir)
    if horizon is not None:
        n = round(horizon / sc.step)
        sc = dataclasses.replace(sc, stop=sc.start + n * sc.step, n_steps=n)
    runs = []
    for compiled in (False, True):
        c = Cosimulation(sc, progress=False, compiled=compiled)
        r = c.run()
        assert r.ok, r.error
        assert c.loop_kind == ("compiled" if compiled else "python")
        runs.append(r)
    a, b = runs
    assert a.columns == b.columns and np.array_equal(a.data, b.data)
    assert a.peaks == b.peaks and a.instance_steps == b.instance_steps
    assert np.max(np.abs(a.column("plant.theta"))) > 1e-6     # the bus moved


def test_compiled_implicit_pass_bit_identical_to_python(native_dir):
    """The implicit master's C pass, FMU-state calls and checks with the native FMUs: the stiff
    tracking scenario's first 3 s bit-identical to its Python pass (rows, peaks, counters)."""
    from sasa.cosim import fixedstep
    from sasa.cosim.master import Cosimulation
    from sasa.cosim.scenario import load_scenario
    if fixedstep.load() is None:
        pytest.skip("the compiled loop did not build")
    sc = load_scenario(ROOT / "scenarios" / "stiff" / "tracking_cfg1_delta0.5.toml",
                       build_dir=native_dir)
    n = round(3.0 / sc.step)
    sc = dataclasses.replace(sc, stop=sc.start + n * sc.step, n_steps=n)
    out = []
    for compiled in (False, True):
        c = Cosimulation(sc, progress=False, compiled=compiled)
        r = c.run()
        assert r.ok, r.error
        assert c.loop_kind == ("compiled" if compiled else "python")
        out.append((r, dict(c.implicit_stats)))
    (a, sa), (b, sb) = out
    assert np.array_equal(a.data, b.data) and a.peaks == b.peaks and sa == sb
    assert sa["rollbacks"] > 0
