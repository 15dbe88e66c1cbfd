"""The errors sasa raises on purpose, under one base.

* :class:`SasaError` -- the base; ``exit_status`` is what the ``sasa`` command returns for it.
* :class:`FileError` -- an invalid input file (a scenario, a campaign): one or more
  :class:`Problem` s, each naming the key, what is wrong and what is allowed. Validators collect
  every problem they find and raise them together, as FMPy's ``validate_fmu`` lists them.
* :class:`RunFailure` -- a co-simulation that stopped (an FMU error, a non-finite value, a bound
  left), naming the instance and the time.

Other modules subclass these: ``sasa.params.ParameterError``,
``sasa.cosim.scenario.ScenarioError``, ``sasa.campaign.spec.CampaignError``, ... This module
imports nothing of sasa (the FMUs embed it).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

__all__ = ["SasaError", "Problem", "FileError", "RunFailure", "BuildError", "MissingDependency"]


class SasaError(Exception):
    """Base of every error sasa raises on purpose."""

    exit_status = 1
    """Exit status of the ``sasa`` command for this error (2: invalid input, 1: a failure)."""


@dataclass(frozen=True)
class Problem:
    """One problem of an input file: the key (dotted path), what is wrong, what is allowed."""

    key: str
    problem: str
    allowed: str | None = None

    def __str__(self) -> str:
        text = f"{self.key}: {self.problem}" if self.key else self.problem
        return text + (f" (allowed: {self.allowed})" if self.allowed else "")


class FileError(SasaError):
    """An invalid input file: every problem found, each naming the key and what is allowed.

    ``FileError(path, key, problem, allowed)`` is one problem; ``FileError(path,
    problems=[...])`` several. ``key``, ``problem`` and ``allowed`` are those of the first.
    """

    exit_status = 2

    def __init__(self, path: Path | str, key: str = "", problem: str = "",
                 allowed: str | None = None, *, problems: list[Problem] | None = None):
        self.path = str(path)
        self.problems: list[Problem] = list(problems) if problems else [Problem(key, problem,
                                                                                 allowed)]
        first = self.problems[0]
        self.key, self.problem, self.allowed = first.key, first.problem, first.allowed
        if len(self.problems) == 1:
            msg = f"{self.path}: {first}"
        else:
            msg = f"{self.path}: {len(self.problems)} problems:\n" + "\n".join(
                f"  {p}" for p in self.problems)
        super().__init__(msg)


class RunFailure(SasaError):
    """A co-simulation that stopped: the instance (or None for the master), the time, the cause.

    ``add_row``: the state at ``t`` is complete and belongs in the partial result.
    """

    def __init__(self, instance: str | None, t: float, cause: str, add_row: bool = False):
        self.instance = instance
        self.t = t
        self.cause = cause
        self.add_row = add_row
        where = f"instance {instance!r}" if instance else "the master"
        super().__init__(f"{where} failed at t = {t:.9g} s: {cause}")


class BuildError(SasaError):
    """The FMUs could not be built."""


class MissingDependency(SasaError):
    """An optional dependency a command needs is not installed (the message says how to)."""
