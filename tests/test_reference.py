"""The monolithic continuous-controller reference (sasa.study.reference: LSODA with the closed
loop's analytic Jacobian, sasa.closedloop) reproduces the former reference (Radau at rtol 1e-10
with the law composed with the plant's right-hand side and a finite-difference Jacobian, recorded
in tests/data/reference_theta.csv by ``benchmarks/bench_reference.py --record``) within 1e-9 rad
over the whole horizon of every paper scenario; the closed loop's right-hand side is the law and
the equations of motion composed call by call, and its Jacobian their derivative."""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from sasa.closedloop import ClosedLoopODE
from sasa.cosim.scenario import load_scenario
from sasa.dynamics import EquationsOfMotion
from sasa.fmi import reader
from sasa.galerkin import galerkin_model
from sasa.simulate import _measure
from sasa.study.reference import monolithic_reference, scenario_values

ROOT = Path(__file__).resolve().parents[1]
RECORDED = Path(__file__).with_name("data") / "reference_theta.csv"
NAMES = sorted(p.stem for p in (ROOT / "scenarios" / "stiff").glob("*.toml"))
TOL = 1e-9   # rad


def recorded() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    rows: dict[str, list[tuple[float, float]]] = {}
    with open(RECORDED) as f:
        lines = (line for line in f if not line.startswith("#"))
        for r in csv.DictReader(lines):
            rows.setdefault(r["scenario"], []).append((float(r["time"]), float(r["theta"])))
    return {k: (np.array([t for t, _ in v]), np.array([th for _, th in v])) for k, v in rows.items()}


def test_every_paper_scenario_is_recorded():
    assert sorted(recorded()) == NAMES


@pytest.mark.parametrize("name", NAMES)
def test_reference_reproduces_the_former_one_over_the_whole_horizon(fmu_dir, name):
    t, theta = recorded()[name]
    sc = load_scenario(ROOT / "scenarios" / "stiff" / f"{name}.toml", build_dir=fmu_dir)
    assert t[-1] == pytest.approx(sc.stop - sc.start)
    ref = monolithic_reference(sc, t)
    dev = np.abs(ref.theta - theta)
    print(f"{name}: max |theta - theta_former| = {dev.max():.3e} rad over {t[-1]:g} s "
          f"({ref.wall:.2f} s, {ref.nfev} evaluations)")
    assert np.abs(theta).max() > 1e-4          # a real motion
    assert dev.max() < TOL


def _loop(fmu_dir, name):
    sc = load_scenario(ROOT / "scenarios" / "stiff" / f"{name}.toml", build_dir=fmu_dir)
    pv = scenario_values(sc, "plant", "SasaPlant")
    N = reader.sizes_of(sc.instances["plant"].variables)["N"]
    ctl = reader.controller(scenario_values(sc, "controller", "SasaController"), N)
    traj = reader.trajectory(scenario_values(sc, "reference", "SasaReference"))
    eom = EquationsOfMotion(galerkin_model(reader.model_params(pv)[0], N))
    return eom, ctl, traj


@pytest.mark.parametrize("name", ["slewing_cfg1_delta1", "tracking_cfg2_delta0.5"])
def test_compiled_rhs_equals_the_numpy_one(fmu_dir, name):
    """ClosedLoopODE.compiled_rhs (C) against ClosedLoopODE.rhs on small and large states (the
    large ones saturate a patch): the same arithmetic to round-off of the largest term."""
    eom, ctl, traj = _loop(fmu_dir, name)
    ode = ClosedLoopODE(eom, ctl, traj)
    fast = ode.compiled_rhs()
    if fast is None:
        pytest.skip("no C compiler: the closed-loop kernel is not built")
    rng = np.random.default_rng(11)
    for scale in (1e-6, 1e-3):
        for t in (0.0, 0.37, 2.5, 63.0):
            z = rng.standard_normal(ode.size) * scale
            want = ode.rhs(t, z)
            assert np.max(np.abs(fast(t, z) - want)) <= 1e-13 * np.max(np.abs(want))


@pytest.mark.parametrize("name", ["slewing_cfg1_delta1", "tracking_cfg2_delta0.5"])
def test_closed_loop_rhs_and_jacobian(fmu_dir, name):
    """The right-hand side against SasaController.law + EquationsOfMotion.rhs (small and large
    states: the large ones saturate a patch, the small ones none), the Jacobian against central differences of
    it (the best of three steps: round-off and the clip's kinks spoil some)."""
    eom, ctl, traj = _loop(fmu_dir, name)
    n, N = eom.n, ctl.model.n
    ode = ClosedLoopODE(eom, ctl, traj)
    rng = np.random.default_rng(7)
    seen = set()
    for scale in (1e-6, 1e-3):
        z = rng.standard_normal(ode.size) * scale
        for t in (0.0, 0.37, 2.5):
            out = ctl.law(_measure(z[:2 * n + 2], n, np.eye(n), traj, t), z[2 * n + 2 + N:])
            want = np.concatenate([eom.rhs(t, z[:2 * n + 2], out.V), z[2 * n + 2 + N:],
                                   out.eta_r_ddot])
            assert np.max(np.abs(ode.rhs(t, z) - want)) <= 1e-13 * np.max(np.abs(want))
            assert np.allclose(ode.voltages(t, z), out.V, rtol=1e-13, atol=1e-13 * ctl.V_max)
            seen.add((scale, bool(out.saturated)))
            J = ode.jacobian(t, z)
            for j in range(ode.size):
                errs = []
                for rel in (1e-3, 1e-4, 1e-5, 1e-6):
                    h = np.longdouble(rel * max(abs(z[j]), 1e-9))
                    zp, zm = z.astype(np.longdouble), z.astype(np.longdouble)   # less round-off
                    zp[j] += h
                    zm[j] -= h
                    fd = (ode.rhs(t, zp).astype(np.longdouble) - ode.rhs(t, zm)) / (2 * h)
                    errs.append(float(np.max(np.abs(J[:, j] - fd)) / (np.abs(fd).max() + 1e-300)))
                assert min(errs) <= 1e-5, (t, scale, j, errs)
    assert {(1e-6, False), (1e-3, True)} <= seen, seen
