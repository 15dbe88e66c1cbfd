"""fmu-manipulation-toolbox containers of reference + plant + controller (native FMUs), run with
FMPy's ``simulate_fmu``: the container's default (parallel, Jacobi) mode gives the Jacobi
master's result and its sequential mode (plant before controller) the Gauss-Seidel one, for
``scenarios/sampled/slewing_cfg1_delta1.toml`` (its parameters as START lines; the controller
reads the delay from the plant's echo), and the FMUs with no parameter set track the default
reference (sasa.interop.container)."""
from __future__ import annotations

import dataclasses
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sasa.cosim.master import run_scenario
from sasa.cosim.scenario import load_scenario, load_scenario_doc
from sasa.fmi import cbuild
from sasa.interop.container import build_container
from sasa.study import host_defaults as hd

pytest.importorskip("fmu_manipulation_toolbox")
if shutil.which("fmucontainer") is None and not Path(sys.executable).with_name("fmucontainer").exists():
    pytest.skip("fmucontainer not installed", allow_module_level=True)

ROOT = Path(__file__).resolve().parents[1]
SLEW = ROOT / "scenarios" / "sampled" / "slewing_cfg1_delta1.toml"
SWAP = ROOT / "scenarios" / "swap" / "slew_fe8_robust.toml"


@pytest.fixture(scope="module")
def native_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("native_container")
    cbuild.build_native_fmus(out, components=("SasaPlant", "SasaController", "SasaReference",
                                                 "SasaRobustController"),
                             quiet=True, fmi_versions=(2,))
    return out


_SIMULATE = """
import sys, numpy as np
from fmpy import simulate_fmu
r = simulate_fmu(sys.argv[1], stop_time=float(sys.argv[2]), output_interval=float(sys.argv[3]))
np.save(sys.argv[4], r)
"""


def _simulate(fmu: Path, stop: float = 10.0, step: float = 0.01):
    """FMPy's simulate_fmu of a container, in a process of its own (a second container loaded
    into the same process crashed it: measured, a segmentation fault), which must exit with 0."""
    out = fmu.with_suffix(".npy")
    p = subprocess.run([sys.executable, "-c", _SIMULATE, str(fmu), repr(stop), repr(step), str(out)],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    return np.load(out)


@pytest.mark.parametrize("sequential", [False, True])
def test_container_gives_the_masters_result(native_dir, tmp_path, sequential):
    sc = load_scenario(SLEW, build_dir=native_dir)
    fmu = build_container(sc, tmp_path / "c", sequential=sequential)
    r = _simulate(fmu)
    t, theta = r["time"], r["plant.theta"]
    ref_sc = sc if sequential else dataclasses.replace(sc, algorithm="jacobi", order=None)
    ref = run_scenario(ref_sc, progress=False)
    assert ref.ok, ref.error
    want = np.interp(t, ref.column("time"), ref.column("plant.theta"))
    late = t >= 9.0
    assert np.all(np.abs(theta[late] - 1e-3) <= 2e-5)            # settled within 2 %
    assert np.max(np.abs(theta[late] - want[late])) <= 1e-9


def test_container_of_the_defaults_tracks_in_parallel_mode(native_dir, tmp_path):
    doc = hd.scenario_doc(0.01, "Jacobi")
    doc["output"] = {"record": ["plant.theta", "reference.theta_d"]}
    sc = load_scenario_doc(doc, tmp_path / "defaults.toml", build_dir=native_dir)
    r = _simulate(build_container(sc, tmp_path / "d"))
    t = r["time"]
    e = r["plant.theta"] - r["reference.theta_d"]
    assert np.max(np.abs(e[t >= 5.0])) <= hd.TRACKING_BOUND


@pytest.mark.parametrize("sequential", [False, True])
def test_container_with_the_robust_controller_swapped_in(native_dir, tmp_path, sequential):
    """The swap of docs/robust.md in a container: scenarios/swap/slew_fe8_robust.toml (the paper
    slew with SasaRobustController on the finite-element beam) settles within 2 % by 2 s in the
    container's parallel (Jacobi: one untold sample of latency) and sequential modes, each as the
    master of the same scheme does."""
    sc = load_scenario(SWAP, build_dir=native_dir)
    assert sc.instances["controller"].fmu.name == "SasaRobustController.fmu"
    r = _simulate(build_container(sc, tmp_path / "s", sequential=sequential))
    t, theta = r["time"], r["plant.theta"]
    ref_sc = sc if sequential else dataclasses.replace(sc, algorithm="jacobi", order=None)
    ref = run_scenario(ref_sc, progress=False)
    assert ref.ok, ref.error
    want = np.interp(t, ref.column("time"), ref.column("plant.theta"))
    assert np.all(np.abs(theta[t >= 2.0] - 1e-3) <= 2e-5)
    assert np.max(np.abs(theta - want)) <= 1e-9


def test_container_build_logs_no_error_and_exposes_the_optional_rate_inputs(native_dir, tmp_path):
    """V_rate[1..2] (unconnected, no value: zero-order hold) become container inputs with the
    plant's start value 0, so the toolbox reports no unconnected input; without those INPUT
    lines (the control) it logs each of them as an ERROR."""
    import xml.etree.ElementTree as ET
    import zipfile

    from sasa.interop import container

    sc = load_scenario(SLEW, build_dir=native_dir)
    assert container.unconnected_inputs(sc) == [("plant", "V_rate[1]"), ("plant", "V_rate[2]")]
    fmu = build_container(sc, tmp_path / "c")
    log = (tmp_path / "c" / f"{SLEW.stem}.fmucontainer.log").read_text()
    assert "ERROR" not in log, log
    with zipfile.ZipFile(fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    inputs = {v.get("name"): v.find("Real").get("start") for v in root.iter("ScalarVariable")
              if v.get("causality") == "input"}
    assert {k: float(x) for k, x in inputs.items()} == {"plant.V_rate[1]": 0.0,
                                                        "plant.V_rate[2]": 0.0}

    d = tmp_path / "control"
    d.mkdir()
    for f in (tmp_path / "c").glob("*.fmu"):
        if f != fmu:
            shutil.copyfile(f, d / f.name)
    csv = "".join(line + "\n" for line in container.container_csv(sc).splitlines()
                  if not line.startswith("INPUT;"))
    (d / "control.csv").write_text(csv)
    tool = Path(sys.executable).with_name("fmucontainer")
    p = subprocess.run([str(tool if tool.exists() else "fmucontainer"), "-container",
                        f"control.csv:{sc.step!r}", "-fmu-directory", str(d), "-no-auto-input",
                        "-no-auto-link", "-no-auto-output"], cwd=d, capture_output=True,
                       text=True, timeout=600)
    errors = [line for line in (p.stdout + p.stderr).splitlines() if line.startswith("ERROR")]
    assert len(errors) == 2 and all("V_rate[" in e and "not connected" in e for e in errors), errors


def test_container_built_from_the_exported_ssp_gives_the_jacobi_result(fmu_dir, tmp_path):
    """fmucontainer reads an .ssp's connections but not its parameter bindings: built from
    `sasa export-ssp scenarios/sampled/slewing_cfg1_delta1.toml` (FMU copies that declare the
    scenario's parameters, which the pythonfmu FMUs run), its default parallel (Jacobi) mode
    settles the slew within 2 % and agrees with the Jacobi master over the last second."""
    from sasa.interop.ssp import export_ssp
    sc = load_scenario(SLEW, build_dir=fmu_dir)
    d = tmp_path / "fromssp"
    d.mkdir()
    package = export_ssp(sc, d / "slew.ssp")
    tool = Path(sys.executable).with_name("fmucontainer")
    p = subprocess.run([str(tool if tool.exists() else "fmucontainer"), "-container",
                        f"{package.name}:0.01", "-fmu-directory", str(d)],
                       cwd=d, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0 and (d / "slew.fmu").exists(), p.stdout[-3000:] + p.stderr[-3000:]
    r = _simulate(d / "slew.fmu")
    t = r["time"]
    theta = r[next(n for n in r.dtype.names if n.endswith(".theta") and "plant" in n.lower())]
    late = t >= 9.0
    assert np.all(np.abs(theta[late] - 1e-3) <= 2e-5)
    jac = run_scenario(dataclasses.replace(sc, algorithm="jacobi", order=None), progress=False)
    assert jac.ok, jac.error
    want = np.interp(t, jac.column("time"), jac.column("plant.theta"))
    assert np.max(np.abs(theta[late] - want[late])) <= 1e-9
