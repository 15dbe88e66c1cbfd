"""The main job (``make all``): run every scenario set, the references and the stability sweep
on JOBS processes at once, then write ``OUT/report.md`` and ``OUT/report.html``.

    python -m sasa.study.mainjob run --out results --jobs 2 --sasa .venv/bin/sasa \\
        --paper scenarios/stiff --set experiment=scenarios/experiment \\
        [--set sampled=scenarios/sampled] --set openloop=scenarios/openloop \\
        --gs scenarios/paper/slewing_cfg1_delta1.toml --gs scenarios/paper-short/tracking_cfg1_delta0.5.toml \\
        [--t0-file results/.make_all_start] [--robustness] \\
        [--build-command ".venv/bin/sasa build --if-stale" --build auto]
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
commands), forked from the job's own after it imported the modules the tasks share
(:data:`PRELOAD`), so an FMU process that aborts at exit (pythonfmu's exit-time fault) costs
nothing: a run task is judged by the summaries it wrote, not by its exit status. The tasks start
longest first (:func:`order_tasks`: the CPU times of the previous job in OUT where it ran the
same FMUs, else estimates).
With ``--build-command`` the job builds the FMUs itself, first, and runs the tasks that need none
(the stability sweep, the linear tables) beside the build. The job fails (exit 1) if a scenario
has no completed summary written by this job; the report is written in every case.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import resource
import shlex
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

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
    cost: float = 1.0               # expected CPU time [s]: the order the tasks start in
    needs_fmus: bool = True         # False: may run while the FMUs are being built


def _chunks(items: list, n: int) -> list[list]:
    n = max(1, min(n, len(items)))
    return [items[i::n] for i in range(n)]


def _tomls(directory: Path) -> list[Path]:
    return sorted(Path(directory).glob("*.toml"))


def _simulation(path: Path) -> dict:
    """The [simulation] table of a scenario file ({} if it has none)."""
    import tomllib

    return tomllib.loads(Path(path).read_text()).get("simulation", {})


def _horizon(sim: dict) -> float:
    """The simulated time [s] of a [simulation] table (0 if it does not say)."""
    try:
        return float(sim["stop"]) - float(sim.get("start", 0.0))
    except (KeyError, TypeError, ValueError):
        return 0.0


def _steps(path: Path) -> float:
    """The co-simulation steps of a scenario file (0 if it does not say)."""
    sim = _simulation(path)
    try:
        return _horizon(sim) / float(sim["step"])
    except (KeyError, TypeError, ValueError, ZeroDivisionError):
        return 0.0


def run_cost(scenarios: list[Path]) -> float:
    """Expected CPU time of a ``sasa run`` of ``scenarios`` [s] (the 2-core VM, native FMUs:
    about 0.25 s per scenario, 3 us per step, 0.4 s per process)."""
    return 0.4 + sum(0.25 + 3e-6 * _steps(p) for p in scenarios)


def order_tasks(tasks: list[Task], measured: dict[str, float] | None = None) -> list[Task]:
    """The tasks longest first (the longest-processing-time order, which keeps the cores busy
    to the end): by each task's CPU time in ``measured`` (name -> s, e.g. a previous job's
    job.json), else by its :attr:`Task.cost` estimate."""
    measured = measured or {}
    for t in tasks:
        if t.name in measured:
            t.cost = float(measured[t.name])
    return sorted(tasks, key=lambda t: -t.cost)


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
    return [Task("robustness runs", "robustness matrix", cmd, cost=17.0),
            *[Task(f"robustness linear {g}", "robustness matrix",
                   me + ["linear", "--out", str(rob), "--group", g], cost=LINEAR_COST[g],
                   needs_fmus=False)
              for g in LINEAR_GROUPS]]


LINEAR_GROUPS = {"baseline-paper": ("baseline", "paper-zoh-d1", "paper-zoh-d0.5", "paper-zoh-d0"),
                 "robust": ("robust",)}
"""The linear table's rows, per process of the main job."""
LINEAR_COST = {"baseline-paper": 5.0, "robust": 7.5}
"""Their expected CPU time [s] (the 2-core VM)."""
BUILD_STAGE = "FMU build"
"""The name and stage of the job's own FMU build task (``--build-command``)."""


def plan(out: Path, sasa: str, paper: Path, sets: dict[str, Path], gs: list[Path], jobs: int,
         build: Path | None = None, python: str = sys.executable,
         set_builds: dict[str, Path] | None = None, robustness: bool = False) -> list[Task]:
    """The tasks, longest first (:func:`order_tasks` by their estimates). ``sasa``: the sasa command
    (split like a shell word list, e.g. "python -m sasa.cli"). ``set_builds``: the FMU directory
    of a set that needs other FMUs than ``build`` (e.g. the open-loop checks' finite-element
    plant, which the native FMUs fix at build)."""
    base = shlex.split(sasa) + ["run", "--no-build", "--no-progress"]
    me = [python, "-m", "sasa.study.mainjob"]
    run = list(base)
    if build is not None:
        run += ["--build-dir", str(build)]
    tasks = [Task(f"gs {p.stem}", "gauss-seidel 5e-5 s", run + ["--out", str(out / "gs"), str(p)],
                  [str(p)], str(out / "gs"), cost=run_cost([p])) for p in gs]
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
                          + [f"{p}@{grid[p.stem]:g}" for p in group],
                          cost=sum(0.4 + 0.02 * _horizon(_simulation(p)) for p in group)))
    for i, group in enumerate(_chunks(papers, jobs)):
        tasks.append(Task(f"paper {i + 1}", f"paper scenarios ({paper})",
                          run + ["--no-plot", "--out", str(out / "paper")] + [str(p) for p in group],
                          [str(p) for p in group], str(out / "paper"), cost=run_cost(group)))
    for name, d in sets.items():
        files = _tomls(d)
        set_run = run
        if set_builds and name in set_builds:
            set_run = base + ["--build-dir", str(set_builds[name])]
        for i, group in enumerate(_chunks(files, jobs if len(files) > 8 else 1)):
            tasks.append(Task(f"{name} {i + 1}", f"{name} ({d})",
                              set_run + ["--out", str(out / name)] + [str(p) for p in group],
                              [str(p) for p in group], str(out / name), cost=run_cost(group)))
    tasks.append(Task("stability", "stability sweep", me + ["stability", "--out", str(out)],
                      cost=3.5, needs_fmus=False))
    return order_tasks(tasks)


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


PRELOAD = ("numpy", "scipy.integrate", "scipy.linalg", "control", "fmpy", "fmpy.fmi2",
           "fmpy.fmi3", "matplotlib.pyplot", "sasa.cli", "sasa.cosim.master", "sasa.cosim.results",
           "sasa.cosim.plots", "sasa.study.matrix", "sasa.study.matrix_linear",
           "sasa.study.reference", "sasa.stability", "sasa.robust_design")
"""The modules :func:`execute` imports once, before the tasks: each task's process is a fork of
the job's, so it starts with them imported (python-control alone takes about 1.8 s of CPU to
import: its scipy.signal and matplotlib)."""


def entry_point(cmd: list[str]) -> tuple[str, list[str]] | None:
    """(module, argv) when ``cmd`` runs this installation of sasa: ``python -m sasa.cli ...``,
    ``python -m sasa.study.mainjob ...`` with this interpreter, or the ``sasa`` script beside
    it; a forked process then calls the module's ``main(argv)`` instead of executing ``cmd``.
    None for any other command."""
    exe = os.path.abspath(sys.executable)
    if len(cmd) >= 3 and os.path.abspath(cmd[0]) == exe and cmd[1] == "-m" \
            and cmd[2] in ("sasa.cli", "sasa.study.mainjob"):
        return cmd[2], cmd[3:]
    if cmd and os.path.abspath(cmd[0]) == os.path.join(os.path.dirname(exe), "sasa"):
        return "sasa.cli", cmd[1:]
    return None


def _preload(modules: tuple[str, ...]) -> None:
    import importlib

    if "matplotlib.pyplot" in modules:
        try:
            import matplotlib
            matplotlib.use("Agg")
        except ImportError:
            pass
    for name in modules:
        try:
            importlib.import_module(name)
        except ImportError:         # an optional extra (fmpy.fmi3, matplotlib) not installed
            pass


def _child(task: Task, log: Path) -> None:
    """The forked task process: its output to ``log``, then this installation's entry point
    (:func:`entry_point`) or ``exec`` of the command; never returns."""
    code = 1
    try:
        fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        os.close(fd)
        # new streams on the descriptors (the inherited ones may be another file's, or buffers)
        sys.stdout = open(1, "w", buffering=1, closefd=False)
        sys.stderr = open(2, "w", buffering=1, closefd=False)
        entry = entry_point(task.cmd)
        if entry is None:
            os.execvp(task.cmd[0], task.cmd)
        import importlib
        module, argv = entry
        sys.argv = [task.cmd[0], *argv]
        code = importlib.import_module(module).main(argv)
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    except BaseException:   # noqa: BLE001 -- reported in the task's log, judged by the parent
        import traceback
        traceback.print_exc()
    finally:
        for f in (sys.stdout, sys.stderr):
            try:
                f.flush()
            except (OSError, ValueError):
                pass
        os._exit(code if isinstance(code, int) and 0 <= code < 256 else 1)


def execute(tasks: list[Task], jobs: int, log_dir: Path, first: Task | None = None,
            then: Callable[[bool], list[Task]] | None = None,
            preload: tuple[str, ...] = PRELOAD) -> list[Task]:
    """Run the tasks, ``jobs`` at once, longest first (:func:`order_tasks`); each in its own
    process (a fork of this one, after importing ``preload``), its output to ``log_dir/<name>.log``;
    sets each task's times, CPU time, exit status and verdict (:func:`_judge`). ``first`` (the
    FMU build) starts before the imports and holds one of the ``jobs`` places while the tasks
    that need no FMUs run; when it ends, ``then(ok)`` gives the tasks that need its FMUs. Returns
    every task run, in the order they started."""
    log_dir.mkdir(parents=True, exist_ok=True)
    todo, running, started = order_tasks(list(tasks)), {}, []

    def start(task: Task) -> None:
        log = log_dir / (task.name.replace(" ", "_") + ".log")
        task.log = str(log)
        sys.stdout.flush()
        sys.stderr.flush()
        task.start = time.time()
        pid = os.fork()
        if pid == 0:
            _child(task, log)
        running[pid] = task
        started.append(task)

    if first is not None:
        start(first)
    _preload(preload)
    while todo or running:
        while todo and len(running) < max(1, jobs):
            start(todo.pop(0))
        pid, status, usage = os.wait4(-1, 0)
        task = running.pop(pid, None)
        if task is None:            # not one of the tasks' processes
            continue
        task.end = time.time()
        task.returncode = os.waitstatus_to_exitcode(status)
        task.cpu = usage.ru_utime + usage.ru_stime
        _judge(task)
        print(f"[{task.end - task.start:6.1f} s wall, {task.cpu:5.1f} s CPU] {task.name}: {'ok' if task.ok else 'FAILED'}"
              + (f" ({task.note})" if task.note else ""), flush=True)
        if task is first and then is not None:
            todo = order_tasks(todo + then(task.ok))
    return started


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
            tmax = _largest_stable_period(st, scheme, np.asarray(periods, float), rho)
        except (ValueError, KeyError) as e:     # a scheme this version of sasa.stability lacks
            print(f"stability: scheme {scheme!r} skipped: {e}", file=sys.stderr)
            continue
        at = {f"{T:g}": float(st.spectral_radius(T, scheme)) for T in (5e-5, 1e-2)}
        out[scheme] = {"label": label, "rho": rho.tolist(), "T_max": float(tmax), "rho_at": at,
                       "T_min": float(periods[0])}
    return out


def _largest_stable_period(st, scheme: str, periods: np.ndarray, rho: np.ndarray,
                           T_hi: float = 1.0, per_decade: int = 48) -> float:
    """T_max of ``scheme`` (:func:`sasa.stability.largest_stable_on`) on the scan of the swept
    ``periods`` (their radii ``rho`` reused), continued beyond the last one up to ``T_hi`` [s]
    on a log scan of ``per_decade`` points a decade while the loop stays stable."""
    from ..stability import largest_stable, largest_stable_on

    known = dict(zip(periods.tolist(), rho.tolist()))

    def radius(T: float) -> float:
        r = known.get(float(T))
        return st.spectral_radius(T, scheme) if r is None else r

    tmax = largest_stable_on(radius, periods.tolist())
    if math.isinf(tmax) and periods[-1] < T_hi:
        n = max(2, int(math.ceil(per_decade * math.log10(T_hi / periods[-1]))) + 1)
        tmax = largest_stable(radius, float(periods[-1]), T_hi, n_scan=n)
    return tmax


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


def resolve_build_dir(value: str, built: bool = True) -> str:
    """The FMU directory ``--build`` names: ``auto`` is ``build/native`` when it holds the native
    SasaPlant (``sasa build`` made the native FMUs: a C compiler was found), else ``build``
    (the pythonfmu FMUs); with ``built`` False (before the build) ``auto`` is only a
    placeholder for the tasks that need no FMUs."""
    if value != "auto":
        return value
    return "build/native" if built and Path("build/native/SasaPlant.fmu").is_file() else "build"


def previous_costs(tasks: list[Task], job_json: Path, build_dir: str | Path) -> dict[str, float]:
    """The CPU time [s] each of ``tasks`` took in a previous job (its job.json; {} if there is
    none), by name, for :func:`order_tasks`: a task that needs the FMUs only if that job ran the
    same FMU directory (the pythonfmu FMUs take several times the native ones' time)."""
    try:
        job = json.loads(Path(job_json).read_text())
        cpu = {t["name"]: float(t["cpu"]) for t in job["tasks"] if t.get("ok") and t.get("cpu")}
    except (OSError, ValueError, KeyError, TypeError):
        return {}
    same = str(job.get("build")) == str(build_dir)
    return {t.name: cpu[t.name] for t in tasks if t.name in cpu and (same or not t.needs_fmus)}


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
    set_builds = {k: Path(v) for k, v in (item.split("=", 1) for item in args.set_build)}
    build_dir = args.build         # resolved (auto) once the FMUs are built

    def planned(fmus: str) -> list[Task]:
        tasks = plan(out, args.sasa, Path(args.paper), sets, [Path(p) for p in args.gs], args.jobs,
                     Path(fmus), set_builds=set_builds, robustness=args.robustness)
        for t in tasks:
            if t.name == "stability":
                for s in args.stability_scheme:
                    t.cmd += ["--scheme", s]
        return order_tasks(tasks, previous_costs(tasks, out / "job.json", fmus))

    if args.build_command:
        # the tasks that need no FMUs run while they are built; the others are planned after
        first = Task(BUILD_STAGE, BUILD_STAGE, shlex.split(args.build_command), cost=16.0)

        def then(ok: bool) -> list[Task]:
            nonlocal build_dir
            if not ok:
                print(f"main job: the FMU build failed (log {first.log}): the FMU tasks are not run",
                      file=sys.stderr, flush=True)
                return []
            build_dir = resolve_build_dir(args.build)
            print(f"main job: the FMUs of {build_dir}/", flush=True)
            return [t for t in planned(build_dir) if t.needs_fmus]

        todo = [t for t in planned(resolve_build_dir(args.build, built=False)) if not t.needs_fmus]
        print(f"main job: the FMU build and {len(todo)} tasks that need no FMUs on {args.jobs} "
              "processes", flush=True)
        tasks = execute(todo, args.jobs, out / "logs", first, then)
    else:
        build_dir = resolve_build_dir(args.build)
        todo = planned(build_dir)
        print(f"main job: {len(todo)} tasks on {args.jobs} processes", flush=True)
        tasks = execute(todo, args.jobs, out / "logs")
    t_end = time.time()
    me = resource.getrusage(resource.RUSAGE_SELF)
    job = {"started": t_start, "t0": t0, "finished": t_end, "jobs": args.jobs,
           "cpu_main": me.ru_utime + me.ru_stime, "built_fmus": bool(args.build_command),
           "loadavg_start": load_start, "loadavg_end": os.getloadavg(),
           "paper": str(args.paper), "sets": {k: str(v) for k, v in sets.items()},
           "gs": [str(p) for p in args.gs], "build": str(build_dir),
           "tasks": [asdict(t) for t in tasks]}
    (out / "job.json").write_text(json.dumps(job, indent=1))
    from .mainreport import write_main_report
    md, html_path = write_main_report(out, build_dir)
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
    r.add_argument("--build", default="build",
                   help="the FMU directory (default: build); auto: build/native if it holds the "
                        "native FMUs after the build, else build")
    r.add_argument("--build-command", metavar="CMD",
                   help="build the FMUs first with CMD (e.g. 'sasa build --if-stale'), the tasks "
                        "that need no FMUs beside it")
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
