"""Interoperability: the sasa FMUs in importers sasa did not write.

* libcosim (Open Simulation Platform, libcosimpy): its fixed-step algorithm against the sasa
  master in Jacobi mode, same scenario, same 0.01 s step.
* a C host (interop/c_host/sasa_host.c), compiled here with the system compiler against FMPy's
  copy of the FMI 2.0 headers, loading the FMU binaries with dlopen.

The scenario is scenarios/interop/slew_100hz_jacobi.toml: a 10 s horizon, 100 Hz coupling, gains
that are stable at that rate (the paper's K_theta = 0.5 and K_xi = 0.5 are not).
"""
from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "interop" / "slew_100hz_jacobi.toml"
THETA_TOL = 1e-9  # rad

HAVE_LIBCOSIM = importlib.util.find_spec("libcosimpy") is not None
needs_libcosim = pytest.mark.skipif(
    not HAVE_LIBCOSIM, reason="libcosimpy is not installed (pip install -e '.[interop]', part of `make setup`)")


def _env() -> dict:
    env = dict(os.environ)
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    return env


@pytest.fixture(scope="module")
def scenario(fmu_dir):
    from sasa.cosim.scenario import load_scenario

    return load_scenario(SCENARIO, build_dir=fmu_dir)


@pytest.fixture(scope="module")
def master_run(scenario):
    """The sasa master (FMPy FMU2Slave) on the interop scenario, Jacobi at 0.01 s."""
    from sasa.cosim.master import run_scenario

    assert scenario.algorithm == "jacobi" and scenario.step == 0.01
    r = run_scenario(scenario, progress=False)
    assert r.ok, r.error
    return r


def _compare(master, columns, data, names, tol, skip_first=True):
    """Max |difference| per column (from t_1 on when skip_first); returns a dict and a text."""
    lo = 1 if skip_first else 0
    assert len(data) == len(master.data), (len(data), len(master.data))
    np.testing.assert_allclose(data[lo:, 0], master.data[lo:, 0], rtol=0, atol=1e-12)
    diffs = {}
    for c in names:
        a = master.column(c)[lo:]
        b = data[lo:, columns.index(c)]
        diffs[c] = float(np.max(np.abs(a - b)))
    text = ", ".join(f"{c}: {d:.3g} (max |value| {np.max(np.abs(master.column(c))):.3g})"
                     for c, d in diffs.items())
    return diffs, text


def test_interop_scenario_is_bounded_and_moves_toward_the_target(master_run):
    """At 100 Hz with these gains the sampled loop is stable: no saturation, theta stays small and
    positive (the slew is to +1 mrad) and its rate decays. A non-trivial signal to compare."""
    th = master_run.column("plant.theta")
    V = master_run.column("controller.V[1]")
    print(f"theta(10 s) = {th[-1]:.6g} rad, max |V| = {np.max(np.abs(V)):.4g} V")
    assert np.all(np.isfinite(th))
    assert np.max(np.abs(V)) < 200.0            # never saturates: the loop is linear, not clipped
    assert 1e-7 < th[-1] < 1e-3
    assert np.max(np.abs(th)) < 1e-3
    assert abs(master_run.column("plant.theta_dot")[-1]) < 1e-6


@needs_libcosim
def test_libcosim_fixed_step_matches_the_sasa_master_in_jacobi_mode(scenario, master_run, tmp_path, fmu_dir):
    """libcosim's fixed-step algorithm (every slave steps from the values exchanged at t_k) runs
    the three FMUs (in a child process: libcosim segfaults instead of raising on some FMU errors)
    and gives theta(t) within 1e-9 rad of the sasa master's Jacobi run. Measured: 3.5e-16 rad,
    round-off: libcosim's time points k * 1e7 ns / 1e9 differ from k * 0.01 in the last bit.
    libcosim initialises inside its first step, so the t_0 row is not compared (it is rest)."""
    from sasa.cosim.results import read_csv

    out = tmp_path / "libcosim.csv"
    p = subprocess.run([sys.executable, "-m", "sasa.interop.libcosim", str(SCENARIO), "--build-dir", str(fmu_dir),
                        "-o", str(out)], capture_output=True, text=True, env=_env(), timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    columns, data = read_csv(out)
    names = ["plant.theta", "plant.theta_dot", "plant.tip_deflection", "controller.V[1]", "reference.theta_d"]
    diffs, text = _compare(master_run, columns, data, names, THETA_TOL)
    print("libcosim vs sasa master (jacobi, 0.01 s):", text)
    assert diffs["plant.theta"] < THETA_TOL, text
    assert diffs["plant.tip_deflection"] < 1e-12, text
    assert diffs["controller.V[1]"] < 1e-9, text


needs_cc = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                              reason="no C compiler (cc/gcc) on PATH")


@needs_cc
def test_c_host_runs_the_fmus_and_matches_the_sasa_master(scenario, master_run, tmp_path):
    """interop/c_host/sasa_host.c, compiled here against FMPy's FMI 2.0 headers, dlopens the three
    FMUs' linux64 binaries and runs the scenario (Jacobi, as the master). The environment is what
    any non-Python host needs for pythonfmu FMUs and nothing more: libpython preloaded
    (LD_PRELOAD) and PYTHONPATH naming the site-packages with numpy/scipy.

    Unrepaired, pythonfmu's exit-time fault makes such a host abort in free() at exit now and then
    (the FMUs repair it, :func:`sasa.fmi.native.make_exit_safe`): the run must end with the host's
    "sasa_host: done" line and exit status 0. Measured: bit-equal to the master (0 rad difference)."""
    from sasa.interop.chost import build_host, host_env, run_host, write_plan
    from sasa.cosim.results import read_csv

    exe = build_host(tmp_path / "sasa_host")
    plan = write_plan(scenario, tmp_path / "work")
    env = host_env()
    assert Path(env["LD_PRELOAD"]).is_file() and "site-packages" in env["PYTHONPATH"]
    out = tmp_path / "c_host.csv"
    p = run_host(exe, plan, out, timeout=300)
    print(f"C host exit status {p.returncode}; stderr tail: {p.stderr[-300:]!r}")
    assert out.is_file(), p.stderr[-3000:]
    assert p.returncode == 0 and "sasa_host: done" in p.stderr, p.stderr[-3000:]
    columns, data = read_csv(out)
    assert columns == master_run.columns
    names = ["plant.theta", "plant.theta_dot", "plant.tip_deflection", "controller.V[1]", "reference.theta_d"]
    diffs, text = _compare(master_run, columns, data, names, THETA_TOL, skip_first=False)
    print("C host vs sasa master (jacobi, 0.01 s):", text)
    assert diffs["plant.theta"] < THETA_TOL, text
    assert diffs["plant.tip_deflection"] < 1e-12, text
    assert diffs["controller.V[1]"] < 1e-9, text


# ----------------------------------------------------------------------------------------------
# SSP


@pytest.fixture(scope="module")
def ssp_file(fmu_dir, tmp_path_factory):
    """`sasa export-ssp` of the interop scenario."""
    from sasa.cli import main

    out = tmp_path_factory.mktemp("ssp") / "slew_100hz_jacobi.ssp"
    assert main(["export-ssp", str(SCENARIO), "--build-dir", str(fmu_dir), "-o", str(out)]) == 0
    return out


def test_export_ssp_writes_a_schema_valid_package_with_units_parameters_and_experiment(ssp_file, scenario):
    """The package holds SystemStructure.ssd and the three FMUs under resources/; the SSD validates
    against the SSP 1.0 XML schema (the normative XSDs, as FMPy ships them) and carries the
    components, connectors with the FMUs' units, every connection, the parameter values and the
    default experiment with the fixed step."""
    from lxml import etree

    from sasa.interop.ssp import NS, SSD_NAME, validate_ssd

    with zipfile.ZipFile(ssp_file) as z:
        names = sorted(z.namelist())
        ssd = z.read(SSD_NAME)
    # an instance given parameters gets its own copy declaring them (tests/test_ssp_hosts.py)
    assert names == [SSD_NAME, "resources/SasaController_controller.fmu", "resources/SasaPlant.fmu",
                     "resources/SasaReference_reference.fmu"], names
    validate_ssd(ssd)
    root = etree.fromstring(ssd)
    assert root.get("version") == "1.0"
    comps = {c.get("name"): c for c in root.findall("ssd:System/ssd:Elements/ssd:Component", NS)}
    assert set(comps) == {"reference", "plant", "controller"}
    assert comps["plant"].get("source") == "resources/SasaPlant.fmu"
    theta = comps["plant"].find("ssd:Connectors/ssd:Connector[@name='theta']", NS)
    assert theta.get("kind") == "output" and theta.find("ssc:Real", NS).get("unit") == "rad"
    v_in = comps["plant"].find("ssd:Connectors/ssd:Connector[@name='V[1]']", NS)
    assert v_in.get("kind") == "input" and v_in.find("ssc:Real", NS).get("unit") == "V"
    units = {u.get("name") for u in root.findall("ssd:Units/ssc:Unit", NS)}
    assert {"rad", "rad/s", "V", "m"} <= units
    volt = root.find("ssd:Units/ssc:Unit[@name='V']/ssc:BaseUnit", NS)
    assert (volt.get("kg"), volt.get("m"), volt.get("s"), volt.get("A")) == ("1", "2", "-3", "-1")
    conns = root.findall("ssd:System/ssd:Connections/ssd:Connection", NS)
    assert len(conns) == len(scenario.connections)
    got = {(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
           for c in conns}
    assert got == {(c.src, c.src_var, c.dst, c.dst_var) for c in scenario.connections}
    k = comps["controller"].find(".//ssv:Parameter[@name='K_theta']/ssv:Real", NS)
    assert float(k.get("value")) == scenario.instances["controller"].parameters["K_theta"]
    drive = comps["controller"].find(".//ssv:Parameter[@name='drive[1]']/ssv:Boolean", NS)
    assert drive.get("value") == "true"
    de = root.find("ssd:DefaultExperiment", NS)
    assert float(de.get("startTime")) == 0.0 and float(de.get("stopTime")) == 10.0
    step = de.find(".//osp:FixedStepAlgorithm", NS)
    assert float(step.get("baseStepSize")) == 0.01


def test_ssd_schema_validation_rejects_a_broken_description(ssp_file):
    """The schema check is real: a connector without its required kind fails it."""
    from sasa.interop.ssp import SSD_NAME, validate_ssd

    with zipfile.ZipFile(ssp_file) as z:
        ssd = z.read(SSD_NAME)
    broken = ssd.replace(b'kind="output"', b'', 1)
    with pytest.raises(ValueError, match="SSP 1.0 schema"):
        validate_ssd(broken)


def test_sasa_run_accepts_the_ssp_package_and_reproduces_the_toml_run(ssp_file, master_run, tmp_path):
    """`sasa run FILE.ssp`: components, parameters and connections come from the SSD, the rest
    (algorithm, recorded signals, metrics) from the package's sasa annotation. Same theta(t) as
    the TOML scenario, bit for bit."""
    from sasa.cli import main
    from sasa.cosim.results import read_csv

    assert main(["run", str(ssp_file), "--out", str(tmp_path), "--no-plot", "--no-progress"]) == 0
    columns, data = read_csv(tmp_path / ssp_file.stem / "results.csv")
    assert columns == master_run.columns
    theta = master_run.column("plant.theta")
    d = float(np.max(np.abs(data[:, columns.index("plant.theta")] - theta)))
    print(f"sasa run .ssp vs .toml: max |d theta| = {d:.3g} rad (CSV has 12 significant digits)")
    assert d <= 1e-11 * np.max(np.abs(theta))  # equal up to the CSV's rounding


@needs_libcosim
def test_libcosim_ssp_loader_runs_the_package_and_matches_the_sasa_master(ssp_file, master_run, tmp_path):
    """The same package in libcosim's own SSP loader (cosim_ssp_fixed_step_execution_create): its
    fixed step from the DefaultExperiment's OSP annotation, parameters from the parameter
    bindings. theta(t) within 1e-9 rad of the sasa master (measured 4e-16 rad)."""
    from sasa.cosim.results import read_csv

    out = tmp_path / "libcosim_ssp.csv"
    names = ["plant.theta", "plant.tip_deflection", "controller.V[1]", "reference.theta_d"]
    p = subprocess.run([sys.executable, "-m", "sasa.interop.libcosim", "--ssp", str(ssp_file), "-o", str(out),
                        "--record", *names], capture_output=True, text=True, env=_env(), timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    columns, data = read_csv(out)
    diffs, text = _compare(master_run, columns, data, names, THETA_TOL)
    print("libcosim SSP loader vs sasa master:", text)
    assert diffs["plant.theta"] < THETA_TOL, text
    assert diffs["controller.V[1]"] < 1e-9, text


# ----------------------------------------------------------------------------------------------
# FMI cross-check package


def test_crosscheck_package_has_the_cross_check_layout_and_reproduces(fmu_dir, master_run, tmp_path):
    """`sasa crosscheck` writes fmus/2.0/cs/linux64/sasa/<version>/<Model>/ with the FMU,
    <Model>_in.csv (inputs), <Model>_ref.csv, <Model>_ref.opt and ReadMe.md for the three FMUs.
    Checks: the .opt holds the cross-check keys; an independent re-simulation from the files alone
    (FMPy, defaults, inputs from _in.csv) reproduces every _ref.csv; and the plant's reference,
    made by FMPy from the recorded voltages, equals the sasa master's closed-loop plant output."""
    from sasa.cli import main
    from sasa.interop.crosscheck import read_cc_csv, read_opt, simulate_from_files

    assert main(["crosscheck", "--out", str(tmp_path), "--build-dir", str(fmu_dir), "--scenario", str(SCENARIO)]) == 0
    dirs = sorted((tmp_path / "fmus" / "2.0" / "cs" / "linux64" / "sasa").glob("*/*"))
    assert [d.name for d in dirs] == ["SasaController", "SasaPlant", "SasaReference"]
    for d in dirs:
        m = d.name
        files = sorted(f.name for f in d.iterdir())
        expected = sorted([f"{m}.fmu", f"{m}_ref.csv", f"{m}_ref.opt", "ReadMe.md"]
                          + ([] if m == "SasaReference" else [f"{m}_in.csv"]))
        assert files == expected, files
        opt = read_opt(d / f"{m}_ref.opt")
        assert opt == {"StepSize": 0.01, "StartTime": 0.0, "StopTime": 10.0, "RelTol": 1e-6}
        names, ref = read_cc_csv(d / f"{m}_ref.csv")
        assert names[0] == "time" and len(ref) == 1001 and np.all(np.isfinite(ref))
        again_names, again = simulate_from_files(d)
        assert again_names == names
        err = float(np.max(np.abs(again - ref)))
        print(f"{m}: re-simulated from the files, max |difference| = {err:.3g}")
        assert err == 0.0
        assert "_ref.csv" in (d / "ReadMe.md").read_text()
    names, ref = read_cc_csv(dirs[1] / "SasaPlant_ref.csv")
    d = float(np.max(np.abs(ref[:, names.index("theta")] - master_run.column("plant.theta"))))
    print(f"SasaPlant reference vs master closed loop: max |d theta| = {d:.3g} rad")
    assert d < THETA_TOL
    ctrl_in, data = read_cc_csv(dirs[0] / "SasaController_in.csv")
    assert ctrl_in[:3] == ["time", "theta", "theta_dot"] and "theta_d_ddot" in ctrl_in


# -- the sampled-data controller in the third-party hosts -----------------------------------------

SAMPLED_SCENARIO = ROOT / "scenarios" / "interop" / "slew_100hz_sampled_jacobi.toml"


@pytest.fixture(scope="module")
def sampled_master_run(fmu_dir):
    """The sasa master on the sampled-data interop scenario: Jacobi at 0.01 s, the paper's gains,
    sample_delay = 1."""
    from sasa.cosim.master import run_scenario
    from sasa.cosim.scenario import load_scenario

    sc = load_scenario(SAMPLED_SCENARIO, build_dir=fmu_dir)
    assert sc.algorithm == "jacobi" and sc.step == 0.01
    assert sc.instances["controller"].parameters["sample_delay"] == 1
    r = run_scenario(sc, progress=False)
    assert r.ok, r.error
    return r


def test_sampled_interop_scenario_slews_with_the_paper_gains(sampled_master_run):
    """The paper's simulation gains at 100 Hz in a Jacobi host: the slew completes (the
    zero-order hold with these gains has spectral radius 3.6 at 0.01 s, Jacobi)."""
    r = sampled_master_run
    th, thd = r.column("plant.theta"), r.column("reference.theta_d")
    V = np.abs(r.column("controller.V[1]")).max()
    print(f"theta(10 s) = {th[-1]:.6g} rad (target {thd[-1]:.6g}), max |V| = {V:.4g} V")
    assert V < 200.0
    assert abs(th[-1] - thd[-1]) < 0.05 * abs(thd[-1])


@needs_libcosim
def test_libcosim_runs_the_sampled_data_controller_like_the_sasa_master(sampled_master_run, tmp_path, fmu_dir):
    """libcosim's fixed-step algorithm on the sampled-data scenario agrees with the sasa master's
    Jacobi run to 1e-9 rad (measured 2.1e-14 rad)."""
    from sasa.cosim.results import read_csv

    out = tmp_path / "libcosim_sampled.csv"
    p = subprocess.run([sys.executable, "-m", "sasa.interop.libcosim", str(SAMPLED_SCENARIO), "--build-dir",
                        str(fmu_dir), "-o", str(out)], capture_output=True, text=True, env=_env(), timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    columns, data = read_csv(out)
    names = ["plant.theta", "plant.theta_dot", "controller.V[1]"]
    diffs, text = _compare(sampled_master_run, columns, data, names, THETA_TOL)
    print("libcosim vs sasa master (sampled-data, jacobi, 0.01 s):", text)
    assert diffs["plant.theta"] < THETA_TOL, text


def _have_ecos() -> bool:
    if importlib.util.find_spec("ecospy") is None:
        return False
    return subprocess.run(["sh", "-c", "ldconfig -p | grep -q 'libtbb\\.so\\.12'"]).returncode == 0


needs_ecos = pytest.mark.skipif(not _have_ecos(), reason="ecospy or libtbb12 missing (`make setup` installs both)")


@needs_ecos
def test_ecos_runs_the_sampled_data_controller_like_the_sasa_master(sampled_master_run, tmp_path, fmu_dir):
    """Ecos (ecospy) on the sampled-data scenario, in a child process, agrees with the sasa
    master's Jacobi run to 1e-9 rad (measured 1.1e-12 rad). Ecos steps every model from the
    values at t_k (Jacobi); it reads the controller's outputs for its recorder after the inputs
    changed, which the controller answers with a fresh prediction without disturbing the loop."""
    from sasa.cosim.results import read_csv

    out = tmp_path / "ecos_sampled.csv"
    p = subprocess.run([sys.executable, "-m", "sasa.interop.ecos", str(SAMPLED_SCENARIO), "--build-dir",
                        str(fmu_dir), "-o", str(out)], capture_output=True, text=True, env=_env(), timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    columns, data = read_csv(out)
    names = ["plant.theta", "plant.theta_dot"]
    diffs, text = _compare(sampled_master_run, columns, data, names, THETA_TOL)
    print("Ecos vs sasa master (sampled-data, jacobi, 0.01 s):", text)
    assert diffs["plant.theta"] < THETA_TOL, text
