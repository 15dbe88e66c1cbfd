"""The main job's scheduler (sasa.study.mainjob.execute): each task a forked process whose
output goes to its log, this installation's commands called in the fork, others executed;
exit status and CPU time recorded; the build first, the tasks that need its FMUs only after it;
the longest-first order; and the stability table's T_max search (sasa.stability.largest_stable)
against the full scan it replaces."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from sasa.study.mainjob import Task, entry_point, execute, order_tasks, previous_costs
from sasa.stability import largest_stable, largest_stable_on, stable_intervals

ME = [sys.executable, "-m", "sasa.study.mainjob"]


def test_entry_point_knows_this_installations_commands_only():
    assert entry_point(ME + ["stability", "--out", "x"]) == ("sasa.study.mainjob",
                                                             ["stability", "--out", "x"])
    assert entry_point([sys.executable, "-m", "sasa.cli", "run"]) == ("sasa.cli", ["run"])
    script = str(Path(sys.executable).parent / "sasa")
    assert entry_point([script, "build", "--if-stale"]) == ("sasa.cli", ["build", "--if-stale"])
    assert entry_point(["/usr/bin/sasa", "run"]) is None
    assert entry_point([sys.executable, "-c", "pass"]) is None
    assert entry_point([sys.executable, "-m", "other.module"]) is None


def test_execute_forks_each_task_with_its_log_status_and_cpu_time(tmp_path):
    busy = "import time\nt = time.process_time()\nwhile time.process_time() - t < 0.3: pass\nprint('spun')"
    tasks = [Task("exec ok", "s", [sys.executable, "-c", busy]),
             Task("exec fails", "s", [sys.executable, "-c", "import sys; sys.exit(3)"]),
             # called in the fork: argparse refuses the command with exit status 2
             Task("entry refuses", "s", ME + ["no-such-command"]),
             Task("entry ok", "s", ME + ["linear", "--help"])]
    ran = execute(tasks, 2, tmp_path / "logs", preload=())
    assert sorted(t.name for t in ran) == sorted(t.name for t in tasks)
    by = {t.name: t for t in ran}
    assert by["exec ok"].ok and by["exec ok"].returncode == 0 and by["exec ok"].cpu >= 0.25
    assert "spun" in Path(by["exec ok"].log).read_text()
    assert not by["exec fails"].ok and by["exec fails"].returncode == 3
    assert not by["entry refuses"].ok and by["entry refuses"].returncode == 2
    assert "invalid choice" in Path(by["entry refuses"].log).read_text()
    assert by["entry ok"].ok and "--group" in Path(by["entry ok"].log).read_text()
    for t in ran:
        assert t.end >= t.start > 0


def test_the_tasks_that_need_the_build_start_after_it_the_others_beside_it(tmp_path):
    first = Task("build", "b", [sys.executable, "-c", "import time; time.sleep(0.6)"])
    free = Task("free", "s", [sys.executable, "-c", "pass"], needs_fmus=False)
    later = Task("needs fmus", "s", [sys.executable, "-c", "pass"])
    got = []

    def then(ok: bool) -> list[Task]:
        got.append(ok)
        return [later]

    ran = execute([free], 2, tmp_path / "logs", first, then, preload=())
    assert [t.name for t in ran] == ["build", "free", "needs fmus"] and got == [True]
    assert free.start < first.end <= later.start
    failed = Task("build", "b", [sys.executable, "-c", "raise SystemExit(1)"])
    ran = execute([], 2, tmp_path / "logs2", failed, lambda ok: [] if not ok else [later],
                  preload=())
    assert [t.name for t in ran] == ["build"] and not failed.ok


def test_order_is_longest_first_by_measured_cpu_else_by_estimate():
    a, b, c = Task("a", "s", [], cost=1.0), Task("b", "s", [], cost=5.0), Task("c", "s", [], cost=3.0)
    assert [t.name for t in order_tasks([a, b, c])] == ["b", "c", "a"]
    assert [t.name for t in order_tasks([a, b, c], {"a": 9.0})] == ["a", "b", "c"]


def test_previous_costs_reuse_fmu_task_times_only_from_a_job_on_the_same_fmus(tmp_path):
    import json
    job = tmp_path / "job.json"
    job.write_text(json.dumps({"build": "build/native", "tasks": [
        {"name": "paper 1", "cpu": 1.5, "ok": True}, {"name": "stability", "cpu": 3.0, "ok": True},
        {"name": "sampled 1", "cpu": 9.0, "ok": False}]}))
    tasks = [Task("paper 1", "s", []), Task("stability", "s", [], needs_fmus=False),
             Task("sampled 1", "s", [])]
    assert previous_costs(tasks, job, "build/native") == {"paper 1": 1.5, "stability": 3.0}
    assert previous_costs(tasks, job, "build") == {"stability": 3.0}
    assert previous_costs(tasks, tmp_path / "absent.json", "build") == {}
    job.write_text("{not json")
    assert previous_costs(tasks, job, "build/native") == {}


@pytest.mark.parametrize("edges", [(), (3e-3,), (3e-3, 2e-2, 0.5), (1e-9,)])
def test_largest_stable_is_the_first_stable_interval_of_the_full_scan(edges):
    """rho < 1 below the first edge, alternating beyond; the lazy search evaluates rho only up
    to the first unstable scan point and returns the full scan's first interval's end."""
    calls = []

    def rho(T: float) -> float:
        calls.append(T)
        return 0.5 if sum(T >= e for e in edges) % 2 == 0 else 1.5

    lo, hi, n = 1e-5, 1.0, 240
    iv = stable_intervals(rho, lo, hi, 1e-4, n)
    want = iv[0][1] if iv and iv[0][0] == lo else 0.0
    calls.clear()
    got = largest_stable(rho, lo, hi, 1e-4, n)
    assert got == want
    xs = np.geomspace(lo, hi, n)
    if edges and edges[0] > lo:
        assert math.isfinite(got) and abs(got / edges[0] - 1) < 2e-4
        assert max(calls) <= xs[np.searchsorted(xs, edges[0])]        # no point beyond
    elif not edges:
        assert got == math.inf and len(calls) == n
    else:
        assert got == 0.0 and len(calls) == 1
    assert largest_stable_on(rho, xs.tolist(), 1e-4) == got


def test_report_names_the_time_before_the_job_by_where_the_fmus_were_built():
    from sasa.study.mainjob import BUILD_STAGE
    from sasa.study.mainreport import _stages
    task = {"name": "x", "stage": "s", "start": 1.0, "end": 2.0, "cpu": 0.5, "ok": True}
    outside = _stages({"t0": 100.0, "started": 105.0, "tasks": [task]})
    inside = _stages({"t0": 100.0, "started": 100.2, "built_fmus": True,
                      "tasks": [task, {**task, "stage": BUILD_STAGE}]})
    assert outside[0][:3] == ["setup check and FMU build (make)", "-", "5.0"]
    assert inside[0][0] == "setup check (make)"
    assert [r[0] for r in inside[1:]] == ["s", BUILD_STAGE]
