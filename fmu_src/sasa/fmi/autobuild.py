"""Building the standard FMUs on demand, for the commands that run scenarios.

The engine (:mod:`sasa.cosim`) knows FMUs only through FMI: the scenario loader calls a
``build_missing`` hook when a bare-named FMU is missing. :func:`auto_build` is that hook for
``sasa run`` / ``validate`` / ``stability``: it builds the standard FMUs
(:func:`sasa.fmi.build.build_fmus`) when one of them is not built yet.
"""
from __future__ import annotations

import sys
from pathlib import Path

from ..errors import BuildError

__all__ = ["build_standard_fmus", "auto_build"]


def build_standard_fmus(out_dir: Path, quiet: bool = False, **kw) -> list[Path]:
    """``build_fmus`` into out_dir; any failure becomes a :class:`sasa.errors.BuildError`."""
    try:
        from .build import build_fmus
    except ImportError as e:
        raise BuildError(f"cannot build the standard FMUs: sasa.fmi.build is not available ({e})")
    try:
        return build_fmus(out_dir=Path(out_dir), quiet=quiet, **kw)
    except Exception as e:
        raise BuildError(f"building the FMUs into {out_dir} failed: {type(e).__name__}: {e}")


def auto_build(build_dir: Path) -> None:
    """The ``build_missing`` hook of the scenario loader: when one of the standard FMUs is missing
    from build_dir, build them all there and say so on stderr."""
    from .registry import NAMES
    if all((Path(build_dir) / f"{n}.fmu").is_file() for n in NAMES):
        return
    print(f"sasa: building missing FMUs into {build_dir} ...", file=sys.stderr)
    build_standard_fmus(build_dir, quiet=True)
