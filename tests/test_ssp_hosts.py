"""An SSP package that carries its parameters in its FMUs: a host that reads the connections but
not the parameter bindings (FMPy's ``simulate_ssp``, a Jacobi loop) runs the scenario.

``sasa export-ssp scenarios/sampled/slewing_cfg1_delta1.toml``: the FMU copies declare the
scenario's parameters as start values, and the sasa FMUs run their declared start values. The
controller reads the loop's delay from the plant's echo (``sample_delay = 2``), so the one package
gives the Jacobi result in a Jacobi host and the Gauss-Seidel result in a Gauss-Seidel one.
"""
from __future__ import annotations

import dataclasses
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from sasa.cosim.master import run_scenario
from sasa.cosim.scenario import load_scenario
from sasa.fmi.registry import interface
from sasa.fmi.start_values import declared_starts
from sasa.interop.ssp import NS, SSD_NAME, export_ssp, load_ssp

ROOT = Path(__file__).resolve().parents[1]
SLEW = ROOT / "scenarios" / "sampled" / "slewing_cfg1_delta1.toml"
FINAL = 1e-3          # rad, the slew's final attitude


@pytest.fixture(scope="module")
def scenario(fmu_dir):
    return load_scenario(SLEW, build_dir=fmu_dir)


@pytest.fixture(scope="module")
def package(scenario, tmp_path_factory) -> Path:
    return export_ssp(scenario, tmp_path_factory.mktemp("ssp") / "slew.ssp")


def _theta(result) -> tuple[np.ndarray, np.ndarray]:
    return result.column("time"), result.column("plant.theta")


def test_the_copies_declare_the_scenarios_parameters_and_the_bindings_stay(scenario, package):
    with zipfile.ZipFile(package) as z:
        ssd = ET.fromstring(z.read(SSD_NAME))
        sources = {c.get("name"): c.get("source")
                   for c in ssd.iterfind(".//ssd:Component", NS)}
        bound = {c.get("name"): {p.get("name") for p in c.iterfind(".//ssv:Parameter", NS)}
                 for c in ssd.iterfind(".//ssd:Component", NS)}
        for name, inst in scenario.instances.items():
            assert set(inst.parameters) == bound.get(name, set())
            with zipfile.ZipFile(z.open(sources[name])) as fmu:
                xml = fmu.read("modelDescription.xml")
            iface = interface(inst.model_description.modelName)
            starts = declared_starts(xml, iface)
            for pname, value in inst.parameters.items():
                assert starts[iface.by_name[pname]] == value, (name, pname)


def test_fmpy_simulate_ssp_settles_and_agrees_with_the_jacobi_master(scenario, package):
    from fmpy.ssp.simulation import simulate_ssp

    r = simulate_ssp(str(package), stop_time=10.0, step_size=0.01)
    t, theta = r["time"], r["plant.theta"]
    assert t[-1] == pytest.approx(10.0, abs=1e-9)
    late = t >= 9.0
    assert np.all(np.abs(theta[late] - FINAL) <= 0.02 * FINAL)      # settled within 2 %
    jac = run_scenario(dataclasses.replace(scenario, algorithm="jacobi", order=None), progress=False)
    assert jac.ok, jac.error
    tj, thj = _theta(jac)
    assert tj[-1] == pytest.approx(10.0)
    assert abs(theta[-1] - thj[-1]) <= 1e-9
    # FMPy's loop starts every connector at 0.0 (its first step sees no reference), the master
    # reads the outputs at t = 0: the transients differ, the settled attitudes do not
    assert np.max(np.abs(theta[late] - np.interp(t[late], tj, thj))) <= 1e-9


def test_the_same_package_gives_the_gauss_seidel_result_under_gauss_seidel(scenario, package):
    gs = run_scenario(scenario, progress=False)
    from_package = run_scenario(load_ssp(package), progress=False)
    assert gs.ok and from_package.ok
    assert scenario.algorithm == "gauss-seidel"
    t, theta = _theta(gs)
    t2, theta2 = _theta(from_package)
    assert np.array_equal(t, t2) and np.array_equal(theta, theta2)
    late = t >= 9.0
    assert np.all(np.abs(theta[late] - FINAL) <= 0.02 * FINAL)


def test_the_robust_controller_swapped_in_runs_from_its_package(fmu_dir, tmp_path):
    """scenarios/swap/slew_fe8_robust.toml (SasaRobustController on the finite-element beam)
    exported and run by FMPy's simulate_ssp: the plant's copy carries discretisation = fem, and
    the loop settles within 2 % by 2 s with one untold sample of latency (Jacobi), as the Jacobi
    master does; the paper's package above needs the echo for that, this controller does not."""
    from fmpy.ssp.simulation import simulate_ssp

    sc = load_scenario(ROOT / "scenarios" / "swap" / "slew_fe8_robust.toml", build_dir=fmu_dir)
    package = export_ssp(sc, tmp_path / "swap.ssp")
    r = simulate_ssp(str(package), stop_time=10.0, step_size=0.01)
    t, theta = r["time"], r["plant.theta"]
    assert np.all(np.abs(theta[t >= 2.0] - FINAL) <= 0.02 * FINAL)
    jac = run_scenario(dataclasses.replace(sc, algorithm="jacobi", order=None), progress=False)
    assert jac.ok, jac.error
    tj, thj = _theta(jac)
    late = t >= 9.0
    # FMPy's loop starts every connector at 0.0, so its first step sees no reference: the slew
    # starts one step later, and the first beam mode's residual ringing (damped by the plant's
    # 0.65 % alone at 100 Hz) keeps 2.4e-9 rad of that difference at 9 s (measured)
    assert np.max(np.abs(theta[late] - np.interp(t[late], tj, thj))) <= 1e-8
