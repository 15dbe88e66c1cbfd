"""Run a sasa scenario in libcosim (Open Simulation Platform), a co-simulation engine sasa did not write.

libcosim's fixed-step algorithm steps every slave from the values exchanged at t_k and transfers
outputs after the step, like sasa's ``jacobi`` algorithm: a scenario with ``algorithm = "jacobi"``
run here and by :mod:`sasa.cosim.master` should give the same results (tests/test_interop.py).

The scenario (a validated :class:`sasa.cosim.scenario.Scenario`) supplies everything: FMU files,
parameters (libcosim "initial values"), unconnected input values, connections, step, stop and the
recorded variables. libcosim counts time in integer nanoseconds: the step must be a whole number
of nanoseconds. Instance steps (multi-rate) are not mapped: every instance steps at
``simulation.step``.

Facts (libcosimpy 0.0.6, measured): its default log level is very verbose (set to error here); a
missing import inside a pythonfmu FMU makes it segfault instead of raising, and it cannot load FMI
3.0 FMUs, so run it in a separate process when that matters (``python -m sasa.interop.libcosim``).
It ignores FMI 2.0 Enumeration variables (it logs "Enumeration variable type not supported"), so
FMUs that declare them run as their integer-coded copies (:mod:`sasa.interop.compat`: the same
binary, the codes declared as Integer), and an SSP package with such FMUs as a converted copy.

Command line::

    python -m sasa.interop.libcosim SCENARIO -o results.csv [--build-dir DIR]
    python -m sasa.interop.libcosim --ssp FILE.ssp -o results.csv --record plant.theta ...

Output: a CSV with ``time`` and one column per recorded variable, values written with 17
significant digits (round-trip exact), one row per communication point, t_0 included.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

from ..errors import InvalidValue, ToolFailure
from ..files import atomic_directory
from .compat import integer_coded_copy
from ..cosim.csvfile import write_csv

__all__ = ["run_libcosim", "run_libcosim_ssp", "write_csv17", "NS"]

NS = 1_000_000_000  # libcosim time unit: 1 ns


def _ns(t: float, what: str) -> int:
    n = round(t * NS)
    if abs(n - t * NS) > 1e-6 * max(1.0, abs(t * NS)):
        raise InvalidValue(f"{what} = {t!r} s: allowed a whole number of nanoseconds (libcosim's time unit)")
    return n


def _quiet() -> None:
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.ERROR)


def _record(execution, observer, slaves: dict[str, int], names: dict[str, dict[str, tuple[int, int]]],
            record: list[str], n_steps: int, first_row: bool) -> np.ndarray:
    """Step n_steps times, reading the recorded variables from a last-value observer after each."""
    from libcosimpy.CosimEnums import CosimVariableType

    plan = []
    for q in record:
        inst, var = q.split(".", 1)
        vr, typ = names[inst][var]
        plan.append((slaves[inst], vr, typ))
    readers = {CosimVariableType.REAL.value: observer.last_real_values,
               CosimVariableType.INTEGER.value: observer.last_integer_values,
               CosimVariableType.BOOLEAN.value: observer.last_boolean_values}

    def row():
        return [float(readers[typ](idx, [vr])[0]) for idx, vr, typ in plan]

    rows = []
    for k in range(n_steps):
        if not execution.step(1):
            from libcosimpy._internal import get_last_error_message

            raise ToolFailure(f"libcosim step {k + 1} failed: {get_last_error_message()}")
        if k == 0 and first_row:
            rows.append(None)  # placeholder: libcosim initialises inside its first step
        rows.append(row())
    return rows


def run_libcosim(scenario, record: list[str] | None = None) -> tuple[list[str], np.ndarray]:
    """Run a validated scenario in libcosim's fixed-step algorithm; return (columns, data).

    libcosim initialises inside its first step and exposes no values before it: the t_0 row
    holds the parameter values where a recorded variable is a parameter, NaN elsewhere. Compare
    from t_1 on.
    """
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    _quiet()
    sc = scenario
    if abs(sc.start) > 0:
        raise InvalidValue(f"simulation.start = {sc.start!r} s: libcosim runs start at t = 0 here (allowed: 0)")
    step_ns = _ns(sc.step, "simulation.step")
    execution = CosimExecution.from_step_size(step_ns)
    types = {"Real": CosimVariableType.REAL.value, "Integer": CosimVariableType.INTEGER.value,
             "Enumeration": CosimVariableType.INTEGER.value, "Boolean": CosimVariableType.BOOLEAN.value}
    slaves: dict[str, int] = {}
    names: dict[str, dict[str, tuple[int, int]]] = {}
    keep = []
    for name, inst in sc.instances.items():
        if inst.fmi_version != "2.0":
            raise InvalidValue(f"instances.{name}.fmu: {inst.fmu.name} is FMI {inst.fmi_version}; libcosim loads "
                               "FMI 2.0 FMUs only (allowed: FMI 2.0)")
        slave = CosimLocalSlave(fmu_path=str(integer_coded_copy(inst.fmu)), instance_name=name)
        keep.append(slave)
        idx = execution.add_local_slave(slave)
        if idx < 0:
            from libcosimpy._internal import get_last_error_message

            raise ToolFailure(f"libcosim cannot load {inst.fmu}: {get_last_error_message()}")
        slaves[name] = idx
        names[name] = {v.name: (v.vr, types.get(v.type, -1)) for v in inst.variables.values()}

    def initial(inst_name: str, var_name: str, value) -> None:
        inst = sc.instances[inst_name]
        var = inst.variables[var_name]
        idx = slaves[inst_name]
        t = var.value_type
        ok = {"Real": lambda: execution.real_initial_value(idx, var.vr, float(value)),
              "Integer": lambda: execution.integer_initial_value(idx, var.vr, int(value)),
              "Boolean": lambda: execution.boolean_initial_value(idx, var.vr, bool(value))}[t]()
        if not ok:
            raise ToolFailure(f"libcosim refused the initial value {inst_name}.{var_name} = {value!r}")

    for name, inst in sc.instances.items():
        for pname, val in inst.parameters.items():
            initial(name, pname, val)
    for (iname, vname), val in sc.inputs.items():
        initial(iname, vname, val)
    connect = {"Real": execution.connect_real_variables, "Integer": execution.connect_integer_variables,
               "Boolean": execution.connect_boolean_variables}
    for c in sc.connections:
        src = sc.instances[c.src].variables[c.src_var]
        dst = sc.instances[c.dst].variables[c.dst_var]
        if connect[c.type](slaves[c.src], src.vr, slaves[c.dst], dst.vr) != 0:  # 0: success
            raise ToolFailure(f"libcosim refused the connection {c}")
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    rec = list(record) if record is not None else list(sc.record)
    rows = _record(execution, observer, slaves, names, rec, sc.n_steps, first_row=True)
    rows[0] = [_initial_value(sc, q) for q in rec]
    t = np.array([k * step_ns for k in range(sc.n_steps + 1)], dtype=float) / NS
    data = np.column_stack([t, np.array(rows, dtype=float)])
    del execution, observer, keep
    return ["time"] + rec, data


def _initial_value(sc, q: str) -> float:
    """What is known at t_0 without asking libcosim: a parameter's value or start, else NaN."""
    inst, var = q.split(".", 1)
    i = sc.instances[inst]
    if var in i.parameters:
        return float(i.parameters[var])
    return float("nan")


def run_libcosim_ssp(ssp: Path | str, record: list[str], stop: float, step: float) -> tuple[list[str], np.ndarray]:
    """Run an SSP package (.ssp or an unpacked SystemStructure.ssd) in libcosim's SSP loader.

    ``record`` holds "component.variable" names; the step is the fixed step given to libcosim.
    """
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver

    _quiet()
    step_ns = _ns(step, "step")
    n_steps = round(stop / step)
    execution = CosimExecution.from_ssp_file(str(integer_coded_ssp(ssp)), step_size=step_ns)
    slaves = {}
    names: dict[str, dict[str, tuple[int, int]]] = {}
    for info in execution.slave_infos():
        name = info.name.decode()
        slaves[name] = info.index
        names[name] = {v.name.decode(): (v.reference, v.type) for v in execution.slave_variables(info.index)}
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    rows = _record(execution, observer, slaves, names, list(record), n_steps, first_row=True)
    rows[0] = [float("nan")] * len(record)
    t = np.array([k * step_ns for k in range(n_steps + 1)], dtype=float) / NS
    data = np.column_stack([t, np.array(rows, dtype=float)])
    del execution, observer
    return ["time"] + list(record), data


def integer_coded_ssp(ssp: Path | str) -> Path:
    """An SSP package libcosim can run: ``ssp`` itself if none of its FMUs declares an
    Enumeration, else a copy unpacked once per package content into
    ``$TMPDIR/sasa-ssp-intcodes-<sha256>/`` whose FMUs are integer-coded
    (:func:`sasa.interop.compat.integer_coded_fmu`) and whose ``ssv:Enumeration`` parameter values
    are ``ssv:Integer`` codes; returns the path of its SystemStructure.ssd."""
    import hashlib
    import shutil
    import tempfile
    import zipfile

    from lxml import etree

    from .compat import has_enumerations, integer_coded_fmu
    from ..cosim.scenario import enumeration_items
    from .ssp import NS, SSD_NAME

    ssp = Path(ssp)
    if ssp.is_dir() or ssp.suffix == ".ssd":
        return ssp
    with zipfile.ZipFile(ssp) as z:
        fmus = [n for n in z.namelist() if n.endswith(".fmu")]
        digest = hashlib.sha256(ssp.read_bytes()).hexdigest()[:20]
        out = Path(tempfile.gettempdir()) / f"sasa-ssp-intcodes-{digest}"
        ssd = out / SSD_NAME
        if ssd.exists():
            return ssd
    with atomic_directory(out) as tmp:    # or another process's, if made meanwhile
        with zipfile.ZipFile(ssp) as z:
            z.extractall(tmp)
        coded = [f for f in fmus if has_enumerations(tmp / f)]
        if not coded:
            shutil.rmtree(tmp)          # nothing to recode: no directory is kept
            return ssp
        from fmpy import read_model_description
        items = {}
        for f in coded:
            items[f] = enumeration_items(read_model_description(str(tmp / f)))
            integer_coded_fmu(tmp / f, tmp / f)
        root = etree.parse(str(tmp / SSD_NAME))
        for comp in root.iter(f"{{{NS['ssd']}}}Component"):
            enum_items = items.get(comp.get("source"), {})
            for par in comp.iter(f"{{{NS['ssv']}}}Parameter"):
                el = par.find("ssv:Enumeration", NS)
                if el is not None and par.get("name") in enum_items:
                    el.tag = f"{{{NS['ssv']}}}Integer"
                    el.set("value", str(dict(enum_items[par.get("name")])[el.get("value")]))
        root.write(str(tmp / SSD_NAME), xml_declaration=True, encoding="UTF-8")
    return ssd


def write_csv17(path: Path | str, columns: list[str], data: np.ndarray) -> None:
    """CSV with a header row, values with 17 significant digits (exact round trip)."""
    write_csv(path, columns, data, digits=17)


def main(argv=None) -> int:
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    ap = argparse.ArgumentParser(prog="python -m sasa.interop.libcosim", description=__doc__.split("\n")[0])
    ap.add_argument("scenario", nargs="?", help="a scenario TOML file")
    ap.add_argument("--ssp", help="an SSP package (.ssp) or SystemStructure.ssd instead of a scenario")
    ap.add_argument("-o", "--out", required=True, help="CSV file to write")
    ap.add_argument("--build-dir", help="where bare FMU names are looked up")
    ap.add_argument("--record", nargs="*", help="\"instance.variable\" names (default: the scenario's)")
    ap.add_argument("--stop", type=float, help="stop time [s] (SSP runs; default: the package's)")
    ap.add_argument("--step", type=float, help="step [s] (SSP runs; default: the package's)")
    a = ap.parse_args(argv)
    if a.ssp:
        from .ssp import read_default_experiment

        start, stop, step = read_default_experiment(a.ssp)
        cols, data = run_libcosim_ssp(a.ssp, a.record or [], a.stop or stop, a.step or step)
    else:
        if not a.scenario:
            ap.error("give a SCENARIO or --ssp FILE")
        from ..cosim.scenario import load_scenario

        sc = load_scenario(a.scenario, build_dir=Path(a.build_dir) if a.build_dir else None)
        cols, data = run_libcosim(sc, a.record)
    write_csv17(a.out, cols, data)
    print(f"wrote {a.out}: {len(data)} rows", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
