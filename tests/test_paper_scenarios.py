"""The paper's scenarios (scenarios/paper/): the co-simulated theta(t) of the built FMUs agrees with
the physics core's monolithic continuous-controller reference (sasa.simulate) within 1e-6 rad.

CI runs the first 0.1 s of each scenario (the fast transient, where the sampled loop departs most
from the continuous one, is in the first millisecond). SASA_FULL_RUNS=1 runs every scenario over
its whole horizon (about 15 min for a 100 s tracking run)."""
from __future__ import annotations

import dataclasses
import os
import warnings
from pathlib import Path

import numpy as np
import pytest

from sasa.cosim.master import run_scenario
from sasa.cosim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
NAMES = ["tracking_cfg1_delta1", "tracking_cfg1_delta0.5", "tracking_cfg1_delta0",
         "slewing_cfg1_delta1", "slewing_cfg1_delta0.5", "slewing_cfg1_delta0",
         "tracking_cfg2_delta0.5", "tracking_cfg2_delta0", "slewing_cfg2_delta0.5", "slewing_cfg2_delta0"]
FULL = os.environ.get("SASA_FULL_RUNS") == "1"
HORIZON = 0.1  # s, unless FULL
TOL = 1e-6  # rad


@pytest.fixture(scope="session")
def sasa_fmus(tmp_path_factory):
    from sasa.fmi.build import build_fmus

    out = tmp_path_factory.mktemp("sasa_build")
    build_fmus(out_dir=out, quiet=True)
    return out


def test_paper_scenario_files_are_all_there():
    assert sorted(p.stem for p in (ROOT / "scenarios" / "paper").glob("*.toml")) == sorted(NAMES)


def monolithic_reference(sc, t_eval):
    """The continuous closed loop of the scenario's parameters, from sasa.simulate."""
    from sasa.control import SasaController
    from sasa.dynamics import EquationsOfMotion
    from sasa.galerkin import galerkin_model
    from sasa.params import ControlGains, table1
    from sasa.simulate import simulate_closed_loop
    from sasa.trajectory import Trajectory

    c = sc.instances["controller"].parameters
    r = sc.instances["reference"].parameters
    assert not sc.instances["plant"].parameters, "the reference below assumes the Table 1 plant"
    model = galerkin_model(table1(), 4)
    gains = ControlGains(lambda_theta=c["lambda_theta"], K_theta=c["K_theta"], K_xi=c["K_xi"], delta=c["delta"])
    drive = [bool(c.get("drive[1]", True)), bool(c.get("drive[2]", False))]
    ctl = SasaController(model, gains, drive, c.get("V_max", 200.0))
    traj = Trajectory(profile=r.get("profile", 0), amplitude=r.get("amplitude", 1e-3),
                      frequency=r.get("frequency", 0.02), start_time=r.get("start_time", 0.0),
                      duration=r.get("duration", 10.0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return simulate_closed_loop(EquationsOfMotion(model), ctl, traj, float(t_eval[-1]), t_eval=t_eval)


@pytest.mark.parametrize("name", NAMES)
def test_cosimulated_theta_matches_monolithic_continuous_reference(sasa_fmus, name):
    sc = load_scenario(ROOT / "scenarios" / "paper" / f"{name}.toml", build_dir=sasa_fmus)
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
