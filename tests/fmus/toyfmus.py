"""Build the tiny test FMUs (pythonfmu) once per test session.

sasatest_toyplant:      x' = -a x + u, exact zero-order-hold step; outputs x, steps (Integer)
sasatest_toycontroller: u = k (r - x) with direct feedthrough (a getter); inputs r, x, enabled
sasatest_failing:       y = t; doStep fails at fail_at, y turns NaN at nan_at; output count (Integer)

Script module names are unique (pythonfmu FMUs share the host's sys.modules).
"""
from __future__ import annotations

from pathlib import Path

HERE = Path(__file__).parent
SCRIPTS = ("sasatest_toyplant", "sasatest_toycontroller", "sasatest_failing")
_built: dict[str, Path] = {}


def build_toy_fmus(tmp_path_factory) -> dict[str, Path]:
    if not _built:
        from pythonfmu import FmuBuilder

        out = tmp_path_factory.mktemp("toyfmus")
        for name in SCRIPTS:
            _built[name] = Path(FmuBuilder.build_FMU(HERE / f"{name}.py", dest=out))
    return dict(_built)
