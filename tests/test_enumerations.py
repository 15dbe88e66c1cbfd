"""The integer codes as FMI enumerations.

``discretisation``, ``actuator_reading``, ``profile``, ``sample_delay``, ``design_model``,
``metric``, ``sample_hold`` and ``basis`` are <Enumeration>
variables with a type definition per code (FMI 2.0 ``SimpleType/Enumeration``, FMI 3.0
``EnumerationType``) in every kind of FMU; a scenario may give the item name or the number;
hosts that ignore enumerations (libcosim 0.0.6, Ecos 0.7) get integer-coded copies
(:mod:`sasa.interop.compat`) that keep every binary and value reference.
"""
from __future__ import annotations

import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from sasa.cli import main
from sasa.cosim.master import run_scenario
from sasa.cosim.scenario import ScenarioError, load_scenario_doc
from sasa.fmi.registry import NAMES, interface
from sasa.interop.compat import has_enumerations, integer_coded_fmu

ROOT = Path(__file__).resolve().parents[1]
INTEROP = ROOT / "scenarios" / "interop" / "slew_100hz_jacobi.toml"


def _codes(name):
    return [s for s in interface(name) if s.items is not None]


def test_the_interface_declares_the_codes_with_item_names():
    got = {(n, s.name): s.items for n in NAMES for s in _codes(n)}
    assert got == {
        ("SasaPlant", "actuator_reading"): ("composite", "literal"),
        ("SasaPlant", "discretisation"): ("galerkin", "fem"),
        ("SasaController", "actuator_reading"): ("composite", "literal"),
        ("SasaController", "sample_delay"): ("none", "one_period", "echo"),
        ("SasaController", "design_model"): ("galerkin", "fem"),
        ("SasaController", "metric"): ("euclidean", "mass", "pullback"),
        ("SasaController", "sample_hold"): ("theta", "model"),
        ("SasaMarkers", "basis"): ("galerkin", "fem"),
        ("SasaMarkers", "actuator_reading"): ("composite", "literal"),
        ("SasaReference", "profile"): ("sine", "step", "septic"),
        ("SasaVoltage", "profile"): ("step", "sine"),
        ("SasaRobustController", "actuator_reading"): ("composite", "literal"),
        ("SasaRobustController", "design_model"): ("galerkin", "fem"),
    }


@pytest.mark.parametrize("name", NAMES)
def test_pythonfmu_fmi2_fmus_declare_enumerations(fmu_dir, name):
    path = fmu_dir / f"{name}.fmu"
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    by_name = {v.name: v for v in md.modelVariables}
    for spec in _codes(name):
        v = by_name[spec.name]
        assert v.type == "Enumeration" and v.declaredType.name == spec.declared_type
        assert [(i.name, int(i.value)) for i in v.declaredType.items] == list(
            zip(spec.items, spec.range.choices))
        assert int(v.start) == spec.start and v.valueReference == interface(name).by_name[spec.name]
    # nothing else became an enumeration
    assert {v.name for v in md.modelVariables if v.type == "Enumeration"} == {
        s.name for s in _codes(name)}


def _doc(**reference_params) -> dict:
    doc = tomllib.loads(INTEROP.read_text())
    doc["simulation"]["stop"] = 0.2
    doc["instances"]["reference"]["parameters"].update(reference_params)
    return doc


def test_an_item_name_runs_exactly_as_its_number(fmu_dir):
    runs = {}
    for value in (2, "septic"):
        sc = load_scenario_doc(_doc(profile=value), INTEROP, build_dir=fmu_dir)
        assert sc.instances["reference"].parameters["profile"] == 2
        r = run_scenario(sc, progress=False)
        assert r.ok, r.error
        runs[value] = r
    assert np.array_equal(runs[2].data, runs["septic"].data)
    sine = run_scenario(load_scenario_doc(_doc(profile="sine"), INTEROP, build_dir=fmu_dir),
                        progress=False)
    assert not np.array_equal(sine.column("reference.theta_d"), runs[2].column("reference.theta_d"))


@pytest.mark.parametrize("value,what", [("cosine", "has no item 'cosine'"),
                                        (3, "is an Enumeration, got 3"),
                                        (True, "is an Enumeration, got True")])
def test_an_unknown_item_or_code_is_refused_at_validation_naming_the_items(fmu_dir, tmp_path,
                                                                          capsys, value, what):
    with pytest.raises(ScenarioError) as e:
        load_scenario_doc(_doc(profile=value), INTEROP, build_dir=fmu_dir)
    text = str(e.value)
    assert "instances.reference.parameters.profile" in text and what in text, text
    assert '"sine" (0), "step" (1), "septic" (2)' in text, text
    bad = tmp_path / "bad.toml"
    bad.write_text(INTEROP.read_text().replace("profile = 2 ", f"profile = {value!r} ".replace(
        "'", '"').replace("True", "true")))
    assert main(["validate", str(bad), "--build-dir", str(fmu_dir), "--no-build"]) == 2
    assert "profile" in capsys.readouterr().err


def test_integer_coded_copy_changes_only_the_declaration(fmu_dir, tmp_path):
    src = fmu_dir / "SasaPlant.fmu"
    dst = integer_coded_fmu(src, tmp_path / "SasaPlant.fmu")
    assert has_enumerations(src) and not has_enumerations(dst)
    assert validate_fmu(str(dst)) == []
    a, b = read_model_description(str(src)), read_model_description(str(dst))
    assert a.guid == b.guid
    for va, vb in zip(a.modelVariables, b.modelVariables, strict=True):
        assert (va.name, va.valueReference, va.causality, va.start) == (
            vb.name, vb.valueReference, vb.causality, vb.start)
        assert vb.type == ("Integer" if va.type == "Enumeration" else va.type)
        if va.type == "Enumeration":
            assert (vb.min, vb.max) == ("0", str(len(va.declaredType.items) - 1)) or (
                int(vb.min), int(vb.max)) == (0, len(va.declaredType.items) - 1)
    with zipfile.ZipFile(src) as za, zipfile.ZipFile(dst) as zb:
        assert za.namelist() == zb.namelist()
        for n in za.namelist():
            if n != "modelDescription.xml":
                assert za.read(n) == zb.read(n), n


_LIBCOSIM_VARIABLES = """
import sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimSlave import CosimLocalSlave
log_output_level(CosimLogLevel.ERROR)
ex = CosimExecution.from_step_size(step_size=10_000_000)
idx = ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path=sys.argv[1], instance_name="ref"))
print(sorted(v.name.decode() for v in ex.slave_variables(idx)))
"""


def test_libcosim_sees_the_codes_only_in_the_integer_coded_copy(tmp_path):
    """Why the copies exist: libcosim 0.0.6 drops an Enumeration variable from its view."""
    pytest.importorskip("libcosimpy")
    from sasa.fmi.cbuild import NativeBuildError, build_native_fmu
    try:   # the native FMU: libcosim loads it in-process with no Python inside
        src = build_native_fmu("SasaReference", tmp_path / "native")
    except NativeBuildError as e:   # pragma: no cover - no C compiler
        pytest.skip(str(e))
    coded = integer_coded_fmu(src, tmp_path / "coded" / "SasaReference.fmu")
    seen = {}
    for kind, path in (("enumeration", src), ("integer", coded)):
        p = subprocess.run([sys.executable, "-c", _LIBCOSIM_VARIABLES, str(path)],
                           capture_output=True, text=True, timeout=120)
        assert p.returncode == 0, p.stderr[-2000:]
        seen[kind] = eval(p.stdout.strip().splitlines()[-1])  # noqa: S307 - our own output
    assert "profile" not in seen["enumeration"] and "amplitude" in seen["enumeration"]
    assert "profile" in seen["integer"]


def test_fmi3_enumerations_are_read_and_written_as_int64(tmp_path):
    """FMI 3.0: fmi3SetInt64/GetInt64 on an Enumeration; Int32 on it is an fmi3Error."""
    import fmpy
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi3 import FMU3Slave
    from sasa.fmi.cbuild import NativeBuildError, build_native_fmu
    try:
        path = build_native_fmu("SasaReference", tmp_path, fmi_version=3)
    except NativeBuildError as e:   # pragma: no cover - no C compiler
        pytest.skip(str(e))
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    assert next(v for v in md.modelVariables if v.name == "profile").type == "Enumeration"
    s = FMU3Slave(guid=md.guid, unzipDirectory=fmpy.extract(str(path)),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="ref")
    s.instantiate()
    s.enterInitializationMode()
    with pytest.raises(FMICallException):
        s.setInt32([vr["profile"]], [1])
    s.setInt64([vr["profile"]], [1])
    s.setFloat64([vr["amplitude"], vr["start_time"]], [2e-3, 0.0])
    s.exitInitializationMode()
    assert s.getInt64([vr["profile"]]) == [1]
    s.doStep(0.0, 0.1)
    assert s.getFloat64([vr["theta_d"]]) == [2e-3]   # the step profile
    s.terminate()
    s.freeInstance()


def test_ssp_export_writes_item_names_or_integer_codes(fmu_dir, tmp_path):
    from sasa.cosim.scenario import load_scenario
    from sasa.interop.ssp import NS, SSD_NAME, export_ssp, validate_ssd
    from lxml import etree

    sc = load_scenario(INTEROP, build_dir=fmu_dir)
    for coded in (False, True):
        out = export_ssp(sc, tmp_path / f"p{int(coded)}.ssp", integer_codes=coded)
        with zipfile.ZipFile(out) as z:
            ssd = z.read(SSD_NAME)
            root = etree.fromstring(ssd)
            source = root.find(".//ssd:Component[@name='reference']", NS).get("source")
            ref_has_enum = has_enumerations_bytes(z.read(source), tmp_path)
        validate_ssd(ssd)
        par = root.find(".//ssd:Component[@name='reference']//ssv:Parameter[@name='profile']", NS)
        if coded:
            assert par.find("ssv:Integer", NS).get("value") == "2" and not ref_has_enum
        else:
            assert par.find("ssv:Enumeration", NS).get("value") == "septic" and ref_has_enum


def has_enumerations_bytes(data: bytes, tmp: Path) -> bool:
    p = tmp / "inner.fmu"
    p.write_bytes(data)
    return has_enumerations(p)
