"""Native (C) FMUs (issue 14): interface, standards, semantics, and agreement with the numpy
physics and the pythonfmu FMUs."""
from __future__ import annotations

import math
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
from sasa.fmi.interface import INTERFACES  # noqa: E402

pytestmark = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                                reason="no C compiler")


@pytest.fixture(scope="module")
def native_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("native")
    cbuild.build_native_fmus(out, quiet=True)
    return out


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
        self.slave.instantiate(loggingOn=False)
        if init:
            self.initialise(params or {}, start)

    def set(self, name, value):
        t = self.type[name]
        if t == "Real":
            self.slave.setReal([self.vr[name]], [float(value)])
        elif t == "Integer":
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
        assert (v.causality, v.variability, v.type) == (spec.causality, spec.variability, spec.type)
        assert v.description == spec.description
        assert v.unit == spec.unit
        if spec.causality != "output":
            start = {"Real": float, "Integer": int, "Boolean": bool}[spec.type](v.start)
            assert start == spec.start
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
