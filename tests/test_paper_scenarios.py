"""The paper's scenarios (scenarios/paper/): the co-simulated theta(t) of the built FMUs agrees with
the physics core's monolithic continuous-controller reference (sasa.simulate) within 1e-6 rad.

CI runs the first 0.1 s of each scenario (the fast transient, where the sampled loop departs most
from the continuous one, is in the first millisecond). SASA_FULL_RUNS=1 runs every scenario over
its whole horizon (about 15 min for a 100 s tracking run)."""
from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest

from sasa.cosim.master import run_scenario
from sasa.study.reference import monolithic_reference
from sasa.cosim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
NAMES = ["tracking_cfg1_delta1", "tracking_cfg1_delta0.5", "tracking_cfg1_delta0",
         "slewing_cfg1_delta1", "slewing_cfg1_delta0.5", "slewing_cfg1_delta0",
         "tracking_cfg2_delta0.5", "tracking_cfg2_delta0", "slewing_cfg2_delta0.5", "slewing_cfg2_delta0"]
FULL = os.environ.get("SASA_FULL_RUNS") == "1"
HORIZON = 0.1  # s, unless FULL
TOL = 1e-6  # rad


def test_paper_scenario_files_are_all_there():
    assert sorted(p.stem for p in (ROOT / "scenarios" / "paper").glob("*.toml")) == sorted(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_cosimulated_theta_matches_monolithic_continuous_reference(fmu_dir, name):
    sc = load_scenario(ROOT / "scenarios" / "paper" / f"{name}.toml", build_dir=fmu_dir)
    if not FULL:
        n = round(HORIZON / sc.step)
        sc = dataclasses.replace(sc, stop=sc.start + n * sc.step, n_steps=n, record_every=1)
    r = run_scenario(sc, progress=False)
    assert r.ok, r.error
    t = r.column("time")
    theta = r.column("plant.theta")
    ref = monolithic_reference(sc, t)
    dev = np.abs(theta - ref.theta)
    k = int(np.argmax(dev))
    print(f"{name}: {r.steps} steps of {sc.step:g} s, max |theta_cosim - theta_ref| = {dev[k]:.3e} rad "
          f"at t = {t[k]:.5f} s (|theta| up to {np.abs(ref.theta).max():.3e} rad)")
    assert dev[k] < TOL
    # the voltages agree too once the fast transient (time constant ~30 us) has passed
    late = t >= 0.01
    v_dev = np.abs(r.column("controller.V[1]")[late] - ref.V[late, 0]).max()
    print(f"{name}: max |V1_cosim - V1_ref| after 10 ms = {v_dev:.3e} V")
    assert v_dev < 1e-2 * np.abs(ref.V[late]).max()
