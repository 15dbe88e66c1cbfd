"""fmu-manipulation-toolbox's `fmutool -check` (schema conformity and the standard's semantic
rules) on every FMU the project builds: pythonfmu FMI 2.0 and 3.0, native FMI 2.0 and 3.0.

The check is the toolbox's own, independent of FMPy's validation; a copy with one variable's
causality misspelt shows that it reports what it finds.
"""
from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

FMUTOOL = Path(sys.executable).with_name("fmutool")
pytestmark = pytest.mark.skipif(not FMUTOOL.exists(), reason="fmu-manipulation-toolbox (the interop extra) is not installed")


def check(fmu: Path) -> tuple[str, list[str]]:
    """fmutool -check's output and its ERROR lines."""
    p = subprocess.run([str(FMUTOOL), "-input", str(fmu), "-check"], capture_output=True,
                       text=True, timeout=120)
    out = p.stdout + p.stderr
    return out, [line for line in out.splitlines() if line.startswith("ERROR")]


def _fmus(directory: Path) -> list[Path]:
    found = sorted(directory.glob("*.fmu"))
    assert found, f"no FMU in {directory}"
    return found


@pytest.mark.parametrize("kind", ["pythonfmu-2", "pythonfmu-3", "native-2", "native-3"])
def test_every_fmu_passes_fmutool_check(request, kind):
    directory = {"pythonfmu-2": lambda: request.getfixturevalue("fmu_dir"),
                 "pythonfmu-3": lambda: request.getfixturevalue("fmu3_dir"),
                 "native-2": lambda: request.getfixturevalue("native_dir"),
                 "native-3": lambda: request.getfixturevalue("native_dir") / "fmi3"}[kind]()
    version = kind[-1]
    for fmu in _fmus(directory):
        out, errors = check(fmu)
        assert not errors, f"{fmu.name}: {errors}"
        assert f"seems to be compliant with FMI-{version}.0" in out, (fmu.name, out)
        assert f"No semantic error against the FMI-{version} standard" in out, (fmu.name, out)


def test_fmutool_check_reports_a_misspelt_causality(native_dir, tmp_path):
    src = native_dir / "SasaVoltage.fmu"
    bad = tmp_path / "SasaVoltage.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(bad, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                text = data.decode()
                assert 'causality="output"' in text
                data = text.replace('causality="output"', 'causality="outptu"', 1).encode()
            zout.writestr(item, data)
    out, errors = check(bad)
    assert any("unknown causality 'outptu'" in e for e in errors), out
    shutil.rmtree(tmp_path, ignore_errors=True)
