"""Mean cost of one doStep of each SASA FMU, loaded with FMPy's low-level FMU2Slave API.

Usage: .venv/bin/python benchmarks/bench_fmus.py [--fmus build] [--steps 2000]

For each FMU and communication step h in {1e-4, 1e-2} s, the loop is the one a master runs:
set the inputs, doStep, get the outputs; the figure is the mean wall time of the doStep call
alone, and of the whole exchange. For the plant, the cost of the physics object alone
(sasa.plant.Plant.do_step + outputs) is printed as well: the difference is the FMI and shell
overhead. The FMUs are built into a temporary directory unless --fmus names a directory that
holds them.
"""
from __future__ import annotations

from provenance import print_header  # noqa: E402  (benchmarks/ is the script's directory)
import argparse
import math
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave


def load(path: Path, name: str):
    md = read_model_description(str(path))
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    s.instantiate(loggingOn=False)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outs = [v.valueReference for v in md.modelVariables if v.causality == "output"
            and v.type == "Real"]
    ins = [v.valueReference for v in md.modelVariables if v.causality == "input"]
    return s, vr, ins, outs


def bench_fmu(path: Path, h: float, n: int) -> tuple[float, float]:
    s, vr, ins, outs = load(path, f"bench{h}")
    t, dostep, total = 0.0, 0.0, 0.0
    rng = np.random.default_rng(0)
    for k in range(n + 20):
        u = (rng.standard_normal(len(ins)) * 1e-4).tolist()
        if "V[1]" in vr:   # the plant: a voltage
            u = [50.0 * math.sin(2 * math.pi * 3 * t)] + [0.0] * (len(ins) - 1)
        t0 = time.perf_counter()
        if ins:
            s.setReal(ins, u)
        t1 = time.perf_counter()
        s.doStep(t, h)
        t2 = time.perf_counter()
        s.getReal(outs)
        t3 = time.perf_counter()
        if k >= 20:   # warm-up: coefficient caches, first calls
            dostep += t2 - t1
            total += t3 - t0
        t += h
    s.terminate()
    s.fmi2FreeInstance(s.component)
    return dostep / n * 1e6, total / n * 1e6


def bench_physics(h: float, n: int) -> float:
    from sasa.params import table1
    from sasa.plant import Plant
    p = Plant(table1(), N=4)
    p.reset()
    V = np.array([50.0, 0.0])
    for _ in range(20):
        p.do_step(V, h)
    t0 = time.perf_counter()
    for _ in range(n):
        p.do_step(V, h)
        p.outputs()
    return (time.perf_counter() - t0) / n * 1e6


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--fmus", type=Path, default=None, help="directory with the built FMUs")
    ap.add_argument("--steps", type=int, default=2000, help="doSteps per measurement")
    a = ap.parse_args(argv)
    print_header()   # the command, date, machine, load and commit of these figures
    tmp = None
    if a.fmus is None or not (a.fmus / "SasaPlant.fmu").exists():
        from sasa.fmi.build import build_fmus
        tmp = tempfile.TemporaryDirectory(prefix="sasa_bench_")
        fmu_dir = Path(tmp.name)
        build_fmus(fmu_dir, quiet=True)
    else:
        fmu_dir = a.fmus
    print(f"# {' '.join([Path(sys.executable).name] + sys.argv)}")
    print(f"# {time.strftime('%Y-%m-%d')}  {platform.node()}  {platform.processor() or platform.machine()}"
          f"  python {platform.python_version()}  OPENBLAS_NUM_THREADS="
          f"{os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}  FMUs: N=4 n=2 M=6")
    import zipfile
    with zipfile.ZipFile(Path(fmu_dir) / "SasaPlant.fmu") as z:
        kernel = any("_stepper_kernel-" in n for n in z.namelist())
    print(f"# plant substeps: {'compiled kernel (sasa.stepper_kernel)' if kernel else 'numpy'}")
    print(f"{'FMU':<16}{'h [s]':>8}{'doStep [us]':>14}{'set+doStep+get [us]':>22}")
    for name in ("SasaPlant", "SasaController", "SasaReference"):
        for h in (1e-4, 1e-2):
            ds, tot = bench_fmu(fmu_dir / f"{name}.fmu", h, a.steps if h < 1e-3 else a.steps // 4)
            print(f"{name:<16}{h:>8.0e}{ds:>14.1f}{tot:>22.1f}")
    for h in (1e-4, 1e-2):
        us = bench_physics(h, a.steps if h < 1e-3 else a.steps // 4)
        print(f"{'Plant (physics)':<16}{h:>8.0e}{us:>14.1f}{'(do_step + outputs)':>22}")
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
