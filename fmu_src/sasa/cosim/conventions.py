"""Conventions by which the engine reads an FMU's interface beyond what FMI declares.

**Rate companion inputs.** An FMI 2 co-simulation FMU that cannot interpolate its inputs
(``canInterpolateInputs`` false) may still take a first-order hold through a second Real input
named after the first: the rate of ``X`` over a communication step is the input ``X_rate``, and of
an indexed ``V[1]`` it is ``V_rate[1]`` (unit: the unit of ``X`` per second, start 0 = a
zero-order hold). The engine finds such an input in ``modelDescription.xml`` by this name only; an
FMU without it is held. The implicit master ramps through it, and the scenario reader leaves it to
the master (it need not be connected or given a value).
"""
from __future__ import annotations

__all__ = ["rate_input_name"]


def rate_input_name(name: str) -> str:
    """The rate companion of input ``name``: ``V[1]`` -> ``V_rate[1]``, ``x`` -> ``x_rate``."""
    base, sep, idx = name.partition("[")
    return f"{base}_rate{sep}{idx}"
