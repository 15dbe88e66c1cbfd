"""Cost of the sampled-data controller: SasaController doStep at 10 ms through FMPy.

Usage: .venv/bin/python benchmarks/bench_sampled.py [--fmus build] [--steps 2000]

Side by side in one run, on the same inputs: the controller FMU with sample_period = 0 (the
continuous law, its states advanced with the inputs held) and sample_period = 0.01 (the sampled-data
realisation: one prediction per doStep, exponential Euler with one substep), with
sample_delay 0 and 1, sample_hold 0 and 1. The loop is a master's: set the inputs, doStep, get the outputs; printed are
the mean doStep and the mean whole exchange, and the physics object alone
(sasa.sampled.SampledController.sample). A benchmark, not a timed test (the goal: doStep <= 300 us).
"""
from __future__ import annotations

from provenance import print_header  # noqa: E402  (benchmarks/ is the script's directory)
import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave


def bench(path: Path, params: dict, n: int, h: float = 0.01) -> tuple[float, float]:
    md = read_model_description(str(path))
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
    s.instantiate(loggingOn=False)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    for k, v in params.items():
        (s.setInteger if k in ("sample_delay", "sample_hold") else s.setReal)([vr[k]], [v])
    s.exitInitializationMode()
    outs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    ins = [v.valueReference for v in md.modelVariables if v.causality == "input"]
    rng = np.random.default_rng(0)
    t, dostep, total = 0.0, 0.0, 0.0
    for k in range(n + 20):
        u = (rng.standard_normal(len(ins)) * 1e-6).tolist()
        t0 = time.perf_counter()
        s.setReal(ins, u)
        t1 = time.perf_counter()
        s.doStep(t, h)
        t2 = time.perf_counter()
        s.getReal(outs)
        t3 = time.perf_counter()
        if k >= 20:
            dostep += t2 - t1
            total += t3 - t0
        t += h
    s.terminate()
    s.fmi2FreeInstance(s.component)
    return dostep / n * 1e6, total / n * 1e6


def bench_physics(n: int) -> float:
    from sasa.control import ControlInputs, SasaController
    from sasa.galerkin import galerkin_model
    from sasa.params import ControlGains, table1
    from sasa.sampled import SampledController
    m = galerkin_model(table1(), 4)
    sc = SampledController(SasaController(m, ControlGains(), (True, False), 200.0), 0.01)
    rng = np.random.default_rng(0)
    us = [ControlInputs(*(rng.standard_normal(2) * 1e-6), rng.standard_normal(4) * 1e-6,
                        rng.standard_normal(4) * 1e-6, 1e-3, 0.0, 0.0) for _ in range(n)]
    t0 = time.perf_counter()
    for u in us:
        sc.sample(u)
    return (time.perf_counter() - t0) / n * 1e6


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--fmus", type=Path, default=None, help="directory with the built FMUs")
    ap.add_argument("--steps", type=int, default=2000)
    a = ap.parse_args(argv)
    print_header()   # the command, date, machine, load and commit of these figures
    tmp = None
    if a.fmus is None or not (a.fmus / "SasaController.fmu").exists():
        from sasa.fmi.build import build_fmus
        tmp = tempfile.TemporaryDirectory(prefix="sasa_bench_")
        fmu_dir = Path(tmp.name)
        build_fmus(fmu_dir, quiet=True)
    else:
        fmu_dir = a.fmus
    print(f"# {' '.join([Path(sys.executable).name] + sys.argv)}")
    print(f"# {time.strftime('%Y-%m-%d')}  {platform.node()}  {platform.machine()}  {os.cpu_count()} cores"
          f"  python {platform.python_version()}  OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}")
    print(f"{'SasaController at h = 0.01 s':<40}{'doStep [us]':>12}{'set+doStep+get [us]':>22}")
    path = fmu_dir / "SasaController.fmu"
    rows = [("sample_period 0 (continuous law, ZOH)", {}),
            ("sample_period 0.01, sample_delay 0", {"sample_period": 0.01}),
            ("sample_period 0.01, sample_delay 1", {"sample_period": 0.01, "sample_delay": 1}),
            ("same, sample_hold 1, sample_delay 0", {"sample_period": 0.01, "sample_hold": 1}),
            ("same, sample_hold 1, sample_delay 1",
             {"sample_period": 0.01, "sample_delay": 1, "sample_hold": 1})]
    res = {}
    for label, params in rows:
        res[label] = bench(path, params, a.steps)
        print(f"{label:<40}{res[label][0]:>12.1f}{res[label][1]:>22.1f}")
    base = res[rows[0][0]][0]
    for label, _ in rows[1:]:
        print(f"ratio doStep {label} / continuous law: {res[label][0] / base:.1f}")
    print(f"{'SampledController.sample (physics)':<40}{bench_physics(a.steps):>12.1f}")
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
