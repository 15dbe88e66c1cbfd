"""The `sasa` command in a fresh process: exit statuses 0 / 1 / 2, files written, no traceback.

The process must exit with status 0 after a full run: a crash at interpreter exit (which pythonfmu
FMUs in the process can cause) must not hide behind results that were already written."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from cosim_helpers import failing_text, loop_text, write


def sasa(*args, cwd=None):
    exe = Path(sys.executable).with_name("sasa")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "sasa.cli"]
    return subprocess.run(cmd + [str(a) for a in args], capture_output=True, text=True, cwd=cwd, timeout=300)


def test_run_writes_results_and_exits_0(fmus, tmp_path):
    sc = write(tmp_path / "loop.toml", loop_text(fmus))
    other = write(tmp_path / "ok2.toml", failing_text(fmus))
    out = tmp_path / "res"
    p = sasa("run", sc, other, "--out", out, "--no-build")
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr
    for stem in ("loop", "ok2"):
        d = out / stem
        assert {f.name for f in d.iterdir()} == {"results.csv", "summary.json", "plot.png"}
        s = json.loads((d / "summary.json").read_text())
        assert s["status"] == "completed" and s["steps"] > 0
    header = (out / "loop" / "results.csv").read_text().splitlines()[0]
    assert header == "time,ctrl.u,plant.x,plant.steps"


def test_failed_run_exits_1_with_message_and_keeps_earlier_result(fmus, tmp_path):
    path = tmp_path / "s.toml"
    out = tmp_path / "res"
    write(path, failing_text(fmus))
    assert sasa("run", path, "--out", out, "--no-build").returncode == 0
    good = (out / "s" / "results.csv").read_bytes()

    write(path, failing_text(fmus, fail_at=0.5))
    p = sasa("run", path, "--out", out, "--no-build")
    assert p.returncode == 1, p.stderr
    assert "Traceback" not in p.stderr and "Traceback" not in p.stdout
    assert "instance 'f' failed at t = 0.4 s" in p.stderr and "deliberate failure" in p.stderr, p.stderr
    assert "partial result" in p.stderr
    assert (out / "s" / "results.csv").read_bytes() == good
    assert (out / "s" / "results.partial.csv").is_file()
    assert json.loads((out / "s" / "summary.partial.json").read_text())["status"] == "failed"


def test_invalid_scenario_exits_2_without_traceback_or_output(fmus, tmp_path):
    path = write(tmp_path / "bad.toml", loop_text(fmus).replace("stop = 1.0", "stop = -2.0"))
    out = tmp_path / "res"
    p = sasa("run", path, "--out", out, "--no-build")
    assert p.returncode == 2
    assert p.stderr.startswith("error: ") and "simulation.stop" in p.stderr and "Traceback" not in p.stderr
    assert not out.exists()
    p = sasa("validate", path, "--no-build")
    assert p.returncode == 2 and "simulation.stop" in p.stderr


def test_validate_plot_and_report(fmus, tmp_path):
    sc = write(tmp_path / "loop.toml", loop_text(fmus))
    p = sasa("validate", sc, "--no-build")
    assert p.returncode == 0 and "ok:" in p.stdout
    out = tmp_path / "res"
    assert sasa("run", sc, "--out", out, "--no-build", "--no-plot").returncode == 0
    assert not (out / "loop" / "plot.png").exists()
    p = sasa("plot", out / "loop" / "results.csv")
    assert p.returncode == 0, p.stderr
    assert (out / "loop" / "plot.png").stat().st_size > 1000
    p = sasa("report", out)
    assert p.returncode == 0, p.stderr
    assert "| loop | completed |" in p.stdout
    assert (out / "report.md").read_text() == p.stdout


def test_run_builds_missing_standard_fmus_then_runs_the_real_loop_and_exits_0(tmp_path):
    """A fresh project (no build/): `sasa run` builds SasaPlant/SasaController/SasaReference into
    <project>/build, co-simulates 10 ms of a paper slew with them and exits 0 (no crash at exit)."""
    root = Path(__file__).resolve().parents[1]
    proj = tmp_path / "proj"
    (proj / "scenarios").mkdir(parents=True)
    (proj / "pyproject.toml").write_text("")
    text = (root / "scenarios" / "paper" / "slewing_cfg1_delta1.toml").read_text()
    sc = write(proj / "scenarios" / "short_slew.toml", text.replace("stop = 10.0", "stop = 0.01"))
    p = sasa("run", sc, "--out", proj / "results", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "building missing FMUs" in p.stderr and "Traceback" not in p.stderr
    assert {f.name for f in (proj / "build").iterdir()} >= {"SasaPlant.fmu", "SasaController.fmu", "SasaReference.fmu"}
    s = json.loads((proj / "results" / "short_slew" / "summary.json").read_text())
    assert s["status"] == "completed" and s["steps"] == 200
    assert s["metrics"]["peak_abs_voltage"]["controller.V[1]"] > 0


def test_progress_bar_draws_only_on_a_terminal():
    import io

    from sasa.progress import ProgressBar

    class Tty(io.StringIO):
        def isatty(self):
            return True

    for stream, drawn in ((Tty(), True), (io.StringIO(), False)):
        bar = ProgressBar(100, "x", stream=stream)
        bar.last = -1e9
        bar.update(50, "2 failed")
        bar.close()
        assert ("50/100  50.0%" in stream.getvalue() and "2 failed" in stream.getvalue()) == drawn


def test_real_fmu_rejecting_a_parameter_fails_the_run_cleanly(tmp_path, fmu_dir):
    """SasaPlant refuses l = -1 at fmi2ExitInitializationMode: exit status 1, the FMU's message,
    no traceback and no crash (an FMU in the error state gets only fmi2FreeInstance)."""
    root = Path(__file__).resolve().parents[1]
    build = fmu_dir
    text = (root / "scenarios" / "paper" / "slewing_cfg1_delta1.toml").read_text()
    text = text.replace("stop = 10.0", "stop = 0.01").replace(
        'fmu = "SasaPlant"', 'fmu = "SasaPlant"\n[instances.plant.parameters]\nl = -1.0', 1)
    sc = write(tmp_path / "bad_length.toml", text)
    p = sasa("run", sc, "--out", tmp_path / "res", "--build-dir", build)
    assert p.returncode == 1, (p.returncode, p.stderr)
    assert "instance 'plant' failed at t = 0 s" in p.stderr and "invalid parameter l = -1" in p.stderr, p.stderr
    assert "Traceback" not in p.stderr
    assert not (tmp_path / "res" / "bad_length" / "results.csv").exists()
    assert (tmp_path / "res" / "bad_length" / "summary.partial.json").is_file()


def test_the_command_line_parser_loads_no_numpy():
    """``sasa --help`` and argument errors answer at once: building the parser imports no numpy,
    scipy or FMPy (each command imports what it needs when it runs)."""
    import subprocess
    import sys
    code = ("import sys, sasa.cli; sasa.cli._parser(); "
            "print(sorted(m for m in ('numpy', 'scipy', 'fmpy', 'matplotlib') if m in sys.modules))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "[]", p.stdout
