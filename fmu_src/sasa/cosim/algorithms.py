"""The registry of coupling algorithms, by the name a scenario gives (``simulation.algorithm``).

``gauss-seidel`` and ``jacobi`` (:mod:`sasa.cosim.algorithm`), ``implicit``
(:mod:`sasa.cosim.implicit`). Another :class:`~sasa.cosim.algorithm.Algorithm` subclass becomes
selectable with :func:`register_algorithm`.
"""
from __future__ import annotations

from .algorithm import Algorithm, GaussSeidel, Jacobi
from .implicit import Implicit

__all__ = ["ALGORITHMS", "register_algorithm"]

ALGORITHMS: dict[str, type[Algorithm]] = {cls.name: cls for cls in (GaussSeidel, Jacobi, Implicit)}


def register_algorithm(cls: type[Algorithm]) -> type[Algorithm]:
    """Make an Algorithm subclass selectable as ``simulation.algorithm = cls.name``."""
    ALGORITHMS[cls.name] = cls
    return cls
