"""The errors sasa raises on purpose, under one base.

* :class:`SasaError` -- the base; ``exit_status`` is what the ``sasa`` command returns for it.
* :class:`FileError` -- an invalid input file (a scenario, a campaign): one or more
  :class:`Problem` s, each naming the key, what is wrong and what is allowed. Validators collect
  every problem they find and raise them together, as FMPy's ``validate_fmu`` lists them.
* :class:`ProblemCollector` -- the one collector of the input-file readers (scenario, campaign):
  it reads the TOML file, gathers the problems of checks that go on after a problem, and raises
  them in one :class:`FileError`.
* :class:`RunFailure` -- a co-simulation that stopped (an FMU error, a non-finite value, a bound
  left), naming the instance and the time.
* :class:`InvalidValue`, :class:`UnknownName`, :class:`InvalidType` -- an argument, option or
  setting outside what is allowed; also a ``ValueError``, ``KeyError``, ``TypeError``, so that
  code catching the builtin class catches them.
* :class:`NonFiniteState` -- a computed state became NaN or infinite (a ``FloatingPointError``).
* :class:`ToolFailure` -- a program or library sasa drives failed (a ``RuntimeError``).
* :class:`BuildError`, :class:`MissingDependency`, :class:`InternalError`.

Other modules subclass these: ``sasa.params.ParameterError``,
``sasa.cosim.scenario.ScenarioError``, ``sasa.campaign.spec.CampaignError``, ... This module
imports nothing of sasa (the FMUs embed it).
"""
from __future__ import annotations

import contextlib
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

__all__ = ["SasaError", "Problem", "FileError", "ProblemCollector", "DependentCheck", "RunFailure",
           "InvalidValue", "UnknownName", "InvalidType", "NonFiniteState", "ToolFailure",
           "BuildError", "MissingDependency", "InternalError"]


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


class DependentCheck(SasaError):
    """Leaves a check that depends on a part already reported invalid; a
    :meth:`ProblemCollector.collecting` block drops it (the problem is not reported twice)."""


class ProblemCollector:
    """The problems of one input file, collected so that one :class:`FileError` reports them all.

    ``error`` is the file's error class (a :class:`FileError`); a reader raises ``self.err(key,
    problem, allowed)`` inside ``with self.collecting():`` to record it and go on, and ends with
    :meth:`raise_problems`.
    """

    error: type[FileError] = FileError
    what: str = "input"
    """The kind of file, in the messages ("cannot read the scenario file")."""

    def __init__(self, path: Path | str):
        self.path = Path(path)
        self.problems: list[Problem] = []

    def err(self, key: str, problem: str, allowed: str | None = None) -> FileError:
        """The file's error for one problem (to raise)."""
        return self.error(self.path, key, problem, allowed)

    def add(self, key: str, problem: str, allowed: str | None = None) -> None:
        """Record one problem and go on."""
        self.problems.append(Problem(key, problem, allowed))

    @contextlib.contextmanager
    def collecting(self) -> Iterator[None]:
        """Record the problems a block raises and go on (every problem is reported)."""
        try:
            yield
        except self.error as e:
            self.problems.extend(e.problems)
        except DependentCheck:
            pass

    def raise_problems(self) -> None:
        """Raise every problem recorded so far in one error (nothing if there is none)."""
        if self.problems:
            raise self.error(self.path, problems=self.problems)

    def read_toml(self) -> tuple[bytes, dict[str, Any]]:
        """The file's bytes and its TOML document; an unreadable file or invalid TOML is the
        file's error at once."""
        try:
            text = self.path.read_bytes()
        except OSError as e:
            raise self.error(self.path, "", f"cannot read the {self.what} file: {e.strerror}")
        try:
            return text, tomllib.loads(text.decode("utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
            raise self.error(self.path, "", f"not valid TOML: {e}")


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


class BuildError(SasaError, RuntimeError):
    """The FMUs could not be built (a ``RuntimeError`` too)."""


class MissingDependency(SasaError):
    """An optional dependency a command needs is not installed (the message says how to)."""


class InvalidValue(SasaError, ValueError):
    """An argument, option or setting outside what is allowed: the message names it, its value
    and the allowed values."""

    exit_status = 2


class UnknownName(SasaError, KeyError):
    """A name that is not there (a parameter of a component, a variable group): the message
    names it and what is allowed."""

    exit_status = 2

    def __str__(self) -> str:
        return Exception.__str__(self)   # the message as written (KeyError's str quotes it)


class InvalidType(SasaError, TypeError):
    """A value of a type sasa does not take there: the message names it and the allowed types."""

    exit_status = 2


class NonFiniteState(SasaError, FloatingPointError):
    """A computed state became NaN or infinite: the message says which and over what step."""


class ToolFailure(SasaError, RuntimeError):
    """A program or library sasa drives (a C compiler, libcosim, the C host, SciPy's integrator)
    failed: the message names it and carries what it said."""


class InternalError(SasaError, RuntimeError):
    """sasa reached a state its own code rules out (the compiled and the Python paths of one
    computation disagree, an accessor sasa never calls was called): a bug of sasa."""
