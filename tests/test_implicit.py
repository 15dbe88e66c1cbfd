"""The stiff-loop master (algorithm = "implicit", sasa.cosim.implicit) on the paper's slew: stable
and close to the continuous-controller monolithic reference at a 1 ms step where the explicit
Gauss-Seidel master diverges; second-order convergence in the step; the first-order hold of the
voltages (V_rate) is ten times more accurate than the held mean; the exact linear analysis
(sasa.stability, schemes "implicit" and "implicit-hold") predicts where each is stable."""
from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
HORIZON = 1.2  # s: through the fastest part of the slew (the largest deviation is near t = 1.1 s)


@pytest.fixture(scope="module")
def slew(fmu_dir):
    from sasa.cosim.scenario import load_scenario
    return load_scenario(ROOT / "scenarios" / "paper" / "slewing_cfg1_delta0.5.toml", build_dir=fmu_dir)


def _lifted(sc):
    """V_max = 1e6 V in plant and controller: a +-200 V clip would turn a divergence into a bounded chatter."""
    inst = {k: dataclasses.replace(v, parameters={**v.parameters, "V_max": 1e6}) if k != "reference" else v
            for k, v in sc.instances.items()}
    return dataclasses.replace(sc, instances=inst)


def _run(sc, h, algorithm, horizon=HORIZON, **options):
    from sasa.cosim.master import Cosimulation

    n = round(horizon / h)
    sc = dataclasses.replace(sc, step=h, stop=n * h, n_steps=n, record_every=max(1, round(0.01 / h)),
                             algorithm=algorithm, options=options)
    cs = Cosimulation(sc, progress=False)
    return cs.run(), getattr(cs, "implicit_stats", None)


@pytest.fixture(scope="module")
def reference(slew):
    from sasa.control import SasaController
    from sasa.dynamics import EquationsOfMotion
    from sasa.galerkin import galerkin_model
    from sasa.params import ControlGains, table1
    from sasa.simulate import simulate_closed_loop
    from sasa.trajectory import Trajectory

    c = slew.instances["controller"].parameters
    model = galerkin_model(table1(), 4)
    ctl = SasaController(model, ControlGains(c["lambda_theta"], c["K_theta"], c["K_xi"], c["delta"]),
                         [True, False], 200.0)
    t = np.round(np.arange(round(HORIZON / 0.01) + 1) * 0.01, 12)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return simulate_closed_loop(EquationsOfMotion(model), ctl, Trajectory(profile=1, amplitude=1e-3),
                                    HORIZON, t_eval=t)


def _dev(r, ref):
    t = r.column("time")
    return float(np.abs(r.column("plant.theta") - np.interp(t, ref.t, ref.theta)).max())


def test_implicit_master_is_stable_and_accurate_at_1ms_where_gauss_seidel_diverges(slew, reference):
    gs, _ = _run(_lifted(slew), 1e-3, "gauss-seidel")
    imp, st = _run(slew, 1e-3, "implicit")
    d = _dev(imp, reference)
    print(f"1 ms: gauss-seidel {gs.status} ({gs.error}); implicit {imp.status}, max |theta - theta_ref| "
          f"= {d:.3e} rad, {st}")
    assert not gs.ok and "bound exceeded" in gs.error
    assert imp.ok, imp.error
    assert d < 1e-5
    assert st["jacobians"] >= 1 and st["passes"] >= imp.steps and st["max_residual"] <= 1e-6


def test_implicit_master_converges_at_second_order_in_the_step(slew, reference):
    d1 = _dev(_run(slew, 1e-3, "implicit")[0], reference)
    d2 = _dev(_run(slew, 5e-4, "implicit")[0], reference)
    print(f"max |theta - theta_ref|: 1 ms {d1:.3e} rad, 0.5 ms {d2:.3e} rad, ratio {d1 / d2:.2f}")
    assert d1 / d2 > 3.0
    assert d2 < 2e-6


def test_the_voltage_ramp_beats_the_held_mean_on_tracking(fmu_dir):
    """Tracking (cfg 1, delta 0.5), first 1.2 s at 2 ms: the first-order hold of the voltages
    (the default) is within 1e-6 rad of the continuous loop, the held mean is not."""
    from sasa.study.reference import monolithic_reference
    from sasa.cosim.scenario import load_scenario
    sc = load_scenario(ROOT / "scenarios" / "paper" / "tracking_cfg1_delta0.5.toml", build_dir=fmu_dir)
    ref = monolithic_reference(sc, np.round(np.arange(round(HORIZON / 0.01) + 1) * 0.01, 12))
    ramp, _ = _run(sc, 2e-3, "implicit")
    hold, _ = _run(sc, 2e-3, "implicit", input_rates=False)
    d_ramp, d_hold = _dev(ramp, ref), _dev(hold, ref)
    print(f"tracking, 2 ms: ramp {d_ramp:.3e} rad, held mean {d_hold:.3e} rad")
    assert ramp.ok and hold.ok
    assert d_ramp < 1e-6 < d_hold and d_hold > 5 * d_ramp


def test_linear_analysis_predicts_where_the_implicit_master_is_stable(slew, reference):
    """The analysis says: with the held mean stable at 1 ms and unstable at 5 ms; with the ramp
    (the default) stable at 5 and 10 ms. The master agrees: the held mean diverges at 5 ms, the
    ramp stays bounded at 10 ms (100 Hz; the step slew's first 10 ms are then one exchange, so
    the error is large: 2.7e-4 rad of the 1e-3 rad slew, measured)."""
    from sasa.params import ControlGains
    from sasa.stability import SasaStability

    c = slew.instances["controller"].parameters
    st = SasaStability(gains=ControlGains(c["lambda_theta"], c["K_theta"], c["K_xi"], c["delta"]))
    assert st.spectral_radius(1e-3, "implicit-hold", theta=0.5) < 1
    assert st.spectral_radius(5e-3, "implicit-hold", theta=0.5) > 1
    assert st.spectral_radius(5e-3, "implicit") < 1
    assert st.spectral_radius(1e-2, "implicit") < 1
    r, _ = _run(_lifted(slew), 5e-3, "implicit", horizon=1.0, input_rates=False)
    print(f"5 ms, held mean: {r.status} ({r.error})")
    assert not r.ok
    r, _ = _run(_lifted(slew), 1e-2, "implicit")
    d = _dev(r, reference)
    print(f"10 ms, ramp: {r.status}, max |theta - theta_ref| = {d:.3e} rad")
    assert r.ok and d < 5e-4


def test_implicit_options_are_validated(slew):
    r, _ = _run(slew, 1e-3, "implicit", horizon=0.01, theta=1.5)
    assert not r.ok and "theta" in r.error


def test_adaptive_refinement_meets_1e6_on_the_slew_at_a_10ms_macro_step(slew, reference):
    """adaptive = true: each 10 ms macro step is split into 2**level substeps, starting fine
    (the continuous loop's fast transient at t = 0) and coarsening while the voltages' first-order
    hold stays accurate. Fixed 1 ms steps are 4.8e-6 rad off on this slew; adaptive 10 ms is within 1e-6."""
    r, st = _run(slew, 1e-2, "implicit", adaptive=True)
    d = _dev(r, reference)
    print(f"adaptive 10 ms: max |theta - theta_ref| = {d:.3e} rad, {st}")
    assert r.ok and d < 1e-6
    # refined where needed only: a tenth of the substeps of running the finest level throughout
    assert st["finest_level"] == 6 and st["substeps"] < 0.1 * 2**6 * r.steps


def test_adaptive_refinement_rejects_and_refines_at_a_late_reference_step(fmu_dir):
    """A slew that starts at t = 0.5 s: by then the master has coarsened to whole 10 ms steps; the
    jump of theta_d makes the interpolation error of that macro step exceed v_tol, so it is rolled
    back and redone finer. Within 1e-6 rad of the continuous loop; fixed 10 ms steps are not."""
    from sasa.study.reference import monolithic_reference
    from sasa.cosim.scenario import load_scenario
    sc = load_scenario(ROOT / "scenarios" / "paper" / "slewing_cfg1_delta0.5.toml", build_dir=fmu_dir)
    ref_inst = sc.instances["reference"]
    sc = dataclasses.replace(sc, instances={**sc.instances, "reference": dataclasses.replace(
        ref_inst, parameters={**ref_inst.parameters, "start_time": 0.5})})
    ref = monolithic_reference(sc, np.round(np.arange(round(HORIZON / 0.01) + 1) * 0.01, 12))
    r, st = _run(sc, 1e-2, "implicit", adaptive=True)
    fixed, _ = _run(sc, 1e-2, "implicit")
    d, d_fixed = _dev(r, ref), _dev(fixed, ref)
    print(f"late slew: adaptive {d:.3e} rad, fixed 10 ms {d_fixed:.3e} rad, {st}")
    assert st["rejected"] >= 1
    assert r.ok and d < 1e-6 < d_fixed


def test_adaptive_options_are_validated(slew):
    r, _ = _run(slew, 1e-2, "implicit", horizon=0.02, adaptive=True, v_tol=-1.0)
    assert not r.ok and "v_tol" in r.error


def test_the_ramp_goes_through_input_derivatives_or_the_rate_inputs_alike(fmu_dir, fmu_noshim_dir):
    """With the status shim the plant declares canInterpolateInputs and the master ramps V with
    fmi2SetRealInputDerivatives; without it (no shim: canInterpolateInputs false) through the
    V_rate inputs. Both give bit-identical runs."""
    from fmpy import read_model_description
    from sasa.cosim.master import Cosimulation
    from sasa.cosim.scenario import load_scenario
    plain = fmu_noshim_dir
    assert read_model_description(str(fmu_dir / "SasaPlant.fmu")).coSimulation.canInterpolateInputs
    assert not read_model_description(str(plain / "SasaPlant.fmu")).coSimulation.canInterpolateInputs
    runs = []
    for d, how in ((fmu_dir, "input derivatives"), (plain, "rate inputs")):
        sc = load_scenario(ROOT / "scenarios" / "stiff" / "slewing_cfg1_delta0.5.toml", build_dir=d)
        sc = dataclasses.replace(sc, stop=0.2, n_steps=20)
        cs = Cosimulation(sc, progress=False)
        r = cs.run()
        assert r.ok, r.error
        assert cs.implicit_stats["ramped"] == {"plant": how}
        runs.append(r.column("plant.theta"))
    np.testing.assert_array_equal(runs[0], runs[1])
