"""Shared helpers for the co-simulation tests: scenario text around the toy FMUs."""
from __future__ import annotations

from pathlib import Path

LOOP = """\
description = "toy loop: x' = -a x + u, u = k (r - x)"
connections = ["plant.x -> ctrl.x", "ctrl.u -> plant.u"]

[simulation]
start = 0.0
stop = 1.0
step = 0.01
algorithm = "{algorithm}"

[instances.ctrl]
fmu = "{ctrl}"
[instances.ctrl.parameters]
k = 3.0

[instances.plant]
fmu = "{plant}"
[instances.plant.parameters]
a = 2.0
x0 = 0.5

[inputs]
"ctrl.r" = 1.0
"ctrl.enabled" = true
"""

FAILING = """\
[simulation]
stop = 1.0
step = 0.1
[instances.f]
fmu = "{failing}"
[instances.f.parameters]
fail_at = {fail_at}
nan_at = {nan_at}
{extra}
"""


def loop_text(fmus: dict[str, Path], algorithm: str = "gauss-seidel") -> str:
    return LOOP.format(algorithm=algorithm, ctrl=fmus["sasatest_toycontroller"], plant=fmus["sasatest_toyplant"])


def failing_text(fmus: dict[str, Path], fail_at: float = 1e300, nan_at: float = 1e300, extra: str = "") -> str:
    return FAILING.format(failing=fmus["sasatest_failing"], fail_at=fail_at, nan_at=nan_at, extra=extra)


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path
