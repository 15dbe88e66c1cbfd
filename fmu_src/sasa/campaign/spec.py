"""Campaign files: a base scenario, parameters to vary, samples, pass criteria (TOML).

Format
------
::

    description = "Monte Carlo of the 100 Hz slew"      # optional
    scenario = "../experiment/slewing_cfg1_delta0.5.toml" # the base scenario, relative to this file
    samples = 200        # random draws (default 1); with grid parameters: draws per grid point
    seed = 20261213      # seed of the draws (default 0)

    [parameters."plant.d31"]          # "instance.parameter" of the base scenario (Real or Integer)
    distribution = "uniform"          # uniform: low, high
    low = -0.2
    high = 0.2
    relative = true                   # value = base * (1 + x); default false: value = x

    [parameters."plant.J_theta"]
    distribution = "normal"           # normal: mean (default 0 relative, else required), std
    std = 0.1
    relative = true

    [parameters.K]                    # a label of your own, with the variables it sets:
    target = ["controller.K_theta"]   # one value set on every target (e.g. plant and controller)
    values = [0.005, 0.01, 0.02]      # grid: explicit values
    # or: range = [1e-3, 1e-1], num = 9, spacing = "log"   ("linear" by default; ends included)

    [criteria]                        # a run passes when it completed and every criterion holds
    peak_abs_voltage = { max = 200.0 }  # any metric column: { max = ... } and/or { min = ... }
    final_abs_error = { max = 1e-4 }
    saturated = false                 # a Boolean metric: must equal this

The base value of a relative parameter is its value in the base scenario, else the FMU's start
value (modelDescription). Runs: the Cartesian product of the grid parameters (in file order, the
last varying fastest) times ``samples`` draws of the random parameters; run ``i`` is grid point
``i // samples`` with draw ``i % samples``. Draw ``s`` uses ``numpy.random.default_rng([seed, s])``
and takes the random parameters in file order, so a run's values depend only on the seed and its
draw number (not on ``samples``), and every grid point sees the same draws (common random numbers).

Metric columns (from :func:`sasa.cosim.metrics.summarize`): ``max_abs_error_last_half``,
``rms_error``, ``final_abs_error`` [rad], ``settling_time_2pct`` [s] (slew), ``peak_abs_voltage``
[V] (the largest over the voltage signals; a column per signal too), ``max_abs_tip_deflection``
[m], ``saturated``. A criterion on a metric that is empty for a run (e.g. a slew that never
settles) fails. Every problem is a :class:`CampaignError` naming the file and the key.
"""
from __future__ import annotations

import hashlib
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..errors import FileError, ProblemCollector

__all__ = ["CampaignError", "Parameter", "Criterion", "Campaign", "Run", "load_campaign",
           "metric_columns", "evaluate"]

_TOP = ("description", "scenario", "samples", "seed", "parameters", "criteria")
_PARAM_KEYS = ("target", "values", "range", "num", "spacing", "distribution", "low", "high", "mean", "std",
               "relative")
_DISTRIBUTIONS = ("uniform", "normal")


class CampaignError(FileError):
    """An invalid campaign (file, key, problem) or results that do not belong to it."""


def _num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


@dataclass(frozen=True)
class Parameter:
    name: str  # column name
    targets: tuple[tuple[str, str], ...]  # (instance, variable)
    kind: str  # "grid" | "uniform" | "normal"
    values: tuple[float, ...] = ()  # grid values (relative factors x when relative)
    a: float = 0.0  # uniform low / normal mean
    b: float = 0.0  # uniform high / normal std
    relative: bool = False
    base: float | None = None  # base value (relative parameters)
    integer: bool = False  # the targets are Integer variables
    log: bool = False  # a log-spaced grid (plots use a log axis)

    def value(self, x: float) -> float | int:
        v = self.base * (1.0 + x) if self.relative else x
        return int(round(v)) if self.integer else float(v)

    def draw(self, rng: np.random.Generator) -> float:
        return float(rng.uniform(self.a, self.b)) if self.kind == "uniform" else float(rng.normal(self.a, self.b))


@dataclass(frozen=True)
class Criterion:
    metric: str
    max: float | None = None
    min: float | None = None
    equals: bool | None = None

    def label(self) -> str:
        if self.equals is not None:
            return f"{self.metric} == {str(self.equals).lower()}"
        parts = []
        if self.min is not None:
            parts.append(f"{self.metric} >= {self.min:g}")
        if self.max is not None:
            parts.append(f"{self.metric} <= {self.max:g}")
        return " and ".join(parts)

    def holds(self, value: Any) -> bool:
        if value is None or value == "":
            return False
        if self.equals is not None:
            return bool(value) == self.equals
        v = float(value)
        if not math.isfinite(v):
            return False
        return (self.max is None or v <= self.max) and (self.min is None or v >= self.min)


@dataclass(frozen=True)
class Run:
    id: int
    values: dict[str, float | int]  # parameter column -> value

    def overrides(self, campaign: "Campaign") -> dict[str, dict[str, Any]]:
        """instance -> {variable: value}."""
        out: dict[str, dict[str, Any]] = {}
        for p in campaign.parameters:
            for inst, var in p.targets:
                out.setdefault(inst, {})[var] = self.values[p.name]
        return out


@dataclass(frozen=True)
class Campaign:
    path: Path
    name: str
    description: str
    scenario_path: Path
    samples: int
    seed: int
    parameters: tuple[Parameter, ...]
    criteria: tuple[Criterion, ...]
    scenario: Any = field(repr=False, compare=False, default=None)  # the validated base Scenario
    fingerprint: str = ""

    @property
    def grid_parameters(self) -> tuple[Parameter, ...]:
        return tuple(p for p in self.parameters if p.kind == "grid")

    @property
    def random_parameters(self) -> tuple[Parameter, ...]:
        return tuple(p for p in self.parameters if p.kind != "grid")

    @property
    def n_runs(self) -> int:
        return math.prod(len(p.values) for p in self.grid_parameters) * self.samples

    def plan(self) -> list[Run]:
        grid = self.grid_parameters
        rand = self.random_parameters
        draws = []
        for s in range(self.samples):
            rng = np.random.default_rng([self.seed, s])
            draws.append({p.name: p.value(p.draw(rng)) for p in rand})
        runs = []
        points = itertools.product(*[p.values for p in grid]) if grid else [()]
        for point in points:
            gv = {p.name: p.value(x) for p, x in zip(grid, point)}
            for s in range(self.samples):
                vals = {**gv, **draws[s]}
                runs.append(Run(len(runs), {p.name: vals[p.name] for p in self.parameters}))
        return runs

    def metric_columns(self) -> list[str]:
        return metric_columns(self.scenario)


def metric_columns(scenario) -> list[str]:
    """The metric columns a run of ``scenario`` gets (see the module docstring)."""
    m = scenario.metrics
    cols: list[str] = []
    if m.attitude and m.desired:
        cols += ["max_abs_error_last_half", "rms_error", "final_abs_error"]
        if m.kind == "slew":
            cols.append("settling_time_2pct")
    if m.voltages:
        cols.append("peak_abs_voltage")
        cols += [f"peak_abs_voltage:{v}" for v in m.voltages]
    if m.tip:
        cols.append("max_abs_tip_deflection")
    if m.saturated or (m.voltages and m.v_limit):
        cols.append("saturated")
    return cols


def evaluate(criteria: tuple[Criterion, ...], row: dict[str, Any]) -> tuple[bool, list[str]]:
    """(passed, labels of the criteria that failed) for a result row; a run that did not complete fails."""
    if row.get("status") != "completed":
        return False, ["completed"]
    failed = [c.label() for c in criteria if not c.holds(row.get(c.metric))]
    return not failed, failed


# ----------------------------------------------------------------------------------------------


class _Loader(ProblemCollector):
    error = CampaignError
    what = "campaign"

    def parameter(self, label: str, t: Any, scenario) -> Parameter:
        where = f'parameters."{label}"'
        if not isinstance(t, dict):
            raise self.err(where, "must be a table", "values = [...], range = [lo, hi], or distribution = ...")
        for k in t:
            if k not in _PARAM_KEYS:
                raise self.err(f"{where}.{k}", "unknown key", ", ".join(_PARAM_KEYS))
        target = t.get("target", label)
        targets_raw = [target] if isinstance(target, str) else target
        if not isinstance(targets_raw, list) or not targets_raw or not all(isinstance(x, str) for x in targets_raw):
            raise self.err(f"{where}.target", f"must be \"instance.parameter\" or a list of them, got {target!r}")
        targets, types, bases, enums = [], set(), [], set()
        for q in targets_raw:
            key = f"{where}.target" if "target" in t else where
            if "." not in q:
                raise self.err(key, f"{q!r} is not \"instance.parameter\"")
            inst, var = q.split(".", 1)
            if inst not in scenario.instances:
                raise self.err(key, f"unknown instance {inst!r} of {scenario.path.name}", ", ".join(scenario.instances))
            spec = scenario.instances[inst]
            v = spec.variables.get(var)
            if v is None:
                names = [n for n, x in spec.variables.items() if x.causality == "parameter"]
                raise self.err(key, f"unknown parameter {var!r} of instance {inst!r} ({spec.fmu.name})",
                               ", ".join(names[:40]))
            if v.causality != "parameter" or v.variability == "constant":
                raise self.err(key, f"{q} has causality {v.causality!r}", "parameters")
            if v.value_type not in ("Real", "Integer"):
                raise self.err(key, f"{q} is a {v.type} parameter", "Real or Integer parameters")
            types.add(v.value_type)
            enums.add(v.items)
            base = spec.parameters.get(var, v.start)
            bases.append(float(base) if base is not None else None)
            targets.append((inst, var))
        if len(types) > 1:
            raise self.err(where, "targets mix Real and Integer parameters")
        relative = t.get("relative", False)
        if not isinstance(relative, bool):
            raise self.err(f"{where}.relative", f"must be true or false, got {relative!r}")
        base = bases[0]
        if relative:
            if base is None or any(b != base for b in bases):
                raise self.err(f"{where}.relative", f"targets have different or no base values {bases}",
                               "targets with one base value")
        forms = [k for k in ("values", "range", "distribution") if k in t]
        if len(forms) != 1:
            raise self.err(where, "give exactly one of values, range, distribution" if forms else
                           "no values", "values = [...], range = [lo, hi] with num, or distribution")
        integer = "Integer" in types
        common = dict(name=label, targets=tuple(targets), relative=relative, base=base if relative else None,
                      integer=integer)
        form = forms[0]
        if enums != {None}:   # Enumeration targets: a list of item names or codes
            return self.enumeration_values(where, t, enums, form, relative, common)
        if form == "values":
            vals = t["values"]
            if not isinstance(vals, list) or not vals or not all(_num(x) for x in vals):
                raise self.err(f"{where}.values", f"must be a non-empty array of finite numbers, got {vals!r}")
            return Parameter(kind="grid", values=tuple(float(x) for x in vals), **common)
        if form == "range":
            r = t["range"]
            if not isinstance(r, list) or len(r) != 2 or not all(_num(x) for x in r):
                raise self.err(f"{where}.range", f"must be [low, high], got {r!r}")
            num = t.get("num")
            if not isinstance(num, int) or isinstance(num, bool) or num < 1:
                raise self.err(f"{where}.num", f"must be an integer >= 1, got {num!r}")
            spacing = t.get("spacing", "linear")
            if spacing not in ("linear", "log"):
                raise self.err(f"{where}.spacing", f"unknown spacing {spacing!r}", "linear, log")
            if spacing == "log":
                if not (r[0] > 0 and r[1] > 0):
                    raise self.err(f"{where}.range", f"log spacing needs positive ends, got {r!r}")
                vals = np.geomspace(r[0], r[1], num)
            else:
                vals = np.linspace(r[0], r[1], num)
            return Parameter(kind="grid", values=tuple(float(x) for x in vals), log=spacing == "log", **common)
        dist = t["distribution"]
        if dist not in _DISTRIBUTIONS:
            raise self.err(f"{where}.distribution", f"unknown distribution {dist!r}", ", ".join(_DISTRIBUTIONS))
        for k in ("low", "high", "mean", "std"):
            if k in t and not _num(t[k]):
                raise self.err(f"{where}.{k}", f"must be a finite number, got {t[k]!r}")
        if dist == "uniform":
            if "low" not in t or "high" not in t or not t["low"] < t["high"]:
                raise self.err(where, "uniform needs low < high", "low = ..., high = ...")
            return Parameter(kind="uniform", a=float(t["low"]), b=float(t["high"]), **common)
        if "std" not in t or not t["std"] > 0:
            raise self.err(f"{where}.std", "normal needs std > 0")
        if "mean" not in t and not relative:
            raise self.err(f"{where}.mean", "missing (an absolute normal parameter needs its mean)")
        return Parameter(kind="normal", a=float(t.get("mean", 0.0)), b=float(t["std"]), **common)

    def enumeration_values(self, where: str, t: dict, enums: set, form: str, relative: bool,
                           common: dict) -> Parameter:
        """The grid of an Enumeration parameter: ``values`` holding item names or
        codes, converted to the codes; every target must have the same items."""
        if len(enums) > 1:
            raise self.err(where, "targets mix Enumeration and other parameters, or different "
                           "enumerations", "targets of one enumeration type")
        items = next(iter(enums))
        allowed = ", ".join(f'"{n}" ({c})' for n, c in items)
        if form != "values" or relative:
            raise self.err(where, "an Enumeration parameter takes values = [...] (not range, "
                           "distribution or relative)", f"values from {allowed}")
        codes = dict(items)
        vals = t["values"]
        if not isinstance(vals, list) or not vals:
            raise self.err(f"{where}.values", f"must be a non-empty array, got {vals!r}", allowed)
        out = []
        for x in vals:
            if isinstance(x, str) and x in codes:
                out.append(codes[x])
            elif _num(x) and float(x).is_integer() and int(x) in codes.values():
                out.append(int(x))
            else:
                raise self.err(f"{where}.values", f"{x!r} is not an item", f"one of {allowed}")
        return Parameter(kind="grid", values=tuple(float(c) for c in out), **common)

    def criteria(self, table: Any, metrics: list[str]) -> tuple[Criterion, ...]:
        if not isinstance(table, dict):
            raise self.err("criteria", "must be a table of metric = {max = ...} or metric = true/false")
        out = []
        for name, spec in table.items():
            with self.collecting():
                out += self.criterion(name, spec, metrics)
        return tuple(out)

    def criterion(self, name: str, spec: Any, metrics: list[str]) -> list[Criterion]:
        key = f"criteria.{name}"
        if name not in metrics:
            raise self.err(key, f"unknown metric {name!r} for this scenario's [metrics]", ", ".join(metrics) or "none")
        if isinstance(spec, bool):
            if name != "saturated":
                raise self.err(key, "true/false applies to Boolean metrics only", "saturated")
            return [Criterion(name, equals=spec)]
        if not isinstance(spec, dict) or not spec or any(k not in ("max", "min") for k in spec):
            raise self.err(key, f"must be {{max = x}} and/or {{min = x}}, got {spec!r}")
        for k, v in spec.items():
            if not _num(v):
                raise self.err(f"{key}.{k}", f"must be a finite number, got {v!r}")
        return [Criterion(name, max=spec.get("max"), min=spec.get("min"))]


def load_campaign(path: Path | str, build_dir: Path | None = None,
                  build_missing: Callable[[Path], None] | None = None) -> Campaign:
    """Read and validate a campaign and its base scenario (sasa.cosim.scenario.load_scenario)."""
    from sasa.cosim.scenario import load_scenario

    path = Path(path)
    ld = _Loader(path)
    text, doc = ld.read_toml()
    for k in doc:
        if k not in _TOP:
            with ld.collecting():
                raise ld.err(k, "unknown key", ", ".join(_TOP))
    desc = doc.get("description", "")
    if not isinstance(desc, str):
        with ld.collecting():
            raise ld.err("description", "must be a string")
    sc_raw = doc.get("scenario")
    if not isinstance(sc_raw, str) or not sc_raw:
        raise ld.err("scenario", "missing" if sc_raw is None else f"must be a path, got {sc_raw!r}",
                     "the base scenario file, relative to the campaign file")
    sc_path = Path(sc_raw).expanduser()
    if not sc_path.is_absolute():
        sc_path = (path.resolve().parent / sc_path).resolve()
    if not sc_path.is_file():
        ld.add("scenario", f"no such scenario file: {sc_path}")
        ld.raise_problems()
    # the base scenario: its own file, its own problems (a ScenarioError)
    scenario = load_scenario(sc_path, build_dir=build_dir, build_missing=build_missing)
    samples = doc.get("samples", 1)
    if not isinstance(samples, int) or isinstance(samples, bool) or samples < 1:
        with ld.collecting():
            raise ld.err("samples", f"must be an integer >= 1, got {samples!r}")
    seed = doc.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        with ld.collecting():
            raise ld.err("seed", f"must be an integer >= 0, got {seed!r}")
    ptab = doc.get("parameters", {})
    if not isinstance(ptab, dict) or not ptab:
        with ld.collecting():
            raise ld.err("parameters", "missing: nothing to vary", "[parameters.\"instance.parameter\"] tables")
        ptab = {}
    params = []
    seen: dict[tuple[str, str], str] = {}
    for label, t in ptab.items():
        if isinstance(t, dict) and not any(k in t for k in _PARAM_KEYS) and all(isinstance(v, dict) for v in t.values()):
            # TOML dotted key written unquoted: [parameters.plant.d31] -> {"plant": {"d31": {...}}}
            items = [(f"{label}.{k}", v) for k, v in t.items()]
        else:
            items = [(label, t)]
        for lab, tt in items:
            with ld.collecting():
                p = ld.parameter(lab, tt, scenario)
                for tg in p.targets:
                    if tg in seen:
                        raise ld.err(f'parameters."{lab}"', f"{tg[0]}.{tg[1]} is already varied by {seen[tg]!r}")
                    seen[tg] = lab
                params.append(p)
    metrics = metric_columns(scenario)
    criteria = ()
    with ld.collecting():
        criteria = ld.criteria(doc.get("criteria", {}), metrics)
    ld.raise_problems()
    fp = hashlib.sha256(text + b"\0" + sc_path.read_bytes()).hexdigest()[:16]
    return Campaign(path.resolve(), path.stem, desc, sc_path, samples, seed, tuple(params), criteria,
                    scenario, fp)
