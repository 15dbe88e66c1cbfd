"""The controllers' step through FMPy: the native SasaIntegralController and SasaRobustController
against their pythonfmu FMUs, side by side in one process, in interleaved rounds; and each one's
exitInitializationMode (the robust controller's: its design model, default the finite-element
beam of 60 elements truncated to 8 clamped modes, and its first discretisation).

Run: .venv/bin/python benchmarks/bench_controller_dostep.py [--n 1000] [--rounds 7]
[--native build/native] [--pythonfmu build].
A call is what a master does per communication step of 10 ms: set the 13 inputs, doStep, get
V[1], V[2]. Each round: n calls of each FMU, one after the other (native first); figures in
us/call, per round, the best round (the least disturbed on a shared machine) and the median.
"""
from __future__ import annotations

from provenance import print_header  # noqa: E402  (benchmarks/ is the script's directory)
import argparse
import os
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COMPONENTS = ("SasaIntegralController", "SasaRobustController")
INPUTS = (["theta", "theta_dot"] + [f"eta[{j}]" for j in range(1, 5)]
          + [f"eta_dot[{j}]" for j in range(1, 5)] + ["theta_d", "theta_d_dot", "theta_d_ddot"])


def slave(path: Path, name: str):
    """(slave, value references, exitInitializationMode wall time [s])."""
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
    t0 = time.perf_counter()
    s.exitInitializationMode()
    init = time.perf_counter() - t0
    return s, {v.name: v.valueReference for v in md.modelVariables}, init


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--native", type=Path, default=ROOT / "build/native")
    ap.add_argument("--pythonfmu", type=Path, default=ROOT / "build")
    a = ap.parse_args(argv)
    print_header()   # the command, date, machine, load and commit of these figures
    print(f"load average {load()}")
    for component in COMPONENTS:
        slaves = {}
        for kind, d in (("native", a.native), ("pythonfmu", a.pythonfmu)):
            s, vr, init = slave(d / f"{component}.fmu", kind)
            slaves[kind] = [s, vr, 0.0]
            print(f"{component} {kind:9s} exitInitializationMode {init * 1e3:8.2f} ms")
        per = {k: [] for k in slaves}
        for r in range(a.rounds + 1):                 # round 0: warm-up, not counted
            for kind, st in slaves.items():
                s, vr, t = st
                ins = [vr[n] for n in INPUTS]
                outs = [vr["V[1]"], vr["V[2]"]]
                t0 = time.perf_counter()
                for k in range(a.n):
                    s.setReal(ins, [1e-4 * (k % 7), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                                    1e-3, 0.0, 0.0])
                    s.doStep(t, 0.01)
                    s.getReal(outs)
                    t += 0.01
                if r:
                    per[kind].append((time.perf_counter() - t0) / a.n * 1e6)
                st[2] = t
            if r:
                print(f"{component} round {r}: native {per['native'][-1]:7.2f} us, pythonfmu "
                      f"{per['pythonfmu'][-1]:7.2f} us  (load {load()})")
        for kind in slaves:
            print(f"{component} {kind:9s} best {min(per[kind]):7.2f} us/call, median "
                  f"{statistics.median(per[kind]):7.2f} us/call")
        print(f"{component} ratio pythonfmu/native: best {min(per['pythonfmu']) / min(per['native']):.1f}, "
              f"median {statistics.median(per['pythonfmu']) / statistics.median(per['native']):.1f}")
        for s, _, _ in slaves.values():
            s.terminate()
            s.freeInstance()
    print(f"load average {load()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
