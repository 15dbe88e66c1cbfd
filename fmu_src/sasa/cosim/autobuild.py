"""Building the standard FMUs on demand, for the commands that run scenarios.

The co-simulation layer knows FMUs only through FMI; this is its one use of the builder
(:func:`sasa.fmi.build.build_fmus`, imported when needed), so that ``sasa run`` / ``validate`` /
``stability`` can build the standard FMUs a scenario names when they are missing.
"""
from __future__ import annotations

import sys
from pathlib import Path

from ..errors import BuildError

__all__ = ["build_standard_fmus", "auto_build"]


def build_standard_fmus(out_dir: Path, quiet: bool = False, **kw) -> list[Path]:
    """``build_fmus`` into out_dir; any failure becomes a :class:`sasa.errors.BuildError`."""
    try:
        from ..fmi.build import build_fmus
    except ImportError as e:
        raise BuildError(f"cannot build the standard FMUs: sasa.fmi.build is not available ({e})")
    try:
        return build_fmus(out_dir=Path(out_dir), quiet=quiet, **kw)
    except Exception as e:
        raise BuildError(f"building the FMUs into {out_dir} failed: {type(e).__name__}: {e}")


def auto_build(build_dir: Path) -> None:
    """The ``build_missing`` hook of the scenario loader: build into build_dir, say so on stderr."""
    print(f"sasa: building missing FMUs into {build_dir} ...", file=sys.stderr)
    build_standard_fmus(build_dir, quiet=True)
