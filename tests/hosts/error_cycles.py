"""Error, reset and free cycles of SasaPlant FMI 2.0 FMUs, in this process, through FMPy.

    python error_cycles.py [--cycles K] FMU...

Per cycle: an invalid parameter (mu = -1) makes fmi2ExitInitializationMode fail (fmi2Error with
the status shim, fmi2Fatal without it); fmi2Reset; a valid initialisation; a NaN voltage makes
fmi2DoStep fail (fmi2Error / fmi2Discard); fmi2Reset; and every second cycle the instance is
freed and a new one made. Prints "errors ok: <statuses>" last. Used under valgrind memcheck by
tests/test_host_safety.py.
"""
from __future__ import annotations

import argparse
import sys

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave


def cycles(path: str, k: int) -> list[int]:
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipdir = extract(path)
    statuses: list[int] = []
    s = None
    for i in range(k):
        if s is None:
            s = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier="SasaPlant",
                          instanceName=f"errors{i}")
            s.instantiate(loggingOn=False)
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.setReal([vr["mu"]], [-1.0])
        try:
            s.exitInitializationMode()
            raise SystemExit("an invalid parameter was accepted")
        except FMICallException as e:
            statuses.append(e.status)
        s.reset()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        s.setReal([vr["V[1]"]], [float("nan")])
        try:
            s.doStep(0.0, 1e-3)
            raise SystemExit("a NaN input was accepted")
        except FMICallException as e:
            statuses.append(e.status)
        s.reset()
        if i % 2 == 1:
            s.freeInstance()
            s = None
    if s is not None:
        s.freeInstance()
    return statuses


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cycles", type=int, default=4)
    ap.add_argument("fmus", nargs="+")
    a = ap.parse_args(argv)
    seen = []
    for path in a.fmus:
        seen.append(sorted(set(cycles(path, a.cycles))))
    print(f"errors ok: {seen}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
