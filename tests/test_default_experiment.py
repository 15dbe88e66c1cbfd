"""Every FMU declares a <DefaultExperiment> that runs the paper slew (start 0, 10 s, 10 ms steps):
the model descriptions of the pythonfmu and native builds, FMI 2.0 and 3.0, and a host that is
told nothing (FMPy's simulate_fmu) runs that experiment."""
from __future__ import annotations

import zipfile
from xml.etree import ElementTree as ET

import tomllib
from pathlib import Path

import numpy as np
import pytest

from sasa.fmi import cbuild
from sasa.fmi.registry import COMPONENTS, NAMES

PAPER_SLEW = Path(__file__).resolve().parents[1] / "scenarios/sampled/slewing_cfg1_delta1.toml"


def _default_experiment(xml: bytes) -> dict[str, float]:
    root = ET.fromstring(xml)
    nodes = root.findall("DefaultExperiment")
    assert len(nodes) == 1
    # schema order (FMI 2.0 and 3.0): after LogCategories, before ModelVariables
    tags = [c.tag for c in root]
    assert tags.index("DefaultExperiment") < tags.index("ModelVariables")
    if "LogCategories" in tags:
        assert tags.index("LogCategories") < tags.index("DefaultExperiment")
    return {k: float(v) for k, v in nodes[0].attrib.items()}


def _paper_slew() -> dict[str, float]:
    sim = tomllib.loads(PAPER_SLEW.read_text())["simulation"]
    return {"startTime": sim["start"], "stopTime": sim["stop"], "stepSize": sim["step"]}


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("fmi_version", [2, 3])
def test_native_model_descriptions_run_the_paper_slew(name, fmi_version):
    iface = COMPONENTS[name].interface()
    if fmi_version == 2:
        xml = cbuild.model_description2(iface, "{x}", ["a.c"])
    else:
        xml = cbuild.model_description3(iface, "{x}")
    assert _default_experiment(xml) == _paper_slew()


def test_pythonfmu_fmus_declare_the_paper_slew(fmu_dir):
    for name in NAMES:
        with zipfile.ZipFile(fmu_dir / f"{name}.fmu") as z:
            assert _default_experiment(z.read("modelDescription.xml")) == _paper_slew(), name


def test_fmpy_runs_the_default_experiment_unasked(tmp_path):
    """A host told nothing runs 0..10 s at 10 ms (FMPy falls back to 1 s at 2 ms without it)."""
    from fmpy import read_model_description, simulate_fmu

    fmu = cbuild.build_native_fmu("SasaReference", tmp_path)
    md = read_model_description(str(fmu))
    assert float(md.defaultExperiment.stopTime) == 10.0
    res = simulate_fmu(str(fmu))
    t = res["time"]
    assert t[0] == 0.0 and t[-1] == pytest.approx(10.0, abs=1e-12)
    assert np.allclose(np.diff(t), 0.01, rtol=0, atol=1e-12)
