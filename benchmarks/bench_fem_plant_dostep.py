"""The finite-element plant's doStep at 10 ms through FMPy: the native SasaPlant against the
pythonfmu SasaPlant, both with discretisation = fem (8 modes, 60 elements, Table 1), side by side
in one process, in interleaved rounds; and each one's exitInitializationMode (the assembly and
the eigen-analysis of the finite-element beam).

Run: .venv/bin/python benchmarks/bench_fem_plant_dostep.py [--n 2000] [--rounds 7]
[--native build/native/SasaPlant.fmu] [--pythonfmu build/SasaPlant.fmu] [--modes 8] [--elements 60].
Each round: n doStep calls of each FMU, one after the other (native first); figures in us/call,
per round, the best round (the least disturbed on a shared machine) and the median round.
"""
from __future__ import annotations

from provenance import print_header  # noqa: E402  (benchmarks/ is the script's directory)
import argparse
import os
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def fem_slave(path: Path, name: str, modes: int, elements: int):
    """(slave, value references, exitInitializationMode wall time [s]) of a SasaPlant FMU with
    discretisation = fem, V[1] = 20 V."""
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
    s.setInteger([vr["discretisation"], vr["fem_modes"], vr["fem_elements"]], [1, modes, elements])
    t0 = time.perf_counter()
    s.exitInitializationMode()
    init = time.perf_counter() - t0
    s.setReal([vr["V[1]"]], [20.0])
    return s, vr, init


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--native", type=Path, default=ROOT / "build/native/SasaPlant.fmu")
    ap.add_argument("--pythonfmu", type=Path, default=ROOT / "build/SasaPlant.fmu")
    ap.add_argument("--modes", type=int, default=8)
    ap.add_argument("--elements", type=int, default=60)
    a = ap.parse_args(argv)
    print_header()   # the command, date, machine, load and commit of these figures
    print(f"load average {load()}")
    kinds = {"native": a.native, "pythonfmu": a.pythonfmu}
    slaves = {}
    for kind, path in kinds.items():
        s, vr, init = fem_slave(path, kind, a.modes, a.elements)
        slaves[kind] = [s, 0.0]
        print(f"{kind:9s} FE plant exitInitializationMode {init * 1e3:8.2f} ms  {path}")
    for s, _ in slaves.values():          # warm-up: the step matrices of 1 ms substeps
        for _ in range(20):
            s.doStep(0.0, 0.01)
    per = {k: [] for k in kinds}
    for r in range(a.rounds):
        for kind, st in slaves.items():
            s = st[0]
            t = st[1]
            t0 = time.perf_counter()
            for _ in range(a.n):
                s.doStep(t, 0.01)
                t += 0.01
            per[kind].append((time.perf_counter() - t0) / a.n * 1e6)
            st[1] = t
        print(f"round {r + 1}: native {per['native'][-1]:7.2f} us, pythonfmu "
              f"{per['pythonfmu'][-1]:7.2f} us, ratio {per['pythonfmu'][-1] / per['native'][-1]:6.1f}"
              f"  (load {load()})")
    bn, bp = min(per["native"]), min(per["pythonfmu"])
    mn, mp = statistics.median(per["native"]), statistics.median(per["pythonfmu"])
    print(f"best round: native FE plant doStep 10 ms (FMPy) {bn:7.2f} us, pythonfmu {bp:7.2f} us, "
          f"ratio {bp / bn:.1f}")
    print(f"median round: native {mn:7.2f} us, pythonfmu {mp:7.2f} us, ratio {mp / mn:.1f}")
    for s, _ in slaves.values():
        s.terminate()
        s.freeInstance()
    print(f"load average {load()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
