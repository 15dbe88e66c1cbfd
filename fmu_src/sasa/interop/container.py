"""A scenario as an fmu-manipulation-toolbox container: one FMU that holds the scenario's FMUs.

``python -m sasa.interop.container SCENARIO -o DIR`` writes ``DIR/<scenario>.csv`` (the
toolbox's description: one ``FMU`` line per instance, one ``LINK`` per connection, one ``START``
per parameter and unconnected input value, one ``INPUT`` per other unconnected input, one
``OUTPUT`` per recorded output) beside copies of the FMUs, and runs ``fmucontainer -container
<scenario>.csv:<step> -fmu-directory DIR -no-auto-input -no-auto-link -no-auto-output`` (the
description is complete; the toolbox's default, parallel mode: every FMU steps from the values
of the last communication point, a Jacobi scheme).

Optional inputs (SasaPlant's ``V_rate[i]``, SasaController's ``V_applied[i]``): the toolbox logs
every input of an embedded FMU that is neither linked nor exposed as a container input as an
ERROR, whatever its start value, variability or initial (no declaration in the FMU exempts an
input; changing its causality would retype an existing variable), and its automatic exposure
works on the array aggregates it forms from ``x[k]`` names, which an FMI 2.0 container cannot
expose (more ERROR lines). So each unconnected input without a scenario value is exposed
explicitly, by scalar, as the container input ``<instance>.<variable>`` with the FMU's own start
value (0 V/s for ``V_rate``: zero-order hold): the build logs no ERROR and the FMUs see what they
see unconnected. Run the container with ``fmpy simulate DIR/<scenario>.fmu``. The
controller reads the scheme's delay from the plant's echo (``sample_delay = 2``), so the
scenarios of ``scenarios/sampled/`` need no setting for it; START lines carry the parameters
into the native FMUs too (the container sets them).
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from pathlib import Path

from ..cosim.scenario import load_scenario
from ..errors import InvalidValue, ToolFailure
from .ssp import instance_values

__all__ = ["container_csv", "build_container", "unconnected_inputs"]


def _text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value) if isinstance(value, float) else str(value)


def unconnected_inputs(scenario) -> list[tuple[str, str]]:
    """(instance, input) of every input that no connection feeds and the scenario gives no
    value, in the order of the instances and of their FMUs' variables."""
    fed = {(c.dst, c.dst_var) for c in scenario.connections}
    out = []
    for name, inst in scenario.instances.items():
        md = inst.model_description
        if md is None:
            from fmpy import read_model_description
            md = read_model_description(str(inst.fmu), validate=False)
        for v in md.modelVariables:
            if (v.causality == "input" and (name, v.name) not in fed
                    and (name, v.name) not in scenario.inputs):
                out.append((name, v.name))
    return out


def container_csv(scenario) -> str:
    """The toolbox's CSV description of a validated scenario (one FMU file per instance)."""
    files = {}
    for name, inst in scenario.instances.items():
        if inst.fmu.name in files.values():
            raise InvalidValue(f"instance {name}: {inst.fmu.name} is used twice (a container names "
                             "its FMUs by file)")
        files[name] = inst.fmu.name
    lines = ["rule;from_fmu;from_port;to_fmu;to_port"]
    lines += [f"FMU;{f};;;" for f in files.values()]
    for c in scenario.connections:
        lines.append(f"LINK;{files[c.src]};{c.src_var};{files[c.dst]};{c.dst_var}")
    for name in scenario.instances:
        for var, value in instance_values(scenario, name).items():
            lines.append(f"START;{files[name]};{var};{_text(value)};")
    for name, var in unconnected_inputs(scenario):
        lines.append(f"INPUT;;{name}.{var};{files[name]};{var}")
    for rec in scenario.record:
        inst, _, var = rec.partition(".")
        if inst in files:
            lines.append(f"OUTPUT;{files[inst]};{var};;{inst}.{var}")
    return "\n".join(lines) + "\n"


def build_container(scenario, out_dir: Path, sequential: bool = False) -> Path:
    """Write the CSV and the FMUs into ``out_dir`` and build ``out_dir/<stem>.fmu`` with
    ``fmucontainer`` (parallel mode unless ``sequential``); returns its path. The tool's output
    is kept in ``out_dir/<stem>.fmucontainer.log``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for inst in scenario.instances.values():
        shutil.copyfile(inst.fmu, out_dir / inst.fmu.name)
    stem = Path(scenario.path).stem
    csv = out_dir / f"{stem}.csv"
    csv.write_text(container_csv(scenario))
    tool = Path(sys.executable).with_name("fmucontainer")
    cmd = [str(tool if tool.exists() else "fmucontainer"), "-container",
           f"{csv.name}:{scenario.step!r}", "-fmu-directory", str(out_dir),
           "-no-auto-input", "-no-auto-link", "-no-auto-output"]
    if sequential:
        cmd.append("-sequential")
    p = subprocess.run(cmd, cwd=out_dir, capture_output=True, text=True, timeout=600)
    (out_dir / f"{stem}.fmucontainer.log").write_text(p.stdout + p.stderr)
    fmu = out_dir / f"{stem}.fmu"
    if p.returncode != 0 or not fmu.exists():
        raise ToolFailure(f"fmucontainer failed ({p.returncode}):\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}")
    return fmu


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", type=Path)
    ap.add_argument("-o", "--out", type=Path, required=True, help="directory for the container")
    ap.add_argument("--build-dir", type=Path, default=None)
    ap.add_argument("--sequential", action="store_true", help="Gauss-Seidel in listed order")
    a = ap.parse_args(argv)
    sc = load_scenario(a.scenario, build_dir=a.build_dir)
    print(build_container(sc, a.out, a.sequential))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
