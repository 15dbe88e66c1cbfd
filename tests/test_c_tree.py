"""The package's C tree (sasa/c): the native FMUs export every function of their FMI version."""
from __future__ import annotations

import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

from sasa.ccompiler import C_DIR, find_compiler
from sasa.fmi import cbuild

needs_cc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")


def header_functions(version: int) -> set[str]:
    """The functions fmi<version>Functions.h (FMPy's copy of the standard header) declares."""
    text = (cbuild.fmi_headers() / f"fmi{version}Functions.h").read_text()
    return set(re.findall(rf"FMI{version}_Export\s+fmi{version}\w+TYPE\s+(fmi{version}\w+)\s*;",
                          text))


def test_the_header_parser_finds_the_standard_functions():
    assert len(header_functions(2)) == 44
    assert len(header_functions(3)) == 75
    assert {"fmi2DoStep", "fmi2GetNominalsOfContinuousStates"} <= header_functions(2)
    assert {"fmi3DoStep", "fmi3GetFloat32", "fmi3ActivateModelPartition"} <= header_functions(3)


@pytest.fixture(scope="module")
def small_native(tmp_path_factory) -> Path:
    """SasaReference and SasaVoltage, native, FMI 2.0 and 3.0 (the quickest to compile)."""
    out = tmp_path_factory.mktemp("native_small")
    cbuild.build_native_fmus(out, components=("SasaReference", "SasaVoltage"), quiet=True)
    return out


def _exports(fmu: Path, platform: str, tmp: Path) -> set[str]:
    name = f"binaries/{platform}/{fmu.stem}.so"
    with zipfile.ZipFile(fmu) as z:
        z.extract(name, tmp)
    out = subprocess.run(["nm", "-D", "--defined-only", str(tmp / name)], capture_output=True,
                         text=True, check=True).stdout
    return {line.split()[-1] for line in out.splitlines() if line.strip()}


@needs_cc
@pytest.mark.skipif(shutil.which("nm") is None, reason="no nm")
@pytest.mark.parametrize("version,platform,subdir", [(2, "linux64", "."), (3, "x86_64-linux", "fmi3")])
@pytest.mark.parametrize("component", ["SasaReference", "SasaVoltage"])
def test_native_binary_exports_exactly_the_functions_of_its_fmi_version(
        small_native, tmp_path, version, platform, subdir, component):
    """Every function of fmi2Functions.h / fmi3Functions.h is exported under its unprefixed name
    (importers such as FMPy resolve them all), and no other fmi function."""
    exports = _exports(small_native / subdir / f"{component}.fmu", platform, tmp_path)
    fmi = {s for s in exports if s.startswith("fmi")}
    assert fmi == header_functions(version), (sorted(header_functions(version) - fmi),
                                              sorted(fmi - header_functions(version)))
