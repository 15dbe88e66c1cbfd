"""The fixed-step master against the exact discrete-time solution of a toy loop, multi-rate,
failures with partial results, and metrics/report logic."""
from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

from cosim_helpers import failing_text, loop_text, write
from sasa.cosim.master import gauss_seidel_order, run_scenario
from sasa.cosim.metrics import error_metrics, settling_time
from sasa.study.report import claims
from sasa.cosim.results import read_csv, write_run
from sasa.cosim.scenario import load_scenario

A, K, R, X0, H, N = 2.0, 3.0, 1.0, 0.5, 0.01, 100


def _alpha_beta(h=H):
    e = math.exp(-A * h)
    return e, (1.0 - e) / A


def exact_gauss_seidel(n=N, ctrl_mult=1):
    """x_{k+1} = alpha x_k + beta k (r - x_j), j = the last controller sample at or before k."""
    al, be = _alpha_beta()
    x = [X0]
    for k in range(n):
        j = (k // ctrl_mult) * ctrl_mult
        x.append(al * x[k] + be * (K * (R - x[j])))
    return np.array(x)


def exact_jacobi(n=N, ctrl_mult=1):
    """Jacobi: the plant uses the controller output exchanged at the start of the step, which the
    controller computed from the plant output one controller step earlier."""
    al, be = _alpha_beta()
    x = [X0]
    for k in range(n):
        j = max((k // ctrl_mult - 1) * ctrl_mult, 0)
        x.append(al * x[k] + be * (K * (R - x[j])))
    return np.array(x)


def _run(fmus, tmp_path, algorithm="gauss-seidel", edit=lambda t: t, name="loop"):
    sc = load_scenario(write(tmp_path / f"{name}.toml", edit(loop_text(fmus, algorithm))))
    return run_scenario(sc, progress=False)


@pytest.mark.parametrize("algorithm,exact", [("gauss-seidel", exact_gauss_seidel), ("jacobi", exact_jacobi)])
def test_single_rate_loop_matches_exact_recurrence(fmus, tmp_path, algorithm, exact):
    r = _run(fmus, tmp_path, algorithm)
    assert r.ok, r.error
    t = r.column("time")
    np.testing.assert_allclose(t, np.linspace(0, 1, N + 1), rtol=0, atol=1e-12)
    x = r.column("plant.x")
    ref = exact()
    print("max deviation", np.max(np.abs(x - ref)))
    np.testing.assert_allclose(x, ref, rtol=1e-13, atol=1e-15)
    assert r.steps == N and r.instance_steps == {"ctrl": N, "plant": N}
    np.testing.assert_array_equal(r.column("plant.steps"), np.arange(N + 1))  # Integer output recorded


def test_gauss_seidel_order_does_not_change_this_loop(fmus, tmp_path):
    swap = lambda t: t.replace('algorithm = "gauss-seidel"', 'algorithm = "gauss-seidel"\norder = ["plant", "ctrl"]')
    r = _run(fmus, tmp_path, edit=swap)
    np.testing.assert_allclose(r.column("plant.x"), exact_gauss_seidel(), rtol=1e-13)


def test_jacobi_differs_from_gauss_seidel(fmus, tmp_path):
    gs = _run(fmus, tmp_path, "gauss-seidel", name="gs").column("plant.x")
    ja = _run(fmus, tmp_path, "jacobi", name="ja").column("plant.x")
    assert np.max(np.abs(gs - ja)) > 1e-4


@pytest.mark.parametrize("algorithm,exact", [("gauss-seidel", exact_gauss_seidel), ("jacobi", exact_jacobi)])
def test_multi_rate_controller_holds_its_output(fmus, tmp_path, algorithm, exact):
    slow = lambda t: t.replace("[instances.ctrl.parameters]", "step = 0.03\n[instances.ctrl.parameters]").replace(
        "stop = 1.0", "stop = 0.99")
    r = _run(fmus, tmp_path, algorithm, edit=slow)
    assert r.ok, r.error
    assert r.instance_steps == {"ctrl": 33, "plant": 99}
    np.testing.assert_allclose(r.column("plant.x"), exact(99, ctrl_mult=3), rtol=1e-13, atol=1e-15)


def test_last_slow_step_is_shortened_to_end_at_stop(fmus, tmp_path):
    slow = lambda t: t.replace("[instances.ctrl.parameters]", "step = 0.03\n[instances.ctrl.parameters]")
    r = _run(fmus, tmp_path, edit=slow)
    assert r.ok
    assert r.instance_steps == {"ctrl": 34, "plant": 100}
    assert r.column("time")[-1] == 1.0


def test_record_every_decimates_rows(fmus, tmp_path):
    dec = lambda t: t + '\n[output]\nrecord = ["plant.x"]\nevery = 7\n'
    r = _run(fmus, tmp_path, edit=dec)
    assert r.columns == ["time", "plant.x"]
    t = r.column("time")
    np.testing.assert_allclose(t, np.r_[np.arange(0, 100, 7) * H, 1.0], atol=1e-12)
    np.testing.assert_allclose(r.column("plant.x"), exact_gauss_seidel()[np.r_[np.arange(0, 100, 7), 100]], rtol=1e-13)


def test_gauss_seidel_order_is_topological_and_breaks_cycles_by_listing_order():
    assert gauss_seidel_order(["a", "b", "c"], [("c", "b"), ("b", "a")]) == ["c", "b", "a"]
    assert gauss_seidel_order(["plant", "ref", "ctrl"], [("ref", "ctrl"), ("plant", "ctrl"), ("ctrl", "plant")]) \
        == ["ref", "plant", "ctrl"]
    assert gauss_seidel_order(["ctrl", "plant"], [("plant", "ctrl"), ("ctrl", "plant")]) == ["ctrl", "plant"]
    assert gauss_seidel_order(["x"], [("x", "x")]) == ["x"]


# ---- failures ---------------------------------------------------------------------------------

def test_fmu_error_mid_run_gives_partial_result_naming_instance_time_and_cause(fmus, tmp_path):
    sc = load_scenario(write(tmp_path / "fail.toml", failing_text(fmus, fail_at=0.5)))
    r = run_scenario(sc, progress=False)
    assert r.status == "failed"
    assert r.failed_instance == "f"
    assert r.failed_time == pytest.approx(0.4)
    assert "instance 'f' failed at t = 0.4 s" in r.error
    assert "fmi2DoStep" in r.error and "deliberate failure" in r.error, r.error
    np.testing.assert_allclose(r.column("time"), [0, 0.1, 0.2, 0.3, 0.4], atol=1e-12)
    assert r.steps == 4


def test_non_finite_value_stops_the_run(fmus, tmp_path):
    sc = load_scenario(write(tmp_path / "nan.toml", failing_text(fmus, nan_at=0.3)))
    r = run_scenario(sc, progress=False)
    assert r.status == "failed"
    assert "non-finite value f.y = nan" in r.error and "t = 0.3 s" in r.error, r.error
    assert np.isnan(r.column("f.y")[-1]) and r.column("time")[-1] == pytest.approx(0.3)


def test_bound_exceeded_stops_the_run(fmus, tmp_path):
    sc = load_scenario(write(tmp_path / "bound.toml", failing_text(fmus, extra='[bounds]\n"f.y" = [-1.0, 0.55]')))
    r = run_scenario(sc, progress=False)
    assert r.status == "failed"
    assert "bound exceeded: f.y = 0.6 outside [-1, 0.55]" in r.error and "t = 0.6 s" in r.error, r.error


def test_error_during_initialisation_is_a_failed_run(fmus, tmp_path):
    text = loop_text(fmus).replace("x0 = 0.5", "x0 = 0.5") + '\n[bounds]\n"plant.x" = [0.0, 0.1]\n'
    r = run_scenario(load_scenario(write(tmp_path / "init.toml", text)), progress=False)
    assert r.status == "failed" and "t = 0 s" in r.error and "plant.x = 0.5" in r.error
    assert len(r.data) == 1


def test_failed_run_never_overwrites_an_earlier_complete_result(fmus, tmp_path):
    out = tmp_path / "out"
    path = tmp_path / "s.toml"
    good = run_scenario(load_scenario(write(path, failing_text(fmus))), progress=False)
    assert good.ok
    write_run(good, out)
    d = out / "s"
    before = {p.name: p.read_bytes() for p in d.iterdir()}
    assert set(before) == {"results.csv", "summary.json", "plot.png"}

    bad = run_scenario(load_scenario(write(path, failing_text(fmus, fail_at=0.35))), progress=False)
    assert not bad.ok
    write_run(bad, out)
    for name, content in before.items():
        assert (d / name).read_bytes() == content, f"{name} was overwritten by a failed run"
    summary = json.loads((d / "summary.partial.json").read_text())
    assert summary["status"] == "failed" and "deliberate failure" in summary["error"]
    cols, data = read_csv(d / "results.partial.csv")
    assert cols == ["time", "f.y", "f.count"] and len(data) == 4

    again = run_scenario(load_scenario(write(path, failing_text(fmus))), progress=False)
    write_run(again, out)
    assert not (d / "summary.partial.json").exists() and not (d / "results.partial.csv").exists()
    assert not any(p.name.endswith(".tmp") for p in d.iterdir())


def test_result_files_get_the_mode_of_a_new_file(fmus, tmp_path):
    """Atomic writes go through mkstemp (mode 0600); the results must still be readable by the
    people a user shares them with, as any file they write: 0644 under umask 022."""
    import stat
    res = run_scenario(load_scenario(write(tmp_path / "s.toml", failing_text(fmus))), progress=False)
    write_run(res, tmp_path / "out")
    for p in (tmp_path / "out" / "s").iterdir():
        assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~_umask(), p.name


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def test_many_runs_in_one_process(fmus, tmp_path):
    for i in range(5):
        assert _run(fmus, tmp_path, name=f"r{i}").ok


# ---- metrics and report logic ------------------------------------------------------------------

def test_error_metrics_and_settling_time():
    t = np.linspace(0, 10, 1001)
    theta_d = np.full_like(t, 1e-3)
    theta = 1e-3 * (1 - np.exp(-t))
    m = error_metrics(t, theta, theta_d)
    assert m["max_abs_error_last_half"] == pytest.approx(1e-3 * math.exp(-5), rel=1e-9)
    ts = settling_time(t, theta, theta_d)
    assert ts == pytest.approx(-math.log(0.02), abs=0.011)
    assert settling_time(t, theta * 0.5, theta_d) is None  # never settles


def _summary(name, kind, cfg, delta, err=None, ts=None, vmax=10.0, sat=False):
    return {"scenario": name, "status": "completed", "kind": kind, "tags": {"config": cfg, "delta": delta},
            "metrics": {"max_abs_error_last_half": err, "settling_time_2pct": ts,
                        "peak_abs_voltage": {"V[1]": vmax}, "saturated": sat}}


def test_claim_verdicts_follow_the_numbers():
    good = [_summary("t1", "tracking", 1, 1.0, err=1e-7), _summary("t05", "tracking", 1, 0.5, err=1e-6),
            _summary("t0", "tracking", 1, 0.0, err=1e-5),
            _summary("s1", "slew", 1, 1.0, ts=2.0), _summary("s0", "slew", 1, 0.0, ts=None)]
    verdicts = [v for _, v, _ in claims(good)]
    assert verdicts == ["holds", "holds", "holds"]
    bad = [_summary("t1", "tracking", 1, 1.0, err=1e-5), _summary("t0", "tracking", 1, 0.0, err=1e-6, vmax=250.0)]
    verdicts = [v for _, v, _ in claims(bad)]
    assert verdicts == ["fails", "fails", "not evaluated"]


def test_report_lists_failed_runs_and_keeps_markdown_table_valid(fmus, tmp_path):
    from sasa.study.report import write_report

    out = tmp_path / "out"
    write_run(run_scenario(load_scenario(write(tmp_path / "good.toml", failing_text(fmus))), progress=False), out)
    write_run(run_scenario(load_scenario(write(tmp_path / "bad.toml", failing_text(fmus, fail_at=0.5))),
                           progress=False), out)
    path, text = write_report(out)
    assert path == out / "report.md" and path.read_text() == text
    rows = [line for line in text.splitlines() if line.startswith("| ")]
    assert any(r.startswith("| good | completed |") for r in rows)
    assert any(r.startswith("| bad | failed |") for r in rows)
    assert "Failed runs:" in text and "deliberate failure" in text
    ncols = rows[0].count(" | ")
    table = rows[:3]
    assert all(r.replace("\\|", "").count(" | ") == ncols for r in table)
