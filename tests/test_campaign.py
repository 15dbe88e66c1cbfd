"""Campaigns: plan, validation, Dask execution with instance reuse, resume, failures, crashes."""
from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sasa.campaign import CampaignError, load_campaign, run_campaign
from sasa.campaign.table import RunTable
from sasa.study.loops import closed_loop, toml_array

distributed = pytest.importorskip("distributed", reason="sasa.campaign execution needs dask[distributed]")

ROOT = Path(__file__).resolve().parents[1]

# The 100 Hz slew (gains stable with a 100 Hz zero-order hold), cut to 1 s so that each run takes ~0.2-0.5 s.
SLEW = """\
description = "100 Hz slew, 1 s (campaign tests)"
{connections}
[simulation]
stop = 1.0
step = 0.01
order = ["reference", "plant", "controller"]
[instances.reference]
fmu = "{fmus}/SasaReference.fmu"
[instances.reference.parameters]
profile = 1
amplitude = 1e-3
[instances.plant]
fmu = "{fmus}/SasaPlant.fmu"
[instances.controller]
fmu = "{fmus}/SasaController.fmu"
[instances.controller.parameters]
lambda_theta = 1.0
K_theta = 0.0105
K_xi = 0.021
delta = 0.5
V_max = 200.0
[metrics]
kind = "slew"
attitude = "plant.theta"
desired = "reference.theta_d"
voltages = ["controller.V"]
tip = "plant.tip_deflection"
saturated = "controller.saturated"
v_limit = 200.0
[bounds]
"plant.theta" = [-0.05, 0.05]
"""

# 8 runs: 4 values of delta (1.5 is invalid: the controller rejects it, deliberately) x 2 draws of J_theta
CAMPAIGN = """\
description = "test campaign"
scenario = "slew.toml"
samples = 2
seed = {seed}
[parameters."plant.J_theta"]
distribution = "uniform"
low = -0.2
high = 0.2
relative = true
[parameters.delta]
target = "controller.delta"
values = [0.0, 0.5, 1.0, 1.5]
[criteria]
peak_abs_voltage = {{ max = 200.0 }}
saturated = false
max_abs_error_last_half = {{ max = 2e-3 }}
"""

# A toy FMU that ends its process (os._exit) when time reaches crash_at: "an FMU crashing the
# interpreter"; doStep returns fmi2Discard at fail_at. Each step sleeps so that runs overlap.
CRASHING = '''\
"""Test FMU: os._exit(17) at crash_at, doStep fails (fmi2Discard) at fail_at, y = gain t."""
import os
import sys
import time

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real

_KEEP = []  # pythonfmu 0.7.0 releases a reference to this module's globals at each instantiate/reset


class sasatest_crashing(Fmi2Slave):
    author = "sasa tests"
    description = "crashes its host process on purpose"

    def __init__(self, **kwargs):
        _KEEP.append(vars(sys.modules[__name__]))
        super().__init__(**kwargs)
        self.crash_at = 1e300
        self.fail_at = 1e300
        self.gain = 1.0
        self.sleep = 0.0
        self.y = 0.0
        for name in ("crash_at", "fail_at", "gain", "sleep"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))
        self.register_variable(Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def do_step(self, current_time, step_size):
        t = current_time + step_size
        if t >= self.crash_at - 1e-12:
            os._exit(17)
        if t >= self.fail_at - 1e-12:
            return False
        if self.sleep > 0:
            time.sleep(self.sleep)
        self.y = self.gain * t
        return True
'''

TOY = """\
[simulation]
stop = 1.0
step = 0.1
[instances.c]
fmu = "{fmu}"
[instances.c.parameters]
sleep = 0.02
"""

# run 2 crashes its worker at t = 0.5 s, run 4 fails (fmi2Discard) at t = 0.3 s
TOY_CAMPAIGN = """\
scenario = "toy.toml"
[parameters.crash]
target = "c.crash_at"
values = [1e300, 1e300, 0.5, 1e300, 1e300, 1e300, 1e300, 1e300]
"""


@pytest.fixture(scope="module")
def crash_fmu(tmp_path_factory) -> Path:
    from pythonfmu import FmuBuilder

    d = tmp_path_factory.mktemp("crashfmu")
    script = d / "sasatest_crashing.py"
    script.write_text(CRASHING)
    return Path(FmuBuilder.build_FMU(script, dest=d))


def _slew_campaign(d: Path, fmu_dir: Path, seed: int = 7) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    (d / "slew.toml").write_text(SLEW.format(fmus=fmu_dir, connections=toml_array(closed_loop())))
    p = d / "campaign.toml"
    p.write_text(CAMPAIGN.format(seed=seed))
    return p


def _toy_campaign(d: Path, fmu: Path, text: str = TOY_CAMPAIGN) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    (d / "toy.toml").write_text(TOY.format(fmu=fmu))
    p = d / "campaign.toml"
    p.write_text(text)
    return p


# ----------------------------------------------------------------------------------------------
# plan and validation (no cluster)


def test_plan_is_grid_times_seeded_draws_relative_to_the_base_value(tmp_path, fmu_dir):
    c = load_campaign(_slew_campaign(tmp_path, fmu_dir))
    plan = c.plan()
    assert c.n_runs == len(plan) == 8
    J0 = 1.0759e-6  # Table 1, the FMU's start value
    js = [r.values["plant.J_theta"] for r in plan]
    print("J_theta draws:", js[:2])
    assert all(0.8 * J0 <= j <= 1.2 * J0 for j in js)
    assert js[0] != js[1] and js[0::2] == [js[0]] * 4  # common draws across the delta grid
    assert [r.values["delta"] for r in plan] == [0.0, 0.0, 0.5, 0.5, 1.0, 1.0, 1.5, 1.5]
    assert plan[5].overrides(c) == {"plant": {"J_theta": js[5]}, "controller": {"delta": 1.0}}
    again = load_campaign(tmp_path / "campaign.toml").plan()
    assert [r.values for r in again] == [r.values for r in plan]
    # a draw depends on (seed, draw number) only, not on the number of samples
    text = (tmp_path / "campaign.toml").read_text().replace("samples = 2", "samples = 5")
    (tmp_path / "five.toml").write_text(text)
    five = load_campaign(tmp_path / "five.toml").plan()
    assert [r.values["plant.J_theta"] for r in five[:2]] == js[:2]


@pytest.mark.parametrize("edit, message", [
    (('"plant.J_theta"', '"plant.nonsense"'), "unknown parameter 'nonsense'"),
    (('"plant.J_theta"', '"plant.theta"'), "causality 'output'"),
    (('distribution = "uniform"', 'distribution = "cauchy"'), "unknown distribution"),
    (("max_abs_error_last_half", "overshoot"), "unknown metric 'overshoot'"),
    (("values = [0.0, 0.5, 1.0, 1.5]", "values = []"), "non-empty array"),
    (('scenario = "slew.toml"', 'scenario = "none.toml"'), "no such scenario file"),
])
def test_invalid_campaigns_name_the_key(tmp_path, fmu_dir, edit, message):
    p = _slew_campaign(tmp_path, fmu_dir)
    p.write_text(p.read_text().replace(*edit))
    with pytest.raises(CampaignError) as e:
        load_campaign(p)
    print(e.value)
    assert message in str(e.value) and str(p) in str(e.value)


def test_campaign_validation_reports_every_problem(tmp_path, fmu_dir):
    """Three independent problems, one message listing all three."""
    p = _slew_campaign(tmp_path, fmu_dir)
    text = (p.read_text().replace('"plant.J_theta"', '"plant.nonsense"')
            .replace("values = [0.0, 0.5, 1.0, 1.5]", "values = []")
            .replace("max_abs_error_last_half", "overshoot"))
    p.write_text(text)
    with pytest.raises(CampaignError) as e:
        load_campaign(p)
    keys = [q.key for q in e.value.problems]
    print(e.value)
    assert keys == ['parameters."plant.nonsense"', 'parameters."delta".values', "criteria.overshoot"], keys
    assert str(e.value).startswith(f"{p}: 3 problems:")


def test_missing_dask_gives_a_clear_message(tmp_path, fmu_dir, monkeypatch):
    from sasa.campaign.runner import MissingDependency

    c = load_campaign(_slew_campaign(tmp_path, fmu_dir))
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    with pytest.raises(MissingDependency, match=r"pip install 'sasa\[distributed\]'"):
        run_campaign(c, tmp_path / "out", workers=1, plots=False, quiet=True)


# ----------------------------------------------------------------------------------------------
# execution on a LocalCluster of 2 workers


def test_small_campaign_on_two_workers_table_reuse_failed_run_and_resume(tmp_path, fmu_dir):
    from sasa.campaign.worker import apply_overrides, row_from_result
    from sasa.cosim.master import run_scenario

    c = load_campaign(_slew_campaign(tmp_path, fmu_dir))
    out = tmp_path / "out"
    seen = []
    o = run_campaign(c, out, workers=2, quiet=True, on_row=seen.append)
    rows = {r["run"]: r for r in o.rows}
    for r in o.rows:
        print(r["run"], r["delta"], r["status"], r["passed"], r["worker"], r["instantiations"],
              f"{r['wall_time']:.3f} s", r["peak_abs_voltage"], r["error"][:90])
    assert o.executed == 8 and o.skipped == 0 and o.complete and len(seen) == 8
    # the table on disk: 8 rows, every planned input, one status per run
    table = RunTable(out / "runs.csv", []).latest()
    assert sorted(table) == list(range(8))
    for run in c.plan():
        assert table[run.id]["plant.J_theta"] == run.values["plant.J_theta"]  # exact round trip
        assert table[run.id]["delta"] == run.values["delta"]
    # the deliberately invalid delta = 1.5 runs: failed with the FMU's message, not crashed
    for rid in (6, 7):
        assert rows[rid]["status"] == "failed" and not rows[rid]["passed"]
        assert "invalid parameter delta = 1.5" in rows[rid]["error"]
    for rid in range(6):
        r = rows[rid]
        assert r["status"] == "completed" and r["error"] == "", r["error"]
        assert r["passed"], r["failed_criteria"]
        assert 0 < r["peak_abs_voltage"] < 200 and r["saturated"] is False
        assert r["wall_time"] > 0 and r["steps"] == 100
    # each worker extracted each FMU once and reused its instances (a rejected controller is
    # replaced, the plant and the reference never are)
    workers = {r["worker"] for r in o.rows}
    assert 1 <= len(workers) <= 2
    assert sum(r["extractions"] for r in o.rows) == 3 * len(workers)
    assert sum(1 for r in o.rows if r["instantiations"] == 0) >= 3
    assert sum(r["instantiations"] for r in o.rows) <= 3 * len(workers) + 2
    # a reused instance gives the result of a fresh one, bit for bit
    run5 = c.plan()[5]
    fresh = row_from_result(run_scenario(apply_overrides(c.scenario, run5.overrides(c)), progress=False),
                            c.metric_columns())
    for m in c.metric_columns():
        assert rows[5][m] == fresh[m], (m, rows[5][m], fresh[m])
    assert o.summary["passed"] == 6 and o.summary["failed"] == 2 and o.summary["crashed"] == 0
    assert (out / "summary.json").is_file() and (out / "plots" / "metrics.png").is_file()
    assert (out / "plots" / "passfail.png").is_file()

    # resume: nothing left to do
    again = run_campaign(c, out, workers=2, quiet=True, plots=False)
    assert again.executed == 0 and again.skipped == 8
    assert len(RunTable(out / "runs.csv", []).read()) == 8
    # an interrupted campaign: the last 3 rows never made it, the writer died mid-row
    lines = (out / "runs.csv").read_text().splitlines(keepends=True)
    (out / "runs.csv").write_text("".join(lines[:6]) + lines[6][:25])
    resumed = run_campaign(c, out, workers=2, quiet=True, plots=False)
    assert resumed.executed == 3 and resumed.skipped == 5
    assert sorted(RunTable(out / "runs.csv", []).latest()) == list(range(8))
    assert [r["status"] for r in resumed.rows] == [rows[i]["status"] for i in range(8)]
    # a different campaign (other seed, so other inputs) must not mix into this directory
    other = load_campaign(_slew_campaign(tmp_path / "other", fmu_dir, seed=8))
    with pytest.raises(CampaignError, match="another campaign"):
        run_campaign(other, out, workers=1, quiet=True, plots=False)


def test_a_worker_process_that_dies_costs_only_its_run(tmp_path, crash_fmu):
    c = load_campaign(_toy_campaign(tmp_path, crash_fmu))
    o = run_campaign(c, tmp_path / "out", workers=2, quiet=True, plots=False)
    for r in o.rows:
        print(r["run"], r["status"], r["worker"], r["error"][:100])
    assert o.complete and [r["run"] for r in o.rows] == list(range(8))
    crashed = [r for r in o.rows if r["status"] == "crashed"]
    assert [r["run"] for r in crashed] == [2]
    assert "worker process died" in crashed[0]["error"] and not crashed[0]["passed"]
    others = [r for r in o.rows if r["run"] != 2]
    assert all(r["status"] == "completed" and r["passed"] for r in others)
    # the nanny restarted the dead worker: later runs ran on a new process as well
    assert len({r["worker"] for r in others}) >= 2
    # --retry-failed runs the crashed run again (and it crashes again), nothing else
    again = run_campaign(c, tmp_path / "out", workers=1, quiet=True, plots=False, retry_failed=True)
    assert again.executed == 1 and again.rows[2]["status"] == "crashed"


def test_a_crash_inside_a_batch_of_runs_costs_only_its_run(tmp_path, crash_fmu, monkeypatch):
    """Short runs go several per Dask task (runner.BATCH_SECONDS, forced large here so that
    every task after the first two holds several runs): when a worker dies in such a task, its
    runs are run again one per task, so only the crashing run is recorded crashed."""
    from sasa.campaign import runner

    monkeypatch.setattr(runner, "BATCH_SECONDS", 100.0)
    values = ["1e300"] * 40
    values[30] = "0.5"
    text = TOY_CAMPAIGN.replace("values = [1e300, 1e300, 0.5, 1e300, 1e300, 1e300, 1e300, 1e300]",
                                f"values = [{', '.join(values)}]")
    p = _toy_campaign(tmp_path, crash_fmu, text)
    (tmp_path / "toy.toml").write_text((tmp_path / "toy.toml").read_text().replace("sleep = 0.02", "sleep = 0.0"))
    o = run_campaign(load_campaign(p), tmp_path / "out", workers=2, quiet=True, plots=False)
    assert o.complete and [r["run"] for r in o.rows] == list(range(40))
    assert [r["run"] for r in o.rows if r["status"] == "crashed"] == [30]
    assert all(r["status"] == "completed" for r in o.rows if r["run"] != 30)


def test_cli_sweep_records_a_failing_fmu_and_exits_0(tmp_path, crash_fmu):
    text = TOY_CAMPAIGN.replace("[parameters.crash]\ntarget = \"c.crash_at\"", "[parameters.fail]\ntarget = \"c.fail_at\"")
    text = text.replace("values = [1e300, 1e300, 0.5, 1e300, 1e300, 1e300, 1e300, 1e300]", "values = [1e300, 0.3, 1e300]")
    p = _toy_campaign(tmp_path, crash_fmu, text)
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    r = subprocess.run([sys.executable, "-m", "sasa.cli", "sweep", str(p), "--workers", "1", "--out",
                        str(tmp_path / "out")], capture_output=True, text=True, env=env, timeout=240)
    print(r.stdout, r.stderr[-2000:])
    assert r.returncode == 0
    assert "3/3 runs recorded: 2 passed" in r.stdout and "1 failed" in r.stdout
    rows = RunTable(tmp_path / "out" / "runs.csv", []).latest()
    assert rows[1]["status"] == "failed" and "fmi2DoStep" in rows[1]["error"]
    assert rows[2]["status"] == "completed" and rows[2]["instantiations"] == 0  # reused after the discard


ENUM_CAMPAIGN = """\
scenario = "slew.toml"
[parameters.reading]
target = ["plant.actuator_reading", "controller.actuator_reading"]
values = {values}
"""


@pytest.mark.parametrize("values,want", [('["composite", "literal"]', [0.0, 1.0]),
                                         ("[1, 0]", [1.0, 0.0]),
                                         ('["literal", 0]', [1.0, 0.0])])
def test_an_enumeration_parameter_takes_item_names_or_codes(tmp_path, fmu_dir, values, want):
    p = _slew_campaign(tmp_path, fmu_dir)
    p.write_text(ENUM_CAMPAIGN.format(values=values))
    c = load_campaign(p)
    assert [r.values["reading"] for r in c.plan()] == want
    assert c.plan()[1].overrides(c)["plant"] == {"actuator_reading": int(want[1])}


@pytest.mark.parametrize("values,message", [('["composite", "bent"]', "'bent' is not an item"),
                                            ("[2]", "2 is not an item"),
                                            ("[0.5]", "0.5 is not an item")])
def test_an_enumeration_parameter_refuses_other_values_naming_the_items(tmp_path, fmu_dir, values,
                                                                      message):
    p = _slew_campaign(tmp_path, fmu_dir)
    p.write_text(ENUM_CAMPAIGN.format(values=values))
    with pytest.raises(CampaignError) as e:
        load_campaign(p)
    assert message in str(e.value) and '"composite" (0), "literal" (1)' in str(e.value), str(e.value)
