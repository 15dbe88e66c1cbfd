"""What ``sasa run`` accepts as a run specification: a scenario TOML file or an SSP package.

:func:`load_run_spec` dispatches on the suffix to :func:`sasa.cosim.scenario.load_scenario` or
:func:`sasa.interop.ssp.load_ssp` (``sasa export-ssp``'s packages); both give a validated
:class:`~sasa.cosim.scenario.Scenario`.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

from ..cosim.scenario import Scenario, load_scenario
from .ssp import load_ssp

__all__ = ["load_run_spec"]


def load_run_spec(path: Path | str, build_dir: Path | None = None,
                  build_missing: Callable[[Path], None] | None = None) -> Scenario:
    """A validated scenario from a ``.toml`` scenario file or a ``.ssp`` package."""
    if Path(path).suffix.lower() == ".ssp":
        return load_ssp(path, build_missing=build_missing)
    return load_scenario(path, build_dir=build_dir, build_missing=build_missing)
