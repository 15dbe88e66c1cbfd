"""Run a sasa scenario in Ecos (ecospy, the PyPI wheel of the Ecos co-simulation engine).

Another fixed-step host sasa did not write (C++ over fmi4c). Its fixed-step algorithm steps every
model from the values exchanged at t_k, like sasa's ``jacobi`` algorithm, so a scenario with
``algorithm = "jacobi"`` run here and by :mod:`sasa.cosim.master` gives the same results
(tests/test_interop.py). Needs ``apt-get install libtbb12`` and executable bits on the wheel's
bundled ``ecos``/``proxyfmu`` binaries (``make setup`` does both; :func:`ensure_executables` sets
the bits at run time too). Identifiers are ``instance::variable``. Instance steps (multi-rate) are
not mapped: every instance steps at ``simulation.step``.

Command line::

    python -m sasa.interop.ecos SCENARIO -o results.csv [--build-dir DIR]

Output: a CSV like :mod:`sasa.interop.libcosim` (``time`` and the recorded variables, 17 digits).
"""
from __future__ import annotations

import argparse
import os
import stat
import sys
from pathlib import Path

import numpy as np

from ..errors import InvalidValue, MissingDependency
from .compat import integer_coded_copy

__all__ = ["run_ecos", "ensure_executables"]


def ensure_executables() -> None:
    """chmod +x the wheel's bundled executables (the wheel installs them without the bit)."""
    import importlib.util
    spec = importlib.util.find_spec("ecospy")
    if spec is None or spec.origin is None:
        raise MissingDependency("ecospy is not installed (pip install -e '.[interop]', part of `make setup`)")
    for name in ("ecos", "proxyfmu"):
        f = Path(spec.origin).parent / "binaries" / name
        if f.exists() and not os.access(f, os.X_OK):
            f.chmod(f.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)


def run_ecos(scenario, record: list[str] | None = None) -> tuple[list[str], np.ndarray]:
    """Run a validated scenario in Ecos' fixed-step algorithm; return (columns, data); row 0 is
    read after Ecos' initialisation, before the first step."""
    ensure_executables()
    from ecospy import EcosSimulation, EcosSimulationStructure
    from ecospy.lib import EcosLib

    EcosLib.set_log_level("warn")
    sc = scenario
    if abs(sc.start) > 0:
        raise InvalidValue(f"simulation.start = {sc.start!r} s: Ecos runs start at t = 0 here (allowed: 0)")
    ss = EcosSimulationStructure()
    for name, inst in sc.instances.items():
        # Ecos registers no variable for an FMI 2.0 Enumeration: its integer-coded copy
        ss.add_model(name, str(integer_coded_copy(inst.fmu)))
    params: dict[str, object] = {}
    for name, inst in sc.instances.items():
        for pname, val in inst.parameters.items():
            params[f"{name}::{pname}"] = val
    for (iname, vname), val in sc.inputs.items():
        params[f"{iname}::{vname}"] = val
    for k, v in params.items():        # Ecos types parameter values by their Python type
        var = sc.instances[k.split("::")[0]].variables[k.split("::", 1)[1]]
        params[k] = {"Real": float, "Integer": int, "Boolean": bool}[var.value_type](v)
    ss.add_parameter_set("initialValues", params)
    make = {"Real": ss.make_real_connection, "Integer": ss.make_int_connection,
            "Boolean": ss.make_bool_connection}
    for c in sc.connections:
        make[c.type](f"{c.src}::{c.src_var}", f"{c.dst}::{c.dst_var}")
    rec = list(record) if record is not None else list(sc.record)
    ids = [q.replace(".", "::", 1) for q in rec]
    types = [sc.instances[q.split(".", 1)[0]].variables[q.split(".", 1)[1]].value_type for q in rec]
    rows = []
    with EcosSimulation(structure=ss, step_size=sc.step) as sim:
        sim.init(parameter_set="initialValues")

        def row():
            return [float(sim.get_real(i)) if t == "Real" else
                    float(sim.get_bool(i)) if t == "Boolean" else float(sim.get_integer(i))
                    for i, t in zip(ids, types)]
        rows.append(row())
        for _ in range(sc.n_steps):
            sim.step(1)
            rows.append(row())
        sim.terminate()
    t = np.arange(sc.n_steps + 1) * sc.step
    return ["time"] + rec, np.column_stack([t, np.array(rows, dtype=float)])


def main(argv=None) -> int:
    from .libcosim import write_csv17
    from ..cosim.scenario import load_scenario

    ap = argparse.ArgumentParser(prog="python -m sasa.interop.ecos", description=__doc__.splitlines()[0])
    ap.add_argument("scenario")
    ap.add_argument("-o", "--out", required=True)
    ap.add_argument("--build-dir")
    a = ap.parse_args(argv)
    sc = load_scenario(Path(a.scenario), build_dir=Path(a.build_dir) if a.build_dir else None)
    columns, data = run_ecos(sc)
    write_csv17(a.out, columns, data)
    print(f"wrote {a.out}: {len(data)} rows", file=sys.stderr)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)   # skip interpreter teardown, which pythonfmu FMUs in the process can crash


if __name__ == "__main__":
    sys.exit(main())
