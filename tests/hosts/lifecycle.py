"""One full FMI lifecycle of each FMU given, in this process, through FMPy's low-level API.

    python lifecycle.py [--fmi 2|3] [--unzip-root DIR] FMU...

For each FMU: extract (under DIR if given), instantiate, setup experiment / enter and exit
initialisation, one doStep of 1 ms, read every output, terminate, free the instance (FMPy
then unloads the library); without --unzip-root the extraction is removed afterwards.
Prints "lifecycle ok: <n> FMUs" last. Used by tests/test_host_safety.py
under valgrind memcheck and in many fresh processes: the interpreter's exit after this is the
point of the test.
"""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile

from fmpy import extract, read_model_description


def lifecycle(path: str, fmi: int, unzip_root: str | None) -> None:
    md = read_model_description(path)
    unzipdir = tempfile.mkdtemp(prefix="sasa_life_", dir=unzip_root)
    extract(path, unzipdir=unzipdir)
    outputs = [v.valueReference for v in md.modelVariables if v.causality == "output"
               and v.type in ("Real", "Float64")]
    if fmi == 2:
        from fmpy.fmi2 import FMU2Slave
        s = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="life")
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        s.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
        values = s.getReal(outputs) if outputs else []
    else:
        from fmpy.fmi3 import FMU3Slave
        s = FMU3Slave(guid=md.guid, unzipDirectory=unzipdir,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="life")
        s.instantiate()
        s.enterInitializationMode(startTime=0.0)
        s.exitInitializationMode()
        s.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
        values = s.getFloat64(outputs) if outputs else []
    s.terminate()
    s.freeInstance()
    if unzip_root is None:
        shutil.rmtree(unzipdir, ignore_errors=True)
    if any(v != v for v in values):
        raise SystemExit(f"{path}: NaN output after one step")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--fmi", type=int, choices=(2, 3), default=2)
    ap.add_argument("--unzip-root", default=None)
    ap.add_argument("fmus", nargs="+")
    a = ap.parse_args(argv)
    for path in a.fmus:
        lifecycle(path, a.fmi, a.unzip_root)
    print(f"lifecycle ok: {len(a.fmus)} FMUs", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
