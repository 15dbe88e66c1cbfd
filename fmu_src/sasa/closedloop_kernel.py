"""The compiled right-hand side of :class:`sasa.closedloop.ClosedLoopODE` (``closedloop_kernel.c``)
via ctypes.

The C file repeats :meth:`ClosedLoopODE.rhs` line for line; the numpy method stays the reference
and the fallback. As :mod:`sasa.stepper_kernel`: the library is named after a hash of its source
and header (``c/include/closedloop_kernel.h``, which :class:`ClosedLoop` and :data:`SIGNATURES`
mirror), found beside the source or in the cache, or compiled on first use with the system C
compiler; without one :func:`load` returns None. ``SASA_NO_KERNEL=1`` forces the numpy path.
``python -m sasa.closedloop_kernel`` compiles it (the Makefile's setup does).
"""
from __future__ import annotations

import ctypes

import numpy as np

from . import ccompiler

SOURCE = ccompiler.C_DIR / "kernel" / "closedloop_kernel.c"
CFLAGS = ("-O2", "-std=c99", "-shared", "-fPIC")

_dbl = ctypes.POINTER(ctypes.c_double)


class ClosedLoop(ctypes.Structure):
    """``sasa_closed_loop`` (``c/include/closedloop_kernel.h``, the declaration this mirrors)."""
    _fields_ = [("n", ctypes.c_int), ("N", ctypes.c_int), ("p", ctypes.c_int),
                ("identity", ctypes.c_int), ("P", _dbl), ("lam", ctypes.c_double),
                ("Kl", ctypes.c_double), ("J0c", ctypes.c_double), ("V_max", ctypes.c_double),
                ("b", ctypes.c_double), ("w0", ctypes.c_double), ("Sc", _dbl), ("Cp", _dbl),
                ("aC", _dbl), ("aT", _dbl), ("aS", _dbl), ("Kz", _dbl), ("Sp", _dbl), ("G", _dbl),
                ("Ez", _dbl), ("m0col", _dbl), ("m0rest", _dbl), ("w", _dbl)]


SIGNATURES = {
    "sasa_closed_loop_rhs": (ctypes.c_int, [ctypes.POINTER(ClosedLoop), ctypes.c_double,
                                            ctypes.c_double, ctypes.c_double, ctypes.c_void_p,
                                            ctypes.c_void_p]),
}
"""The entry points of the kernel: (restype, argtypes) of each, as declared in the header."""

ARRAYS = ("P", "Sc", "Cp", "aC", "aT", "aS", "Kz", "Sp", "G", "Ez", "m0col", "m0rest", "w")
"""The structure's matrices, by the names of :class:`sasa.closedloop.ClosedLoopODE`'s attributes."""

_LIBRARY = ccompiler.Library(SOURCE, "closedloop_kernel", CFLAGS, "the closed-loop kernel",
                            SIGNATURES, "SASA_NO_KERNEL")


def load() -> ctypes.CDLL | None:
    """The kernel library (compiled on first use if needed), or None: numpy fallback."""
    return _LIBRARY.load()


class KernelRHS:
    """``rhs(t, z)`` of a :class:`sasa.closedloop.ClosedLoopODE` in C: the command from the
    ODE's trajectory, the rest from row-major copies of its matrices (held here)."""

    def __init__(self, lib: ctypes.CDLL, ode) -> None:
        self._keep = {k: np.ascontiguousarray(getattr(ode, k), dtype=float) for k in ARRAYS}
        ptr = {k: v.ctypes.data_as(_dbl) for k, v in self._keep.items()}
        self.st = ClosedLoop(n=ode.n, N=ode.N, p=int(ode.aC.shape[0]), identity=int(ode.identity),
                             lam=float(ode.lam), Kl=float(ode.Kl), J0c=float(ode.J0c),
                             V_max=float(ode.V_max), b=float(ode.b), w0=float(ode.w0), **ptr)
        self._ref = ctypes.byref(self.st)
        self._fn = lib.sasa_closed_loop_rhs
        self.size, self.traj = ode.size, ode.traj

    def __call__(self, t: float, z: np.ndarray) -> np.ndarray:
        z = np.ascontiguousarray(z, dtype=float)
        out = np.empty(self.size)
        d, dd, ddd = self.traj(t)
        self._fn(self._ref, d, dd, ddd, z.ctypes.data, out.ctypes.data)
        return out


def main(argv=None) -> int:
    return _LIBRARY.setup("closed-loop kernel", "the monolithic reference runs in numpy")


if __name__ == "__main__":
    raise SystemExit(main())
