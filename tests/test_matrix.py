"""The robustness matrix through the FMUs (sasa.study.matrix, `sasa robustness`)."""
from __future__ import annotations

import csv
import tomllib
from pathlib import Path

import pytest

from sasa.cli import main
from sasa.study import matrix as mx

ROOT = Path(__file__).resolve().parents[1]
ROBUST = ROOT / "scenarios" / "robust"


def _cell_of(path: Path) -> mx.Cell:
    row, plant, error, sensing, lat, rate, task = path.stem.split("_")
    return mx.Cell(row, plant, error, sensing, int(lat[3:]), float(rate[:-2]), task)


def test_scenario_files_are_the_matrix_cells():
    """Every file of scenarios/robust is what sasa.study.matrix.cell_doc writes for its cell
    (generate.py is current), 36 of them."""
    files = sorted(ROBUST.glob("*.toml"))
    assert len(files) == 36
    for p in files:
        assert tomllib.loads(p.read_text()) == mx.cell_doc(_cell_of(p)), p.name


def _run_file(path: Path, fmu_dir: Path) -> dict:
    cell = _cell_of(path)
    return mx.run_cell({"cell": cell, "doc": tomllib.loads(path.read_text()),
                        "build_dir": fmu_dir})


def test_a_cell_the_paper_law_fails_and_the_baseline_passes(fmu_dir):
    """FE-8, the plant state, Gauss-Seidel at 100 Hz, slew: the paper's law (sampled-data,
    sample_hold 1, delta 0.5) stops short of the slew; the integral baseline settles within 2 s
    at the holding voltage."""
    paper = _run_file(ROBUST / "paper-sh1-d0.5_FE-8_nominal_state_lat0_100hz_slew.toml", fmu_dir)
    base = _run_file(ROBUST / "baseline_FE-8_nominal_state_lat0_100hz_slew.toml", fmu_dir)
    print(paper, base, sep="\n")
    assert paper["status"] == "completed" and not paper["pass"]
    assert paper["settling"] is None and paper["max_err_last_half"] > 1e-4
    assert base["pass"] and base["settling"] <= 2.0
    assert base["peak_V"] == pytest.approx(32.608, rel=1e-3)


def test_cli_runs_a_cell_and_writes_csv_table_and_figure(fmu_dir, tmp_path, capsys):
    rc = main(["robustness", "--rows", "baseline", "--plants", "G4", "--errors", "d31-20",
               "--sensing", "state", "--latency", "1", "--rates", "50", "--tasks", "slew",
               "--out", str(tmp_path), "--build-dir", str(fmu_dir), "--no-build",
               "--no-progress", "--linear"])
    assert rc == 0
    rows = list(csv.DictReader(open(tmp_path / "robustness.csv")))
    assert len(rows) == 1 and rows[0]["task"] == "slew" and rows[0]["pass"] == "1"
    assert float(rows[0]["disk_margin"]) > 0 and rows[0]["outcome"] == "pass"
    assert float(rows[0]["spectral_radius"]) < 1 and float(rows[0]["phase_margin"]) > 0
    lin = list(csv.DictReader(open(tmp_path / "linear.csv")))
    assert {(r["plant"], float(r["rate"]), r["latency"]) for r in lin} == {
        (p, f, lat) for p in ("G4", "FE-8", "FE-16", "testbed") for f in (100.0, 50.0)
        for lat in ("0", "1")}
    assert all(r["row"] == "baseline" and r["stable"] == "1" for r in lin)
    assert (tmp_path / "matrix.md").is_file() and (tmp_path / "robustness.png").is_file()
    assert "1/1 cells pass" in capsys.readouterr().out


@pytest.mark.parametrize("args, name", [
    (["--plants", "FE-7"], "FE-7"),
    (["--errors", "E_b+30"], "E_b+30"),
    (["--sensing", "gps"], "gps"),
    (["--latency", "2"], "latency"),
    (["--rates", "300"], "rate"),
    (["--rows", "baseline", "--rates", "200"], "damp the beam"),
    (["--tasks", "hover"], "hover"),
    (["--rows", "lqr"], "lqr"),
])
def test_bad_axis_value_exits_2_naming_it(args, name, capsys, tmp_path):
    assert main(["robustness", "--no-build", "--out", str(tmp_path), *args]) == 2
    assert name in capsys.readouterr().err


def test_controller_fmu_without_the_interface_exits_2_naming_it(fmu_dir, capsys, tmp_path):
    bad = fmu_dir / "SasaReference.fmu"
    assert main(["robustness", "--rows", "--controller", str(bad), "--no-build",
                 "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "SasaReference.fmu" in err and "theta" in err
    ok = mx.check_controller_fmu(fmu_dir / "SasaIntegralController.fmu")
    assert ok["sampled"]


@pytest.mark.skipif(__import__("shutil").which("cc") is None, reason="no C compiler")
def test_cell_without_build_dir_runs_the_native_fmus(fmu_dir, native_dir, tmp_path, monkeypatch):
    """Without --build-dir a cell runs the native FMUs of build/native where they serve it (the
    noisy markers stay pythonfmu), with the figures of the pythonfmu run (theta apart by
    round-off); native = False keeps the pythonfmu FMUs."""
    import shutil
    import sasa.cosim.scenario as scen
    build = tmp_path / "build"
    shutil.copytree(fmu_dir, build)
    shutil.copytree(native_dir, build / "native")
    monkeypatch.setattr(scen, "default_build_dir", lambda path: build)
    path = ROBUST / "baseline_FE-8_nominal_markers-noise_lat1_100hz_slew.toml"
    cell, doc = _cell_of(path), tomllib.loads(path.read_text())
    nat = mx.run_cell({"cell": cell, "doc": doc, "build_dir": None})
    assert nat["kinds"] == {"reference": "native", "plant": "native", "controller": "native",
                            "markers": "pythonfmu"}
    py = mx.run_cell({"cell": cell, "doc": doc, "build_dir": None, "native": False})
    assert "kinds" not in py
    ref = _run_file(path, fmu_dir)
    assert py["status"] == nat["status"] == "completed" and py["pass"] == nat["pass"] == ref["pass"]
    for k in ("settling", "max_err_last_half", "peak_V", "tip_ringing", "residual_vibration"):
        assert py[k] == ref[k], k
        assert nat[k] == pytest.approx(ref[k], rel=1e-6, abs=1e-12), k


def test_subset_report_holds_each_rows_worst_cell_of_the_recorded_run():
    """The main job's cells (`--subset report`) contain, for every row of the recorded
    `--subset worst` run (docs/measurements/robustness-worst.csv), one of that row's worst cells
    (sasa.study.matrix.worst_cells), and for the robust row its worst cell at each of 200 and
    1000 Hz of the recorded damping-rate run (docs/measurements/robustness-damping.csv)."""
    data = ROOT / "docs" / "measurements"
    cells = set(mx.REPORT_CELLS)
    seen = set()
    for name in ("robustness-worst.csv", "robustness-damping.csv"):
        rows = mx.read_csv_rows(data / name)
        groups: dict = {}
        for r in rows:
            if r["row"] in mx.REPORT_ROWS:
                groups.setdefault((r["row"], r["rate"]), []).append(r)
        for key, rs in groups.items():
            worst = {mx.cell_key(r) for r in mx.worst_cells(rs)}
            assert worst & cells, (name, key, sorted(worst))
            seen.add(key)
    assert {(row, 100.0) for row in mx.REPORT_ROWS} | {("robust", 200.0), ("robust", 1000.0)} \
        <= seen


def test_subset_report_holds_each_rows_worst_cell_of_the_full_matrix(tmp_path):
    """The main job's cells hold, for every report row at every rate it runs, one of its worst
    cells in the recorded full matrix (docs/measurements/robustness-full.csv.gz; the robust row
    from its later run, robustness-robust-row.csv.gz)."""
    import gzip
    data = ROOT / "docs" / "measurements"
    rows = []
    for name in ("robustness-full", "robustness-robust-row"):
        plain = data / f"{name}.csv"
        with gzip.open(data / f"{name}.csv.gz", "rt", newline="") as src:
            text = src.read()
        tmp = tmp_path / plain.name
        tmp.write_text(text)
        got = mx.read_csv_rows(tmp)
        rows += [r for r in got if (r["row"] == "robust") == (name == "robustness-robust-row")]
    assert len(rows) == 13824
    cells = set(mx.REPORT_CELLS)
    groups: dict = {}
    for r in rows:
        if r["row"] in mx.REPORT_ROWS:
            groups.setdefault((r["row"], r["rate"]), []).append(r)
    assert len(groups) == 4 * 2 + 4
    for key, rs in groups.items():
        worst = {mx.cell_key(r) for r in mx.worst_cells(rs)}
        assert worst & cells, (key, sorted(worst)[:3])


def test_a_diverged_cell_has_no_figures_and_reads_diverged():
    """A run stopped at the |theta| bound keeps its peak voltage only; its outcome is "diverged"
    and the summary counts it instead of printing its last error."""
    cell = mx.Cell("baseline", "FE-8", "nominal", "state", 0, 100.0, "tracking")
    import numpy as np
    t = np.linspace(0, 3, 301)
    fig = mx.cell_figures(cell, t, 1e3 * t, np.zeros_like(t), np.full((301, 1), 200.0),
                          np.zeros_like(t), np.ones_like(t), ok=False)
    assert fig["max_err_last_half"] is None and fig["peak_V"] == 200.0
    r = {**{k: getattr(cell, k) for k in ("row", "plant", "error", "sensing", "latency", "rate",
                                         "task")}, **fig, "status": "failed", "pass": False,
         "error_message": "plant: bound exceeded: plant.theta = 0.06 outside [-0.05, 0.05]"}
    assert mx.outcome(r) == "diverged"
    line = mx.row_summary([r])
    assert line[mx.SUMMARY_HEAD.index("worst tracking [rad]")] == "1 diverged"


@pytest.mark.parametrize("rate", [50.0, 200.0])
def test_stored_robust_tunings_are_what_sasa_design_produces(rate):
    from sasa.params import table1
    from sasa.robust_design import design
    from sasa.study.matrix_axes import ROBUST_TUNINGS
    assert design(table1(), rate).tuning.as_dict() == ROBUST_TUNINGS[("table1", rate)]


def test_robust_row_takes_the_designed_tuning_and_runs_at_damping_rates():
    from sasa.study.matrix_axes import ROBUST_TUNINGS, rates_of
    doc = mx.cell_doc(mx.Cell("robust", "FE-8", "nominal", "state", 1, 1000.0, "ringdown"))
    ctl = doc["instances"]["controller"]
    assert ctl["fmu"] == "SasaRobustController"
    assert ctl["parameters"]["damping_gain"] == ROBUST_TUNINGS[("table1", 1000.0)]["damping_gain"]
    assert ctl["parameters"]["first_period"] == 1e-3
    assert rates_of(mx.ROWS["robust"]) == (100.0, 50.0, 200.0, 1000.0)
    assert rates_of(mx.ROWS["baseline"]) == (100.0, 50.0)


def test_main_report_has_the_robustness_section_with_failures_in_words(tmp_path):
    """The main job's report renders OUT/robustness (here the recorded `--subset worst` CSV and a
    small linear table): the per-row table, the per-cell table with "diverged" for the runs that
    left the bound (never their last error), the figure embedded in the HTML, the linear table."""
    import shutil

    from sasa.study.mainreport import write_main_report
    from sasa.study.matrix_axes import ROWS
    from sasa.study.matrix_linear import linear_table, write_linear
    rob = tmp_path / "robustness"
    rob.mkdir()
    shutil.copy(ROOT / "docs" / "measurements" / "robustness-worst.csv", rob / "robustness.csv")
    write_linear(linear_table({"baseline": ROWS["baseline"]}, plants=("G4",), rates=(100.0,)),
                 rob / "linear-baseline-paper.csv")
    md, html = write_main_report(tmp_path, tmp_path / "no-build")
    text = md.read_text()
    sec = text[text.index("## Robustness matrix"):text.index("## Every run")]
    assert "| paper-sh1-d0.5 | 24 | 1 |" in sec and "diverged" in sec
    assert "e+" not in sec          # no last value of a diverged run (up to 1e80 rad)
    assert "| baseline | 100 | G4 | " in sec
    assert (tmp_path / "figures" / "robustness.png").is_file()
    assert "data:image/png;base64" in html.read_text()


def test_main_job_plans_the_robustness_tasks_on_the_jobs_fmu_kind(tmp_path):
    """`mainjob run --robustness` adds the report subset's runs and the linear table (two
    processes); a native FMU directory runs native where it can, a pythonfmu one pythonfmu only."""
    from sasa.study.mainjob import LINEAR_GROUPS, robustness_tasks
    nat = robustness_tasks(tmp_path, "sasa", tmp_path / "build" / "native")
    assert [t.name for t in nat] == ["robustness runs"] + [f"robustness linear {g}"
                                                           for g in LINEAR_GROUPS]
    run = nat[0].cmd
    assert run[:4] == ["sasa", "robustness", "--subset", "report"]
    assert "--build-dir" not in run and "--pythonfmu" not in run
    py = robustness_tasks(tmp_path, "sasa", tmp_path / "build")[0].cmd
    assert py[py.index("--build-dir") + 1] == str(tmp_path / "build") and "--pythonfmu" in py
    assert set(sum(LINEAR_GROUPS.values(), ())) <= set(mx.ROWS)


def _trace(doc: dict, fmu_dir: Path, stop: float = 1.0):
    import numpy as np

    from sasa.cosim.master import run_scenario
    from sasa.cosim.scenario import load_scenario_doc
    doc = {**doc, "simulation": {**doc["simulation"], "stop": stop}}
    r = run_scenario(load_scenario_doc(doc, mx.SCENARIO_DIR / "x.toml", build_dir=fmu_dir),
                     progress=False)
    assert r.ok, r.error
    return np.column_stack([r.column("plant.theta"), r.column("controller.V[1]")])


def test_latency_is_one_sample_behind_the_marker_chain_as_on_the_state(fmu_dir):
    """The integral baseline feeds back theta only, and the noiseless marker chain passes theta
    through unchanged, so each latency's run behind the markers is the run on the plant state,
    bit for bit: latency 1 is one sample there too (sasa.study.matrix.host_scheme). A Jacobi
    host behind the markers delays by two samples and gives another run."""
    import numpy as np
    runs = {(s, lat): _trace(mx.cell_doc(mx.Cell("baseline", "G4", "nominal", s, lat, 100.0,
                                                 "slew")), fmu_dir)
            for s in ("state", "markers") for lat in (0, 1)}
    for lat in (0, 1):
        assert np.array_equal(runs["state", lat], runs["markers", lat]), lat
    assert np.max(np.abs(runs["state", 0][:, 0] - runs["state", 1][:, 0])) > 1e-6
    jacobi = mx.cell_doc(mx.Cell("baseline", "G4", "nominal", "markers", 1, 100.0, "slew"))
    jacobi["simulation"] = {k: v for k, v in jacobi["simulation"].items() if k != "order"}
    jacobi["simulation"]["algorithm"] = "jacobi"
    two = _trace(jacobi, fmu_dir)
    assert np.max(np.abs(two[:, 0] - runs["state", 1][:, 0])) > 1e-6


def test_rate_summary_reports_slew_ringing_and_noiseless_residual_vibration():
    """The by-rate table: tip ringing over the completed slews, residual vibration over the
    noiseless slews only (with noise it measures the noise), median / largest in um."""
    def row(sensing, ring, resid, task="slew", ok=True):
        return {"row": "r", "rate": 100.0, "task": task, "sensing": sensing, "pass": ok,
                "status": "completed", "settling": 0.5, "peak_V": 20.0, "tip_ringing": ring,
                "residual_vibration": resid, "max_err_last_half": 1e-6}
    rs = [row("state", 1e-6, 1e-8), row("markers", 3e-6, 3e-8), row("markers-noise", 5e-6, 9e-6),
          row("state", 7e-6, 4e-6, task="tracking", ok=False)]
    out = dict(zip(mx.RATE_HEAD, mx.rate_summary(rs)))
    assert out["passed / cells"] == "3 / 4"
    assert out["slew tip ringing median / max [um]"] == "3 / 5"
    assert out["slew residual vibration median / max [um] (noiseless)"] == "0.02 / 0.03"
    assert out["worst tracking [rad]"] == "1e-06"
