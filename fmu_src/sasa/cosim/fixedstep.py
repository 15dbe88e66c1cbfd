"""The compiled inner loop of the Gauss-Seidel and Jacobi algorithms (``fixedstep_loop.c``), via ctypes.

:func:`compiled_plan` describes a prepared :class:`sasa.cosim.master.Cosimulation` (its instances'
value-reference arrays, the FMI 2 function pointers of FMPy's ``_functions`` table, the bounds,
peaks and recorded values) to the C loop, which then runs blocks of macro steps with no Python
per step. It makes the same FMI calls with the same arguments in the same order as
:class:`sasa.cosim.algorithm.GaussSeidel` / :class:`~sasa.cosim.algorithm.Jacobi`, so results are
bit-identical; the master turns a stop of the C loop into the Python loop's exception (same
message, time, instance, rows). It returns None, and the master keeps the Python loop, when:
the library cannot be loaded (no C compiler; ``SASA_NO_LOOP=1``), the algorithm is not exactly
GaussSeidel or Jacobi, or an instance's hot-path calls are not plain FMPy table functions
(FMI 3 adapters, an FMI call logger, anything replaced).

The library is named after a hash of the C source (``_fixedstep_loop-<hash>.so`` beside it, or in
``$SASA_CACHE_DIR``, default ``~/.cache/sasa``) and compiled on first use when missing.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from ..ccompiler import find_compiler

__all__ = ["load", "compiled_plan", "CompiledPlan", "FUNCTION_IDS"]

SOURCE = Path(__file__).with_name("fixedstep_loop.c")
CFLAGS = ("-O2", "-std=c99", "-D_POSIX_C_SOURCE=199309L", "-ffp-contract=off", "-shared", "-fPIC")

T_REAL, T_INT = 0, 1
FAIL_NONE, FAIL_FMI, FAIL_CHECK = 0, 1, 2
FID_DOSTEP = -1
FUNCTION_IDS = {"fmi2SetReal": 0, "fmi2SetInteger": 1, "fmi2SetBoolean": 2,
                "fmi2GetReal": 3, "fmi2GetInteger": 4, "fmi2GetBoolean": 5}
_FUNCTION_NAMES = {v: k for k, v in FUNCTION_IDS.items()} | {FID_DOSTEP: "fmi2DoStep"}

_vp = ctypes.c_void_p


class Group(ctypes.Structure):
    _fields_ = [("type", ctypes.c_int), ("fid", ctypes.c_int), ("n", ctypes.c_int),
                ("vrs", _vp), ("vals", _vp), ("fn", _vp), ("src", _vp), ("src_j", _vp)]


class Watch(ctypes.Structure):
    _fields_ = [("arr", _vp), ("j", ctypes.c_int), ("type", ctypes.c_int),
                ("lo", ctypes.c_double), ("hi", ctypes.c_double), ("slot", ctypes.c_int)]


class Inst(ctypes.Structure):
    _fields_ = [("component", _vp), ("do_step", _vp), ("mult", ctypes.c_int),
                ("n_in", ctypes.c_int), ("in_", _vp), ("n_fetch", ctypes.c_int), ("fetch", _vp),
                ("real_vals", _vp), ("n_real", ctypes.c_int),
                ("n_bounds", ctypes.c_int), ("bounds", _vp), ("n_peaks", ctypes.c_int),
                ("peaks", _vp), ("time_spent", ctypes.c_double), ("n_steps", ctypes.c_longlong)]


class Loop(ctypes.Structure):
    _fields_ = [("jacobi", ctypes.c_int), ("n_inst", ctypes.c_int), ("inst", _vp),
                ("order", _vp), ("n_order", ctypes.c_int),
                ("start", ctypes.c_double), ("h", ctypes.c_double), ("stop", ctypes.c_double),
                ("n_steps", ctypes.c_longlong), ("every", ctypes.c_longlong),
                ("n_rec", ctypes.c_int), ("rec", _vp), ("peak_values", _vp),
                ("fail_kind", ctypes.c_int), ("fail_inst", ctypes.c_int),
                ("fail_fid", ctypes.c_int), ("fail_status", ctypes.c_int),
                ("fail_k", ctypes.c_longlong)]


def library_name() -> str:
    digest = hashlib.sha256(SOURCE.read_bytes()).hexdigest()[:12]
    return f"_fixedstep_loop-{digest}.so"


def _cache_dir() -> Path:
    return Path(os.environ.get("SASA_CACHE_DIR", Path.home() / ".cache" / "sasa"))


def compile_loop(dest_dir: Path | None = None) -> Path:
    """Compile the loop into dest_dir (default: beside the source); RuntimeError without a compiler."""
    cc = find_compiler()
    if cc is None:
        raise RuntimeError("no C compiler ($CC, cc, gcc or clang) found to build the master's loop")
    dest_dir = Path(dest_dir) if dest_dir is not None else SOURCE.parent
    dest_dir.mkdir(parents=True, exist_ok=True)
    target = dest_dir / library_name()
    fd, tmp = tempfile.mkstemp(suffix=".so", dir=dest_dir)
    os.close(fd)
    try:
        proc = subprocess.run([*cc, *CFLAGS, SOURCE.name, "-o", tmp, "-lm"], cwd=SOURCE.parent,
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"compiling {SOURCE.name} failed:\n{proc.stderr}")
        os.chmod(tmp, 0o755)
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return target


_LIB: ctypes.CDLL | None = None
_TRIED = False


def load() -> ctypes.CDLL | None:
    """The loop library (compiled on first use if needed), or None: the Python loop."""
    global _LIB, _TRIED
    if os.environ.get("SASA_NO_LOOP", "") not in ("", "0"):
        return None
    if _LIB is not None or _TRIED:
        return _LIB
    _TRIED = True
    name = library_name()
    path = next((d / name for d in (SOURCE.parent, _cache_dir()) if (d / name).is_file()), None)
    if path is None:
        for d in (SOURCE.parent, _cache_dir()):
            try:
                path = compile_loop(d)
                break
            except (OSError, RuntimeError):
                continue
    if path is None:
        return None
    lib = ctypes.CDLL(str(path))
    fn = lib.sasa_fixed_step_run
    fn.argtypes = [ctypes.POINTER(Loop), ctypes.c_longlong, ctypes.c_longlong, _vp,
                   ctypes.POINTER(ctypes.c_int)]
    fn.restype = ctypes.c_int
    _LIB = lib
    return lib


def _addr(obj) -> int:
    return ctypes.addressof(obj)


def _ctype(arr) -> int | None:
    t = getattr(arr, "_type_", None)
    return T_REAL if t is ctypes.c_double else T_INT if t is ctypes.c_int else None


class _Unsupported(Exception):
    pass


def _cfunc(call) -> tuple[int, int]:
    """(function pointer, function id) of a :func:`sasa.cosim.master.fast_call` closure."""
    f = getattr(call, "_cfunc", None)
    if f is None:
        raise _Unsupported(getattr(call, "__name__", repr(call)))
    return ctypes.cast(f, _vp).value, FUNCTION_IDS.get(call.__name__, FID_DOSTEP)


class CompiledPlan:
    """A prepared co-simulation as the C loop sees it; :meth:`run_block` runs macro steps."""

    def __init__(self, lib, cosim, jacobi: bool):
        self._fn = lib.sasa_fixed_step_run
        self._keep: list = []          # every ctypes object the C structures point to
        cs = self.cosim = cosim
        self.instances = list(cs.instances)
        index = {id(rt): i for i, rt in enumerate(self.instances)}
        peak_labels = list(cs._peak_values)
        self.peak_labels = peak_labels
        self.peak_int: dict[str, bool] = {}
        slot = {q: i for i, q in enumerate(peak_labels)}
        insts = (Inst * len(self.instances))()
        for i, rt in enumerate(self.instances):
            comp = rt.slave.component
            comp = comp.value if isinstance(comp, ctypes.c_void_p) else comp
            if not comp:
                raise _Unsupported("no component")
            r = insts[i]
            r.component = comp
            r.do_step, _ = _cfunc(rt.do_step)
            r.mult = rt.mult
            groups = (Group * max(len(rt.input_plan), 1))()
            for g, (setter, vrs, vals, n, gather) in enumerate(rt.input_plan):
                ty = _ctype(vals)
                if ty is None or any(_ctype(a) != ty for a, _ in gather):
                    raise _Unsupported("input types")
                src = (_vp * n)(*[_addr(a) for a, _ in gather])
                src_j = (ctypes.c_int * n)(*[j for _, j in gather])
                fn, fid = _cfunc(setter)
                groups[g] = Group(ty, fid, n, _addr(vrs), _addr(vals), fn, _addr(src), _addr(src_j))
                self._keep += [src, src_j, vrs, vals, gather]
            r.n_in, r.in_ = len(rt.input_plan), _addr(groups)
            fetch = (Group * max(len(rt.fetch_plan), 1))()
            for g, (getter, vrs, vals, n) in enumerate(rt.fetch_plan):
                ty = _ctype(vals)
                if ty is None:
                    raise _Unsupported("fetch type")
                fn, fid = _cfunc(getter)
                fetch[g] = Group(ty, fid, n, _addr(vrs), _addr(vals), fn, None, None)
                self._keep += [vrs, vals]
            r.n_fetch, r.fetch = len(rt.fetch_plan), _addr(fetch)
            if rt.real_vals is not None:
                r.real_vals, r.n_real = _addr(rt.real_vals), len(rt.real_vals)
            bounds = (Watch * max(len(rt.bounds), 1))()
            for b, (arr, j, lo, hi, _label) in enumerate(rt.bounds):
                ty = _ctype(arr)
                if ty is None:
                    raise _Unsupported("bound type")
                bounds[b] = Watch(_addr(arr), j, ty, float(lo), float(hi), 0)
            r.n_bounds, r.bounds = len(rt.bounds), _addr(bounds)
            peaks = (Watch * max(len(rt.peaks), 1))()
            for p, (arr, j, label) in enumerate(rt.peaks):
                ty = _ctype(arr)
                if ty is None:
                    raise _Unsupported("peak type")
                peaks[p] = Watch(_addr(arr), j, ty, 0.0, 0.0, slot[label])
                self.peak_int[label] = ty == T_INT
            r.n_peaks, r.peaks = len(rt.peaks), _addr(peaks)
            r.time_spent, r.n_steps = rt.time_spent, rt.n_steps
            self._keep += [groups, fetch, bounds, peaks]
        self.insts = insts
        order = (ctypes.c_int * max(len(cs.order), 1))(*[index[id(rt)] for rt in cs.order])
        n_rec = len(cs._record_plan)
        rec = (Watch * max(n_rec, 1))()
        for c, (arr, j) in enumerate(cs._record_plan):
            ty = _ctype(arr)
            if ty is None:
                raise _Unsupported("record type")
            rec[c] = Watch(_addr(arr), j, ty, 0.0, 0.0, 0)
        self.peak_values = (ctypes.c_double * max(len(peak_labels), 1))(
            *[float(cs._peak_values[q]) for q in peak_labels])
        self._keep += [order, rec]
        self.loop = Loop(jacobi=int(jacobi), n_inst=len(self.instances), inst=_addr(insts),
                         order=_addr(order), n_order=len(cs.order), start=cs.start, h=cs.h,
                         stop=cs.stop, n_steps=cs.n_steps, every=cs.sc.record_every, n_rec=n_rec,
                         rec=_addr(rec), peak_values=_addr(self.peak_values))
        self.block = 1024                               # the master's progress-update period
        self.rows = np.empty((self.block + 1, n_rec + 1))
        self._n_rows = ctypes.c_int(0)

    def run_block(self, k0: int, k_end: int, rows: list) -> tuple[int, int, int, str | None, int]:
        """Run macro steps k0..k_end-1 (at most :attr:`block` of them), append the rows recorded
        to ``rows`` and copy the counters and peaks back. Returns (kind, k, instance index,
        FMI function name, status): kind FAIL_NONE, or the failing step k and what failed
        (FAIL_FMI: a call returned status > fmi2Warning; FAIL_CHECK: Cosimulation.check of that
        instance after step k raises)."""
        L = self.loop
        bad = self._fn(ctypes.byref(L), k0, k_end, self.rows.ctypes.data, ctypes.byref(self._n_rows))
        m = self._n_rows.value
        if m:
            rows.extend(self.rows[:m].tolist())
        self.sync()
        if not bad:
            return FAIL_NONE, k_end, -1, None, 0
        return (L.fail_kind, L.fail_k, L.fail_inst, _FUNCTION_NAMES.get(L.fail_fid),
                L.fail_status)

    def sync(self) -> None:
        """Copy time spent, step counts and peaks back into the master's objects."""
        for rt, r in zip(self.instances, self.insts):
            rt.time_spent, rt.n_steps = r.time_spent, r.n_steps
        pv = self.cosim._peak_values
        for i, q in enumerate(self.peak_labels):
            v = self.peak_values[i]
            if v != pv[q]:
                pv[q] = int(v) if self.peak_int.get(q) else v


def compiled_plan(cosim, alg) -> CompiledPlan | None:
    """The C loop for ``alg`` on the prepared ``cosim``, or None (use the Python loop)."""
    from .algorithm import GaussSeidel, Jacobi

    if type(alg) not in (GaussSeidel, Jacobi):
        return None
    lib = load()
    if lib is None:
        return None
    try:
        return CompiledPlan(lib, cosim, jacobi=type(alg) is Jacobi)
    except _Unsupported:
        return None


def main(argv=None) -> int:
    """Compile the loop (the Makefile's setup runs this); without a compiler say so and go on."""
    import sys

    name = library_name()
    found = next((d / name for d in (SOURCE.parent, _cache_dir()) if (d / name).is_file()), None)
    try:
        path = found or compile_loop()
    except (OSError, RuntimeError) as e:
        print(f"sasa: master loop not compiled ({e}); Gauss-Seidel and Jacobi run in Python",
              file=sys.stderr)
        return 0
    print(f"master loop: {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
