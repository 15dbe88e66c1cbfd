"""Drive the C host interop/c_host/sasa_host.c: compile it, write its plan, run it.

The C host is an FMI 2.0 importer with no Python of its own; it runs a scenario's FMUs with the
Jacobi algorithm of :mod:`sasa.cosim.master` from a plain-text plan (format in the C file's
header) that :func:`write_plan` derives from a validated scenario: the FMUs unzipped, parameters,
unconnected inputs, connections and recorded variables by value reference.

What the host process needs for pythonfmu FMUs (they carry no interpreter: the
binary runs the slave in the host process's own Python):

* libpython preloaded: ``LD_PRELOAD=<LIBDIR>/libpython3.11.so.1.0`` (:func:`host_env`);
* ``PYTHONPATH`` with the site-packages holding numpy and scipy (the sasa physics is embedded in
  each FMU's resources/, sasa itself is not needed);
* nothing else: pythonfmu's exit-time fault (an abort in free() at exit) is repaired by the FMUs
  themselves (:func:`sasa.fmi.native.make_exit_safe`); six runs of the interop scenario exit 0,
  and under valgrind memcheck a run shows no invalid read, write or free
  (docs/measurements/host-memory-safety.md).

Command line::

    python -m sasa.interop.chost SCENARIO -o results.csv [--work DIR] [--build-dir DIR]
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

from ..errors import InvalidValue, MissingDependency, ToolFailure

__all__ = ["HOST_SOURCE", "fmi2_headers", "build_host", "write_plan", "host_env", "run_host"]

HOST_SOURCE = Path(__file__).resolve().parents[3] / "interop" / "c_host" / "sasa_host.c"
_TYPE = {"Real": "R", "Integer": "I", "Enumeration": "I", "Boolean": "B"}


def fmi2_headers() -> Path:
    """The directory with fmi2Functions.h: FMPy ships the standard FMI 2.0 headers."""
    import fmpy

    d = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (d / "fmi2Functions.h").is_file():
        raise MissingDependency(f"no fmi2Functions.h in {d} (FMPy ships the FMI 2.0 headers there: "
                                "reinstall fmpy)")
    return d


def build_host(out: Path | str, source: Path | str = HOST_SOURCE, cc: str | None = None) -> Path:
    """Compile the C host with the system compiler (``cc``, or $CC); return the executable."""
    cc = cc or os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise MissingDependency("no C compiler (cc or gcc) on PATH, and $CC not set (install gcc)")
    out = Path(out)
    cmd = [cc, "-O2", "-Wall", "-Wextra", "-std=c99", "-D_GNU_SOURCE", f"-I{fmi2_headers()}", str(source),
           "-ldl", "-o", str(out)]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        raise ToolFailure(f"{' '.join(cmd)} failed:\n{p.stderr}")
    return out


def _fmt(value, type_: str) -> str:
    if type_ == "B":
        return "1" if value else "0"
    if type_ == "I":
        return str(int(value))
    return repr(float(value))


def write_plan(scenario, work: Path | str, record: list[str] | None = None) -> Path:
    """Unzip the scenario's FMUs under ``work`` and write ``work/plan.txt`` for the C host."""
    sc = scenario
    if sc.algorithm != "jacobi":
        raise InvalidValue(f"simulation.algorithm = {sc.algorithm!r}: the C host runs the Jacobi algorithm "
                           "(allowed: 'jacobi')")
    if any(inst.mult != 1 for inst in sc.instances.values()):
        raise InvalidValue("instances.*.step: the C host steps every instance at simulation.step "
                           "(allowed: no instance steps)")
    work = Path(work).resolve()
    from ..cosim.master import gauss_seidel_order

    names = list(sc.instances)
    order = list(sc.order) if sc.order else gauss_seidel_order(names, [(c.src, c.dst) for c in sc.connections])
    lines = [f"# plan for {sc.path}", f"start {sc.start!r}", f"stop {sc.stop!r}", f"step {sc.step!r}"]
    unzipped: dict[Path, Path] = {}
    for name in order:
        inst = sc.instances[name]
        if inst.fmu not in unzipped:
            d = work / f"{inst.fmu.stem}_{len(unzipped)}"
            if d.exists():
                shutil.rmtree(d)
            with zipfile.ZipFile(inst.fmu) as z:
                z.extractall(d)
            unzipped[inst.fmu] = d
        d = unzipped[inst.fmu]
        if " " in str(d):
            raise InvalidValue(f"work directory {d}: the C host's plan format needs paths without spaces "
                               "(allowed: a path without spaces)")
        lines.append(f"fmu {name} {d} {inst.model_identifier} {inst.guid}")
    for name in order:
        inst = sc.instances[name]
        for p, val in inst.parameters.items():
            v = inst.variables[p]
            t = _TYPE[v.type]
            lines.append(f"set {name} {t} {v.vr} {_fmt(val, t)}")
    for (iname, vname), val in sc.inputs.items():
        v = sc.instances[iname].variables[vname]
        t = _TYPE[v.type]
        lines.append(f"input {iname} {t} {v.vr} {_fmt(val, t)}")
    for c in sc.connections:
        s = sc.instances[c.src].variables[c.src_var]
        d = sc.instances[c.dst].variables[c.dst_var]
        lines.append(f"conn {_TYPE[s.type]} {c.src} {s.vr} {c.dst} {d.vr}")
    for q in (record if record is not None else sc.record):
        iname, vname = q.split(".", 1)
        v = sc.instances[iname].variables[vname]
        lines.append(f"record {iname} {_TYPE[v.type]} {v.vr} {q}")
    plan = work / "plan.txt"
    plan.write_text("\n".join(lines) + "\n")
    return plan


def libpython() -> Path:
    """The shared libpython of this interpreter (what a non-Python host must preload)."""
    libdir = sysconfig.get_config_var("LIBDIR")
    name = sysconfig.get_config_var("INSTSONAME") or sysconfig.get_config_var("LDLIBRARY")
    p = Path(libdir) / name
    if not p.is_file():
        raise MissingDependency(f"no shared libpython at {p} (a Python built with --enable-shared is needed)")
    return p


def host_env(base: dict | None = None) -> dict:
    """Environment for the C host: libpython preloaded, this Python's site-packages importable."""
    env = dict(os.environ if base is None else base)
    env["LD_PRELOAD"] = str(libpython())
    paths = [sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]]
    env["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(paths))
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    return env


def run_host(exe: Path | str, plan: Path | str, out_csv: Path | str, timeout: float = 600) -> subprocess.CompletedProcess:
    """Run the C host; returns the completed process (the caller checks the CSV and the status)."""
    return subprocess.run([str(exe), str(plan), str(out_csv)], capture_output=True, text=True,
                          env=host_env(), timeout=timeout)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sasa.interop.chost", description=__doc__.split("\n")[0])
    ap.add_argument("scenario")
    ap.add_argument("-o", "--out", required=True, help="CSV file to write")
    ap.add_argument("--work", default="c_host_work", help="directory for the executable, plan and unzipped FMUs")
    ap.add_argument("--build-dir", help="where bare FMU names are looked up")
    a = ap.parse_args(argv)
    from ..cosim.scenario import load_scenario

    sc = load_scenario(a.scenario, build_dir=Path(a.build_dir) if a.build_dir else None)
    work = Path(a.work)
    work.mkdir(parents=True, exist_ok=True)
    exe = build_host(work / "sasa_host")
    plan = write_plan(sc, work)
    p = run_host(exe, plan, a.out)
    sys.stderr.write(p.stderr)
    return p.returncode


if __name__ == "__main__":
    raise SystemExit(main())
