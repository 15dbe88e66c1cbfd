"""SasaIntegralController.fmu: SasaController's interface, the integral baseline's law through
the master (against the linear sampled loop of sasa.robustness), its errors."""
from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from sasa import robustness as rb
from sasa.baseline import BaselineGains
from sasa.cosim.master import run_scenario
from sasa.cosim.scenario import load_scenario_doc
from sasa.fmi.registry import interface

ROOT = Path(__file__).resolve().parents[1]
SLEW = ROOT / "scenarios" / "sampled" / "slewing_cfg1_delta0.5.toml"


def _doc(plant: dict, stop: float = 3.0, algorithm: str = "gauss-seidel", **ctl) -> dict:
    doc = tomllib.loads(SLEW.read_text())
    doc["simulation"].update(stop=stop, algorithm=algorithm)
    if algorithm == "jacobi":
        doc["simulation"].pop("order", None)
    doc["instances"]["plant"]["parameters"] = plant
    doc["instances"]["controller"] = {"fmu": "SasaIntegralController", "parameters": ctl}
    return doc


def _run(doc, fmu_dir):
    r = run_scenario(load_scenario_doc(doc, SLEW, build_dir=fmu_dir), progress=False)
    assert r.ok, r.error
    return r


def test_inputs_and_outputs_are_sasacontrollers():
    """Every input of SasaController, with its name, unit, causality and variability, in the
    same order; V[1..n] and saturated as outputs with SasaController's units."""
    ours, theirs = interface("SasaIntegralController"), interface("SasaController")
    key = lambda v: (v.name, v.unit, v.causality, v.variability, v.type)  # noqa: E731
    assert [key(v) for v in ours if v.causality == "input"] == \
        [key(v) for v in theirs if v.causality == "input"]
    out = {v.name: key(v) for v in theirs if v.causality == "output"}
    mine = [key(v) for v in ours if v.causality == "output"]
    assert mine == [out["V[1]"], out["V[2]"], out["saturated"]]


@pytest.mark.parametrize("algorithm, latency", [("gauss-seidel", 0), ("jacobi", 1)])
def test_fmu_slew_on_fe8_is_the_linear_sampled_loop(fmu_dir, algorithm, latency):
    """The FE-8 plant FMU with the baseline FMU at 100 Hz, Gauss-Seidel (plant first) and
    Jacobi, against the linear cell loop with 0 and 1 sample of latency (sasa.robustness.simulate,
    no noise; with Gauss-Seidel the command reaches the prefilter one sample later): the same
    attitude to 1e-3 of the slew."""
    r = _run(_doc({"discretisation": 1, "fem_modes": 8}, algorithm=algorithm), fmu_dir)
    t, theta = r.column("time"), r.column("plant.theta")
    task = {**rb.SLEW, "duration": 3.0, "start": 0.01 if latency == 0 else 0.0}
    lin_run = rb.simulate(rb.BaselineLaw(BaselineGains(), 0.01), rb.cell_plant("FE-8", "nominal"),
                          0.01, task, latency=latency, noise=0.0)
    assert np.allclose(t, lin_run.t)
    err = np.max(np.abs(theta - lin_run.theta))
    print(f"{algorithm}: max |theta_fmu - theta_linear| = {err:.3e} rad")
    assert err < 1e-3 * 1e-3
    assert np.max(np.abs(r.column("controller.V[2]"))) == 0.0


def test_bad_polarity_and_step_are_refused_naming_them(fmu_dir):
    doc = _doc({}, stop=0.05, polarity=0)
    with pytest.raises(Exception, match="polarity"):
        r = run_scenario(load_scenario_doc(doc, SLEW, build_dir=fmu_dir), progress=False)
        assert r.ok, r.error
    r = run_scenario(load_scenario_doc(_doc({}, stop=0.05, sample_period=0.02), SLEW,
                                       build_dir=fmu_dir), progress=False)
    assert not r.ok and "sample_period" in str(r.error)
