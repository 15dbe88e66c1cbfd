"""The stiff-loop scenarios (scenarios/stiff/: the paper scenarios with the implicit master at a
10 ms macro step, voltage ramps, adaptive substeps) agree with the physics core's monolithic
continuous-controller reference within 1e-6 rad in theta.

CI runs every slew over its whole 10 s and the tracking runs over their first 20 s (their largest
deviation is in the first 0.1 s; docs/measurements/implicit-master.md has the whole 100 s runs, all within
1e-6 rad). SASA_FULL_RUNS=1 runs the tracking scenarios over their whole horizon too."""
from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest

from sasa.cosim.master import Cosimulation
from sasa.study.reference import monolithic_reference
from sasa.cosim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
NAMES = sorted(p.stem for p in (ROOT / "scenarios" / "paper").glob("*.toml"))
FULL = os.environ.get("SASA_FULL_RUNS") == "1"
TRACKING_HORIZON = 20.0  # s, unless FULL
TOL = 1e-6  # rad


def test_every_paper_scenario_has_its_stiff_version():
    assert sorted(p.stem for p in (ROOT / "scenarios" / "stiff").glob("*.toml")) == NAMES


@pytest.mark.parametrize("name", NAMES)
def test_stiff_scenario_matches_the_continuous_reference(fmu_dir, name):
    sc = load_scenario(ROOT / "scenarios" / "stiff" / f"{name}.toml", build_dir=fmu_dir)
    assert sc.algorithm == "implicit" and sc.step >= 1e-3 and sc.options.get("adaptive")
    if name.startswith("tracking") and not FULL:
        n = round(TRACKING_HORIZON / sc.step)
        sc = dataclasses.replace(sc, stop=sc.start + n * sc.step, n_steps=n)
    cs = Cosimulation(sc, progress=False)
    r = cs.run()
    assert r.ok, r.error
    t = r.column("time")
    ref = monolithic_reference(sc, t)
    dev = np.abs(r.column("plant.theta") - ref.theta)
    k = int(np.argmax(dev))
    st = cs.implicit_stats
    print(f"{name}: {r.steps} macro steps of {sc.step:g} s, {st['substeps']} substeps, "
          f"max |theta - theta_ref| = {dev[k]:.3e} rad at t = {t[k]:.2f} s")
    assert dev[k] < TOL
    # most of the run at the macro step: the refinement is where the voltages bend
    assert st["substeps"] < 2 * r.steps
