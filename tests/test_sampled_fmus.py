"""The sampled-data controller through the built FMUs and the FMPy master.

scenarios/sampled/ (the ten paper simulation scenarios at 10 ms, the paper's gains) on the nominal
Galerkin plant, Gauss-Seidel with the plant first, set beside the continuous law's monolithic
reference (sasa.study.reference, rtol 1e-10) on the same time grid:
slews settle (2 %) within the continuous law's settling time + 0.5 s, tracking's max |e| over the
last half is within 1.25 times the continuous law's, peak |V| <= 200 V. Also: the other host
orderings, sample_period = 0 unchanged bit for bit, and the FMI errors for bad input.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from sasa.cosim.master import run_scenario
from sasa.cosim.metrics import settling_time
from sasa.study.reference import monolithic_reference
from sasa.cosim.scenario import load_scenario, load_scenario_doc

ROOT = Path(__file__).resolve().parents[1]
SAMPLED = ROOT / "scenarios" / "sampled"
NAMES = sorted(p.stem for p in (ROOT / "scenarios" / "paper").glob("*.toml"))


def _run(sc):
    r = run_scenario(sc, progress=False)
    assert r.ok, r.error
    return r


def test_every_paper_scenario_has_a_sampled_twin():
    assert sorted(p.stem for p in SAMPLED.glob("*.toml")) == NAMES


@pytest.mark.parametrize("name", NAMES)
def test_sampled_scenario_at_10_ms_against_the_continuous_law(fmu_dir, name):
    sc = load_scenario(SAMPLED / f"{name}.toml", build_dir=fmu_dir)
    assert sc.step == 0.01 and sc.instances["controller"].parameters["sample_period"] == 0.01
    r = _run(sc)
    t, theta, theta_d = r.column("time"), r.column("plant.theta"), r.column("reference.theta_d")
    ref = monolithic_reference(sc, t)
    V = np.abs(np.column_stack([r.column("controller.V[1]"), r.column("controller.V[2]")])).max()
    half = t >= t[-1] / 2
    e_s = np.abs(theta - theta_d)[half].max()
    e_c = np.abs(ref.theta - ref.theta_d)[half].max()
    ts_s, ts_c = settling_time(t, theta, theta_d), settling_time(t, ref.theta, ref.theta_d)
    print(f"{name}: settling {ts_s} s (continuous {ts_c} s), max|e| last half {e_s:.3e} rad "
          f"(continuous {e_c:.3e}), peak |V| {V:.2f} V (continuous {np.abs(ref.V).max():.2f})")
    assert V <= 200.0
    if name.startswith("slewing") and ts_c is not None:
        assert ts_s is not None and ts_s <= ts_c + 0.5
    else:   # tracking, and the slew that does not settle within 10 s (cfg 2, delta 0)
        assert e_s <= 1.25 * e_c


def _slew_doc(**changes) -> dict:
    import tomllib
    doc = tomllib.loads((SAMPLED / "slewing_cfg1_delta0.5.toml").read_text())
    sim = doc["simulation"]
    for k, v in changes.items():
        if k in ("algorithm", "order", "stop"):
            sim[k] = v
            if k == "algorithm" and v == "jacobi":
                sim.pop("order", None)
        else:
            doc["instances"]["controller"]["parameters"][k] = v
    return doc


@pytest.mark.parametrize("hold", [0, 1])
def test_every_host_ordering_settles_like_the_continuous_law(fmu_dir, hold):
    """Gauss-Seidel plant first / controller first, and Jacobi with sample_delay = 1: the same slew
    (cfg 1, delta 0.5, 10 ms), with either sample_hold. Jacobi with the compensation runs the same
    loop as Gauss-Seidel with the plant first (sasa.stability), so their trajectories agree
    closely."""
    path = SAMPLED / "slewing_cfg1_delta0.5.toml"
    runs = {
        "plant first": _slew_doc(sample_hold=hold),
        "controller first": _slew_doc(order=["reference", "controller", "plant"], sample_hold=hold),
        "jacobi, sample_delay 1": _slew_doc(algorithm="jacobi", sample_delay=1, sample_hold=hold),
    }
    res = {k: _run(load_scenario_doc(d, path, build_dir=fmu_dir)) for k, d in runs.items()}
    t = res["plant first"].column("time")
    for k, r in res.items():
        ts = settling_time(t, r.column("plant.theta"), r.column("reference.theta_d"))
        print(f"{k}: settles in {ts} s")
        assert ts is not None and ts <= 5.68 + 0.5      # continuous law: 5.68 s
    gs, jc = res["plant first"].column("plant.theta"), res["jacobi, sample_delay 1"].column("plant.theta")
    dev = np.abs(gs - jc).max()
    print(f"max |theta_jacobi_compensated - theta_gauss_seidel| = {dev:.3e} rad")
    assert dev < 1e-8


def test_sample_period_zero_is_bit_identical_to_todays_controller(fmu_dir):
    path = ROOT / "scenarios" / "paper" / "slewing_cfg1_delta0.5.toml"
    base = load_scenario(path, build_dir=fmu_dir)
    base = dataclasses.replace(base, stop=0.01, n_steps=200, record_every=1)
    ctrl = base.instances["controller"]
    zero = dataclasses.replace(base, instances={**base.instances, "controller": dataclasses.replace(
        ctrl, parameters={**ctrl.parameters, "sample_period": 0.0})})
    a, b = _run(base), _run(zero)
    assert a.columns == b.columns and np.array_equal(a.data, b.data)


def test_bad_sample_hold_is_refused(fmu_dir):
    doc = _slew_doc(sample_hold=2, stop=0.05)
    with pytest.raises(Exception) as exc:
        r = run_scenario(load_scenario_doc(doc, SAMPLED / "slewing_cfg1_delta0.5.toml",
                                           build_dir=fmu_dir), progress=False)
        assert r.ok, r.error
    assert "sample_hold" in str(exc.value)


def test_step_other_than_the_sample_period_is_refused(fmu_dir):
    doc = _slew_doc(sample_period=0.02, stop=0.05)
    r = run_scenario(load_scenario_doc(doc, SAMPLED / "slewing_cfg1_delta0.5.toml",
                                       build_dir=fmu_dir), progress=False)
    assert not r.ok
    assert "sample_period" in str(r.error)


def test_fmi3_build_has_sample_period_and_agrees_with_fmi2(fmu_dir, fmu3_dir):
    out = fmu3_dir
    doc = _slew_doc(stop=1.0)
    path = SAMPLED / "slewing_cfg1_delta0.5.toml"
    r2 = _run(load_scenario_doc(doc, path, build_dir=fmu_dir))
    sc3 = load_scenario_doc(doc, path, build_dir=out)
    assert {i.fmi_version for i in sc3.instances.values()} == {"3.0"}
    r3 = _run(sc3)
    assert np.abs(r2.column("plant.theta")).max() > 1e-4
    assert np.array_equal(r3.data, r2.data)


EXPERIMENT = ROOT / "scenarios" / "experiment"


@pytest.mark.parametrize("name", sorted(p.stem for p in EXPERIMENT.glob("*_markers.toml")))
def test_experiment_gains_at_100_hz_through_the_marker_chain_do_not_diverge(fmu_dir, name):
    """The paper's experiment gains, 100 Hz, SasaMarkers with the 40 rad/s filter, no noise, on
    the Galerkin plant: the run completes, the voltage stays far below the 200 V limit and the
    error over the last half is below the commanded 1 mrad (the zero-order hold with these
    gains has spectral radius 2.2-8.6 at 0.01 s)."""
    sc = load_scenario(EXPERIMENT / f"{name}.toml", build_dir=fmu_dir)
    assert sc.instances["markers"].parameters["cutoff"] == 40.0
    r = _run(sc)
    t, e = r.column("time"), r.column("plant.theta") - r.column("reference.theta_d")
    V = np.abs(np.column_stack([r.column("controller.V[1]"), r.column("controller.V[2]")])).max()
    e_half = np.abs(e[t >= t[-1] / 2]).max()
    print(f"{name}: max|e| last half {e_half:.3e} rad, peak |V| {V:.2f} V")
    assert V < 100.0 and e_half < 1e-3
