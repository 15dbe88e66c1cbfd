"""Coulomb friction with stiction in the bus bearing (sasa.friction; SasaPlant's bearing_coulomb,
bearing_breakaway): the stick/slip model against analytic cases and the clamped plant, and the
native plant against the numpy one."""
from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

from sasa.friction import BearingFriction
from sasa.params import ParameterError, table1
from sasa.params import testbed as _testbed
from sasa.plant import Plant
from sasa.stepper import PlantStepper

# beams 1e4 times stiffer than Table 1's and well damped: the bus and beams turn as one rigid body
# of inertia J0 (the beams' quasi-static lag under the friction torque is below 1e-12 rad/s)
STIFF = dict(E_b=68.9e9 * 1e4, E_p=66e9 * 1e4, mu=1e-3)


def _plant(params, disc, friction, use_kernel=None, clamped=False):
    p = Plant(params, 4, discretisation=disc, friction=friction, clamped=clamped)
    if use_kernel is not None:
        p.stepper = PlantStepper(p.model, 1e-3, use_kernel=use_kernel, friction=friction)
    return p


@pytest.mark.parametrize("disc,use_kernel", [("galerkin", None), ("galerkin", False), ("fem", None)])
def test_spin_down_decelerates_at_tau_over_J_and_sticks(disc, use_kernel):
    """A bus spinning at w0 with stiff beams at rest relative to it, V = 0: z1 = J0 w0 - tau_c t
    while it slips, theta_dot = w0 - tau_c t / J0, theta = w0 t - tau_c t^2 / (2 J0); it stops at
    t* = J0 w0 / tau_c, at theta* = J0 w0^2 / (2 tau_c), and stays there (theta_dot = 0 and theta
    constant, to the bit)."""
    tau, w0, h = 1e-5, 1e-2, 1e-3
    p = _plant(table1(**STIFF), disc, BearingFriction(coulomb=tau), use_kernel)
    J = p.model.J0
    t_stop = J * w0 / tau
    p.reset(0.0, w0)
    t, th, thd, z = [], [], [], []
    for _ in range(int(round(1.5 * t_stop / h))):
        p.do_step(np.zeros(2), h)
        o = p.outputs()
        t.append(p.t)
        th.append(o["theta"])
        thd.append(o["theta_dot"])
        z.append(o["angular_momentum"])
    t, th, thd, z = map(np.array, (t, th, thd, z))
    slipping = t < t_stop - h
    assert np.max(np.abs(z[slipping] - (J * w0 - tau * t[slipping]))) <= 1e-12 * J * w0
    # the rate after the stiff beams' transient from the torque's onset (7.7e-8 rad/s at 1 ms,
    # 1e-17 rad/s by 0.02 s)
    late = slipping & (t >= 0.02)
    assert np.max(np.abs(thd[late] - (w0 - tau / J * t[late]))) <= 1e-9 * w0
    assert np.max(np.abs(th[slipping] - (w0 * t[slipping] - 0.5 * tau / J * t[slipping] ** 2))) <= 1e-9
    first = int(np.argmax(thd == 0.0))
    assert abs(t[first] - t_stop) <= h
    assert np.all(thd[first:] == 0.0) and np.all(th[first:] == th[first])
    assert abs(th[-1] - J * w0 ** 2 / (2 * tau)) <= 1e-9
    assert np.all(thd[:first] > 0.0)


def _voltage(t: float, V0: float = 50.0, f: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """V1 = V0 (1 - cos w t)^2 [V] (smooth start) and its rate [V/s], for a first-order hold."""
    w = 2 * math.pi * f
    c = 1.0 - math.cos(w * t)
    return np.array([V0 * c * c, 0.0]), np.array([2 * V0 * c * w * math.sin(w * t), 0.0])


def _clamped_run(params, disc, T, h, step_voltage):
    """The clamped plant's states and the torque holding its bus, tau_h = 2 C . eta_ddot with
    2 A eta_ddot = G V - 2 E (eta + mu eta_dot) (the bus row of Eq. 56 at theta_dot = 0)."""
    cl = Plant(params, 4, discretisation=disc, clamped=True)
    m = cl.model
    n, G = m.n, m.input_matrix()
    Y, hold = [cl.y.copy()], []
    for k in range(int(round(T / h))):
        V, R = (np.array([50.0, 0.0]), None) if step_voltage else _voltage(k * h)
        cl.do_step(V, h, R)
        V1 = V if step_voltage else _voltage((k + 1) * h)[0]
        eta, etad = cl.y[1:n + 1], cl.y[n + 2:]
        hold.append(2 * m.C @ np.linalg.solve(2 * m.A, G @ V1 - 2 * m.E @ (eta + m.mu * etad)))
        Y.append(cl.y.copy())
    return np.array(Y), np.array(hold)


@pytest.mark.parametrize("disc", ["galerkin", "fem"])
@pytest.mark.parametrize("step_voltage", [False, True])
def test_internal_torque_below_breakaway_holds_the_bus_above_it_slips(disc, step_voltage):
    """Patch voltages on a bus at rest: with the breakaway torque 2 % above the peak torque that
    holds the clamped plant's bus, the bus never moves and the beams move as the clamped plant's,
    to the bit; 2 % below it, the bus breaks away in the substep of that peak (the step voltage's
    is in its first milliseconds, from the high modes) or before it (the smooth voltage's)."""
    params, T, h = _testbed(), (0.05 if step_voltage else 1.0), 1e-3
    Y, hold = _clamped_run(params, disc, T, h, step_voltage)
    i_peak = int(np.argmax(np.abs(hold)))
    peak = float(abs(hold[i_peak]))
    n = (Y.shape[1] - 2) // 2
    for factor in (1.02, 0.98):
        p = _plant(params, disc, BearingFriction(coulomb=0.5 * peak, breakaway=factor * peak))
        Yf = [p.y.copy()]
        for k in range(int(round(T / h))):
            V, R = (np.array([50.0, 0.0]), None) if step_voltage else _voltage(k * h)
            p.do_step(V, h, R)
            Yf.append(p.y.copy())
        Yf = np.array(Yf)
        if factor > 1:
            assert np.all(Yf[:, 0] == 0.0) and np.all(Yf[:, n + 1] == 0.0)
            assert np.array_equal(Yf[:, 1:n + 1], Y[:, 1:n + 1])
            assert np.array_equal(Yf[:, n + 2:], Y[:, n + 2:])
        else:
            moved = int(np.flatnonzero(Yf[:, n + 1])[0])   # state index k: after k steps
            assert moved <= i_peak + 1
            if step_voltage:
                assert moved == i_peak + 1
            assert np.max(np.abs(Yf[:, 0])) > 1e-5


def test_stuck_bus_resumes_slipping_and_momentum_falls_by_the_coulomb_impulse():
    """Stick-slip under a sine voltage on the FE testbed plant: while slipping (theta_dot != 0
    and of one sign at both ends of a step) z1 falls by tau_c h against theta_dot; while stuck
    theta is constant; the kernel and the numpy stepper agree."""
    tau = 2e-4
    runs = []
    for use_kernel in (None, False):
        p = _plant(_testbed(), "fem", BearingFriction(coulomb=tau), use_kernel)
        out = []
        for k in range(400):
            V, R = _voltage(k * 1e-3, V0=100.0, f=3.0)
            p.do_step(V, 1e-3, R)
            o = p.outputs()
            out.append((o["theta"], o["theta_dot"], o["angular_momentum"]))
        runs.append(np.array(out))
    a, b = runs
    assert np.max(np.abs(a - b)) <= 1e-9 * np.max(np.abs(a), axis=0).max()
    th, thd, z = a.T
    slipping = (thd[1:] != 0.0) & (thd[:-1] != 0.0) & (np.sign(thd[1:]) == np.sign(thd[:-1]))
    assert slipping.sum() > 20 and (thd == 0.0).sum() > 20       # both phases occur
    dz = np.diff(z)[slipping]
    assert np.allclose(dz, -np.sign(thd[1:][slipping]) * tau * 1e-3, rtol=1e-9, atol=0.0)
    # stuck at both ends of a step: theta unchanged, unless the bus broke away and stopped again
    # within the step (a few steps here)
    stuck = (thd[1:] == 0.0) & (thd[:-1] == 0.0)
    assert np.mean(np.diff(th)[stuck] == 0.0) > 0.9


@pytest.mark.parametrize("kw,field", [({"coulomb": -1e-6}, "bearing_coulomb"),
                                      ({"breakaway": math.nan}, "bearing_breakaway"),
                                      ({"coulomb": 2e-6, "breakaway": 1e-6}, "bearing_breakaway")])
def test_invalid_friction_names_the_field(kw, field):
    with pytest.raises(ParameterError) as e:
        BearingFriction(**kw)
    assert e.value.field == field


def test_breakaway_zero_means_coulomb():
    assert BearingFriction(coulomb=3e-6).static == 3e-6
    assert BearingFriction(coulomb=3e-6, breakaway=5e-6).static == 5e-6
    assert not BearingFriction().active and BearingFriction(breakaway=1e-6).active


def test_plant_parameters_build_the_bearing():
    """SasaPlant's parameters as its shells read them (sasa.fmi.reader.plant): bearing_coulomb and
    bearing_breakaway reach the plant's stepper, 0 is none, and a breakaway below the Coulomb
    torque is refused naming bearing_breakaway."""
    from sasa.fmi import reader
    from sasa.fmi.registry import component_values
    p = reader.plant(component_values("SasaPlant", {"bearing_coulomb": 2e-6,
                                                    "bearing_breakaway": 3e-6}), 4)
    assert p.stepper.friction == BearingFriction(coulomb=2e-6, breakaway=3e-6)
    assert not reader.plant(component_values("SasaPlant"), 4).stepper.friction.active
    with pytest.raises(ParameterError) as e:
        reader.plant(component_values("SasaPlant", {"bearing_coulomb": 2e-6,
                                                    "bearing_breakaway": 1e-6}), 4)
    assert e.value.field == "bearing_breakaway"


def test_reference_refuses_a_coulomb_bearing_and_stability_notes_it(fmu_dir):
    """The monolithic reference and the linear analysis have no Coulomb bearing: the reference
    refuses a plant with one, `sasa stability` analyses it frictionless and says so."""
    from pathlib import Path
    from sasa.cosim.scenario import load_scenario
    from sasa.study.reference import monolithic_reference
    from sasa.study.stability_cli import setup_from_scenario
    folder = Path(__file__).resolve().parents[1] / "scenarios" / "friction"
    path = folder / "experiment_markers_galerkin_coulomb1e-6.toml"
    with pytest.raises(ValueError, match="bearing_coulomb"):
        monolithic_reference(load_scenario(path, build_dir=fmu_dir), np.array([0.0, 0.01]))
    notes = setup_from_scenario(path, build_dir=fmu_dir)["notes"]
    assert any("Coulomb bearing" in n for n in notes), notes
    plain = setup_from_scenario(folder / "experiment_markers_galerkin_none.toml", build_dir=fmu_dir)
    assert not any("Coulomb" in n for n in plain["notes"]), plain["notes"]


# ---------------------------------------------------------------------------------------------
# The FMUs: the pythonfmu and native SasaPlant read bearing_coulomb and bearing_breakaway


needs_cc = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                              reason="no C compiler")


@needs_cc
@pytest.mark.parametrize("disc", [0, 1])
@pytest.mark.parametrize("h,ramp", [(0.01, True), (1e-3, False)])
def test_native_plant_stick_slip_matches_numpy_plant(native_dir, tmp_path, disc, h, ramp):
    """Open loop, sine voltages, stick and slip both occurring: the native plant against
    sasa.plant.Plant with the same bearing."""
    pytest.importorskip("fmpy")
    from test_native_fmus import PLANT_OUTPUTS, Fmu
    fr = BearingFriction(coulomb=1e-4, breakaway=1.5e-4)
    params = {"bearing_coulomb": fr.coulomb, "bearing_breakaway": fr.breakaway,
              "discretisation": disc}
    f = Fmu(native_dir / "SasaPlant.fmu", tmp_path, name=f"fr{disc}{h}{ramp}", params=params)
    p = Plant(table1(), 4, discretisation=("galerkin", "fem")[disc], friction=fr)
    t, stuck, moving, G, W = 0.0, 0, 0, [], []
    for _ in range(int(round(1.0 / h))):
        V = np.array([150.0 * math.sin(9.0 * t), -40.0 * math.cos(5.0 * t)])
        R = np.array([1350.0 * math.cos(9.0 * t), 200.0 * math.sin(5.0 * t)]) if ramp else None
        f.slave.setReal([f.vr["V[1]"], f.vr["V[2]"]], V.tolist())
        if ramp:
            f.slave.setRealInputDerivatives([f.vr["V[1]"], f.vr["V[2]"]], [1, 1], R.tolist())
        f.slave.doStep(t, h)
        p.do_step(V, h, R)
        t += h
        got = np.array(f.get(PLANT_OUTPUTS))
        want = p.output_vector()
        assert (got[1] == 0.0) == (want[1] == 0.0)      # the same stick / slip phases
        stuck += want[1] == 0.0
        moving += want[1] != 0.0
        assert abs(got[0] - want[0]) <= 1e-10
        G.append(got)
        W.append(want)
    f.free()
    assert stuck > 5 and moving > 5
    G, W = np.array(G), np.array(W)
    # every output within 1e-6 of its largest size over the run
    assert np.all(np.max(np.abs(G - W), axis=0) <= 1e-6 * np.max(np.abs(W), axis=0))


@needs_cc
def test_native_plant_refuses_breakaway_below_coulomb(native_dir, tmp_path):
    pytest.importorskip("fmpy")
    from test_native_fmus import Fmu
    f = Fmu(native_dir / "SasaPlant.fmu", tmp_path, name="bad", init=False)
    f.slave.setupExperiment(startTime=0.0)
    f.slave.enterInitializationMode()
    f.set("bearing_coulomb", 2e-6)
    f.set("bearing_breakaway", 1e-6)
    with pytest.raises(Exception):
        f.slave.exitInitializationMode()
    assert any("invalid parameter bearing_breakaway" in m and "bearing_coulomb" in m
               for _, m in f.messages), f.messages


@needs_cc
def test_closed_loop_native_agrees_with_pythonfmu(native_dir, fmu_dir):
    """The paper's experiment-gain slew on the FE testbed plant with a 1e-5 N m Coulomb bearing
    (scenarios/friction), first 3 s through the master: the bus sticks and slips, and the native
    and pythonfmu FMUs agree (2.1e-11 rad apart over the whole 20 s run, measured)."""
    pytest.importorskip("fmpy")
    from test_native_fmus import _run
    a = _run("friction/experiment_state_coulomb1e-5.toml", fmu_dir, 3.0)
    b = _run("friction/experiment_state_coulomb1e-5.toml", native_dir, 3.0)
    thd = a.column("plant.theta_dot")
    assert np.any(thd == 0.0) and np.any(thd != 0.0)
    assert np.array_equal(thd == 0.0, b.column("plant.theta_dot") == 0.0)
    assert np.max(np.abs(a.column("plant.theta") - b.column("plant.theta"))) <= 1e-10
