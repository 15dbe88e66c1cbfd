"""The main job (``make all``): run every scenario set, the references and the stability sweep
on JOBS processes at once, then write ``OUT/report.md`` and ``OUT/report.html``.

    python -m sasa.study.mainjob run --out results --jobs 2 --sasa .venv/bin/sasa \\
        --paper scenarios/stiff --set experiment=scenarios/experiment \\
        [--set sampled=scenarios/sampled] --set openloop=scenarios/openloop \\
        --gs scenarios/paper/slewing_cfg1_delta1.toml --gs scenarios/paper-short/tracking_cfg1_delta0.5.toml \\
        [--t0-file results/.make_all_start] [--robustness]
    python -m sasa.study.mainjob report --out results      # re-render the report only

Layout of OUT: ``paper/<stem>/`` (the ten paper scenarios, by the path given to ``--paper``;
results.csv and summary.json: their figures are the report's ``figures/<stem>.png``),
``<set>/<stem>/`` for each ``--set``, ``gs/<stem>/`` (the Gauss-Seidel comparison runs),
``reference/<stem>.csv`` + ``.json`` (the monolithic continuous reference, ``sasa.simulate``, on
the finest output grid of the runs compared with it: time [s], theta [rad]), ``stability.csv`` (spectral radius against the period),
``job.json`` (every task with its command, wall time and outcome), ``figures/``; with
``--robustness``, ``robustness/`` (the robustness matrix's report subset: robustness.csv,
matrix.md, robustness.png, and the linear tables linear-*.csv; :func:`robustness_tasks`).

A task is a separate process (``sasa run`` or this module's ``reference`` / ``stability``
commands), so an FMU process that aborts at exit (pythonfmu's exit-time fault) costs nothing: a run task
is judged by the summaries it wrote, not by its exit status. The job fails (exit 1) if a scenario
has no completed summary written by this job; the report is written in every case.
"""
from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .paperset import PAPER_FIGURES, REFERENCE_GRID, REFERENCE_RTOL  # noqa: F401


@dataclass
class Task:
    """One process of the job. ``scenarios``: the files a run task must leave completed."""
    name: str
    stage: str
    cmd: list[str]
    scenarios: list[str] = field(default_factory=list)
    out: str = ""
    start: float = 0.0
    end: float = 0.0
    cpu: float = 0.0                # user + system CPU time of the process [s]
    returncode: int | None = None
    ok: bool = False
    note: str = ""
    log: str = ""


def _chunks(items: list, n: int) -> list[list]:
    n = max(1, min(n, len(items)))
    return [items[i::n] for i in range(n)]


def _tomls(directory: Path) -> list[Path]:
    return sorted(Path(directory).glob("*.toml"))


def _output_interval(path: Path) -> float:
    """The output interval of a scenario file [s]: simulation.step times output.every."""
    import tomllib

    doc = tomllib.loads(Path(path).read_text())
    return float(doc["simulation"]["step"]) * int(doc.get("output", {}).get("every", 1))


def robustness_tasks(out: Path, sasa: str, build: Path | None, python: str = sys.executable
                     ) -> list[Task]:
    """The robustness matrix's tasks (docs/robustness.md section 5): the runs of
    ``sasa robustness --subset report`` into OUT/robustness (one process: the runs take a few
    tens of seconds), and the linear table (:mod:`sasa.study.matrix_linear`) in two processes
    (the baseline and the paper's law; SasaRobustController), into OUT/robustness/linear-*.csv.
    ``build`` is the job's FMU directory: a native one (``.../native``) runs the project's native
    FMUs where they can serve a cell (`sasa robustness` without --build-dir); a pythonfmu one
    runs its pythonfmu FMUs only."""
    rob = out / "robustness"
    cmd = shlex.split(sasa) + ["robustness", "--subset", "report", "--no-build", "--no-progress",
                               "--jobs", "1", "--out", str(rob)]
    if build is not None:
        b = Path(build)
        cmd += [] if b.name == "native" else ["--build-dir", str(b), "--pythonfmu"]
    me = [python, "-m", "sasa.study.mainjob"]
    return [Task("robustness runs", "robustness matrix", cmd),
            *[Task(f"robustness linear {g}", "robustness matrix",
                   me + ["linear", "--out", str(rob), "--group", g]) for g in LINEAR_GROUPS]]


LINEAR_GROUPS = {"baseline-paper": ("baseline", "paper-zoh-d1", "paper-zoh-d0.5", "paper-zoh-d0"),
                 "robust": ("robust",)}
"""The linear table's rows, per process of the main job."""


def plan(out: Path, sasa: str, paper: Path, sets: dict[str, Path], gs: list[Path], jobs: int,
         build: Path | None = None, python: str = sys.executable,
         set_builds: dict[str, Path] | None = None, robustness: bool = False) -> list[Task]:
    """The tasks, longest first (the pool starts them in this order). ``sasa``: the sasa command
    (split like a shell word list, e.g. "python -m sasa.cli"). ``set_builds``: the FMU directory
    of a set that needs other FMUs than ``build`` (e.g. the open-loop checks' finite-element
    plant, which the native FMUs fix at build)."""
    base = shlex.split(sasa) + ["run", "--no-build", "--no-progress"]
    me = [python, "-m", "sasa.study.mainjob"]
    run = list(base)
    if build is not None:
        run += ["--build-dir", str(build)]
    tasks = [Task(f"gs {p.stem}", "gauss-seidel 5e-5 s", run + ["--out", str(out / "gs"), str(p)],
                  [str(p)], str(out / "gs")) for p in gs]
    if robustness:
        tasks += robustness_tasks(out, sasa, build, python)
    papers = _tomls(paper)
    refs = papers + [p for p in gs if p.stem not in {q.stem for q in papers}]
    # the runs the report compares with a reference: the paper set, the Gauss-Seidel runs and the
    # sampled-data set (mainreport.path_comparison)
    compared = [*papers, *gs, *(_tomls(sets["sampled"]) if "sampled" in sets else [])]
    grid = {p.stem: min(_output_interval(q) for q in compared if q.stem == p.stem) for p in refs}
    for i, group in enumerate(_chunks(refs, jobs)):
        tasks.append(Task(f"reference {i + 1}", "monolithic reference",
                          me + ["reference", "--out", str(out / "reference")]
                          + (["--build", str(build)] if build is not None else [])
                          + [f"{p}@{grid[p.stem]:g}" for p in group]))
    for i, group in enumerate(_chunks(papers, jobs)):
        tasks.append(Task(f"paper {i + 1}", f"paper scenarios ({paper})",
                          run + ["--no-plot", "--out", str(out / "paper")] + [str(p) for p in group],
                          [str(p) for p in group], str(out / "paper")))
    for name, d in sets.items():
        files = _tomls(d)
        set_run = run
        if set_builds and name in set_builds:
            set_run = base + ["--build-dir", str(set_builds[name])]
        for i, group in enumerate(_chunks(files, jobs if len(files) > 8 else 1)):
            tasks.append(Task(f"{name} {i + 1}", f"{name} ({d})",
                              set_run + ["--out", str(out / name)] + [str(p) for p in group],
                              [str(p) for p in group], str(out / name)))
    tasks.append(Task("stability", "stability sweep", me + ["stability", "--out", str(out)]))
    return tasks


def _judge(task: Task) -> None:
    """A run task is ok when every scenario has a completed summary written during the task."""
    if not task.scenarios:
        task.ok = task.returncode == 0
        return
    missing = []
    for s in task.scenarios:
        p = Path(task.out) / Path(s).stem / "summary.json"
        fresh = p.is_file() and p.stat().st_mtime >= task.start - 1.0
        if not fresh or json.loads(p.read_text()).get("status") != "completed":
            missing.append(Path(s).stem)
    task.ok = not missing
    if missing:
        task.note = "no completed summary: " + ", ".join(missing)
    elif task.returncode != 0:
        task.note = (f"exit status {task.returncode} after complete output (pythonfmu exit abort); "
                     "judged by its summaries")


def execute(tasks: list[Task], jobs: int, log_dir: Path) -> None:
    log_dir.mkdir(parents=True, exist_ok=True)

    def one(task: Task) -> None:
        task.start = time.time()
        log = log_dir / (task.name.replace(" ", "_") + ".log")
        with open(log, "w") as f:
            proc = subprocess.Popen(task.cmd, stdout=f, stderr=subprocess.STDOUT)
            _, status, usage = os.wait4(proc.pid, 0)
            proc.returncode = task.returncode = os.waitstatus_to_exitcode(status)
        task.end = time.time()
        task.cpu = usage.ru_utime + usage.ru_stime
        task.log = str(log)
        _judge(task)
        print(f"[{task.end - task.start:6.1f} s wall, {task.cpu:5.1f} s CPU] {task.name}: {'ok' if task.ok else 'FAILED'}"
              + (f" ({task.note})" if task.note else ""), flush=True)

    with ThreadPoolExecutor(max_workers=jobs) as pool:
        list(pool.map(one, tasks))


# ---------------------------------------------------------------------------------------------
# worker commands


def cmd_reference(args) -> int:
    """The continuous-controller monolithic reference of each SCENARIO[@GRID] on a grid of GRID
    seconds (default REFERENCE_GRID)."""
    from .reference import monolithic_reference
    from ..cosim.scenario import load_scenario

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for arg in args.scenarios:
        path, _, g = arg.partition("@")
        grid = float(g) if g else REFERENCE_GRID
        # validated against the FMUs, read by the FMUs' parameter reader (sasa.fmi.reader)
        sc = load_scenario(path, build_dir=Path(args.build) if args.build else None)
        horizon = sc.stop - sc.start
        t = np.round(np.arange(round(horizon / grid) + 1) * grid, 12)
        ref = monolithic_reference(sc, t, rtol=REFERENCE_RTOL)
        stem = Path(path).stem
        np.savetxt(out / f"{stem}.csv", np.column_stack([ref.t, ref.theta]), delimiter=",",
                   header="time,theta", comments="", fmt="%.12g")
        method = f"LSODA, analytic Jacobian, rtol {REFERENCE_RTOL:g}, atol 1e-13"
        (out / f"{stem}.json").write_text(json.dumps({"scenario": stem, "horizon": horizon, "grid": grid,
                                                     "wall_time": ref.wall, "method": method}))
        print(f"{stem}: reference over {horizon:g} s in {ref.wall:.2f} s", flush=True)
    return 0


def stability_curves(periods: np.ndarray, schemes: dict[str, str]) -> dict[str, dict]:
    """Spectral radius of the paper loop (Table 1, lambda 3, K_theta = K_xi = 0.5, delta 0.5,
    patch 1) at each period for each scheme, with the largest stable period T_max [s]: the loop is
    stable at every period of [periods[0], T_max] (the range the curve shows; below about 1e-6 s a
    sampled-data loop's margin 1 - rho, about 0.67 T, is smaller than the round-off of its
    finite-difference linearisation, so rho cannot be told from 1 there)."""
    from ..params import ControlGains
    from ..stability import SasaStability

    st = SasaStability(gains=ControlGains(lambda_theta=3.0, K_theta=0.5, K_xi=0.5, delta=0.5))
    out = {}
    for scheme, label in schemes.items():
        try:
            rho = st.sweep_period(periods, scheme)
            tmax = st.largest_stable_period(scheme, T_min=float(periods[0]))
        except (ValueError, KeyError) as e:     # a scheme this version of sasa.stability lacks
            print(f"stability: scheme {scheme!r} skipped: {e}", file=sys.stderr)
            continue
        at = {f"{T:g}": float(st.spectral_radius(T, scheme)) for T in (5e-5, 1e-2)}
        out[scheme] = {"label": label, "rho": rho.tolist(), "T_max": float(tmax), "rho_at": at,
                       "T_min": float(periods[0])}
    return out


def cmd_linear(args) -> int:
    """The linear table of one group of rows (:data:`LINEAR_GROUPS`) into
    OUT/linear-GROUP.csv."""
    from .matrix_axes import ROWS
    from .matrix_linear import linear_table, write_linear
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rows = linear_table({k: ROWS[k] for k in LINEAR_GROUPS[args.group]})
    write_linear(rows, out / f"linear-{args.group}.csv")
    print(f"linear {args.group}: {len(rows)} loops in {time.perf_counter() - t0:.1f} s")
    return 0


def cmd_stability(args) -> int:
    out = Path(args.out)
    periods = np.geomspace(1e-5, 5e-2, 161)
    schemes = dict(s.split("=", 1) for s in args.scheme)
    t0 = time.perf_counter()
    curves = stability_curves(periods, schemes)
    wall = time.perf_counter() - t0
    out.mkdir(parents=True, exist_ok=True)
    head = "period," + ",".join(curves)
    np.savetxt(out / "stability.csv", np.column_stack([periods] + [curves[k]["rho"] for k in curves]),
               delimiter=",", header=head, comments="", fmt="%.10g")
    (out / "stability.json").write_text(json.dumps({"periods": periods.tolist(), "curves": curves,
                                                    "wall_time": wall}))
    print(f"stability: {len(curves)} schemes x {len(periods)} periods in {wall:.1f} s")
    return 0


# ---------------------------------------------------------------------------------------------


def cmd_run(args) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.time()
    t0 = float(Path(args.t0_file).read_text()) if args.t0_file and Path(args.t0_file).is_file() else t_start
    load_start = os.getloadavg()
    sets = {}
    for s in args.set:
        name, d = s.split("=", 1)
        if Path(d).is_dir() and _tomls(Path(d)):
            sets[name] = Path(d)
        else:
            print(f"set {name}: {d} absent or empty, skipped")
    set_builds = dict(item.split("=", 1) for item in args.set_build)
    tasks = plan(out, args.sasa, Path(args.paper), sets, [Path(p) for p in args.gs], args.jobs,
                 Path(args.build), set_builds={k: Path(v) for k, v in set_builds.items()},
                 robustness=args.robustness)
    for t in tasks:
        if t.name == "stability":
            for s in args.stability_scheme:
                t.cmd += ["--scheme", s]
    print(f"main job: {len(tasks)} tasks on {args.jobs} processes", flush=True)
    execute(tasks, args.jobs, out / "logs")
    t_end = time.time()
    job = {"started": t_start, "t0": t0, "finished": t_end, "jobs": args.jobs,
           "loadavg_start": load_start, "loadavg_end": os.getloadavg(),
           "paper": str(args.paper), "sets": {k: str(v) for k, v in sets.items()},
           "gs": [str(p) for p in args.gs], "build": str(args.build), "tasks": [asdict(t) for t in tasks]}
    (out / "job.json").write_text(json.dumps(job, indent=1))
    from .mainreport import write_main_report
    md, html_path = write_main_report(out, args.build)
    failed = [t for t in tasks if not t.ok]
    print(f"main job: {time.time() - t0:.1f} s since the start of make all; report: {md}, {html_path}")
    for t in failed:
        print(f"FAILED: {t.name}: {t.note or f'exit status {t.returncode}'} (log {t.log})", file=sys.stderr)
    return 1 if failed else 0


def cmd_report(args) -> int:
    from .mainreport import write_main_report
    md, html_path = write_main_report(Path(args.out), args.build)
    print(md, html_path)
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sasa.study.mainjob", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="the whole job")
    r.add_argument("--out", default="results")
    r.add_argument("--jobs", type=int, default=2)
    r.add_argument("--sasa", default="sasa", help="the sasa command")
    r.add_argument("--paper", default="scenarios/stiff", help="directory of the ten paper scenarios")
    r.add_argument("--set", action="append", default=[], metavar="NAME=DIR",
                   help="a further scenario set (skipped when DIR is absent)")
    r.add_argument("--gs", action="append", default=[], metavar="SCENARIO",
                   help="a Gauss-Seidel scenario for the simulation-path comparison")
    r.add_argument("--stability-scheme", action="append", metavar="SCHEME=LABEL",
                   default=["gauss-seidel=Gauss-Seidel, zero-order hold",
                            "jacobi=Jacobi, zero-order hold",
                            "implicit=implicit master, voltage ramp",
                            "sampled-data=sampled-data controller (held prediction)"])
    r.add_argument("--t0-file", help="file holding the epoch time make all started")
    r.add_argument("--build", default="build", help="the FMU directory (default: build)")
    r.add_argument("--set-build", action="append", default=[], metavar="NAME=DIR",
                   help="the FMU directory of set NAME (default: --build)")
    r.add_argument("--robustness", action="store_true",
                   help="also the robustness matrix's report subset and linear table "
                        "(OUT/robustness)")
    r.set_defaults(func=cmd_run)
    f = sub.add_parser("reference", help="monolithic continuous reference of scenarios (worker)")
    f.add_argument("--out", required=True)
    f.add_argument("--build", default=None, help="the FMU directory (default: <project>/build)")
    f.add_argument("scenarios", nargs="+")
    f.set_defaults(func=cmd_reference)
    li = sub.add_parser("linear", help="the robustness matrix's linear table of a row group (worker)")
    li.add_argument("--out", required=True)
    li.add_argument("--group", required=True, choices=tuple(LINEAR_GROUPS))
    li.set_defaults(func=cmd_linear)
    s = sub.add_parser("stability", help="spectral radius against the period (worker)")
    s.add_argument("--out", required=True)
    s.add_argument("--scheme", action="append", default=[], metavar="SCHEME=LABEL")
    s.set_defaults(func=cmd_stability)
    p = sub.add_parser("report", help="write OUT/report.md and OUT/report.html from OUT")
    p.add_argument("--out", default="results")
    p.add_argument("--build", default="build", help="the FMU directory (default: build)")
    p.set_defaults(func=cmd_report)
    args = ap.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
