"""Scenario files: TOML schema and validation.

A scenario is a TOML file (Python's ``tomllib``) that names FMU instances, their parameters, the
connections between them, the time grid, what to record, the metrics and the bounds of a run.
It is validated completely before anything runs, against the modelDescription.xml of every FMU
(read with ``fmpy.read_model_description``; nothing is instantiated), and the algorithm's options
against their ranges. Every problem found is raised in one :class:`ScenarioError` whose message
names the file and, per problem, the key and what is allowed.

Format
------
::

    description = "Tracking, configuration 1, delta = 0.5"     # optional text
    # Top-level arrays must come before the first [table] (a TOML rule): written after
    # [instances.x], `connections = [...]` would belong to that instance.
    connections = [
        "reference.theta_d -> controller.theta_d",
        "plant.eta -> controller.eta",        # vector shorthand: eta[1]..eta[N] -> eta[1]..eta[N]
        "controller.V -> plant.V",
    ]

    [simulation]
    start = 0.0                # s, default 0
    stop = 100.0               # s, > start
    step = 1e-5                # communication step h [s], > 0; (stop - start) a multiple of it
    algorithm = "gauss-seidel" # or "jacobi" (see sasa.cosim.master.ALGORITHMS); default gauss-seidel
    order = ["reference", "plant", "controller"]   # optional Gauss-Seidel order (all instances)
    # [simulation.options]     # options of the algorithm (sasa.cosim.algorithm.Option), checked here

    [output]
    record = ["plant.theta", "controller.V"]   # default: every output of every instance
    every = 100                # record every 100th communication point (default 1)

    [instances.plant]          # instance names: letters, digits, underscore
    fmu = "SasaPlant"          # a bare name: <project>/build/SasaPlant.fmu; or a path to any
                               # .fmu file, relative to this scenario file
    step = 1e-5                # optional instance step: a positive integer multiple of
                               # simulation.step (default: simulation.step)
    [instances.plant.parameters]
    delta = 0.5                # variables with causality "parameter", by name; quote names with
    "patch_start[1]" = 0.011   # brackets or dots

    [inputs]                   # values of unconnected inputs, "instance.variable" = value
    "controller.theta_d_ddot" = 0.0

    [metrics]                  # optional: which signals the metrics and plots use
    kind = "tracking"          # "tracking" or "slew"
    attitude = "plant.theta"
    desired = "reference.theta_d"
    voltages = ["controller.V"]            # expanded like connections
    tip = "plant.tip_deflection"
    saturated = "controller.saturated"
    v_limit = 200.0            # V, optional: |V| >= v_limit also counts as saturation
    [metrics.tags]             # free key = value pairs copied into summary.json (used by the report)
    config = 1
    delta = 0.5

    [bounds]                   # "instance.variable" = [low, high]: leaving it fails the run
    "plant.theta" = [-0.1, 0.1]

Rules (each violation is a ScenarioError):

* Unknown keys anywhere (except under ``metrics.tags``), wrong value types.
* ``step`` and instance steps > 0, instance steps integer multiples of ``simulation.step``
  (relative tolerance 1e-9), ``stop > start`` and ``stop - start`` a multiple of ``step``.
* Unknown FMU file; unknown instance, variable or parameter; a parameter whose causality is not
  ``parameter``.
* Connections ``"a.x -> b.y"``: source causality ``output``, target causality ``input``, equal
  types (Real, Integer, Boolean; String cannot be connected), each input connected at most once.
  A name that is not a variable but has indexed members ``x[1]``, ``x[2]``, ... stands for all of
  them (both sides must have the same indices).
* Every input that is not connected must get a value in ``[inputs]``. A start value in the
  modelDescription does not count: FMI 2.0 gives every input a start value, so it would never
  catch a forgotten connection. A connected input must not appear in ``[inputs]``.
* ``[inputs]``/``[bounds]`` keys may be written quoted (``"plant.theta"``) or as TOML dotted keys
  (``plant.theta``, which TOML turns into a nested table); both are accepted.

FMU names: a bare name (no ``/`` and no ``.fmu`` suffix) means ``<build_dir>/<name>.fmu`` where
``build_dir`` defaults to ``build/`` under the project root: the nearest ancestor directory of the
scenario file that holds a ``pyproject.toml``, else the current directory.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

from ..errors import DependentCheck, FileError, ProblemCollector
from .conventions import rate_input_name
from .algorithms import ALGORITHMS
from .fmi3 import scalar_variables

__all__ = [
    "ScenarioError",
    "Variable",
    "Instance",
    "Connection",
    "Metrics",
    "Scenario",
    "load_scenario",
    "load_scenario_doc",
    "project_root",
    "default_build_dir",
    "resolve_fmu",
]

_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_CONNECTABLE = ("Real", "Integer", "Boolean")
_FMI3_VALUE_TYPES = {"Float64": "Real", "Int32": "Integer"}
_STEP_RTOL = 1e-9


class ScenarioError(FileError):
    """An invalid scenario: every problem found, each naming the file, the key and what is
    allowed (:class:`sasa.errors.FileError`)."""


def enumeration_items(md) -> dict[str, tuple[tuple[str, int], ...]]:
    """The (item name, value) pairs of every Enumeration variable of a model description
    (fmpy.read_model_description), by variable name."""
    out = {}
    for v in md.modelVariables:
        dt = getattr(v, "declaredType", None)
        if v.type == "Enumeration" and dt is not None and getattr(dt, "items", None):
            out[v.name] = tuple((it.name, int(it.value)) for it in dt.items)
    return out


@dataclass(frozen=True)
class Variable:
    """One scalar variable of an FMU, as its modelDescription declares it."""

    name: str
    vr: int
    type: str  # Real | Integer | Boolean | String | Enumeration
    causality: str
    variability: str
    start: str | None
    items: tuple[tuple[str, int], ...] | None = None  # Enumeration: (item name, value) pairs

    @property
    def optional(self) -> bool:
        """An input the FMU reads as "not connected" when it keeps its start value: a Real
        input declared with start NaN (SasaController's V_applied echo)."""
        return (self.causality == "input" and self.start is not None
                and str(self.start).strip().lower() == "nan")

    @property
    def value_type(self) -> str:
        """Type used for getting/setting: Enumeration is handled as Integer; the FMI 3.0 types
        the master supports map to their FMI 2.0 names (Float64 -> Real, Int32 -> Integer)."""
        if self.type == "Enumeration":
            return "Integer"
        return _FMI3_VALUE_TYPES.get(self.type, self.type)


@dataclass(frozen=True)
class Instance:
    name: str
    fmu: Path  # resolved absolute path
    mult: int  # instance step = mult * simulation step
    parameters: dict[str, Any]  # variable name -> value (already type-checked)
    variables: dict[str, Variable]  # every variable of the FMU by name
    guid: str
    model_identifier: str
    fmi_version: str
    model_description: Any = field(repr=False, compare=False, default=None)

    def outputs(self) -> list[Variable]:
        return [v for v in self.variables.values() if v.causality == "output"]

    def inputs(self) -> list[Variable]:
        return [v for v in self.variables.values() if v.causality == "input"]


@dataclass(frozen=True)
class Connection:
    src: str  # instance name
    src_var: str
    dst: str
    dst_var: str
    type: str

    def __str__(self) -> str:
        return f"{self.src}.{self.src_var} -> {self.dst}.{self.dst_var}"


@dataclass(frozen=True)
class Metrics:
    kind: str | None = None  # "tracking" | "slew" | None
    attitude: str | None = None  # "instance.variable"
    desired: str | None = None
    voltages: tuple[str, ...] = ()
    tip: str | None = None
    saturated: str | None = None
    v_limit: float | None = None
    tags: dict[str, Any] = field(default_factory=dict)

    def signals(self) -> list[str]:
        out = [s for s in (self.attitude, self.desired, self.tip, self.saturated) if s]
        return out + list(self.voltages)


@dataclass(frozen=True)
class Scenario:
    path: Path
    description: str
    start: float
    stop: float
    step: float
    n_steps: int
    algorithm: str
    options: dict[str, Any]
    order: tuple[str, ...] | None
    instances: dict[str, Instance]  # in the order listed in the file
    connections: tuple[Connection, ...]
    inputs: dict[tuple[str, str], Any]  # (instance, variable) -> value
    record: tuple[str, ...]  # "instance.variable", in column order
    record_every: int
    metrics: Metrics
    bounds: dict[str, tuple[float, float]]

    @property
    def stem(self) -> str:
        return self.path.stem

    def variable(self, qualified: str) -> tuple[Instance, Variable]:
        inst, var = qualified.split(".", 1)
        return self.instances[inst], self.instances[inst].variables[var]


# ----------------------------------------------------------------------------------------------
# FMU resolution


def project_root(scenario_path: Path) -> Path:
    """The nearest ancestor of the scenario file holding a pyproject.toml, else the cwd."""
    for d in Path(scenario_path).resolve().parents:
        if (d / "pyproject.toml").is_file():
            return d
    return Path.cwd()


def default_build_dir(scenario_path: Path) -> Path:
    return project_root(scenario_path) / "build"


def _is_bare_name(value: str) -> bool:
    return "/" not in value and "\\" not in value and not value.lower().endswith(".fmu")


def resolve_fmu(value: str, scenario_path: Path, build_dir: Path | None = None) -> Path:
    """Where the ``fmu = value`` of a scenario points (the file may not exist)."""
    if _is_bare_name(value):
        return (Path(build_dir) if build_dir else default_build_dir(scenario_path)) / f"{value}.fmu"
    p = Path(os.path.expanduser(value))
    if not p.is_absolute():
        p = Path(scenario_path).resolve().parent / p
    return p.resolve()


# ----------------------------------------------------------------------------------------------
# helpers


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _fmt_keys(keys: Iterable[str]) -> str:
    return ", ".join(keys)


def _qkey(name: str) -> str:
    """A variable name as a TOML key in a message."""
    return name if _NAME_RE.match(name) else f'"{name}"'


def _flatten(table: dict, prefix: str = "") -> list[tuple[str, Any]]:
    """Flatten nested tables made by TOML dotted keys: {"a": {"b": 1}} -> [("a.b", 1)]."""
    out = []
    for k, v in table.items():
        key = f"{prefix}.{k}" if prefix else k
        if isinstance(v, dict):
            out.extend(_flatten(v, key))
        else:
            out.append((key, v))
    return out


_INDEX_RE = re.compile(r"^(.*)\[(\d+)\]$")


def _expand(variables: dict[str, Variable], name: str) -> list[str]:
    """``name`` itself, or its indexed members ``name[1]``, ``name[2]``, ... in index order."""
    if name in variables:
        return [name]
    members = []
    for vname in variables:
        m = _INDEX_RE.match(vname)
        if m and m.group(1) == name:
            members.append((int(m.group(2)), vname))
    return [v for _, v in sorted(members)]


class _ModelDescriptions:
    """Reads each FMU's modelDescription once (cached by path and mtime)."""

    _cache: dict[tuple[str, float], Any] = {}

    @classmethod
    def read(cls, path: Path):
        key = (str(path), path.stat().st_mtime)
        md = cls._cache.get(key)
        if md is None:
            from fmpy import read_model_description

            md = read_model_description(str(path), validate=False)
            cls._cache[key] = md
        return md


# ----------------------------------------------------------------------------------------------
# validation

_TOP_KEYS = ("description", "connections", "simulation", "output", "instances", "inputs", "metrics", "bounds")
_SIM_KEYS = ("start", "stop", "step", "algorithm", "order", "options")
_OUTPUT_KEYS = ("record", "every")
_INSTANCE_KEYS = ("fmu", "step", "parameters")
_METRIC_KEYS = ("kind", "attitude", "desired", "voltages", "tip", "saturated", "v_limit", "tags")
_METRIC_KINDS = ("tracking", "slew")


class _Validator(ProblemCollector):
    error = ScenarioError
    what = "scenario"

    def __init__(self, path: Path, build_dir: Path | None, build_missing: Callable[[Path], None] | None,
                 algorithms: dict[str, Any]):
        super().__init__(path)
        self.build_dir = Path(build_dir) if build_dir else default_build_dir(path)
        self.build_missing = build_missing
        self.built = False
        self.algorithms = algorithms

    def check_keys(self, table: dict, allowed: tuple[str, ...], where: str, hint: str = "") -> None:
        for k in table:
            if k not in allowed:
                key = f"{where}.{_qkey(k)}" if where else _qkey(k)
                problem = "unknown key" + hint
                raise self.err(key, problem, _fmt_keys(allowed))

    def number(self, table: dict, key: str, where: str, default: float | None = None) -> float:
        if key not in table:
            if default is None:
                raise self.err(f"{where}.{key}", "missing", "a number")
            return default
        v = table[key]
        if not _is_number(v) or not math.isfinite(v):
            raise self.err(f"{where}.{key}", f"must be a finite number, got {v!r}")
        return float(v)

    def qualified(self, value: Any, key: str, instances: dict[str, Instance], expand: bool = True,
                  causality: tuple[str, ...] | None = None) -> list[str]:
        """Check an "instance.variable" reference; return the expanded qualified names."""
        if not isinstance(value, str) or "." not in value:
            raise self.err(key, f"expected \"instance.variable\", got {value!r}")
        iname, vname = value.split(".", 1)
        if iname in getattr(self, "failed_instances", ()):
            raise DependentCheck(value)   # the instance itself is already reported invalid
        if iname not in instances:
            raise self.err(key, f"unknown instance {iname!r} in {value!r}", _fmt_keys(instances))
        inst = instances[iname]
        names = _expand(inst.variables, vname) if expand else ([vname] if vname in inst.variables else [])
        if not names:
            raise self.err(key, f"unknown variable {vname!r} of instance {iname!r} ({inst.fmu.name})",
                           _variable_list(inst, causality))
        for n in names:
            var = inst.variables[n]
            if var.value_type not in _CONNECTABLE:
                raise self.err(key, f"{iname}.{n} is a {var.type} variable", "Real, Integer or Boolean variables")
            if causality and var.causality not in causality:
                raise self.err(key, f"{iname}.{n} has causality {var.causality!r}",
                               " or ".join(causality))
        return [f"{iname}.{n}" for n in names]

    # -- FMUs

    def fmu_path(self, value: Any, key: str) -> Path:
        if not isinstance(value, str) or not value:
            raise self.err(key, f"must be an FMU name or a path to a .fmu file, got {value!r}")
        p = resolve_fmu(value, self.path, self.build_dir)
        if not p.is_file() and _is_bare_name(value) and self.build_missing and not self.built:
            self.built = True
            self.build_missing(self.build_dir)
        if not p.is_file():
            if _is_bare_name(value):
                have = sorted(f.stem for f in self.build_dir.glob("*.fmu")) if self.build_dir.is_dir() else []
                raise self.err(key, f"unknown FMU {value!r}: no file {p}",
                               f"FMUs in {self.build_dir}: {', '.join(have) or 'none'} "
                               "(run `sasa build`), or a path to a .fmu file relative to the scenario")
            raise self.err(key, f"unknown FMU: no file {p}", "a path to a .fmu file, relative to the scenario file")
        return p

    def load_instance(self, name: str, table: Any, base_step: float | None) -> Instance:
        where = f"instances.{name}"
        if not _NAME_RE.match(name):
            raise self.err(where, f"bad instance name {name!r}", "letters, digits and underscore, not starting with a digit")
        if not isinstance(table, dict):
            raise self.err(where, "must be a table ([instances.NAME] with fmu = ...)")
        hint = ""
        if any(k in _TOP_KEYS for k in table):
            hint = " (top-level keys such as connections must come before the first [table] in TOML)"
        self.check_keys(table, _INSTANCE_KEYS, where, hint)
        if "fmu" not in table:
            raise self.err(f"{where}.fmu", "missing", "an FMU name such as \"SasaPlant\" or a path to a .fmu file")
        path = self.fmu_path(table["fmu"], f"{where}.fmu")
        try:
            md = _ModelDescriptions.read(path)
        except Exception as e:  # not a zip, no modelDescription, bad XML
            raise self.err(f"{where}.fmu", f"cannot read the modelDescription of {path}: {e}")
        if md.fmiVersion not in ("2.0", "3.0") or md.coSimulation is None:
            raise self.err(f"{where}.fmu", f"{path.name} is FMI {md.fmiVersion}"
                           f"{'' if md.coSimulation else ' without co-simulation'}",
                           "FMI 2.0 or 3.0 co-simulation FMUs")
        # FMI 3.0: arrays as their elements name[i] (the view the master's FMU3Adapter uses)
        mvs = scalar_variables(md) if md.fmiVersion == "3.0" else md.modelVariables
        items = enumeration_items(md)
        variables = {
            v.name: Variable(v.name, int(v.vr if md.fmiVersion == "3.0" else v.valueReference),
                             v.type, v.causality or "local", v.variability or "continuous", v.start,
                             items.get(v.name))
            for v in mvs
        }
        mult = 1
        if "step" in table:
            h = self.number(table, "step", where)
            if h <= 0:
                raise self.err(f"{where}.step", f"must be > 0, got {h!r}")
            if base_step is None:
                raise DependentCheck(where)   # simulation.step is already reported invalid
            mult = round(h / base_step)
            if mult < 1 or abs(mult * base_step - h) > _STEP_RTOL * h:
                raise self.err(f"{where}.step", f"{h!r} is not an integer multiple of simulation.step = {base_step!r}",
                               "positive integer multiples of simulation.step")
        params = table.get("parameters", {})
        if not isinstance(params, dict):
            raise self.err(f"{where}.parameters", "must be a table of name = value")
        values: dict[str, Any] = {}
        for pname, pval in _flatten(params):
            key = f"{where}.parameters.{_qkey(pname)}"
            var = variables.get(pname)
            if var is None:
                raise self.err(key, f"unknown parameter {pname!r} of {path.name}",
                               _variable_list_vars(variables.values(), ("parameter",)))
            if var.causality != "parameter" or var.variability == "constant":
                raise self.err(key, f"{pname!r} has causality {var.causality!r} and variability {var.variability!r}",
                               "variables with causality \"parameter\" (fixed or tunable)")
            values[pname] = self.typed_value(pval, var, key)
        return Instance(name, path, mult, values, variables, md.guid, md.coSimulation.modelIdentifier,
                        md.fmiVersion, md)

    def typed_value(self, value: Any, var: Variable, key: str) -> Any:
        t = var.value_type
        if t == "Real":
            if not _is_number(value):
                raise self.err(key, f"{var.name} is Real, got {value!r}", "a number")
            return float(value)
        if var.items is not None:   # an Enumeration: an item name or its value
            names = dict(var.items)
            allowed = ", ".join(f'"{n}" ({v})' for n, v in var.items)
            if isinstance(value, str):
                if value not in names:
                    raise self.err(key, f"{var.name} has no item {value!r}", f"one of {allowed}")
                return names[value]
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            if not isinstance(value, int) or isinstance(value, bool) or value not in names.values():
                raise self.err(key, f"{var.name} is an Enumeration, got {value!r}",
                               f"one of {allowed}")
            return value
        if t == "Integer":
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            if not isinstance(value, int) or isinstance(value, bool):
                raise self.err(key, f"{var.name} is Integer, got {value!r}", "an integer")
            return value
        if t == "Boolean":
            if not isinstance(value, bool):
                raise self.err(key, f"{var.name} is Boolean, got {value!r}", "true or false")
            return value
        if t == "String":
            if not isinstance(value, str):
                raise self.err(key, f"{var.name} is String, got {value!r}", "a string")
            return value
        raise self.err(key, f"{var.name} has unsupported type {var.type}")

    # -- whole file

    def run(self) -> Scenario:
        _, doc = self.read_toml()
        return self.validate(doc)

    # -- the document, one method per table -------------------------------------------------

    def validate(self, doc: dict) -> Scenario:
        """Validate a parsed scenario document (what the TOML file holds) against the FMUs.

        Every table is checked and every problem found is raised together in one
        :class:`ScenarioError`; a check that depends on a part already found invalid (e.g. a
        connection to an instance whose FMU is missing) is skipped rather than reported twice.
        """
        self.problems: list = []
        self.failed_instances: set[str] = set()
        with self.collecting():
            self.check_keys(doc, _TOP_KEYS, "")
        description = self.table_description(doc)
        timing = self.table_simulation(doc)
        instances = self.table_instances(doc, timing)
        order = self.simulation_order(doc, instances)
        connections, connected = self.table_connections(doc, instances)
        inputs = self.table_inputs(doc, instances, connected)
        every, record = self.table_output(doc, instances)
        metrics = self.table_metrics(doc, instances, record)
        bounds = self.table_bounds(doc, instances)
        if timing is not None:
            alg_cls = self.algorithms[timing["algorithm"]]
            self.problems += alg_cls.check_scenario({n: i.mult for n, i in instances.items()})
        self.raise_problems()
        return Scenario(self.path, description, timing["start"], timing["stop"], timing["step"],
                        timing["n_steps"], timing["algorithm"], timing["options"], order, instances,
                        tuple(connections), inputs, tuple(dict.fromkeys(record)), every, metrics,
                        bounds)

    def table_description(self, doc: dict) -> str:
        description = doc.get("description", "")
        if not isinstance(description, str):
            with self.collecting():
                raise self.err("description", f"must be a string, got {description!r}")
            return ""
        return description

    def table_simulation(self, doc: dict) -> dict | None:
        """[simulation]: the time grid, the algorithm and its options (None if invalid)."""
        problems_before = len(self.problems)
        sim = doc.get("simulation")
        with self.collecting():
            if not isinstance(sim, dict):
                raise self.err("simulation", "missing [simulation] table" if sim is None else "must be a table",
                               "a [simulation] table with stop and step")
            self.check_keys(sim, _SIM_KEYS, "simulation")
        if not isinstance(sim, dict):
            return None
        out: dict[str, Any] = {}
        with self.collecting():
            start = self.number(sim, "start", "simulation", 0.0)
            stop = self.number(sim, "stop", "simulation")
            step = self.number(sim, "step", "simulation")
            if step <= 0:
                raise self.err("simulation.step", f"must be > 0, got {step!r}", "a communication step > 0 s")
            if stop <= start:
                raise self.err("simulation.stop", f"stop = {stop!r} is not after start = {start!r}", "stop > start")
            n_steps = round((stop - start) / step)
            if n_steps < 1 or abs(n_steps * step - (stop - start)) > 1e-6 * step:
                raise self.err("simulation.step", f"stop - start = {stop - start!r} is not an integer multiple of step = {step!r}",
                               "a step that divides stop - start")
            out.update(start=start, stop=stop, step=step, n_steps=n_steps)
        with self.collecting():
            algorithm = sim.get("algorithm", "gauss-seidel")
            if algorithm not in self.algorithms:
                raise self.err("simulation.algorithm", f"unknown algorithm {algorithm!r}", _fmt_keys(self.algorithms))
            options = sim.get("options", {})
            if not isinstance(options, dict):
                raise self.err("simulation.options", "must be a table")
            self.problems += self.algorithms[algorithm].check_options(options)
            out.update(algorithm=algorithm, options=dict(options))
        if len(self.problems) > problems_before or len(out) < 6:
            return None
        return out

    def table_instances(self, doc: dict, timing: dict | None) -> dict[str, Instance]:
        """[instances.NAME]: each FMU, its step and parameters (the valid ones)."""
        insts = doc.get("instances")
        instances: dict[str, Instance] = {}
        if not isinstance(insts, dict) or not insts:
            with self.collecting():
                raise self.err("instances", "missing: no [instances.NAME] table", "one [instances.NAME] table per FMU instance")
            return instances
        base_step = timing["step"] if timing else None
        start = timing["start"] if timing else 0.0
        for name, table in insts.items():
            self.failed_instances.add(name)
            with self.collecting():
                inst = self.load_instance(name, table, base_step)
                tool = getattr(inst.model_description, "generationTool", None) or ""
                if inst.fmi_version == "3.0" and tool.startswith("PythonFMU3") and start != 0.0:
                    # pythonfmu3 0.3.4's fmi3EnterInitializationMode drops startTime (its
                    # setup_experiment is never called): such an FMU always starts at t = 0
                    raise self.err(f"instances.{name}.fmu", f"{inst.fmu.name} is an FMI 3.0 FMU built by "
                                   f"{tool}, which ignores the start time; simulation.start = {start!r}",
                                   "simulation.start = 0 with pythonfmu3 FMUs")
                instances[name] = inst
                self.failed_instances.discard(name)
        return instances

    def simulation_order(self, doc: dict, instances: dict[str, Instance]) -> tuple[str, ...] | None:
        sim = doc.get("simulation")
        order = sim.get("order") if isinstance(sim, dict) else None
        if order is None:
            return None
        names = [*instances, *self.failed_instances]
        with self.collecting():
            if (not isinstance(order, list) or any(not isinstance(o, str) for o in order)
                    or sorted(order) != sorted(names)):
                raise self.err("simulation.order", f"must list every instance exactly once, got {order!r}",
                               f"a permutation of [{', '.join(names)}]")
            return tuple(order)
        return None

    def table_connections(self, doc: dict, instances: dict[str, Instance]):
        """connections: each "a.x -> b.y" (vector names expanded); also {input: its text}."""
        conns_raw = doc.get("connections", [])
        connections: list[Connection] = []
        connected: dict[tuple[str, str], str] = {}
        if not isinstance(conns_raw, list):
            with self.collecting():
                raise self.err("connections", "must be an array of \"a.x -> b.y\" strings")
            return connections, connected
        for i, c in enumerate(conns_raw):
            with self.collecting():
                self.connection(f"connections[{i}]", c, instances, connections, connected)
        return connections, connected

    def connection(self, key: str, c: Any, instances, connections, connected) -> None:
        if not isinstance(c, str) or c.count("->") != 1:
            raise self.err(key, f"expected \"instance.output -> instance.input\", got {c!r}")
        lhs, rhs = (s.strip() for s in c.split("->"))
        srcs = self.qualified(lhs, key, instances)
        dsts = self.qualified(rhs, key, instances)
        if len(srcs) != len(dsts):
            raise self.err(key, f"{lhs} has {len(srcs)} element(s) but {rhs} has {len(dsts)}", "equal sizes")
        for s, d in zip(srcs, dsts):
            si, sv = s.split(".", 1)
            di, dv = d.split(".", 1)
            svar, dvar = instances[si].variables[sv], instances[di].variables[dv]
            if svar.causality != "output":
                raise self.err(key, f"source {s} has causality {svar.causality!r}", "an output as source")
            if dvar.causality != "input":
                raise self.err(key, f"target {d} has causality {dvar.causality!r}", "an input as target")
            if svar.value_type != dvar.value_type:
                raise self.err(key, f"type mismatch: {s} is {svar.type}, {d} is {dvar.type}", "equal types")
            if (di, dv) in connected:
                raise self.err(key, f"input {d} is already connected ({connected[(di, dv)]})",
                               "one connection per input")
            connected[(di, dv)] = c
            connections.append(Connection(si, sv, di, dv, svar.value_type))

    def table_inputs(self, doc: dict, instances: dict[str, Instance], connected) -> dict:
        """[inputs]: values of unconnected inputs; every input connected or given a value."""
        inputs_raw = doc.get("inputs", {})
        inputs: dict[tuple[str, str], Any] = {}
        if not isinstance(inputs_raw, dict):
            with self.collecting():
                raise self.err("inputs", "must be a table of \"instance.variable\" = value")
            inputs_raw = {}
        for q, val in _flatten(inputs_raw):
            with self.collecting():
                key = f'inputs."{q}"'
                names = self.qualified(q, key, instances, causality=("input",))
                vals = val if isinstance(val, list) and len(names) > 1 else [val] * len(names)
                if len(vals) != len(names):
                    raise self.err(key, f"{len(vals)} values for {len(names)} inputs", "one value, or one per element")
                for n, v in zip(names, vals):
                    iname, vname = n.split(".", 1)
                    if (iname, vname) in connected:
                        raise self.err(key, f"input {n} is connected ({connected[(iname, vname)]})",
                                       "values for unconnected inputs only")
                    inputs[(iname, vname)] = self.typed_value(v, instances[iname].variables[vname], key)
        if self.problems:   # a connection or value was refused: "not connected" would mislead
            return inputs
        # the rate companion of a connected input (plant.V_rate[1] of plant.V[1]) belongs to the
        # master: 0 (the start value, a zero-order hold) unless an algorithm ramps the input
        companions = {(i, rate_input_name(v)) for (i, v) in connected}
        for inst in instances.values():
            for var in inst.inputs():
                if ((inst.name, var.name) not in connected and (inst.name, var.name) not in inputs
                        and (inst.name, var.name) not in companions and not var.optional):
                    with self.collecting():
                        raise self.err("inputs", f"input {inst.name}.{var.name} is neither connected nor given a value",
                                       f"a connection \"... -> {inst.name}.{var.name}\" or "
                                       f"\"{inst.name}.{var.name}\" = value under [inputs]")
        return inputs

    def table_output(self, doc: dict, instances: dict[str, Instance]) -> tuple[int, list[str]]:
        """[output]: what to record and how often."""
        output = doc.get("output", {})
        every, record = 1, []
        if not isinstance(output, dict):
            with self.collecting():
                raise self.err("output", "must be a table")
            output = {}
        with self.collecting():
            self.check_keys(output, _OUTPUT_KEYS, "output")
        e = output.get("every", 1)
        if not isinstance(e, int) or isinstance(e, bool) or e < 1:
            with self.collecting():
                raise self.err("output.every", f"must be an integer >= 1, got {e!r}")
        else:
            every = e
        if "record" in output:
            rec = output["record"]
            if not isinstance(rec, list):
                with self.collecting():
                    raise self.err("output.record", "must be an array of \"instance.variable\" strings")
                rec = []
            for i, r in enumerate(rec):
                with self.collecting():
                    record += self.qualified(r, f"output.record[{i}]", instances)
        else:
            record = [f"{inst.name}.{v.name}" for inst in instances.values() for v in inst.outputs()
                      if v.value_type in _CONNECTABLE]
        return every, record

    def table_metrics(self, doc: dict, instances: dict[str, Instance], record: list[str]) -> Metrics:
        """[metrics]: the signals the metrics and plots use (added to ``record``)."""
        mt = doc.get("metrics", {})
        if not isinstance(mt, dict):
            with self.collecting():
                raise self.err("metrics", "must be a table")
            return Metrics()
        with self.collecting():
            self.check_keys(mt, _METRIC_KEYS, "metrics")
        kind = mt.get("kind")
        if kind is not None and kind not in _METRIC_KINDS:
            with self.collecting():
                raise self.err("metrics.kind", f"unknown kind {kind!r}", _fmt_keys(_METRIC_KINDS))
            kind = None

        def one(k: str) -> str | None:
            if k not in mt:
                return None
            with self.collecting():
                return self.qualified(mt[k], f"metrics.{k}", instances, expand=False)[0]
            return None

        voltages: list[str] = []
        vraw = mt.get("voltages", [])
        if isinstance(vraw, str):
            vraw = [vraw]
        if not isinstance(vraw, list):
            with self.collecting():
                raise self.err("metrics.voltages", "must be an array of \"instance.variable\" strings")
            vraw = []
        for i, v in enumerate(vraw):
            with self.collecting():
                voltages += self.qualified(v, f"metrics.voltages[{i}]", instances)
        v_limit = None
        if "v_limit" in mt:
            with self.collecting():
                v_limit = self.number(mt, "v_limit", "metrics")
                if v_limit <= 0:
                    v_limit = None
                    raise self.err("metrics.v_limit", f"must be > 0, got {mt['v_limit']!r}")
        tags = mt.get("tags", {})
        if not isinstance(tags, dict):
            with self.collecting():
                raise self.err("metrics.tags", "must be a table of key = value")
            tags = {}
        metrics = Metrics(kind, one("attitude"), one("desired"), tuple(voltages), one("tip"), one("saturated"),
                          v_limit, dict(tags))
        if kind is not None and not (metrics.attitude and metrics.desired) and not self.problems:
            with self.collecting():
                raise self.err("metrics", f"kind = {kind!r} needs attitude and desired signals", "attitude = ..., desired = ...")
        for sig in metrics.signals():
            if sig not in record:
                record.append(sig)
        return metrics

    def table_bounds(self, doc: dict, instances: dict[str, Instance]) -> dict[str, tuple[float, float]]:
        """[bounds]: "instance.variable" = [low, high] (leaving it fails the run)."""
        braw = doc.get("bounds", {})
        bounds: dict[str, tuple[float, float]] = {}
        if not isinstance(braw, dict):
            with self.collecting():
                raise self.err("bounds", "must be a table of \"instance.variable\" = [low, high]")
            return bounds
        for q, val in _flatten(braw):
            with self.collecting():
                key = f'bounds."{q}"'
                names = self.qualified(q, key, instances)
                if (not isinstance(val, list) or len(val) != 2 or not all(_is_number(x) for x in val)
                        or not val[0] <= val[1]):
                    raise self.err(key, f"must be [low, high] with low <= high, got {val!r}")
                for n in names:
                    bounds[n] = (float(val[0]), float(val[1]))
        return bounds


def _variable_list_vars(variables: Iterable[Variable], causality: tuple[str, ...] | None, limit: int = 40) -> str:
    names = [v.name for v in variables if causality is None or v.causality in causality]
    if not names:
        return "none"
    s = ", ".join(names[:limit])
    return s + (f", ... ({len(names)} in all)" if len(names) > limit else "")


def _variable_list(inst: Instance, causality: tuple[str, ...] | None) -> str:
    return _variable_list_vars(inst.variables.values(), causality)


def load_scenario(path: Path | str, build_dir: Path | None = None,
                  build_missing: Callable[[Path], None] | None = None) -> Scenario:
    """Read and validate a scenario file (TOML); raise ScenarioError with every problem found.

    ``build_dir`` overrides where bare FMU names are looked up; ``build_missing(build_dir)`` is called
    (once, at the first bare-named FMU that is missing); the hook decides what to build.
    An SSP package (``.ssp``) is read by :func:`sasa.interop.ssp.load_ssp`;
    :func:`sasa.interop.loader.load_run_spec` takes either.
    """
    return _Validator(Path(path), build_dir, build_missing, ALGORITHMS).run()


def load_scenario_doc(doc: dict, path: Path | str, build_dir: Path | None = None,
                      build_missing: Callable[[Path], None] | None = None) -> Scenario:
    """Validate an already parsed scenario document; ``path`` names it in messages and resolves
    relative FMU paths (used for SSP packages, :mod:`sasa.interop.ssp`)."""
    return _Validator(Path(path), build_dir, build_missing, ALGORITHMS).validate(doc)
