"""Coupling algorithms: the base class, its options, and the two explicit fixed-step schemes.

An :class:`Algorithm` advances every instance of a :class:`sasa.cosim.master.Cosimulation` from
t_k to t_{k+1} in ``step(k)``. Its options (``[simulation.options]`` of a scenario) are declared
as :class:`Option` s: a type, a default and the allowed range. They are checked when a scenario
is validated (:meth:`Algorithm.check_options`, so ``sasa validate`` refuses an out-of-range
option before anything runs) and read, already checked, by the algorithm
(:meth:`Algorithm.option_values`).

* ``gauss-seidel`` (:class:`GaussSeidel`): instances step one after the other in the
  Gauss-Seidel order; before its doStep an instance's inputs are set from the freshest outputs.
* ``jacobi`` (:class:`Jacobi`): every due instance sets its inputs from the values exchanged at
  t_k, then all step; outputs are exchanged when an instance's own step ends (as libcosim does).

The registry of names is :data:`sasa.cosim.algorithms.ALGORITHMS`; the implicit, iterated
coupling is :class:`sasa.cosim.implicit.Implicit`.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Callable, ClassVar

from ..errors import Problem, RunFailure

__all__ = ["Option", "Algorithm", "GaussSeidel", "Jacobi"]


@dataclass(frozen=True)
class Option:
    """One option of an algorithm: its type, default and allowed values.

    ``check(value) -> bool`` tests the range (after the type); ``allowed`` says it in words.
    ``default`` None means "derived from other options" (the algorithm computes it).
    """

    type: type
    default: Any
    allowed: str
    check: Callable[[Any], bool] = lambda v: True

    def problem(self, value: Any) -> str | None:
        """What is wrong with ``value`` (None: nothing)."""
        if self.type is float:
            ok_type = isinstance(value, (int, float)) and not isinstance(value, bool)
        elif self.type is int:
            ok_type = isinstance(value, int) and not isinstance(value, bool)
        else:
            ok_type = isinstance(value, self.type)
        if not ok_type:
            return f"must be {self.type.__name__}, got {value!r}"
        if self.type is float and not math.isfinite(value):
            return f"must be finite, got {value!r}"
        if not self.check(value):
            return f"out of range: {value!r}"
        return None


def positive(v) -> bool:
    return v > 0


class Algorithm:
    """A fixed-step coupling algorithm: ``step(k)`` advances every instance from t_k to t_{k+1}.

    ``options`` declares the keys allowed under ``[simulation.options]``; subclasses add
    relations between options and limits on the scenario in :meth:`check_scenario`.
    """

    name: ClassVar[str] = ""
    options: ClassVar[dict[str, Option]] = {}

    def __init__(self, cosim, **options):
        self.cosim = cosim
        problems = self.check_options(options)   # a scenario built without validation
        if problems:
            raise RunFailure(None, cosim.start, f"{self.name}: " + "; ".join(map(str, problems)))
        self.option_dict = self.option_values(options)

    # -- options ------------------------------------------------------------------------------
    @classmethod
    def check_options(cls, options: dict[str, Any]) -> list[Problem]:
        """Every problem of an options table (unknown keys, types, ranges, relations)."""
        problems = []
        for key, value in options.items():
            where = f"simulation.options.{key}"
            opt = cls.options.get(key)
            if opt is None:
                problems.append(Problem(where, f"unknown option of algorithm {cls.name!r}",
                                        ", ".join(cls.options) or "none"))
                continue
            bad = opt.problem(value)
            if bad is not None:
                problems.append(Problem(where, bad, opt.allowed))
        if not problems:
            problems += cls.check_relations(cls.option_values(options))
        return problems

    @classmethod
    def check_relations(cls, values: dict[str, Any]) -> list[Problem]:
        """Problems between options (all of them valid on their own); none by default."""
        return []

    @classmethod
    def check_scenario(cls, instance_mults: dict[str, int]) -> list[Problem]:
        """Problems of a scenario's instances for this algorithm (e.g. multi-rate); none here."""
        return []

    @classmethod
    def option_values(cls, options: dict[str, Any]) -> dict[str, Any]:
        """Every option with its value: the given one (already checked), else its default."""
        values = {}
        for key, opt in cls.options.items():
            v = options.get(key, opt.default)
            values[key] = v if v is None else opt.type(v)
        return values

    def step(self, k: int) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def finish(self) -> None:
        """Called once when the run ends (completed or failed), before the result is made: copy
        back into the runtime instances what the algorithm kept elsewhere (counts, time
        spent, peaks). Nothing by default."""


class GaussSeidel(Algorithm):
    name = "gauss-seidel"

    def step(self, k: int) -> None:
        cs = self.cosim
        t = cs.time(k)
        for rt in cs.order:
            if k % rt.mult == 0:
                cs.current = rt
                t0 = time.perf_counter()
                rt.set_inputs()
                rt.do_step(rt.slave.component, t, cs.step_size(rt, k), 1)
                rt.fetch()
                rt.time_spent += time.perf_counter() - t0
                rt.n_steps += 1
                cs.check(rt, cs.time(k + 1))
        cs.current = None


class Jacobi(Algorithm):
    name = "jacobi"

    def step(self, k: int) -> None:
        cs = self.cosim
        t = cs.time(k)
        due = [rt for rt in cs.instances if k % rt.mult == 0]
        for rt in due:
            cs.current = rt
            t0 = time.perf_counter()
            rt.set_inputs()
            rt.time_spent += time.perf_counter() - t0
        for rt in due:
            cs.current = rt
            t0 = time.perf_counter()
            rt.do_step(rt.slave.component, t, cs.step_size(rt, k), 1)
            rt.time_spent += time.perf_counter() - t0
            rt.n_steps += 1
        k1 = k + 1
        last = k1 == cs.n_steps
        for rt in cs.instances:
            if k1 % rt.mult == 0 or last:
                cs.current = rt
                t0 = time.perf_counter()
                rt.fetch()
                rt.time_spent += time.perf_counter() - t0
                cs.check(rt, cs.time(k1))
        cs.current = None
