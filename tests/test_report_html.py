"""The main job's HTML report (sasa.study.mainjob, sasa.study.mainreport) on a fast subset.

The subset: the ten paper scenarios of scenarios/stiff cut to 0.3 s, one open-loop check, the
references and the stability sweep, through the same ``mainjob run`` as ``make all``. Checks: the
HTML is self-contained (every figure an embedded PNG, no external resource), names all ten
scenarios with a figure each, and opens in headless Chromium (Debian package ``chromium``,
``make chromium``) without errors, the screenshot showing the figures. Without Chromium the browser
test is skipped, unless SASA_REQUIRE_CHROMIUM=1 (CI), where it fails.
"""
from __future__ import annotations

import base64
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sasa.study.mainjob import PAPER_FIGURES

ROOT = Path(__file__).resolve().parents[1]
HORIZON = 0.3   # s


def _cut(src: Path, dst: Path, stop: float) -> None:
    text = src.read_text()
    text, n = re.subn(r"(?m)^stop = [0-9.eE+-]+", f"stop = {stop:g}", text)
    assert n == 1, src
    dst.write_text(text)


@pytest.fixture(scope="module")
def report(fmu_dir, tmp_path_factory) -> Path:
    """A results directory made by ``mainjob run`` on the fast subset."""
    tmp = tmp_path_factory.mktemp("mainjob")
    paper, ol = tmp / "paper", tmp / "openloop"
    paper.mkdir()
    ol.mkdir()
    for stem in PAPER_FIGURES:
        _cut(ROOT / "scenarios" / "stiff" / f"{stem}.toml", paper / f"{stem}.toml", HORIZON)
    _cut(ROOT / "scenarios" / "openloop" / "bus_step_100V.toml", ol / "bus_step_100V.toml", 0.5)
    out = tmp / "results"
    cmd = [sys.executable, "-m", "sasa.study.mainjob", "run", "--out", str(out), "--jobs", "2",
           "--sasa", f"{sys.executable} -m sasa.cli", "--paper", str(paper), "--set", f"openloop={ol}",
           "--set", f"absent={tmp / 'no_such_dir'}", "--build", str(fmu_dir)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    print(p.stdout, p.stderr)
    assert (out / "report.html").is_file(), p.stdout + p.stderr
    assert p.returncode == 0, p.stdout + p.stderr
    return out


def test_html_is_self_contained_and_has_a_figure_per_paper_scenario(report):
    html = (report / "report.html").read_text()
    imgs = re.findall(r'<img [^>]*src="([^"]+)"', html)
    assert all(src.startswith("data:image/png;base64,") for src in imgs), [s[:40] for s in imgs]
    for src in imgs:          # each decodes to a PNG
        assert base64.b64decode(src.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(imgs) == len(PAPER_FIGURES) + 1           # + the stability chart
    assert not re.search(r'(src|href)="(https?:)?//', html)
    assert "<script" not in html and "<link" not in html
    for stem, fig in PAPER_FIGURES.items():
        assert f"Fig. {fig}: {stem}" in html, stem
    md = (report / "report.md").read_text()
    for stem in PAPER_FIGURES:
        assert f"(figures/{stem}.png)" in md and (report / "figures" / f"{stem}.png").is_file()


def test_report_header_paths_table_and_open_loop_check(report):
    md = (report / "report.md").read_text()
    assert "| FMU kind | pythonfmu: " in md or "| FMU kind | native" in md or "| FMU kind | mixed" in md
    assert f"| machine | {os.cpu_count()} cores" in md
    job = json.loads((report / "job.json").read_text())
    assert job["sets"] == {"openloop": str(report.parent / "openloop")}     # the absent set is skipped
    # the implicit master against the reference over 0.3 s: every paper row has a number
    rows = [ln for ln in md.splitlines() if ln.startswith("| tracking_cfg") or ln.startswith("| slewing_cfg")]
    path_rows = [ln for ln in rows if "not run" in ln]
    assert len(path_rows) == len(PAPER_FIGURES)       # no Gauss-Seidel run in the subset
    for ln in path_rows:
        dev = float(ln.split("|")[4].split("/")[0])
        assert dev < 1e-5, ln
    ol = next(ln for ln in md.splitlines() if ln.startswith("| bus_step_100V | bus rotation"))
    static = float(ol.split("|")[4])
    assert static == pytest.approx(-3.204e-3, rel=1e-3), ol


def _chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


def _screenshot(html: Path, png: Path, tmp: Path) -> subprocess.CompletedProcess:
    cmd = [_chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run", "--hide-scrollbars",
           f"--user-data-dir={tmp / 'profile'}", "--enable-logging=stderr", "--v=0",
           f"--screenshot={png}", "--window-size=1200,4000", html.resolve().as_uri()]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


def _coloured_fraction(png: Path) -> float:
    """Fraction of pixels with a clearly saturated colour (plot lines; the text is grey/black)."""
    import matplotlib.image as mpimg

    a = mpimg.imread(png)[..., :3].astype(float)
    sat = a.max(axis=2) - a.min(axis=2)
    return float((sat > 0.25).mean())


@pytest.fixture(scope="module")
def browser():
    if _chromium() is None:
        if os.environ.get("SASA_REQUIRE_CHROMIUM"):
            pytest.fail("SASA_REQUIRE_CHROMIUM is set but chromium is not installed (make chromium)")
        pytest.skip("chromium not installed (make chromium)")
    return _chromium()


def test_html_opens_in_headless_chromium_and_the_screenshot_shows_the_figures(report, browser, tmp_path):
    png = tmp_path / "report.png"
    p = _screenshot(report / "report.html", png, tmp_path)
    assert p.returncode == 0 and png.is_file(), p.stderr[-2000:]
    errors = [ln for ln in p.stderr.splitlines()
              if "CONSOLE" in ln or "Failed to load" in ln or "ERR_FILE_NOT_FOUND" in ln or "net::ERR" in ln]
    assert not errors, errors
    with_figures = _coloured_fraction(png)
    # the same page without its images: the colour comes from the figures
    bare = tmp_path / "bare.html"
    bare.write_text(re.sub(r'<img [^>]*>', "", (report / "report.html").read_text()))
    png_bare = tmp_path / "bare.png"
    assert _screenshot(bare, png_bare, tmp_path).returncode == 0
    without = _coloured_fraction(png_bare)
    print(f"coloured pixels: {with_figures:.4f} with the figures, {without:.4f} without")
    assert with_figures > 0.001 and without < 0.1 * with_figures


def test_plan_picks_up_a_sampled_set_and_gives_each_reference_the_finest_compared_grid(tmp_path):
    """A ``sampled`` set with a paper stem refines that stem's reference grid; the experiment set
    (same stems, not compared) does not; the tasks come longest (estimated) first."""
    from sasa.study.mainjob import plan

    paper, sampled, exp = tmp_path / "paper", tmp_path / "sampled", tmp_path / "experiment"
    for d in (paper, sampled, exp):
        d.mkdir()
    for stem in ("slewing_cfg1_delta1", "tracking_cfg1_delta0.5"):
        (paper / f"{stem}.toml").write_text("[simulation]\nstep = 0.01\n[output]\nevery = 1\n")
        (exp / f"{stem}.toml").write_text("[simulation]\nstep = 0.0001\n")
    (sampled / "tracking_cfg1_delta0.5.toml").write_text("[simulation]\nstep = 0.005\n")
    gs = tmp_path / "slewing_cfg1_delta1.toml"
    gs.write_text("[simulation]\nstep = 5e-5\n[output]\nevery = 20\n")
    tasks = plan(tmp_path / "out", "sasa", paper, {"experiment": exp, "sampled": sampled}, [gs], 2)
    assert [t.scenarios for t in tasks if t.stage.startswith("gauss-seidel")] == [[str(gs)]]
    costs = [t.cost for t in tasks]
    assert costs == sorted(costs, reverse=True)          # longest (estimated) first
    refs = [a for t in tasks if t.stage == "monolithic reference" for a in t.cmd if "@" in a]
    grids = {Path(a.split("@")[0]).stem: float(a.split("@")[1]) for a in refs}
    assert grids == {"slewing_cfg1_delta1": pytest.approx(1e-3), "tracking_cfg1_delta0.5": 0.005}
    runs = {t.out for t in tasks if t.scenarios}
    assert str(tmp_path / "out" / "sampled") in runs and str(tmp_path / "out" / "experiment") in runs


def test_deviation_is_taken_on_the_runs_times_within_the_reference_horizon():
    from sasa.study.mainreport import _deviation

    t_ref = np.linspace(0.0, 10.0, 1001)
    ref = (t_ref, 1e-3 * np.sin(t_ref), 1.0)
    t = np.linspace(0.0, 20.0, 201)                       # the run is longer than the reference
    theta = 1e-3 * np.sin(t) + np.where(t <= 10.0, 1e-9 * t, 1.0)
    run = ({"signals": {"attitude": "plant.theta"}}, ["time", "plant.theta"], np.column_stack([t, theta]))
    dev, horizon = _deviation(run, ref)
    assert horizon == pytest.approx(10.0)
    assert dev == pytest.approx(1e-8, rel=1e-6)


def test_read_csv_of_some_columns_gives_those_of_the_whole_file(tmp_path):
    from sasa.cosim.csvfile import read_csv, write_csv
    data = np.arange(40.0).reshape(8, 5) / 7.0
    cols = ["time", "a", "b", "c", "d"]
    write_csv(tmp_path / "r.csv", cols, data)
    all_cols, full = read_csv(tmp_path / "r.csv")
    names, part = read_csv(tmp_path / "r.csv", columns=["c", "time", "missing", "a"])
    assert all_cols == cols and names == ["time", "a", "c"]
    np.testing.assert_array_equal(part, full[:, [0, 1, 3]])
    names, part = read_csv(tmp_path / "r.csv", columns=["b"])
    assert names == ["b"] and part.shape == (8, 1)
    assert read_csv(tmp_path / "r.csv", columns=["missing"])[0] == []
