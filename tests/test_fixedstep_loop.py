"""The compiled loop of the Gauss-Seidel and Jacobi algorithms (sasa.cosim.fixedstep)
against the Python loop: the same scenario both ways gives the same RunResult, bit for bit
(rows, status, error message, failing instance and time, step counts, peaks), completed or
failed; and the cases it does not cover fall back to the Python loop."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from cosim_helpers import failing_text, loop_text, write
from sasa.cosim import fixedstep
from sasa.cosim.master import Cosimulation
from sasa.cosim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(fixedstep.load() is None, reason="no C compiler for the loop")


def both_ways(sc):
    """(Python-loop result, compiled-loop result) of one scenario; the compiled one did run in C."""
    py = Cosimulation(sc, progress=False, compiled=False)
    a = py.run()
    c = Cosimulation(sc, progress=False, compiled=True)
    b = c.run()
    assert (py.loop_kind, c.loop_kind) == ("python", "compiled"), b.error
    return a, b


def assert_same(a, b):
    assert a.columns == b.columns
    assert a.data.shape == b.data.shape
    assert np.array_equal(a.data, b.data, equal_nan=True)
    assert (a.status, a.error, a.failed_instance, a.failed_time) == \
        (b.status, b.error, b.failed_instance, b.failed_time)
    assert a.steps == b.steps and a.instance_steps == b.instance_steps
    assert a.peaks == b.peaks
    assert {k: type(v) for k, v in a.peaks.items()} == {k: type(v) for k, v in b.peaks.items()}


MULTI = lambda t: t.replace("[instances.ctrl.parameters]", "step = 0.03\n[instances.ctrl.parameters]")
EVERY = lambda t: t + '\n[output]\nrecord = ["plant.x", "plant.steps"]\nevery = 7\n'


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("edit", [lambda t: t, MULTI, EVERY], ids=["single", "multirate", "every7"])
def test_toy_loop_bit_identical(fmus, tmp_path, algorithm, edit):
    sc = load_scenario(write(tmp_path / "loop.toml", edit(loop_text(fmus, algorithm))))
    a, b = both_ways(sc)
    assert a.ok and a.steps == 100
    assert_same(a, b)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("kw", [dict(fail_at=0.5), dict(nan_at=0.3),
                                dict(extra='[bounds]\n"f.y" = [-1.0, 0.55]')],
                         ids=["fmi-error", "nan", "bound"])
def test_failures_bit_identical(fmus, tmp_path, algorithm, kw):
    text = failing_text(fmus, **kw).replace("step = 0.1", f'step = 0.1\nalgorithm = "{algorithm}"')
    sc = load_scenario(write(tmp_path / "fail.toml", text))
    a, b = both_ways(sc)
    assert a.status == "failed" and a.error
    assert_same(a, b)


def _paper(build_dir: Path, horizon: float, scenario: str = "paper/tracking_cfg1_delta0.5.toml"):
    sc = load_scenario(ROOT / "scenarios" / scenario, build_dir=build_dir)
    n = round(horizon / sc.step)
    return dataclasses.replace(sc, stop=sc.start + n * sc.step, n_steps=n)


def test_paper_tracking_pythonfmu_bit_identical(fmu_dir):
    """Paper tracking at 5e-5 s with the pythonfmu FMUs, 0.1 s (2000 macro steps; record every
    200, the theta bound, the voltage/tip/saturation peaks)."""
    a, b = both_ways(_paper(fmu_dir, 0.1))
    assert a.ok and a.data.shape[0] == 11
    assert a.peaks["controller.V[1]"] > 0
    assert_same(a, b)


def test_fmi3_adapter_runs_the_python_loop(fmus, tmp_path, monkeypatch):
    """A slave without FMPy's function table (as the FMI 3 adapter) cannot run in C: the default
    falls back to the Python loop, compiled=True refuses."""
    sc = load_scenario(write(tmp_path / "loop.toml", loop_text(fmus)))
    import sasa.cosim.master as master
    orig = master.fast_call
    monkeypatch.setattr(master, "fast_call", lambda s, n: getattr(s, n, None) if n == "fmi2DoStep"
                        else orig(s, n))
    c = Cosimulation(sc, progress=False)
    r = c.run()
    assert r.ok and c.loop_kind == "python"
    r = Cosimulation(sc, progress=False, compiled=True).run()
    assert r.status == "failed" and "compiled loop cannot run" in r.error


def _stats_both_ways(sc):
    out = []
    for compiled in (False, True):
        c = Cosimulation(sc, progress=False, compiled=compiled)
        r = c.run()
        assert c.loop_kind == ("compiled" if compiled else "python"), r.error
        out.append((r, dict(c.implicit_stats)))
    return out


def test_implicit_pythonfmu_bit_identical(fmu_dir):
    """The implicit master (adaptive substeps, ramps, Newton, FMU-state rollback) with its pass,
    FMU-state calls and end-of-step checks in C: rows, peaks and every counter bit-identical to
    its Python pass (stiff tracking, first 0.3 s, pythonfmu FMUs)."""
    (a, sa), (b, sb) = _stats_both_ways(_paper(fmu_dir, 0.3, "stiff/tracking_cfg1_delta0.5.toml"))
    assert a.ok and sa["newton"] > 0 and sa["rollbacks"] > 0 and sa["substeps"] > 30
    assert_same(a, b)
    assert sa == sb


def test_implicit_bound_failure_bit_identical(fmu_dir):
    """A bound left during an implicit run: the same message, time, rows and counts both ways."""
    sc = _paper(fmu_dir, 0.5, "stiff/tracking_cfg1_delta0.5.toml")
    sc = dataclasses.replace(sc, bounds={"plant.theta": (-1e-6, 1e-6)})
    (a, sa), (b, sb) = _stats_both_ways(sc)
    assert a.status == "failed" and "bound exceeded: plant.theta" in a.error, a.error
    assert_same(a, b)
    assert sa == sb


def _late_slew(fmu_dir, horizon: float = 0.7, **options):
    """The paper slew starting at t = 0.5 s under the implicit master at 10 ms (adaptive: coarse
    substeps by then, the jump rejected and redone finer)."""
    sc = _paper(fmu_dir, horizon, "paper/slewing_cfg1_delta0.5.toml")
    ref = sc.instances["reference"]
    inst = {**sc.instances, "reference": dataclasses.replace(
        ref, parameters={**ref.parameters, "start_time": 0.5})}
    return dataclasses.replace(sc, instances=inst, step=0.01, n_steps=round(horizon / 0.01),
                               stop=round(horizon / 0.01) * 0.01, record_every=1,
                               algorithm="implicit", options=options)


@pytest.mark.parametrize("options", [dict(adaptive=True), dict(adaptive=True, predictor=1),
                                     dict(predictor=2), dict(predictor=1), dict(predictor=0)],
                         ids=["adaptive", "adaptive-linear", "fixed-quadratic", "fixed-linear",
                              "fixed-constant"])
def test_implicit_macro_step_in_c_bit_identical(fmu_dir, options):
    """The implicit macro step in C (sasa_implicit_step: substeps, rejections and refinement,
    predictors, Newton, fresh Jacobians) against the Python step: rows, peaks, counters."""
    (a, sa), (b, sb) = _stats_both_ways(_late_slew(fmu_dir, **options))
    assert a.ok and sa["newton"] > 0
    if options.get("adaptive"):
        assert sa["rejected"] >= 1 and sa["finest_level"] == 6
    assert_same(a, b)
    assert sa == sb


def test_implicit_no_convergence_bit_identical(fmu_dir):
    """Newton limited to one iteration with a tolerance it cannot meet: the same failure (message,
    time), rows and counters both ways."""
    sc = _paper(fmu_dir, 0.1, "stiff/tracking_cfg1_delta0.5.toml")
    sc = dataclasses.replace(sc, options={**sc.options, "max_iter": 1, "tol": 1e-13})
    (a, sa), (b, sb) = _stats_both_ways(sc)
    assert a.status == "failed" and "did not converge in 1 iterations" in a.error, a.error
    assert_same(a, b)
    assert sa == sb


def test_implicit_python_error_in_callback_as_in_python(fmu_dir, monkeypatch):
    """An exception in what the C step calls back (here the second Jacobian's inverse) leaves
    the run as it leaves the Python step: raised, after the same calls and counts."""
    from sasa.cosim.implicit import Implicit
    orig, calls = Implicit.new_inverse, []

    def new_inverse(self, h, J):
        calls.append(h)
        if len(calls) % 2 == 0:
            raise np.linalg.LinAlgError("Singular matrix")
        return orig(self, h, J)
    monkeypatch.setattr(Implicit, "new_inverse", new_inverse)
    sc = _paper(fmu_dir, 0.3, "stiff/tracking_cfg1_delta0.5.toml")
    out = []
    for compiled in (False, True):
        c = Cosimulation(sc, progress=False, compiled=compiled)
        with pytest.raises(np.linalg.LinAlgError, match="Singular matrix"):
            c.run()
        out.append((dict(c.implicit_stats), [rt.n_steps for rt in c.order]))
    assert len(calls) == 4 and calls[0] == calls[2] and calls[1] == calls[3]
    assert out[0] == out[1]


def test_implicit_without_table_functions_runs_the_python_step(fmu_dir, monkeypatch):
    """An instance whose doStep is not FMPy's table function (as under an FMI call logger or
    the FMI 3 adapter): no C pass and no C macro step, the Python step, the same rows."""
    import sasa.cosim.master as master
    sc = _paper(fmu_dir, 0.1, "stiff/tracking_cfg1_delta0.5.toml")
    c = Cosimulation(sc, progress=False, compiled=True)
    b = c.run()
    orig = master.fast_call
    monkeypatch.setattr(master, "fast_call", lambda s, n: getattr(s, n, None) if n == "fmi2DoStep"
                        else orig(s, n))
    py = Cosimulation(sc, progress=False)
    a = py.run()
    assert (py.loop_kind, c.loop_kind) == ("python", "compiled")
    assert a.ok and py.implicit_stats == c.implicit_stats
    assert_same(a, b)
