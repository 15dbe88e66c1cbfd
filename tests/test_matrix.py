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
               "--no-progress"])
    assert rc == 0
    rows = list(csv.DictReader(open(tmp_path / "robustness.csv")))
    assert len(rows) == 1 and rows[0]["task"] == "slew" and rows[0]["pass"] == "1"
    assert float(rows[0]["disk_margin"]) > 0
    assert (tmp_path / "matrix.md").is_file() and (tmp_path / "robustness.png").is_file()
    assert "1/1 cells pass" in capsys.readouterr().out


@pytest.mark.parametrize("args, name", [
    (["--plants", "FE-7"], "FE-7"),
    (["--errors", "E_b+30"], "E_b+30"),
    (["--sensing", "gps"], "gps"),
    (["--latency", "2"], "latency"),
    (["--rates", "200"], "rate"),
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
