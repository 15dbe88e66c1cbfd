"""Shared fixtures: the FMUs are built once per test session (sasa.fmi.build.build_fmus)."""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: see sasa/__init__.py

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory) -> Path:
    """A directory holding SasaPlant.fmu, SasaController.fmu and SasaReference.fmu (N=4, n=2, M=6)."""
    from sasa.fmi.build import build_fmus

    out = tmp_path_factory.mktemp("fmus")
    build_fmus(out, quiet=True)
    return out
