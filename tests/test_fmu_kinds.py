"""`sasa run` picks the native FMU of each standard instance where it is built and can serve the
scenario (sasa.fmi.kinds), else the pythonfmu one, and says which ran and why."""
from __future__ import annotations

import dataclasses
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from sasa.cosim.master import run_scenario
from sasa.cosim.scenario import load_scenario, load_scenario_doc
from sasa.fmi import registry
from sasa.fmi.kinds import native_refusal, prefer_native

ROOT = Path(__file__).resolve().parents[1]
needs_cc = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                              reason="no C compiler")


@pytest.mark.parametrize("component,override,word", [
    ("SasaController", {"design_model": 1}, "design_model = fem"),
    ("SasaController", {"metric": 2}, "metric = pullback"),
    ("SasaMarkers", {"basis": 1}, "basis = fem"),
    ("SasaMarkers", {"noise_std": 1e-6}, "noise_std = 1e-06"),
    ("SasaMarkers", {"theta_noise_std": 1e-6}, "theta_noise_std = 1e-06"),
    ("SasaRobustController", {"design_modes": 40}, "design_modes = 40"),
    ("SasaRobustController", {"design_elements": 600}, "design_elements = 600"),
])
def test_native_refusal_names_the_parameter(component, override, word):
    assert native_refusal(component, registry.component_values(component)) is None
    why = native_refusal(component, registry.component_values(component, override))
    assert why is not None and why.startswith(word), why


def test_every_default_instance_can_run_native():
    for component in registry.NAMES:
        assert native_refusal(component, registry.component_values(component)) is None, component
    # the native SasaPlant has the finite-element plant too
    assert native_refusal("SasaPlant", registry.component_values("SasaPlant", {"discretisation": 1})) is None


@needs_cc
def test_prefer_native_moves_each_instance_it_can_and_agrees_with_pythonfmu(fmu_dir, native_dir):
    sc = load_scenario(ROOT / "scenarios" / "stiff" / "slewing_cfg1_delta0.5.toml", build_dir=fmu_dir)
    sc = dataclasses.replace(sc, stop=0.5, n_steps=50)
    nat, choice = prefer_native(sc, fmu_dir, native_dir)
    assert {n: k for n, (k, _, _) in choice.kinds.items()} == {
        "reference": "native", "plant": "native", "controller": "native"}
    assert all(i.fmu.parent == native_dir.resolve() for i in nat.instances.values())
    a, b = run_scenario(sc, progress=False), run_scenario(nat, progress=False)
    assert a.ok and b.ok
    # docs/measurements/native-vs-pythonfmu-agreement.md: round-off, about 1e-13 rad
    assert np.max(np.abs(a.column("plant.theta") - b.column("plant.theta"))) < 1e-12

    doc = tomllib.loads((ROOT / "scenarios" / "stiff" / "slewing_cfg1_delta0.5.toml").read_text())
    doc["instances"]["controller"].setdefault("parameters", {})["metric"] = "pullback"
    path = ROOT / "scenarios" / "stiff" / "slewing_cfg1_delta0.5.toml"
    sc = load_scenario_doc(doc, path, build_dir=fmu_dir)
    mixed, choice = prefer_native(sc, fmu_dir, native_dir)
    kind, where, why = choice.kinds["controller"]
    assert kind == "pythonfmu" and where.parent == fmu_dir.resolve() and "metric = pullback" in why
    assert choice.kinds["plant"][0] == choice.kinds["reference"][0] == "native"
    assert mixed.instances["controller"] is sc.instances["controller"]
    assert mixed.instances["plant"].fmu.parent == native_dir.resolve()


@needs_cc
@pytest.mark.parametrize("row", ["baseline", "robust"])
def test_prefer_native_for_a_matrix_cell_document(fmu_dir, native_dir, row):
    """A robustness-matrix cell with noisy markers at 50 Hz (a document, no scenario file of its
    name): the controller and the plant run native, the noisy markers pythonfmu; theta within
    1e-12 rad of the all-pythonfmu run."""
    from sasa.study import matrix as mx
    entry = mx.ROWS["baseline"] if row == "baseline" else {
        "fmu": "SasaRobustController", "sampled": False, "parameters": {"damping_gain": 2.0}}
    cell = mx.Cell(row, "FE-8", "nominal", "markers-noise", 1, 50.0, "slew")
    doc = mx.cell_doc(cell, entry)
    path = mx.SCENARIO_DIR / f"{cell.name}.toml"
    assert not path.exists()
    sc = load_scenario_doc(doc, path, build_dir=fmu_dir)
    sc = dataclasses.replace(sc, stop=2.0, n_steps=100)
    nat, choice = prefer_native(sc, fmu_dir, native_dir, doc=doc)
    kinds = {n: k for n, (k, _, _) in choice.kinds.items()}
    assert kinds == {"reference": "native", "plant": "native", "controller": "native",
                     "markers": "pythonfmu"}, choice.lines()
    assert "noise_std" in choice.kinds["markers"][2]
    a, b = run_scenario(sc, progress=False), run_scenario(nat, progress=False)
    assert a.ok and b.ok
    assert np.max(np.abs(b.column("plant.theta"))) > 5e-4
    assert np.max(np.abs(a.column("plant.theta") - b.column("plant.theta"))) < 1e-12


def test_prefer_native_without_native_fmus_keeps_pythonfmu_and_says_why(fmu_dir, tmp_path):
    sc = load_scenario(ROOT / "scenarios" / "stiff" / "slewing_cfg1_delta0.5.toml", build_dir=fmu_dir)
    same, choice = prefer_native(sc, fmu_dir, tmp_path / "none")
    assert same is sc
    assert all(k == "pythonfmu" and why.startswith("no ") for k, _, why in choice.kinds.values())


@needs_cc
def test_sasa_run_says_which_kind_ran(fmu_dir, native_dir, tmp_path):
    proj = tmp_path / "proj"
    (proj / "scenarios").mkdir(parents=True)
    (proj / "pyproject.toml").write_text("")
    shutil.copytree(fmu_dir, proj / "build")
    shutil.copytree(native_dir, proj / "build" / "native")
    text = (ROOT / "scenarios" / "openloop" / "bus_step_160V.toml").read_text()
    sc = proj / "scenarios" / "short.toml"
    sc.write_text(text.replace("stop = ", "stop = 0.05 #", 1))
    exe = Path(sys.executable).with_name("sasa")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "sasa.cli"]
    p = subprocess.run(cmd + ["run", str(sc), "--out", str(tmp_path / "res"), "--no-plot",
                              "--no-progress"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert "short: voltage: native" in p.stderr and "short: plant: native" in p.stderr, p.stderr
    p = subprocess.run(cmd + ["run", str(sc), "--out", str(tmp_path / "res2"), "--no-plot",
                              "--no-progress", "--pythonfmu"], capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0 and "native" not in p.stderr, p.stderr
