"""Plant doStep at 10 ms through FMPy, native against pythonfmu, and where the native call's time
goes: the same instance's fmi2DoStep by a bare ctypes call (no FMPy wrapper), and the native
SasaVoltage / SasaReference doStep (the fixed cost of one call through FMPy).

Run: .venv/bin/python benchmarks/bench_plant_dostep.py [--n 20000] [--native build/native/SasaPlant.fmu ...]
[--c]. Each figure: us/call, best of 7 rounds of n calls (bench_native.per_call_us). --c also
times the native binaries' fmi2DoStep from C (benchmarks/native_dostep.c, compiled with the
system compiler: the C side alone, all binaries interleaved in one process).
"""
from __future__ import annotations

from provenance import print_header  # noqa: E402  (benchmarks/ is the script's directory)
import argparse
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from bench_native import _slave, per_call_us, plant_dostep_us  # noqa: E402


def bare_dostep_us(path: Path, n: int, h: float = 0.01, inputs: dict | None = None) -> float:
    """fmi2DoStep of one instance called through its ctypes function directly."""
    s, vr = _slave(path, "bare")
    for k, v in (inputs or {}).items():
        s.setReal([vr[k]], [v])
    f = s._functions["fmi2DoStep"]
    comp = s.component
    t = [0.0]

    def step():
        f(comp, t[0], h, 1)
        t[0] += h
    us = per_call_us(step, n)
    s.terminate()
    s.freeInstance()
    return us


def fmpy_dostep_us(path: Path, n: int, h: float = 0.01) -> float:
    s, vr = _slave(path, "trivial")
    t = [0.0]

    def step():
        s.doStep(t[0], h)
        t[0] += h
    us = per_call_us(step, n)
    s.terminate()
    s.freeInstance()
    return us


def c_dostep_us(paths: list[Path], h: float = 0.01) -> list[tuple[float, float, float]]:
    """(fastest block, 10th percentile, median) [us per fmi2DoStep] of each native FMU's binary,
    called from C (native_dostep.c)."""
    import subprocess
    import tempfile

    import fmpy
    from fmpy import read_model_description
    from sasa.fmi.cbuild import compiler, fmi_headers
    with tempfile.TemporaryDirectory(prefix="sasa_cdostep_") as tmp:
        exe = Path(tmp) / "native_dostep"
        subprocess.run([*compiler(), "-O2", "-std=c99", "-I", str(fmi_headers()),
                        str(ROOT / "benchmarks" / "native_dostep.c"), "-o", str(exe), "-ldl"],
                       check=True)
        args = [str(exe), repr(h)]
        for k, p in enumerate(paths):
            md = read_model_description(str(p))
            d = fmpy.extract(str(p), str(Path(tmp) / f"fmu{k}"))
            args += [str(Path(d) / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"),
                     md.guid]
        out = subprocess.run(args, check=True, capture_output=True, text=True).stdout.split("\n")
    return [tuple(float(x) for x in line.split()[:3]) for line in out if line.strip()]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=20000)
    ap.add_argument("--native", type=Path, nargs="*", default=[ROOT / "build/native/SasaPlant.fmu"])
    ap.add_argument("--pythonfmu", type=Path, default=ROOT / "build/SasaPlant.fmu")
    ap.add_argument("--no-pythonfmu", action="store_true")
    ap.add_argument("--no-detail", action="store_true")
    ap.add_argument("--c", action="store_true", help="also fmi2DoStep from C (native_dostep.c)")
    a = ap.parse_args(argv)
    print_header()   # the command, date, machine, load and commit of these figures
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}")
    for p in a.native:
        print(f"native plant doStep 10 ms (FMPy)   {plant_dostep_us(p, a.n):7.2f} us  {p}")
        if not a.no_detail:
            print(f"native plant fmi2DoStep (ctypes)   {bare_dostep_us(p, a.n, inputs={'V[1]': 20.0}):7.2f} us")
    if not a.no_detail:
        nat = a.native[0].parent
        for name in ("SasaVoltage", "SasaReference"):
            q = nat / f"{name}.fmu"
            if q.exists():
                print(f"native {name} doStep (FMPy)   {fmpy_dostep_us(q, a.n):7.2f} us,"
                      f" ctypes {bare_dostep_us(q, a.n):7.2f} us")
    if a.c:
        for p, (fast, p10, med) in zip(a.native, c_dostep_us(a.native)):
            print(f"native plant fmi2DoStep from C      {fast:7.2f} us (p10 {p10:.2f}, median "
                  f"{med:.2f})  {p}")
    if not a.no_pythonfmu and a.pythonfmu.exists():
        print(f"pythonfmu plant doStep 10 ms (FMPy) {plant_dostep_us(a.pythonfmu, max(1, a.n // 20)):7.2f} us")
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
