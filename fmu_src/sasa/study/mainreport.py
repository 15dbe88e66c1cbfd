"""The main job's report: ``OUT/report.md`` and ``OUT/report.html`` from the results of
:mod:`sasa.study.mainjob`.

Sections: a header (commit, machine, FMU kind, wall times per stage); one figure per paper
scenario in the layout of the paper's Figs. 5-14 (:func:`sasa.study.figures.paper_figure`); the
paper's claims (:func:`sasa.study.report.claims`); the simulation paths side by side (max
|theta - theta_ref| against the monolithic continuous reference ``sasa.simulate``, and wall
times); the stability chart; the open-loop checks against the physics core's static values; every
run. The model behind it: docs/model.md; the scenarios and claims: docs/model.md section 7.
"""
from __future__ import annotations

import json
import os
import platform
import subprocess
import time
import tomllib
import zipfile
from pathlib import Path
from typing import Any, Mapping
from xml.etree import ElementTree

import numpy as np

from .figures import paper_figure, stability_chart
from .paperset import PAPER_FIGURES, REFERENCE_RTOL
from .report import claims, load_summaries
from .report_html import Report
from ..cosim.results import read_csv
from ..files import atomic_write

__all__ = ["write_main_report", "fmu_kinds", "path_comparison", "openloop_checks"]


def _g(x: Any, spec: str = ".3g") -> str:
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "-"
    return format(x, spec)


def _git(*args: str) -> str:
    try:
        return subprocess.run(["git", *args], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return ""


def fmu_kinds(build_dir: Path) -> dict[str, str]:
    """FMU file name -> its modelDescription's generationTool and FMI version."""
    out = {}
    for f in sorted(Path(build_dir).glob("*.fmu")):
        try:
            with zipfile.ZipFile(f) as z:
                root = ElementTree.fromstring(z.read("modelDescription.xml"))
            out[f.name] = f"{root.get('generationTool', '?')}, FMI {root.get('fmiVersion', '?')}"
        except (OSError, KeyError, zipfile.BadZipFile, ElementTree.ParseError) as e:
            out[f.name] = f"unreadable ({e})"
    return out


def _run(directory: Path, extra: tuple[str, ...] = ()) -> tuple[dict, list[str], np.ndarray] | None:
    """(summary, columns, rows) of a completed run: the time, the summary's signals (attitude,
    desired, voltages, tip, saturated) and the ``extra`` columns; None if it did not complete."""
    s, c = directory / "summary.json", directory / "results.csv"
    if not (s.is_file() and c.is_file()):
        return None
    summary = json.loads(s.read_text())
    if summary.get("status") != "completed":
        return None
    sig = summary.get("signals") or {}
    want = ["time", *extra, *(v for k, v in sig.items() if k != "voltages" and v),
            *(sig.get("voltages") or [])]
    cols, data = read_csv(c, columns=want)
    return summary, cols, data


def _reference(out: Path, stem: str) -> tuple[np.ndarray, np.ndarray, float] | None:
    c, j = out / "reference" / f"{stem}.csv", out / "reference" / f"{stem}.json"
    if not (c.is_file() and j.is_file()):
        return None
    d = np.loadtxt(c, delimiter=",", skiprows=1, ndmin=2)
    return d[:, 0], d[:, 1], float(json.loads(j.read_text())["wall_time"])


def _deviation(run, ref) -> tuple[float, float] | None:
    """(max |theta - theta_ref| [rad], horizon [s]) of a run against the reference, on the run's times."""
    if run is None or ref is None:
        return None
    summary, cols, data = run
    att = (summary.get("signals") or {}).get("attitude", "plant.theta")
    t = data[:, 0]
    keep = t <= ref[0][-1] + 1e-9
    th = np.interp(t[keep], ref[0], ref[1])
    return float(np.abs(data[keep, cols.index(att)] - th).max()), float(t[keep][-1])


def path_comparison(out: Path, paper_stems: list[str], columns: dict[str, str]) -> list[dict]:
    """Per paper scenario: the reference wall time and, for each results subdirectory in
    ``columns`` (dir name -> label), max |theta - theta_ref|, the horizon compared and the
    stepping wall time of the run. Missing runs are None."""
    rows = []
    for stem in paper_stems:
        ref = _reference(out, stem)
        row: dict[str, Any] = {"scenario": stem, "reference_wall": ref[2] if ref else None}
        for d in columns:
            run = _run(out / d / stem, ("plant.theta",))
            dev = _deviation(run, ref)
            row[d] = None if run is None else {
                "max_dev": dev[0] if dev else None, "horizon": dev[1] if dev else None,
                "stop": run[0].get("stop"), "wall": run[0].get("wall_time"),
                "algorithm": run[0].get("algorithm"), "step": run[0].get("step")}
        rows.append(row)
    return rows


def _static_per_volt(plant: Mapping[str, Any], V: np.ndarray) -> tuple[str, float]:
    """The physics core's static response to voltages V [V] of SasaPlant's parameter values
    ``plant`` (read by :mod:`sasa.fmi.reader`): ("tip", m) for a clamped beam (bus held),
    ("theta", rad) for the free bus (zero angular momentum from rest), finite elements, 60 elements."""
    from ..fem import fem_model, static_deflection
    from ..fmi import reader

    p, _ = reader.model_params(plant)
    if reader.plant_options(plant)["clamped"]:
        fe = fem_model(p, 60, clamped=True)
        return "tip", float(fe.tip_map() @ static_deflection(fe, V))
    fe = fem_model(p, 60)
    return "theta", float(-2 * fe.C @ static_deflection(fe, V) / fe.J0)


def openloop_checks(out: Path, build_dir: Path, set_name: str = "openloop") -> list[dict]:
    """Each open-loop run against the static value: a step's mean over the last half, a sine's
    peak |response|, each divided by the static response to the (peak) voltage. The instances
    ``plant`` (SasaPlant) and ``voltage`` (SasaVoltage) of each run's scenario, validated against
    the FMUs of build_dir, are read by the FMUs' parameter reader (:mod:`sasa.fmi.reader`)."""
    from ..cosim.scenario import load_scenario
    from ..fmi import reader
    from ..fmi.interface import VOLTAGE_PROFILES
    from .reference import scenario_values

    rows = []
    d = out / set_name
    if not d.is_dir():
        return rows
    for sub in sorted(d.iterdir()):
        run = _run(sub, ("plant.tip_deflection", "plant.theta"))
        if run is None:
            continue
        summary, cols, data = run
        sc = load_scenario(summary["file"], build_dir=Path(build_dir))
        plant = scenario_values(sc, "plant", "SasaPlant")
        volt = scenario_values(sc, "voltage", "SasaVoltage")
        V = reader.group(volt, "amplitude")
        what, static = _static_per_volt(plant, V)
        y = data[:, cols.index("plant.tip_deflection" if what == "tip" else "plant.theta")]
        sine = reader.item(volt, "profile", VOLTAGE_PROFILES) == "sine"
        half = data[:, 0] >= 0.5 * data[-1, 0]
        measured = float(np.abs(y).max()) if sine else float(y[half].mean())
        if sine:
            static = abs(static)
        rows.append({"scenario": sub.name, "description": summary.get("description", ""),
                     "quantity": "tip deflection [m]" if what == "tip" else "bus rotation [rad]",
                     "statistic": "peak |.|" if sine else "mean over the last half",
                     "static": static, "measured": measured, "ratio": measured / static if static else None,
                     "friction": plant["bearing_friction"] > 0})
    return rows


def _undriven(summary: dict) -> list[str]:
    """The voltage signals of patches the scenario's controller does not drive (drive[i] false)."""
    try:
        doc = tomllib.loads(Path(summary["file"]).read_text())
    except (OSError, KeyError, tomllib.TOMLDecodeError):
        return []
    out = []
    for v in (summary.get("signals") or {}).get("voltages") or []:
        inst, _, var = v.partition(".")
        params = doc.get("instances", {}).get(inst, {}).get("parameters", {})
        i = var[var.find("[") + 1:-1] if "[" in var else ""
        if params.get(f"drive[{i}]", i == "1") is False:
            out.append(v)
    return out


def _stages(job: dict) -> list[list[str]]:
    rows = []
    if job.get("t0") and job.get("started"):
        rows.append(["setup check (make)" if job.get("built_fmus") else "setup check and FMU build (make)",
                     "-", _g(job["started"] - job["t0"], ".1f"), "-", "-"])
    if job.get("cpu_main") is not None:
        rows.append(["the job's own process (the imports its tasks share, the scheduling)", "-",
                     "-", "-", _g(job["cpu_main"], ".1f")])
    stages: dict[str, list[dict]] = {}
    for t in job.get("tasks", []):
        stages.setdefault(t["stage"], []).append(t)
    for name, ts in stages.items():
        span = max(t["end"] for t in ts) - min(t["start"] for t in ts)
        busy = sum(t["end"] - t["start"] for t in ts)
        cpu = sum(t.get("cpu", 0.0) for t in ts)
        bad = [t for t in ts if not t["ok"]]
        rows.append([name, str(len(ts)), _g(span, ".1f"), _g(busy, ".1f"), _g(cpu, ".1f")
                     + (f" ({len(bad)} FAILED)" if bad else "")])
    return rows


def robustness_section(rep: Report, out: Path) -> None:
    """The robustness matrix's section from OUT/robustness (``sasa robustness --subset report``
    and the linear tables of :mod:`sasa.study.mainjob`): a table per row, a table per cell, the
    pass/fail figure and the linear table; nothing when the job did not run it."""
    from . import matrix as mx
    from .matrix_axes import REPORT_ROWS, SEARCHED_CORNER
    rob = out / "robustness"
    csv_path = rob / "robustness.csv"
    linear = sorted(rob.glob("linear-*.csv")) if rob.is_dir() else []
    if not csv_path.is_file() and not linear:
        return
    rep.heading("Robustness matrix (the main job's subset)")
    rep.para("Each controller row against plants it was not designed on, through the FMUs on the "
             "master (`sasa robustness --subset report`; docs/robustness.md section 5). The subset "
             "holds each row's worst cell, per rate, of the recorded runs and of the full "
             "matrix (docs/measurements/robustness-matrix.md): FE-8 with model error `worst` (the "
             f"searched corner {SEARCHED_CORNER}) and `d31-20`, the plant state (and the noisy "
             "markers where a row's worst cell is there), latency 0 and 1 that the controller is "
             "not told, slew and ring-down, and the full matrix's worst cells on G4 and the "
             "testbed set at 100 and 50 Hz; at 200 and 1000 Hz for the row that damps the beam. "
             "A cell passes when the run completed, |V| stayed below 200 V and the slew settled "
             "(2 %) within 2 s, the tracking error over the last half stayed within 2e-5 rad, or "
             "the ring-down decayed no slower than the passive beam. A run that left the |theta| <= 0.05 rad bound is "
             "reported as diverged, without figures. DM: the balanced disk margin of the "
             "row's linearised loop in the cell (empty where the row has no linearisation). "
             "The full matrix: `make robustness`. CSV: `robustness/robustness.csv` and "
             "`robustness/linear-*.csv`.")
    if csv_path.is_file():
        rows = mx.read_csv_rows(csv_path)
        groups = mx.by_row(rows)
        rep.table(mx.SUMMARY_HEAD, [mx.row_summary(rs) for rs in groups.values()])
        names = [n for n in REPORT_ROWS if n in groups] + [n for n in groups if n not in REPORT_ROWS]
        cells: dict[str, dict[str, dict]] = {}
        for r in rows:
            cells.setdefault(mx._cell_label(r), {})[r["row"]] = r
        rep.table(["cell"] + names, [[label] + [mx.cell_entry(by[n]) if n in by else "not run"
                                                for n in names] for label, by in cells.items()])
        png = mx.pass_map(rows, out / "figures" / "robustness.png", "Main job's subset")
        if png is not None:
            rep.figure(png, "The robustness subset: one line per controller row, one square per "
                            "cell (pass green, fail red, diverged black; blank: a rate the row "
                            "does not run at).")
    else:
        rep.para("**robustness runs: no robustness.csv** (see the job's log).")
    if linear:
        from .matrix_linear import LINEAR_PLANTS
        lrows = [r for p in linear for r in mx.read_csv_rows(p)]
        rep.para("Linear analysis on the nominal plants (`sasa.study.matrix_linear`; python-control): "
                 "the row's loop broken at its voltage, zero-order hold at the rate, latency 0 / 1 "
                 "sample. Spectral radius of the closed loop (< 1: stable); gain margin [1], phase "
                 "margin [deg] (python-control's, the smallest in size over the unit-gain crossings: negative "
                 "where that crossing lies at a phase lead, its size the lead that would reach -1) "
                 "and disk margin of a stable loop; the first beam mode's damping ratio closed "
                 "loop / passive (the closed-loop pole nearest the passive mode). The paper's "
                 "sampled-data realisations have no linearisation here. CSV: "
                 "`robustness/linear-*.csv`.")
        key: dict[tuple, dict[int, dict]] = {}
        for r in lrows:
            key.setdefault((r["row"], r["rate"], r["plant"]), {})[r["latency"]] = r

        def both(d: dict[int, dict], k: str, spec: str) -> str:
            return " / ".join("-" if d.get(lat, {}).get(k) is None else format(d[lat][k], spec)
                              for lat in (0, 1))

        def zr(d: dict[int, dict]) -> str:     # an unstable loop has no damping figure
            return " / ".join(f"{d[lat]['zeta_closed'] / d[lat]['zeta_passive']:.2f}"
                              if lat in d and d[lat].get("zeta_passive") and d[lat].get("stable")
                              else "-" for lat in (0, 1))

        def dm(d: dict[int, dict]) -> str:
            return " / ".join("-" if lat not in d or d[lat].get("stable") is None else
                              "unstable" if not d[lat]["stable"] else
                              format(d[lat]["disk_margin"], ".3g") for lat in (0, 1))
        order = {p: i for i, p in enumerate(LINEAR_PLANTS)}
        rep.table(["row", "rate [Hz]", "plant", "spectral radius", "gain margin", "phase margin [deg]",
                   "disk margin", "ζ closed / passive"],
                  [[row, f"{rate:g}", plant, both(d, "spectral_radius", ".4f"),
                    both(d, "gain_margin", ".3g"), both(d, "phase_margin", ".3g"),
                    dm(d), zr(d)]
                   for (row, rate, plant), d in sorted(key.items(), key=lambda kv: (
                       kv[0][0], -kv[0][1] if kv[0][1] <= 100 else kv[0][1], order.get(kv[0][2], 9)))])


class _FigurePool:
    """Draws the report's figures in ``jobs`` forked processes while the report goes on (each
    figure's fixed cost, a few tenths of a second, is most of the report's time); in this process
    where fork is not available or jobs is 1. :meth:`wait` raises the first drawing's error."""

    def __init__(self, jobs: int) -> None:
        import multiprocessing as mp
        self._pool = None
        self._futures: list = []
        if jobs > 1 and "fork" in mp.get_all_start_methods():
            import matplotlib
            matplotlib.use("Agg")
            import matplotlib.pyplot  # noqa: F401 -- imported once, before the fork
            from concurrent.futures import ProcessPoolExecutor
            self._pool = ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("fork"))

    def draw(self, path: Path, fn, *args, **kwargs) -> Path:
        """``fn(*args, **kwargs)``, which writes the figure ``path``; returns ``path``."""
        if self._pool is None:
            fn(*args, **kwargs)
        else:
            self._futures.append(self._pool.submit(fn, *args, **kwargs))
        return Path(path)

    def wait(self) -> None:
        try:
            for f in self._futures:
                f.result()
        finally:
            if self._pool is not None:
                self._pool.shutdown()


def write_main_report(out: Path | str, build_dir: Path | str = "build") -> tuple[Path, Path]:
    """Write OUT/report.md, OUT/report.html and OUT/figures/*.png; return the two report paths."""
    out, build_dir = Path(out), Path(build_dir)
    t_report = time.time()
    jp = out / "job.json"
    job = json.loads(jp.read_text()) if jp.is_file() else {}
    rep = Report("sasa: the paper's scenarios, co-simulated")

    # header
    commit = _git("rev-parse", "--short", "HEAD") or "unknown"
    dirty = _git("status", "--porcelain", "--untracked-files=no")
    kinds = fmu_kinds(build_dir)
    tools = sorted(set(kinds.values()))
    kind = ("native" if tools and not any("pythonfmu" in t.lower() for t in tools)
            else "pythonfmu" if tools and all("pythonfmu" in t.lower() for t in tools) else "mixed")
    load = job.get("loadavg_start")
    rep.table(["run", ""], [
        ["commit", commit + (" (with uncommitted changes)" if dirty else "")],
        ["machine", f"{os.cpu_count()} cores, {platform.machine()}, {platform.system()} {platform.release()}, "
                    f"Python {platform.python_version()}"],
        ["load average at the start / end (1, 5, 15 min)",
         " / ".join(", ".join(f"{x:.2f}" for x in job[k]) for k in ("loadavg_start", "loadavg_end") if job.get(k))
         if load else "-"],
        ["FMU kind", f"{kind}: " + "; ".join(f"{k} ({v})" for k, v in kinds.items())],
        ["processes at once (JOBS)", str(job.get("jobs", "-"))],
        ["CPU time of the job's processes (user + system; the job's own, with the imports "
         "its tasks share, included)",
         _g(sum(t.get("cpu", 0.0) for t in job.get("tasks", [])) + job.get("cpu_main", 0.0), ".1f")
         + " s"],
        ["wall time, start of make all to this report", _g(t_report - job["t0"], ".1f") + " s" if job.get("t0") else "-"],
        ["written", time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime(t_report))],
    ])
    rep.para("The model, its equations and conventions: `docs/model.md`; the scenarios and the paper's "
             "claims: `docs/model.md` section 7; measurements: `docs/measurements/`.")
    rep.heading("Wall time per stage")
    rep.para("Span: first start to last end of the stage's tasks (stages overlap: JOBS tasks run at once). "
             "Busy: the sum of its tasks' wall times, each a separate process; CPU: their user + system time "
             "(busy well above CPU means the processes waited for a core: other load on the machine).")
    rep.table(["stage", "tasks", "span [s]", "busy [s]", "CPU [s]"], _stages(job))

    # paper figures
    paper_dir = out / "paper"
    rep.heading("The paper's simulation figures (Figs. 5-14)")
    rep.para(f"Scenarios `{job.get('paper', 'scenarios/stiff')}`; each figure: (a) attitude against desired, "
             "(b) attitude error, (c) patch voltages, as in the paper, and (d) the beam tip deflection.")
    paper_summaries = []
    drawing = _FigurePool(int(job.get("jobs") or 2))
    for stem, fig_no in sorted(PAPER_FIGURES.items(), key=lambda kv: kv[1]):
        run = _run(paper_dir / stem)
        rep.heading(f"Fig. {fig_no}: {stem}", 3)
        if run is None:
            rep.para(f"**{stem}: no completed run** in `{paper_dir / stem}`.")
            continue
        summary, cols, data = run
        paper_summaries.append(summary)
        m = summary.get("metrics") or {}
        pv = [v for v in (m.get("peak_abs_voltage") or {}).values() if v is not None]
        title = (f"Fig. {fig_no} layout: {stem} ({summary.get('algorithm')}, step {summary.get('step'):g} s)")
        png = out / "figures" / f"{stem}.png"
        drawing.draw(png, paper_figure, cols, data, summary, png, title, _undriven(summary))
        rep.figure(png, f"Fig. {fig_no} of the paper, {stem}: {summary.get('description', '')}. "
                        f"max |e| over the last half {_g(m.get('max_abs_error_last_half'))} rad, "
                        f"peak |V| {_g(max(pv) if pv else None)} V, max |tip| {_g(m.get('max_abs_tip_deflection'))} m.")

    # claims
    rep.heading("The paper's claims (docs/model.md section 7)")
    rep.table(["claim", "verdict", "evidence"], [[c, f"**{v}**", e] for c, v, e in claims(paper_summaries)])

    # simulation paths
    rep.heading("Simulation paths on the same scenarios")
    cols_ = {"gs": "Gauss-Seidel, 5e-5 s", "paper": "implicit master, 10 ms macro step"}
    if (out / "sampled").is_dir():
        cols_["sampled"] = "sampled-data controller, 10 ms"
    rows = path_comparison(out, list(PAPER_FIGURES), cols_)
    rep.para("max |θ - θ_ref| [rad] against the monolithic continuous-controller reference (`sasa.simulate`, "
             f"LSODA with the closed loop's analytic Jacobian, rtol {REFERENCE_RTOL:g}, on the runs' output grid) over the horizon compared, on the run's output times; "
             "wall = the co-simulation's stepping loop (the reference: its solve), under the machine load given "
             "in the header. A Gauss-Seidel tracking run "
             "is a short horizon (its 100 s run takes about 200 s: `make paper-gs`).")
    head = ["scenario", "reference wall [s]"] + [f"{lab}: max abs Δθ [rad] / wall [s]" for lab in cols_.values()]
    trows = []
    for r in rows:
        cells = [r["scenario"], _g(r["reference_wall"], ".1f")]
        for d in cols_:
            c = r[d]
            if c is None:
                cells.append("not run")
            else:
                h = f" (0-{c['horizon']:g} s)" if c["horizon"] is not None else ""
                cells.append(f"{_g(c['max_dev'], '.2e')} / {_g(c['wall'], '.1f')}{h}")
        trows.append(cells)
    rep.table(head, trows)

    # stability
    sp = out / "stability.json"
    rep.heading("Stability of the sampled loop against the communication period")
    if sp.is_file():
        st = json.loads(sp.read_text())
        periods = np.array(st["periods"])
        curves = {c["label"]: np.array(c["rho"]) for c in st["curves"].values()}
        png = out / "figures" / "stability.png"
        drawing.draw(png, stability_chart, periods, curves, png,
                     "Table 1, patch 1, λθ = 3, Kθ = Kξ = 0.5, δ = 0.5 (sasa.stability, exact linear analysis)",
                     mark=(5e-5, 1e-2))
        rep.figure(png, "Spectral radius of the linearised loop against the communication period "
                        "(dotted: 5e-5 s and 10 ms). Below 1: stable. docs/model.md section 6.")
        t_min = min(c.get("T_min", periods[0]) for c in st["curves"].values())
        rep.table(["coupling", f"T_max [s] (stable on [{t_min:g} s, T_max])", "ρ at 5e-5 s", "ρ at 10 ms"],
                  [[c["label"], "stable up to 1 s" if c["T_max"] == float("inf") else _g(c["T_max"], ".3g"),
                    _g(c["rho_at"]["5e-05"], ".6g"), _g(c["rho_at"]["0.01"], ".6g")]
                   for c in st["curves"].values()])
    else:
        rep.para("**not computed** (no stability.json).")

    # open-loop checks
    rep.heading("Open-loop actuator checks against the physics core's statics")
    ol = openloop_checks(out, build_dir)
    if ol:
        rep.para("Static value: finite elements (60 elements) of the scenario's plant, the clamped tip "
                 "deflection or the bus rotation at zero angular momentum, for the scenario's (peak) voltages. "
                 "The runs have Table 1's light damping (mu = 1e-4 s), so a step oscillates about the static "
                 "value; a sine's peak includes dynamics.")
        rep.table(["scenario", "quantity", "statistic", "static value", "co-simulated", "ratio"],
                  [[r["scenario"], r["quantity"], r["statistic"], _g(r["static"], ".4g"), _g(r["measured"], ".4g"),
                    _g(r["ratio"], ".4f") + (" (bearing friction: the bus creeps back)" if r["friction"] else "")]
                   for r in ol])
    else:
        rep.para("**no open-loop runs**.")

    robustness_section(rep, out)

    # every run
    rep.heading("Every run")
    every = []
    for d in ["paper", "gs", *job.get("sets", {})]:
        if not (out / d).is_dir():
            continue
        for s in load_summaries(out / d):
            m = s.get("metrics") or {}
            pv = [v for v in (m.get("peak_abs_voltage") or {}).values() if v is not None]
            every.append([d, s.get("scenario", s["_dir"]), s.get("status", "?"), s.get("algorithm", "-"),
                          _g(s.get("step")), _g(s.get("stop")), _g(s.get("wall_time"), ".1f"),
                          _g(m.get("max_abs_error_last_half")), _g(m.get("settling_time_2pct")),
                          _g(max(pv) if pv else None), s.get("error") or ""])
    rep.table(["set", "scenario", "status", "algorithm", "step [s]", "stop [s]", "wall [s]",
               "max abs e, last half [rad]", "settling 2 % [s]", "peak abs V [V]", "error"], every)

    drawing.wait()
    md = out / "report.md"
    with atomic_write(md, "w") as f:
        f.write(rep.markdown(out))
    html_path = out / "report.html"
    with atomic_write(html_path, "w") as f:
        f.write(rep.html())
    for p in (md, html_path):
        p.chmod(0o644)
    return md, html_path
