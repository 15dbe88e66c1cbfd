"""FMI 3.0 build: `sasa build --fmi 3` / build_fmus(..., fmi_version=3) with pythonfmu3.

The FMI 3.0 FMUs come from the same interface descriptions and shell logic as the FMI 2.0 ones,
with the indexed groups (eta[1]..eta[N], V, tau, drive, ...) as FMI 3 arrays;
fmpy validate passes; the sasa master runs them (FMU3Slave behind sasa.cosim.fmi3.FMU3Adapter)
and gets the FMI 2.0 run's theta(t).
"""
from __future__ import annotations

import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pythonfmu3")

from fmpy import read_model_description  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from sasa.cosim.master import run_scenario  # noqa: E402
from sasa.cosim.scenario import load_scenario_doc  # noqa: E402
from sasa.fmi.build import build_fmus  # noqa: E402
from sasa.cosim.fmi3 import scalar_variables  # noqa: E402
from sasa.fmi.interface import fmi3_variables  # noqa: E402
from sasa.fmi.registry import interface  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CORE = ["SasaPlant", "SasaController", "SasaReference"]
NAMES = CORE + ["SasaMarkers", "SasaVoltage", "SasaRobustController",
                 "SasaIntegralController"]
SLEW = ROOT / "scenarios" / "paper" / "slewing_cfg1_delta0.toml"


def test_fmi3_build_returns_the_five_fmus_in_order(fmu3_dir):
    """build_fmus(..., fmi_version=3) (the session's build, tests/conftest.py) returned these."""
    assert (fmu3_dir / "built.txt").read_text().splitlines() == [f"{n}.fmu" for n in NAMES]


def _iface(name):
    return interface(name, 4, 2, 6)


@pytest.mark.parametrize("name", NAMES)
def test_fmi3_fmus_validate_and_are_co_simulation(fmu3_dir, name):
    path = str(fmu3_dir / f"{name}.fmu")
    assert validate_fmu(path) == []
    md = read_model_description(path)
    assert md.fmiVersion == "3.0" and md.coSimulation is not None
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate


@pytest.mark.parametrize("name", NAMES)
def test_fmi3_variables_are_the_interface_groups_as_arrays_plus_time_with_units(fmu3_dir, name):
    """Each indexed group (eta[1]..eta[N]) is one FMI 3 array with <Dimension start="N"/>, every
    other interface variable a scalar; value reference = position; time last."""
    md = read_model_description(str(fmu3_dir / f"{name}.fmu"))
    iface = _iface(name)
    vars3 = fmi3_variables(iface)
    types = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}
    got = [(v.name, int(v.valueReference), v.type, v.causality,
            [d.start for d in v.dimensions]) for v in md.modelVariables]
    want = [(v.name, k, "Enumeration" if v.spec.items else types[v.spec.type], v.spec.causality,
             [len(v.positions)] if v.is_array else []) for k, v in enumerate(vars3)]
    assert got[:-1] == want
    assert got[-1] == ("time", len(vars3), "Float64", "independent", [])
    # every indexed group of the interface is an array of its length, none is left as scalars
    groups = {}
    for s in iface:
        if s.index is not None:
            groups[s.group] = groups.get(s.group, 0) + 1
    arrays = {v.name: v.shape for v in md.modelVariables if v.dimensions}
    assert arrays == {g: (n,) for g, n in groups.items()}
    assert not any("[" in v.name for v in md.modelVariables)
    if name == "SasaPlant":
        assert arrays["eta"] == (4,) and arrays["V"] == (2,) and arrays["marker_position"] == (6,)
    if name == "SasaController":
        drive = next(v for v in md.modelVariables if v.name == "drive")
        assert drive.type == "Boolean" and drive.shape == (2,) and drive.start == "true false"
    defined = {u.name for u in md.unitDefinitions}
    for v, mv in zip(vars3, md.modelVariables):
        if v.spec.type == "Real":
            assert mv.unit == v.spec.unit and mv.unit in defined, v.name
    assert all(v.description for v in md.modelVariables)
    # the scalarised view (scenario validation and the master's adapter): the FMI 2 names
    view = scalar_variables(md)
    assert [v.name for v in view] == [s.name for s in iface] + ["time"]
    sc = {v.name: v for v in view}
    for s in iface:
        if s.index is not None:
            e = sc[s.name]
            assert e.array_vr == next(int(mv.valueReference) for mv in md.modelVariables
                                      if mv.name == s.group) and e.index == s.index


def test_fmi3_model_structure_declares_controller_feedthrough_only(fmu3_dir):
    def deps(name):
        md = read_model_description(str(fmu3_dir / f"{name}.fmu"))
        return {o.variable.name: sorted(d.name for d in (o.dependencies or [])) for o in md.outputs}

    plant, ctrl = deps("SasaPlant"), deps("SasaController")
    assert plant and all(d == [] for d in plant.values())
    iface = _iface("SasaController")
    for v in fmi3_variables(iface):
        if v.spec.causality == "output":
            want = sorted({d.partition("[")[0] for d in v.spec.depends_on})
            assert ctrl[v.name] == want, v.name


def test_fmi3_rebuild_is_byte_identical_and_leaves_fmi2_names_apart(fmu3_dir, fmu_dir, tmp_path):
    paths = build_fmus(tmp_path, fmi_version=3, quiet=True)
    for p in paths:
        assert p.read_bytes() == (fmu3_dir / p.name).read_bytes(), p.name
    with zipfile.ZipFile(paths[0]) as z:
        names3 = z.namelist()
    with zipfile.ZipFile(fmu_dir / "SasaPlant.fmu") as z:
        names2 = z.namelist()
    # its own copy of the package (an FMI 2.0 and an FMI 3.0 FMU share a process safely)
    assert any(n.startswith("resources/sasa_fmu3_") and n.endswith("/fmi/shells3.py") for n in names3)
    assert any(n.startswith("resources/pythonfmu3/") for n in names3)
    assert not any(n.startswith("resources/sasa_fmu3_") for n in names2)
    assert read_model_description(str(fmu_dir / "SasaPlant.fmu")).fmiVersion == "2.0"


def test_build_rejects_other_fmi_versions(tmp_path):
    with pytest.raises(ValueError, match="allowed 2 or 3"):
        build_fmus(tmp_path, fmi_version=1, quiet=True)


def _slew_doc(stop: float) -> dict:
    doc = tomllib.loads(SLEW.read_text())
    doc["simulation"]["stop"] = stop
    doc["output"] = {"every": 1, "record": ["plant.theta", "plant.theta_dot", "plant.eta",
                                            "controller.V", "controller.saturated",
                                            "reference.theta_d"]}
    return doc


def test_master_runs_the_fmi3_fmus_and_agrees_with_the_fmi2_run(fmu3_dir, fmu_dir):
    """0.05 s of the paper's configuration-1 slew at its 5e-5 s step (1000 Gauss-Seidel steps)."""
    doc = _slew_doc(0.05)
    r2 = run_scenario(load_scenario_doc(doc, SLEW, build_dir=fmu_dir), progress=False)
    sc3 = load_scenario_doc(doc, SLEW, build_dir=fmu3_dir)
    assert {i.fmi_version for i in sc3.instances.values()} == {"3.0"}
    r3 = run_scenario(sc3, progress=False)
    assert r2.ok and r3.ok, (r2.error, r3.error)
    assert r3.columns == r2.columns and r3.data.shape == r2.data.shape == (1001, len(r2.columns))
    th2, th3 = r2.column("plant.theta"), r3.column("plant.theta")
    assert np.max(np.abs(th3 - th2)) <= 1e-12
    assert np.max(np.abs(th2)) > 1e-5            # the slew is under way
    np.testing.assert_allclose(r3.data, r2.data, rtol=0, atol=1e-12)
    assert np.array_equal(r3.data, r2.data)      # bit-identical through the FMI 3 arrays


def test_implicit_adaptive_master_on_fmi3_fmus_agrees_with_fmi2_bit_for_bit(fmu3_dir, fmu_dir):
    """The stiff-loop scenario (implicit, voltage ramps, adaptive substeps), first 0.2 s: the FMI 3
    plant is ramped through its V_rate array elements, the FMI 2 plant through
    fmi2SetRealInputDerivatives; the runs are identical."""
    import dataclasses
    from sasa.cosim.master import Cosimulation
    from sasa.cosim.scenario import load_scenario
    runs = {}
    for d, how in ((fmu3_dir, "rate inputs"), (fmu_dir, "input derivatives")):
        sc = load_scenario(ROOT / "scenarios" / "stiff" / "slewing_cfg1_delta0.5.toml", build_dir=d)
        cs = Cosimulation(dataclasses.replace(sc, stop=0.2, n_steps=20), progress=False)
        r = cs.run()
        assert r.ok, r.error
        assert cs.implicit_stats["ramped"] == {"plant": how}
        runs[how] = r.data
    assert np.array_equal(runs["rate inputs"], runs["input derivatives"])


def test_fmi3_array_elements_set_one_at_a_time_agree_with_fmi2(fmu3_dir, fmu_dir):
    """Parameters that are single elements of FMI 3 arrays (eta_0[2], drive[2], a Boolean
    array) reach the FMU through the adapter's read-modify-write of the whole array."""
    doc = _slew_doc(0.01)
    doc["instances"]["plant"].setdefault("parameters", {})["eta_0[2]"] = 1e-4
    doc["instances"]["controller"].setdefault("parameters", {})["drive[2]"] = True
    r2 = run_scenario(load_scenario_doc(doc, SLEW, build_dir=fmu_dir), progress=False)
    r3 = run_scenario(load_scenario_doc(doc, SLEW, build_dir=fmu3_dir), progress=False)
    assert r2.ok and r3.ok, (r2.error, r3.error)
    assert r3.column("plant.eta[2]")[0] == 1e-4 and r3.column("plant.eta[1]")[0] == 0.0
    assert np.any(r3.column("controller.V[2]") != 0.0)   # patch 2 driven; patch 1 still too
    assert np.any(r3.column("controller.V[1]") != 0.0)
    assert np.array_equal(r3.data, r2.data)


def test_fmi3_fmu_state_rollback_and_error_reporting(fmu3_dir):
    """getFMUstate/setFMUstate through the adapter give bit-identical repeats; an invalid
    parameter fails the run with the parameter named (the FMU's log reaches the master)."""
    from fmpy import extract
    from fmpy.fmi3 import FMU3Slave
    import collections
    import shutil
    import tempfile

    from sasa.cosim.fmi3 import FMU3Adapter

    path = fmu3_dir / "SasaPlant.fmu"
    md = read_model_description(str(path))
    vr = {v.name: v.vr for v in scalar_variables(md)}   # eta[1]: element of the array eta
    d = tempfile.mkdtemp()
    try:
        logs = collections.deque(maxlen=20)
        s = FMU3Adapter(FMU3Slave(guid=md.guid, unzipDirectory=extract(str(path), d),
                                  modelIdentifier="SasaPlant", instanceName="p"), logs, md)
        s.instantiate(loggingOn=True)
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        s.setReal([vr["V[1]"]], [50.0])
        c = s.component
        s.fmi2DoStep(c, 0.0, 1e-3, True)
        state = s.getFMUstate()
        outs = [vr["theta"], vr["eta[1]"], vr["time"]]

        def run():
            for k in range(1, 6):
                s.fmi2DoStep(c, k * 1e-3, 1e-3, True)
            return s.getReal(outs)

        a = run()
        s.setFMUstate(state)
        assert s.getReal([vr["time"]]) == [pytest.approx(1e-3, abs=0)]
        b = run()
        assert a == b and a[2] == pytest.approx(6e-3)
        s.freeFMUstate(state)
        s.terminate()
        s.freeInstance()
    finally:
        shutil.rmtree(d, ignore_errors=True)

    doc = _slew_doc(0.001)
    doc["instances"]["plant"]["parameters"] = {"J_theta": -1.0}
    r = run_scenario(load_scenario_doc(doc, SLEW, build_dir=fmu3_dir), progress=False)
    assert not r.ok and r.failed_instance == "plant"
    assert "invalid parameter J_theta = -1.0" in r.error


def test_cli_build_fmi3_writes_fmi3_fmus(tmp_path):
    exe = Path(sys.executable).with_name("sasa")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "sasa.cli"]
    p = subprocess.run(cmd + ["build", "--fmi", "3", "--out", str(tmp_path / "b3"), "--quiet"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    for n in CORE:
        assert read_model_description(str(tmp_path / "b3" / f"{n}.fmu")).fmiVersion == "3.0"


def test_nonzero_start_is_rejected_for_pythonfmu3_fmus(fmu3_dir):
    """pythonfmu3 0.3.4 drops fmi3EnterInitializationMode's startTime: the scenario check says so."""
    from sasa.cosim.scenario import ScenarioError

    doc = _slew_doc(1.05)
    doc["simulation"]["start"] = 1.0
    with pytest.raises(ScenarioError, match="ignores the start time"):
        load_scenario_doc(doc, SLEW, build_dir=fmu3_dir)
