"""The package as a user installs it: ``pip install`` of the wheel (not editable) into a fresh
virtual environment outside the checkout, then ``sasa build`` and ``sasa run`` there; and
``sasa build`` without a C compiler.

The wheel is built from a copy of the checkout's tracked inputs (pyproject.toml, README.md,
fmu_src/ without caches and compiled libraries) with ``pip wheel --no-deps`` and installed with
``pip install --no-deps`` into a new venv (no system site-packages). Its dependencies (numpy,
scipy, FMPy, pythonfmu, pythonfmu3, matplotlib) are the checkout venv's: a ``.pth`` file adds that
venv's site-packages after the new venv's own, so the results can be compared bit for bit with
the checkout's (the same numpy and scipy) and no download is needed. ``sasa`` itself comes from
the wheel only: the checkout's editable install is a ``.pth`` hook of its venv, which a directory
added by a ``.pth`` line does not run, and the test checks where ``sasa`` is imported from.
"""
from __future__ import annotations

import os
import shutil
import site
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from sasa.ccompiler import C_DIR, find_compiler
from sasa.fmi import registry
from sasa.fmi.cbuild import NATIVE_COMPONENTS, build_native_fmus

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "paper" / "slewing_cfg1_delta0.5.toml"
STOP = 0.1
"""The scenario's first 0.1 s (2000 steps of 5e-5 s, as tests/test_outputs_unchanged.py). Each
kind of FMU is compared with the same kind built by the checkout: the native and the pythonfmu
plant agree to round-off here, not bit for bit (tests/test_native_fmus.py)."""

needs_cc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")


def _run(cmd, cwd: Path, env: dict | None = None, timeout: float = 600) -> subprocess.CompletedProcess:
    p = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True,
                       timeout=timeout)
    assert p.returncode == 0, f"{' '.join(map(str, cmd))}: exit {p.returncode}\n{p.stdout}\n{p.stderr}"
    return p


def _copy_sources(dest: Path) -> Path:
    """pyproject.toml, README.md and fmu_src/ of the checkout, without caches, egg-info and
    compiled libraries (what a clean clone has)."""
    dest.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copyfile(ROOT / name, dest / name)
    shutil.copytree(ROOT / "fmu_src", dest / "fmu_src",
                    ignore=shutil.ignore_patterns("__pycache__", "*.so", "*.egg-info", "*.pyc"))
    return dest


def _short_scenario(dest: Path) -> Path:
    text = SCENARIO.read_text()
    assert "stop = 10.0\n" in text
    dest.write_text(text.replace("stop = 10.0\n", f"stop = {STOP}\n", 1))
    return dest


def _env(tmp: Path, **extra) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["SASA_CACHE_DIR"] = str(tmp / "cache")      # no library compiled by the checkout
    env.update(extra)
    return env


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("wheel")
    src = _copy_sources(tmp / "src")
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", tmp / "dist", src], tmp)
    (path,) = (tmp / "dist").glob("sasa-*.whl")
    return path


@pytest.mark.slow
def test_the_wheel_holds_every_file_of_the_c_tree(wheel):
    with zipfile.ZipFile(wheel) as z:
        shipped = {n for n in z.namelist() if n.startswith("sasa/c/")}
    tree = {f"sasa/c/{p.relative_to(C_DIR).as_posix()}" for p in C_DIR.rglob("*")
            if p.suffix in (".c", ".h")}
    assert shipped == tree
    for entry in registry.COMPONENTS.values():
        for path in entry.c_sources:
            assert f"sasa/c/{path}" in shipped, (entry.name, path)


@pytest.mark.slow
@needs_cc
def test_installed_wheel_builds_every_fmu_and_runs_a_paper_scenario_as_the_checkout(
        wheel, tmp_path, fmu_dir):
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", venv], tmp_path)
    py = venv / "bin" / "python"
    _run([py, "-m", "pip", "install", "--no-deps", "--no-index", "-q", wheel], tmp_path)
    purelib = Path(_run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                        tmp_path).stdout.strip())
    (purelib / "_sasa_test_dependencies.pth").write_text(
        "".join(f"{p}\n" for p in site.getsitepackages()))
    env = _env(tmp_path)
    where = _run([py, "-c", "import sasa; print(sasa.__file__)"], tmp_path, env).stdout.strip()
    assert Path(where).is_relative_to(purelib), where

    sasa = venv / "bin" / "sasa"
    out = tmp_path / "build"
    _run([sasa, "build", "--quiet", "--out", out], tmp_path, env)
    _run([sasa, "build", "--quiet", "--fmi", "3", "--out", out / "fmi3"], tmp_path, env)
    expected = [out / f"{n}.fmu" for n in registry.NAMES] \
        + [out / "fmi3" / f"{n}.fmu" for n in registry.NAMES] \
        + [out / "native" / f"{n}.fmu" for n in NATIVE_COMPONENTS] \
        + [out / "native" / "fmi3" / f"{n}.fmu" for n in NATIVE_COMPONENTS]
    assert [p for p in expected if not p.is_file()] == []
    with zipfile.ZipFile(out / "SasaPlant.fmu") as z:      # the plant kernel, compiled in the venv
        assert any(n.endswith(".so") and "/c/kernel/_stepper_kernel-" in n for n in z.namelist())

    checkout_native = build_native_fmus(tmp_path / "checkout-native", quiet=True, fmi_versions=(2,))
    scenario = _short_scenario(tmp_path / "slew.toml")
    checkout = Path(sys.executable).with_name("sasa")
    runs = {"wheel-pythonfmu": (sasa, out), "checkout-pythonfmu": (checkout, fmu_dir),
            "wheel-native": (sasa, out / "native"),
            "checkout-native": (checkout, checkout_native[0].parent)}
    results = {}
    for label, (exe, build_dir) in runs.items():
        _run([exe, "run", scenario, "--out", tmp_path / label, "--build-dir", build_dir,
              "--no-build", "--no-plot", "--no-progress"], tmp_path, env)
        results[label] = (tmp_path / label / "slew" / "results.csv").read_bytes()
    assert results["checkout-pythonfmu"].count(b"\n") > 10
    assert results["wheel-pythonfmu"] == results["checkout-pythonfmu"]
    assert results["wheel-native"] == results["checkout-native"]


@pytest.mark.slow
def test_build_without_a_c_compiler_says_so_in_one_line_and_builds_the_pythonfmu_fmus(tmp_path):
    exe = Path(sys.executable).with_name("sasa")
    out = tmp_path / "build"
    p = _run([exe, "build", "--quiet", "--out", out], tmp_path,
             _env(tmp_path, CC=str(tmp_path / "no-such-compiler")))
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "no C compiler" in lines[0] and "no native FMUs" in lines[0], p.stderr
    assert "Traceback" not in p.stderr
    assert sorted(f.name for f in out.glob("*.fmu")) == sorted(f"{n}.fmu" for n in registry.NAMES)
    assert not (out / "native").exists()
    with zipfile.ZipFile(out / "SasaReference.fmu") as z:    # pythonfmu's own binary, no shim
        assert not any(n.endswith("_pythonfmu.so") for n in z.namelist())
