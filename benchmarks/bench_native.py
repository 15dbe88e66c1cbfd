"""Native (C) FMUs against the pythonfmu FMUs, side by side in one run.

* plant doStep at 10 ms, controller doStep (continuous law) and the sampled-data controller's
  doStep at 10 ms (sample_period = 0.01 s, the paper's gains), through FMPy's low-level FMU2Slave
  API [us/call, best of 7 rounds];
* Gauss-Seidel paper tracking (scenarios/paper/tracking_cfg1_delta0.5.toml, 5e-5 s) with the sasa
  master: both kinds of FMUs, each with the master's Python loop and its compiled loop
  (sasa.cosim.fixedstep), over a common shorter horizon (--gs-common, default 2 s: the
  pythonfmu run costs 2-4 s of wall time per simulated second), and the native FMUs with the
  compiled loop over the full 100 s;
* implicit-master tracking (scenarios/stiff/tracking_cfg1_delta0.5.toml, 10 ms), full 100 s, the
  same four ways (the implicit algorithm's Python pass and its C pass).
Each whole run is timed around ``Cosimulation.run()`` (initialisation included): wall time, and
the process's CPU time in parentheses (less sensitive to other jobs on a shared machine); the
load average is printed at the start and the end.

Run: .venv/bin/python benchmarks/bench_native.py [--build build] [--native build/native]
(FMUs built by `sasa build`; missing ones are built into a temporary directory).
``--only implicit``: just the implicit-master 100 s run with the native FMUs and the compiled
pass, ``--repeat`` times (default 3; the best wall and CPU time are the least disturbed).
"""
from __future__ import annotations

from provenance import print_header  # noqa: E402  (benchmarks/ is the script's directory)
import argparse
import dataclasses
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]


def _slave(path: Path, name: str, params: dict | None = None):
    import fmpy
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(str(path))
    d = fmpy.extract(str(path))
    s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=name)
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    for k, v in (params or {}).items():
        if isinstance(v, bool):
            s.setBoolean([vr[k]], [v])
        else:
            s.setReal([vr[k]], [float(v)])
    s.exitInitializationMode()
    return s, vr


def per_call_us(fn, n: int, rounds: int = 7) -> float:
    """Mean cost of one call [us] in the best of ``rounds`` rounds of n calls (the machine is
    shared: the best round is the least disturbed one)."""
    for _ in range(min(100, n)):
        fn()
    best = float("inf")
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n * 1e6)
    return best


def plant_dostep_us(path: Path, n: int) -> float:
    s, vr = _slave(path, "plant")
    s.setReal([vr["V[1]"]], [20.0])
    t = [0.0]

    def step():
        s.doStep(t[0], 0.01)
        t[0] += 0.01
    us = per_call_us(step, n)
    s.terminate()
    s.freeInstance()
    return us


def controller_dostep_us(path: Path, n: int) -> float:
    s, vr = _slave(path, "controller")
    s.setReal([vr["theta_d"], vr["theta"]], [1e-3, 2e-4])
    t = [0.0]

    def step():
        s.doStep(t[0], 5e-5)
        t[0] += 5e-5
    us = per_call_us(step, n)
    s.terminate()
    s.freeInstance()
    return us


SAMPLED = {"lambda_theta": 3.0, "K_theta": 0.5, "K_xi": 0.5, "delta": 0.5, "drive[1]": True,
           "drive[2]": False, "V_max": 200.0, "sample_period": 0.01}


def controller_sampled_dostep_us(path: Path, n: int) -> float:
    """doStep of the sampled-data controller at its period, 10 ms: one sample (the prediction,
    the held-voltage run) per call."""
    s, vr = _slave(path, "sampled", SAMPLED)
    s.setReal([vr["theta_d"], vr["theta"]], [1e-3, 2e-4])
    t = [0.0]

    def step():
        s.doStep(t[0], 0.01)
        t[0] += 0.01
    us = per_call_us(step, n)
    s.terminate()
    s.freeInstance()
    return us


def run_scenario_wall(scenario: str, build_dir: Path, horizon: float | None,
                      compiled: bool | None = None):
    """(wall time [s], CPU time [s], RunResult) of a scenario run by the sasa master (its whole
    ``run()``: instantiation and initialisation included); ``compiled`` as
    :class:`sasa.cosim.master.Cosimulation` (False: the Python loop, True: the C loop)."""
    from sasa.cosim.master import Cosimulation
    from sasa.cosim.scenario import load_scenario
    sc = load_scenario(ROOT / "scenarios" / scenario, build_dir=build_dir)
    if horizon is not None:
        n = round(horizon / sc.step)
        sc = dataclasses.replace(sc, stop=sc.start + n * sc.step, n_steps=n)
    c = Cosimulation(sc, progress=False, compiled=compiled)
    t0, c0 = time.perf_counter(), time.process_time()
    r = c.run()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    if not r.ok:
        raise RuntimeError(r.error)
    if compiled is not None:
        assert c.loop_kind == ("compiled" if compiled else "python"), c.loop_kind
    return wall, cpu, r


def implicit_only(native: Path, repeat: int) -> int:
    """The implicit-master 100 s tracking run, native FMUs, compiled pass: each run's wall and
    CPU time, then the best of each."""
    walls, cpus = [], []
    for i in range(repeat):
        wall, cpu, _ = run_scenario_wall("stiff/tracking_cfg1_delta0.5.toml", native, None, True)
        walls.append(wall)
        cpus.append(cpu)
        print(f"implicit-master tracking 100 s at 10 ms, native, C pass, run {i + 1}: "
              f"{wall:.3f} s wall ({cpu:.3f} s CPU)")
    print(f"best of {repeat}: {min(walls):.3f} s wall, {min(cpus):.3f} s CPU")
    print(f"# end: {_load()}")
    return 0


def _load() -> str:
    return "load average %.2f %.2f %.2f" % os.getloadavg()


def main(argv=None) -> int:
    import numpy as np

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--build", type=Path, default=ROOT / "build")
    ap.add_argument("--native", type=Path, default=ROOT / "build" / "native")
    ap.add_argument("--gs-common", type=float, default=2.0,
                    help="horizon [s] of the Gauss-Seidel runs made with both kinds of FMUs and loops")
    ap.add_argument("--gs-native", type=float, default=100.0,
                    help="horizon [s] of the Gauss-Seidel run with the native FMUs (compiled loop)")
    ap.add_argument("--calls", type=int, default=5000)
    ap.add_argument("--only", choices=("all", "implicit"), default="all",
                    help="implicit: only the implicit-master 100 s run, native FMUs, C pass")
    ap.add_argument("--repeat", type=int, default=3, help="runs of --only implicit")
    a = ap.parse_args(argv)
    print_header()   # the command, date, machine, load and commit of these figures

    tmp = Path(tempfile.mkdtemp(prefix="bench_native_"))
    build, native = a.build, a.native
    if not (build / "SasaPlant.fmu").exists():
        from sasa.fmi.build import build_fmus
        build = tmp / "build"
        build_fmus(build, quiet=True)
    if not (native / "SasaPlant.fmu").exists():
        from sasa.fmi.cbuild import build_native_fmus
        native = tmp / "native"
        build_native_fmus(native, quiet=True)
    from sasa.cosim import fixedstep
    if fixedstep.load() is None:
        print("# the master's compiled loop did not build (no C compiler?): only Python loops")
        return 1

    print(f"# native vs pythonfmu FMUs, {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}, {time.strftime('%Y-%m-%d %H:%M')}, {platform.node()}")
    print(f"# pythonfmu: {build}   native: {native}")
    print(f"# start: {_load()}")
    if a.only == "implicit":
        return implicit_only(native, a.repeat)
    rows = []
    for what, fn, n in (("plant doStep 10 ms [us]", plant_dostep_us, a.calls // 10),
                        ("controller doStep [us]", controller_dostep_us, a.calls // 2),
                        ("sampled controller doStep 10 ms [us]", controller_sampled_dostep_us,
                         a.calls // 10)):
        py = fn(build / ("SasaPlant.fmu" if "plant" in what else "SasaController.fmu"), n)
        nat = fn(native / ("SasaPlant.fmu" if "plant" in what else "SasaController.fmu"), n)
        rows.append((what, py, nat))
    print(f"{'what':58s} {'pythonfmu':>12s} {'native':>12s} {'ratio':>8s}")
    for what, py, nat in rows:
        print(f"{what:58s} {py:12.3f} {nat:12.3f} {py / nat:8.1f}")

    # whole runs: both kinds of FMUs, the master's Python loop and its compiled loop
    gs = "paper/tracking_cfg1_delta0.5.toml"
    im = "stiff/tracking_cfg1_delta0.5.toml"
    runs = [(f"Gauss-Seidel tracking {a.gs_common:g} s at 5e-5 s", gs, a.gs_common),
            ("implicit-master tracking 100 s at 10 ms", im, None)]
    print(f"\n{'whole run, wall [s] (CPU [s])':44s} {'pythonfmu, Python loop':>23s} "
          f"{'pythonfmu, C loop':>19s} {'native, Python loop':>20s} {'native, C loop':>16s}")
    finals = {}
    for what, scen, horizon in runs:
        cells, res = [], {}
        for kind, d in (("pythonfmu", build), ("native", native)):
            for compiled in (False, True):
                wall, cpu, r = run_scenario_wall(scen, d, horizon, compiled)
                cells.append(f"{wall:.3f} ({cpu:.3f})")
                res[kind, compiled] = r
        print(f"{what:44s} {cells[0]:>23s} {cells[1]:>19s} {cells[2]:>20s} {cells[3]:>16s}")
        same = all(np.array_equal(res[k, False].data, res[k, True].data) for k in ("pythonfmu", "native"))
        th = {k: res[k, True].column("plant.theta") for k in ("pythonfmu", "native")}
        finals[what] = (same, float(np.max(np.abs(th["pythonfmu"] - th["native"]))))
    wall, cpu, r = run_scenario_wall(gs, native, a.gs_native, True)
    print(f"{'Gauss-Seidel tracking %g s at 5e-5 s' % a.gs_native:44s} {'-':>23s} {'-':>19s} "
          f"{'-':>20s} {f'{wall:.3f} ({cpu:.3f})':>16s}")
    for what, (same, dth) in finals.items():
        print(f"# {what}: compiled loop bit-identical to the Python loop: {same}; "
              f"max |theta_pythonfmu - theta_native| = {dth:.3g} rad")
    print(f"# end: {_load()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
