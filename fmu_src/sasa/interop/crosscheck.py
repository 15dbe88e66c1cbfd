"""FMI cross-check package: each FMU with a reference result, in the layout of the FMI cross-check.

``sasa crosscheck [--scenario S] [--build-dir B] --out DIR`` writes, for SasaPlant, SasaController
and SasaReference::

    DIR/fmus/2.0/cs/linux64/sasa/<version>/<Model>/
        <Model>.fmu        the FMU as built
        <Model>_in.csv     input signals ("time", then one column per input; omitted without inputs)
        <Model>_ref.csv    reference result: "time", then every output
        <Model>_ref.opt    StepSize, StartTime, StopTime, RelTol
        ReadMe.md          what the FMU is, how the reference was made, what an importer needs

As in the cross-check, an importer simulates the FMU alone, with its default parameters and the
inputs of ``_in.csv``, at the step of ``_ref.opt``, and compares with ``_ref.csv``. The inputs are
the signals the FMU receives in the closed loop of the scenario (default:
scenarios/interop/slew_100hz_jacobi.toml, 100 Hz, Jacobi): the sasa master records every
connection source at each communication point. The references are computed by FMPy's
``simulate_fmu`` (an importer sasa did not write) from exactly those files; for the plant, whose
parameters in the scenario are the defaults, that reference is also the master's closed-loop
plant output (tests/test_interop.py checks both).

FMPy's co-simulation loop sets the inputs at t_k, steps to t_k+1, then records: with inputs sampled
on the step grid it reproduces a Jacobi master exactly.
"""
from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..cosim.csvfile import read_csv, write_csv
from ..errors import InvalidValue, ToolFailure

__all__ = ["write_crosscheck", "read_opt", "read_cc_csv", "simulate_from_files", "MODELS", "DEFAULT_SCENARIO"]

MODELS = ("SasaPlant", "SasaController", "SasaReference")
DEFAULT_SCENARIO = Path(__file__).resolve().parents[3] / "scenarios" / "interop" / "slew_100hz_jacobi.toml"
REL_TOL = 1e-6


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("sasa")
    except Exception:
        return "0.1.0"


def write_cc_csv(path: Path, names: list[str], data: np.ndarray) -> None:
    """Cross-check CSV: quoted header, comma separated, 17 significant digits."""
    write_csv(path, names, data, digits=17, quoted=True)


read_cc_csv = read_csv
"""Read a cross-check CSV (:func:`sasa.cosim.csvfile.read_csv`: quotes stripped)."""


def read_opt(path: Path | str) -> dict[str, float]:
    out = {}
    for line in Path(path).read_text().splitlines():
        if line.strip():
            k, v = line.split(",", 1)
            out[k.strip()] = float(v)
    return out


def simulate_from_files(model_dir: Path | str, outputs: list[str] | None = None) -> tuple[list[str], np.ndarray]:
    """Simulate <Model>.fmu alone as a cross-check importer would: FMPy, default parameters, the
    inputs of <Model>_in.csv, the options of <Model>_ref.opt; outputs as in <Model>_ref.csv (or
    ``outputs``)."""
    from fmpy import simulate_fmu

    d = Path(model_dir)
    model = d.name
    opt = read_opt(d / f"{model}_ref.opt")
    if outputs is None:
        with open(d / f"{model}_ref.csv") as f:
            outputs = [h.strip().strip('"') for h in f.readline().strip().split(",")][1:]
    ref_names = ["time"] + list(outputs)
    inp = None
    if (d / f"{model}_in.csv").is_file():
        names, data = read_cc_csv(d / f"{model}_in.csv")
        inp = np.array([tuple(r) for r in data], dtype=[(n, np.float64) for n in names])
    res = simulate_fmu(str(d / f"{model}.fmu"), start_time=opt["StartTime"], stop_time=opt["StopTime"],
                       output_interval=opt["StepSize"], fmi_type="CoSimulation", input=inp,
                       output=ref_names[1:], relative_tolerance=opt.get("RelTol"))
    data = np.column_stack([np.asarray(res[n], dtype=float) for n in ref_names])
    return ref_names, data


def write_crosscheck(out: Path | str, scenario_path: Path | str = DEFAULT_SCENARIO,
                     build_dir: Path | None = None) -> list[Path]:
    """Write the cross-check package; returns the model directories."""
    import shutil

    from ..cosim.master import run_scenario
    from ..cosim.scenario import load_scenario

    sc = load_scenario(scenario_path, build_dir=build_dir)
    if sc.algorithm != "jacobi":
        raise InvalidValue(f"simulation.algorithm = {sc.algorithm!r}: the cross-check inputs are taken from a "
                           "Jacobi run, what a lone-FMU importer sees (allowed: 'jacobi')")
    by_fmu = {}
    for inst in sc.instances.values():
        if inst.model_identifier in MODELS and inst.model_identifier not in by_fmu:
            by_fmu[inst.model_identifier] = inst
    missing = [m for m in MODELS if m not in by_fmu]
    if missing:
        raise InvalidValue(f"{scenario_path}: instances: no instance of {', '.join(missing)} "
                           f"(allowed: a scenario with an instance of each of {', '.join(MODELS)})")
    record = list(dict.fromkeys(f"{c.src}.{c.src_var}" for c in sc.connections))
    r = run_scenario(replace(sc, record=tuple(record), record_every=1, bounds={}), progress=False)
    if not r.ok:
        raise ToolFailure(f"the closed-loop run for the inputs failed: {r.error}")
    t = r.data[:, 0]
    root = Path(out) / "fmus" / "2.0" / "cs" / "linux64" / "sasa" / _version()
    dirs = []
    for model in MODELS:
        inst = by_fmu[model]
        d = root / model
        d.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(inst.fmu, d / f"{model}.fmu")
        inputs = sorted((v for v in inst.inputs() if v.value_type == "Real"), key=lambda v: v.vr)
        if inputs:
            cols = [t]
            for v in inputs:
                src = [c for c in sc.connections if c.dst == inst.name and c.dst_var == v.name]
                if src:
                    cols.append(r.column(f"{src[0].src}.{src[0].src_var}"))
                else:
                    cols.append(np.full_like(t, float(sc.inputs.get((inst.name, v.name), v.start or 0.0))))
            write_cc_csv(d / f"{model}_in.csv", ["time"] + [v.name for v in inputs], np.column_stack(cols))
        (d / f"{model}_ref.opt").write_text(
            f"StepSize,{sc.step!r}\nStartTime,{sc.start!r}\nStopTime,{sc.stop!r}\nRelTol,{REL_TOL!r}\n")
        outputs = [v.name for v in sorted(inst.outputs(), key=lambda v: v.vr) if v.value_type in ("Real", "Boolean")]
        names, data = simulate_from_files(d, outputs)
        write_cc_csv(d / f"{model}_ref.csv", names, data)
        (d / "ReadMe.md").write_text(_readme(model, inst, sc, bool(inputs)))
        dirs.append(d)
    return dirs


def _readme(model: str, inst, sc, has_inputs: bool) -> str:
    md = inst.model_description
    src = Path(sc.path).name
    return f"""# {model}

{md.description or model}

FMI 2.0 co-simulation FMU exported by sasa {_version()} (pythonfmu {md.generationTool or ''}), linux64.

## Reference result

`{model}_ref.csv` is the FMU simulated alone with its default parameter values, from
t = {sc.start:g} s to {sc.stop:g} s at a fixed communication step of {sc.step:g} s (`{model}_ref.opt`),
{"with the inputs of `" + model + "_in.csv` set at each communication point before the step" if has_inputs else "without inputs"},
by FMPy's `simulate_fmu` (outputs recorded after each step). The inputs are the signals this FMU
receives in the closed-loop scenario `{src}` (plant, SASA controller and reference exchanged every
{sc.step:g} s, Jacobi), recorded by the sasa master.

Generated by `sasa crosscheck`; checked by tests/test_interop.py.

## What an importer needs

A pythonfmu FMU carries no interpreter: its binary runs Python inside the importing process, so
the process must have a CPython 3.11 with numpy and scipy importable. A host that is not itself
Python must preload libpython (`LD_PRELOAD=.../libpython3.11.so.1.0`) and set `PYTHONPATH` to the
site-packages holding numpy and scipy.

## Comparison options

Every value is written with 17 significant digits; FMPy reproduces this result to the last bit on
the generating machine. A relative tolerance of {REL_TOL:g} is ample for another importer that sets
inputs at communication points and holds them over the step.
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="sasa crosscheck", description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default=str(DEFAULT_SCENARIO))
    ap.add_argument("--build-dir")
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    for d in write_crosscheck(a.out, a.scenario, Path(a.build_dir) if a.build_dir else None):
        print(d)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
