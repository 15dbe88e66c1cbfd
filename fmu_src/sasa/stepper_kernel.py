"""The compiled inner loop of :class:`sasa.stepper.PlantStepper` (``stepper_kernel.c``) via ctypes.

The C file repeats the stepper's ETDRK4 / ETD2RK substeps of Eqs. 56-58 line for line; the numpy
code in :mod:`sasa.stepper` stays the reference and the fallback. The shared library is named
after a hash of the C source (``c/kernel/stepper_kernel.c``) and its header
(``c/include/stepper_kernel.h``, the one declaration of its structures and entry point, which
:class:`PlantTerms`, :class:`StepMatrices` and :data:`SIGNATURES` mirror), as
``_stepper_kernel-<hash>.so`` beside it, so a stale library is never loaded. :func:`load` finds
it, or compiles it with the system C compiler (:func:`sasa.ccompiler.find_compiler`) when it is
missing and the package directory (or ``$SASA_CACHE_DIR``, default ``~/.cache/sasa``) is
writable; without a compiler it returns None and the stepper runs in numpy.
``SASA_NO_KERNEL=1`` forces the numpy path. ``python -m sasa.stepper_kernel`` compiles it (the
Makefile's setup does).
"""
from __future__ import annotations

import ctypes
from pathlib import Path

from . import ccompiler

SOURCE = ccompiler.C_DIR / "kernel" / "stepper_kernel.c"
CFLAGS = ("-O2", "-std=c99", "-shared", "-fPIC")

_dbl = ctypes.POINTER(ctypes.c_double)


class PlantTerms(ctypes.Structure):
    """``sasa_plant_terms`` (``c/include/stepper_kernel.h``, the declaration this mirrors):
    constants of the nonlinear remainder g."""
    _fields_ = [("n", ctypes.c_int), ("p", ctypes.c_int), ("clamped", ctypes.c_int),
                ("S", _dbl), ("Minv_t", _dbl), ("Minv_e", _dbl), ("w", _dbl), ("lin_row", _dbl),
                ("Bacc", _dbl), ("bw", _dbl), ("twoC", _dbl), ("J0", ctypes.c_double),
                ("b", ctypes.c_double)]


class StepMatrices(ctypes.Structure):
    """``sasa_step_matrices``: the exponential-integrator matrices of one substep size."""
    _fields_ = [(k, _dbl) for k in ("E", "E2", "Q2", "F1", "F2", "F3", "P1", "P2")]


SIGNATURES = {
    "sasa_plant_substeps": (ctypes.c_int, [ctypes.POINTER(PlantTerms), ctypes.POINTER(StepMatrices),
                                           ctypes.c_int, ctypes.c_int, ctypes.c_double,
                                           ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]),
}
"""The entry points of the kernel that Python calls: (restype, argtypes) of each, as declared in
``c/include/stepper_kernel.h``."""


def library_name() -> str:
    """File name of the compiled kernel for the current source."""
    return ccompiler.library_name(SOURCE, "stepper_kernel")


def compile_kernel(dest_dir: Path | None = None) -> Path:
    """Compile the kernel into dest_dir (default: beside the source) and return its path
    (:func:`sasa.ccompiler.compile_library`: RuntimeError without a compiler or on failure)."""
    return ccompiler.compile_library(SOURCE, "stepper_kernel", CFLAGS, "the plant kernel", dest_dir)


def find_library() -> Path | None:
    """The compiled kernel for the current source, if one exists (beside the source or in the cache)."""
    return ccompiler.find_library(SOURCE, "stepper_kernel")


_LIBRARY = ccompiler.Library(SOURCE, "stepper_kernel", CFLAGS, "the plant kernel", SIGNATURES,
                            "SASA_NO_KERNEL")


def load() -> ctypes.CDLL | None:
    """The kernel library (compiled on first use if needed), or None: numpy fallback."""
    return _LIBRARY.load()


def main(argv=None) -> int:
    return _LIBRARY.setup("plant kernel", "the plant will step in numpy")


if __name__ == "__main__":
    raise SystemExit(main())
