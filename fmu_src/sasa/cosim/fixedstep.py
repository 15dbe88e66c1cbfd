"""The compiled inner loop of the Gauss-Seidel and Jacobi algorithms and of the implicit one
(``sasa/c/loop/fixedstep_loop.c``), via ctypes.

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

For the implicit algorithm (:mod:`sasa.cosim.implicit`): :func:`implicit_pass` (one pass),
:func:`state_batch` (FMU-state calls of several instances), :func:`compiled_checks` (the
end-of-step counts and checks) and :func:`implicit_steps` (the whole macro step, with callbacks
into the algorithm for the Newton update and a new Jacobian's inverse), under the same conditions.

``sasa/c/loop/fixedstep_loop.h`` declares the structures, constants and entry points that this
module mirrors with ctypes (the Structure classes, the constants, :data:`SIGNATURES`;
tests/test_ctypes_mirrors.py compares them with the header). The library is named after a hash of
the C source and its header (``_fixedstep_loop-<hash>.so`` beside it, or in ``$SASA_CACHE_DIR``,
default ``~/.cache/sasa``) and compiled on first use when missing.
"""
from __future__ import annotations

import ctypes
from pathlib import Path
from typing import NoReturn

import numpy as np

from .. import ccompiler

__all__ = ["load", "compiled_plan", "CompiledPlan", "implicit_pass", "ImplicitPass", "implicit_steps",
           "ImplicitSteps", "FUNCTION_IDS"]

SOURCE = ccompiler.C_DIR / "loop" / "fixedstep_loop.c"
CFLAGS = ("-O2", "-std=c99", "-D_POSIX_C_SOURCE=199309L", "-ffp-contract=off", "-shared", "-fPIC")

T_REAL, T_INT = 0, 1
FAIL_NONE, FAIL_FMI, FAIL_CHECK = 0, 1, 2
FID_DOSTEP = -1
FUNCTION_IDS = {"fmi2SetReal": 0, "fmi2SetInteger": 1, "fmi2SetBoolean": 2,
                "fmi2GetReal": 3, "fmi2GetInteger": 4, "fmi2GetBoolean": 5,
                "fmi2SetRealInputDerivatives": 6}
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


SIGNATURES = {
    "sasa_fixed_step_run": (ctypes.c_int, [ctypes.POINTER(Loop), ctypes.c_longlong,
                                           ctypes.c_longlong, _vp, ctypes.POINTER(ctypes.c_int)]),
    "sasa_count_and_check": (ctypes.c_int, [ctypes.POINTER(Loop)]),
    "sasa_states": (ctypes.c_int, [ctypes.c_int, ctypes.c_int, _vp, _vp, _vp,
                                   ctypes.POINTER(ctypes.c_int)]),
    "sasa_copy_blocks": (None, [ctypes.c_int, _vp, _vp, _vp]),
    "sasa_record_row": (None, [ctypes.POINTER(Loop), ctypes.c_double, _vp]),
    "sasa_implicit_pass": (ctypes.c_int, [_vp, ctypes.c_double, ctypes.c_double, _vp, ctypes.c_int,
                                          _vp]),
    "sasa_implicit_step": (ctypes.c_int, [_vp, ctypes.c_double, ctypes.c_double]),
}
"""The loop's entry points: (restype, argtypes) of each, as declared in ``fixedstep_loop.h``."""


def library_name() -> str:
    return ccompiler.library_name(SOURCE, "fixedstep_loop")


_LIBRARY = ccompiler.Library(SOURCE, "fixedstep_loop", CFLAGS, "the master's loop", SIGNATURES,
                            "SASA_NO_LOOP")


def load() -> ctypes.CDLL | None:
    """The loop library (compiled on first use if needed), or None: the Python loop."""
    return _LIBRARY.load()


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


def _component(rt) -> int:
    comp = rt.slave.component
    comp = comp.value if isinstance(comp, ctypes.c_void_p) else comp
    if not comp:
        raise _Unsupported("no component")
    return comp


def _fill_inst(r: Inst, rt, keep: list, slot: dict | None = None,
               peak_int: dict | None = None) -> None:
    """The C view of a RuntimeInstance: component, doStep, input and fetch plans, the checks."""
    r.component = _component(rt)
    r.do_step, _ = _cfunc(rt.do_step)
    r.mult = rt.mult
    r.n_in, r.in_ = len(rt.input_plan), _addr(_input_groups(rt.input_plan, keep))
    fetch = (Group * max(len(rt.fetch_plan), 1))()
    for g, (getter, vrs, vals, n) in enumerate(rt.fetch_plan):
        ty = _ctype(vals)
        if ty is None:
            raise _Unsupported("fetch type")
        fn, fid = _cfunc(getter)
        fetch[g] = Group(ty, fid, n, _addr(vrs), _addr(vals), fn, None, None)
        keep += [vrs, vals]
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
    if slot is not None:
        for p, (arr, j, label) in enumerate(rt.peaks):
            ty = _ctype(arr)
            if ty is None:
                raise _Unsupported("peak type")
            peaks[p] = Watch(_addr(arr), j, ty, 0.0, 0.0, slot[label])
            peak_int[label] = ty == T_INT
        r.n_peaks = len(rt.peaks)
    r.peaks = _addr(peaks)
    r.time_spent, r.n_steps = rt.time_spent, rt.n_steps
    keep += [fetch, bounds, peaks]


def _input_groups(input_plan: list, keep: list):
    """The C groups of RuntimeInstance.input_plan entries (setter, vrs, vals, n, gather)."""
    groups = (Group * max(len(input_plan), 1))()
    for g, (setter, vrs, vals, n, gather) in enumerate(input_plan):
        ty = _ctype(vals)
        if ty is None or any(_ctype(a) != ty for a, _ in gather):
            raise _Unsupported("input types")
        src = (_vp * n)(*[_addr(a) for a, _ in gather])
        src_j = (ctypes.c_int * n)(*[j for _, j in gather])
        fn, fid = _cfunc(setter)
        groups[g] = Group(ty, fid, n, _addr(vrs), _addr(vals), fn, _addr(src), _addr(src_j))
        keep += [src, src_j, vrs, vals, gather]
    keep.append(groups)
    return groups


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
            _fill_inst(insts[i], rt, self._keep, slot, self.peak_int)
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
        self._check = lib.sasa_count_and_check
        self._lref = ctypes.byref(self.loop)
        self._record = lib.sasa_record_row
        self._row = np.empty(n_rec + 1)
        self._row_p = self._row.ctypes.data

    def row(self, t: float) -> list[float]:
        """Cosimulation._row in C: [t, the recorded values] (Integer values as floats)."""
        self._record(self._lref, t, self._row_p)
        return self._row.tolist()

    def count_and_check(self) -> int:
        """After a macro step of the implicit algorithm: each instance's step counted and its
        check (in the Gauss-Seidel order); the index (in :attr:`instances`) of the first whose
        check fails, or -1. Counts and peaks stay in C until :meth:`sync`."""
        return self._check(self._lref)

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
    return _LIBRARY.setup("master loop", "Gauss-Seidel and Jacobi run in Python")


if __name__ == "__main__":
    raise SystemExit(main())


# ----------------------------------------------------------------------------------------------
# the implicit algorithm's pass


class Item(ctypes.Structure):
    _fields_ = [("src", _vp), ("prev", _vp), ("j", ctypes.c_int), ("tz", ctypes.c_int),
                ("ri", ctypes.c_int)]


class PassPlan(ctypes.Structure):
    _fields_ = [("r", _vp), ("affected", ctypes.c_int), ("feedthrough", ctypes.c_int),
                ("deriv", ctypes.c_int), ("n", ctypes.c_int), ("nr", ctypes.c_int),
                ("items", _vp), ("vrs", _vp), ("vrs_all", _vp), ("held", _vp), ("end", _vp),
                ("dvrs", _vp), ("orders", _vp), ("dvals", _vp), ("set_real", _vp),
                ("set_deriv", _vp), ("n_other", ctypes.c_int), ("other", _vp)]


class Pass(ctypes.Structure):
    _fields_ = [("n_plans", ctypes.c_int), ("plans", _vp), ("nz", ctypes.c_int),
                ("tear_src", _vp), ("tear_j", _vp), ("theta", ctypes.c_double),
                ("fail_plan", ctypes.c_int), ("fail_fid", ctypes.c_int),
                ("fail_status", ctypes.c_int)]


class ImplicitPass:
    """:meth:`sasa.cosim.implicit.Implicit._pass` in C (``sasa_implicit_pass``): call it with
    (t, h, z, first) for the residual r = z - source(t + h), a new float64 array. ``prev``: the
    algorithm's values at t_k per instance name (ctypes double arrays it updates in place)."""

    def __init__(self, lib, alg, prev: dict):
        self._fn = lib.sasa_implicit_pass
        self._keep: list = []
        cs = self.cosim = alg.cosim
        plans = alg.plans
        insts = (Inst * len(plans))()
        cplans = (PassPlan * len(plans))()
        self.rts = [p.rt for p in plans]
        for q, p in enumerate(plans):
            rt = p.rt
            _fill_inst(insts[q], rt, self._keep)
            cp = cplans[q]
            cp.r = _addr(insts[q])
            cp.affected, cp.feedthrough, cp.deriv = int(p.affected), int(p.feedthrough), int(p.deriv)
            cp.n, cp.nr = p.n, p.nr
            items = (Item * max(p.n, 1))()
            for i, (_, src_vals, j, src_name, tz, ri) in enumerate(p.items):
                items[i] = Item(_addr(src_vals), _addr(prev[src_name]), j, tz, ri)
            cp.items = _addr(items)
            cp.vrs, cp.held, cp.end = _addr(p.vrs), _addr(p.held), _addr(p.end)
            if p.deriv:
                cp.dvrs, cp.orders, cp.dvals = _addr(p.dvrs), _addr(p.orders), _addr(p.dvals)
                cp.set_deriv, _ = _cfunc(rt.set_input_derivatives)
            else:
                cp.vrs_all = _addr(p.vrs_all)
            cp.set_real, _ = _cfunc(rt.set_real)
            cp.n_other, cp.other = len(p.other), _addr(_input_groups(p.other, self._keep))
            self._keep += [items, p]
        nz = alg.nz
        tear_src = (_vp * max(nz, 1))(*[_addr(src.fetch_vals["Real"]) for src, _ in alg.tear])
        tear_j = (ctypes.c_int * max(nz, 1))(*[j for _, j in alg.tear])
        self._keep += [tear_src, tear_j]
        self.insts, self.cplans = insts, cplans
        self.P = Pass(n_plans=len(plans), plans=_addr(cplans), nz=nz, tear_src=_addr(tear_src),
                      tear_j=_addr(tear_j), theta=alg.theta)
        self._pref = ctypes.byref(self.P)
        self.z = np.zeros(max(nz, 1))
        self.r = np.zeros(max(nz, 1))
        self._zp, self._rp = self.z.ctypes.data, self.r.ctypes.data
        self.nz = nz

    def __call__(self, t: float, h: float, z: np.ndarray, first: bool = False) -> np.ndarray:
        nz = self.nz
        if nz:
            self.z[:nz] = z
        bad = self._fn(self._pref, t, h, self._zp, first, self._rp)
        if bad:
            self.sync()
            from fmpy.fmi1 import FMICallException
            P = self.P
            self.cosim.current = self.rts[P.fail_plan]
            raise FMICallException(function=_FUNCTION_NAMES.get(P.fail_fid), status=P.fail_status)
        return self.r[:nz].copy()

    def sync(self) -> None:
        """Copy the time spent in each instance's calls back (the C pass counts it)."""
        for rt, r in zip(self.rts, self.insts):
            rt.time_spent = r.time_spent


def implicit_pass(alg, prev: dict) -> ImplicitPass | None:
    """The C pass for an :class:`sasa.cosim.implicit.Implicit` algorithm, or None (its Python pass)."""
    lib = load()
    if lib is None:
        return None
    try:
        return ImplicitPass(lib, alg, prev)
    except _Unsupported:
        return None


def compiled_checks(cosim) -> CompiledPlan | None:
    """A :class:`CompiledPlan` of a prepared co-simulation used only for
    :meth:`CompiledPlan.count_and_check` (the implicit algorithm's end of step), or None."""
    lib = load()
    if lib is None:
        return None
    try:
        return CompiledPlan(lib, cosim, jacobi=False)
    except _Unsupported:
        return None


_STATE_FUNCTIONS = ("fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate")


class StateBatch:
    """fmi2GetFMUstate / fmi2SetFMUstate / fmi2FreeFMUstate of several instances in one C call
    each, in the instances' order (what FMPy's getFMUstate... do one by one: a fresh state per
    get, FMICallException above fmi2Warning; a failing set names its instance)."""

    def __init__(self, lib, cosim, rts: list):
        self._fn = lib.sasa_states
        self.cosim, self.rts, self.n = cosim, list(rts), len(rts)
        n = max(self.n, 1)
        self.comps = (_vp * n)(*[_component(rt) for rt in rts])
        self.fns = []
        for name in _STATE_FUNCTIONS:
            ptrs = []
            for rt in rts:
                funcs = getattr(rt.slave, "_functions", None)
                if (not funcs or name not in funcs
                        or getattr(rt.slave, "fmiCallLogger", None) is not None):
                    raise _Unsupported(name)
                ptrs.append(ctypes.cast(funcs[name], _vp).value)
            self.fns.append((_vp * n)(*ptrs))
        self._status = ctypes.c_int(0)
        self._sref = ctypes.byref(self._status)
        self._arr = _vp * n

    def _call(self, what: int, states) -> None:
        i = self._fn(what, self.n, self.fns[what], self.comps, states, self._sref)
        if i >= 0:
            from fmpy.fmi1 import FMICallException
            if what == 1:
                self.cosim.current = self.rts[i]
            raise FMICallException(function=_STATE_FUNCTIONS[what], status=self._status.value)

    def save(self):
        states = self._arr()
        self._call(0, states)
        return states

    def restore(self, states) -> None:
        self._call(1, states)
        self.cosim.current = None

    def free(self, states) -> None:
        self._call(2, states)


class BlockCopy:
    """Copy several ctypes arrays into others in one C call (``pairs``: (dst, src, bytes))."""

    def __init__(self, lib, pairs: list):
        n = max(len(pairs), 1)
        self._fn, self.n = lib.sasa_copy_blocks, len(pairs)
        self.dst = (_vp * n)(*[_addr(d) for d, _, _ in pairs])
        self.src = (_vp * n)(*[_addr(s) for _, s, _ in pairs])
        self.size = (ctypes.c_size_t * n)(*[b for _, _, b in pairs])
        self._keep = pairs

    def __call__(self) -> None:
        self._fn(self.n, self.dst, self.src, self.size)


def state_batch(cosim, rts: list) -> StateBatch | None:
    lib = load()
    if lib is None:
        return None
    try:
        return StateBatch(lib, cosim, rts)
    except _Unsupported:
        return None


def block_copy(pairs: list) -> BlockCopy | None:
    lib = load()
    return BlockCopy(lib, pairs) if lib is not None else None


# ----------------------------------------------------------------------------------------------
# the implicit algorithm's whole macro step

_CALLBACK = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_int, ctypes.c_double)
CB_HAS_JACOBIAN, CB_NEWTON, CB_INVERT = 0, 1, 2
IF_PASS, IF_STATES, IF_NO_CONVERGENCE, IF_CALLBACK, IF_FETCH, IF_CHECK, IF_LEVEL = range(1, 8)


class StateSet(ctypes.Structure):
    _fields_ = [("n", ctypes.c_int), ("fns", _vp * 3), ("comps", _vp), ("states", _vp)]


class ImplicitState(ctypes.Structure):
    _fields_ = [("pass_", _vp), ("checks", _vp), ("nz", ctypes.c_int), ("adaptive", ctypes.c_int),
                ("predictor", ctypes.c_int), ("max_iter", ctypes.c_int),
                ("max_level", ctypes.c_int), ("tol", ctypes.c_double),
                ("v_tol", ctypes.c_double), ("fd_step", ctypes.c_double),
                ("rolled", StateSet), ("all", StateSet),
                ("z", _vp), ("r", _vp), ("zn", _vp), ("J", _vp), ("rr", _vp), ("zz", _vp),
                ("rj", _vp), ("n_hist", ctypes.c_int), ("hist_t", ctypes.c_double * 3),
                ("hist_z", _vp), ("saved_n_hist", ctypes.c_int),
                ("saved_hist_t", ctypes.c_double * 3), ("saved_hist_z", _vp),
                ("n_prev", ctypes.c_int), ("prev", _vp), ("prev_src", _vp), ("prev_saved", _vp),
                ("prev_size", _vp), ("level", ctypes.c_int), ("cb", _CALLBACK),
                ("passes", ctypes.c_longlong), ("newton", ctypes.c_longlong),
                ("rollbacks", ctypes.c_longlong), ("accepted_first", ctypes.c_longlong),
                ("substeps", ctypes.c_longlong), ("rejected", ctypes.c_longlong),
                ("max_residual", ctypes.c_double), ("finest_level", ctypes.c_int),
                ("fail_kind", ctypes.c_int), ("fail_what", ctypes.c_int),
                ("fail_set", ctypes.c_int), ("fail_index", ctypes.c_int),
                ("fail_status", ctypes.c_int), ("fail_t", ctypes.c_double),
                ("fail_rn", ctypes.c_double)]


_COUNTERS = ("passes", "newton", "rollbacks", "accepted_first", "substeps", "rejected")


def _state_set(batch: StateBatch, keep: list) -> StateSet:
    """The C view of a :class:`StateBatch` with its own slots for the states."""
    slots = batch._arr()
    keep.append(slots)
    return StateSet(batch.n, (_vp * 3)(*[_addr(f) for f in batch.fns]), _addr(batch.comps),
                    _addr(slots))


class ImplicitSteps:
    """:meth:`sasa.cosim.implicit.Implicit.step` in C (``sasa_implicit_step``): the whole macro
    step (adaptive substeps, prediction, passes, Newton, FMU-state rollback, the end-of-step
    counts and checks). Call it with (t0, t1): the instance index whose check failed, or -1; an
    FMI, convergence or Python failure raises what the Python step raises. The Newton update and
    the inverse of a new Jacobian are the algorithm's (``alg.newton_update``, ``alg.new_inverse``),
    called back from C; the counters, level and history stay in C until :meth:`sync`."""

    def __init__(self, lib, alg, cpass: ImplicitPass, checks: CompiledPlan, rolled: StateBatch,
                 every: StateBatch, copy_prev: BlockCopy):
        self._fn = lib.sasa_implicit_step
        self.alg, self.cosim, self.checks = alg, alg.cosim, checks
        self.batches = (rolled, every)
        self.cpass = cpass
        nz = self.nz = alg.nz
        sizes = {"z": nz, "r": nz, "zn": nz, "J": nz * nz, "rr": nz, "zz": nz, "rj": nz,
                 "hist_z": 3 * nz, "saved_hist_z": 3 * nz}     # the C buffers, float64
        self.buf = {k: np.zeros(n) for k, n in sizes.items()}
        self.z, self.r, self.zn = self.buf["z"], self.buf["r"], self.buf["zn"]
        self.J = self.buf["J"].reshape(nz, nz)
        self.prev_saved = [(ctypes.c_char * size)() for size in copy_prev.size[:copy_prev.n]]
        prev_saved = (_vp * max(copy_prev.n, 1))(*[_addr(b) for b in self.prev_saved])
        self._cb = _CALLBACK(self._callback)
        self._error: BaseException | None = None
        self._keep: list = [cpass, checks, rolled, every, copy_prev, prev_saved]
        S = self.S = ImplicitState(
            pass_=_addr(cpass.P), checks=_addr(checks.loop), nz=nz, adaptive=int(alg.adaptive),
            predictor=alg.predictor, max_iter=alg.max_iter, max_level=alg.max_level, tol=alg.tol,
            v_tol=alg.v_tol, fd_step=alg.fd_step, rolled=_state_set(rolled, self._keep),
            all=_state_set(every, self._keep), n_prev=copy_prev.n, prev=_addr(copy_prev.dst),
            prev_src=_addr(copy_prev.src), prev_saved=_addr(prev_saved),
            prev_size=_addr(copy_prev.size), level=alg.level, cb=self._cb,
            max_residual=alg.stats["max_residual"], finest_level=alg.stats["finest_level"],
            **{k: v.ctypes.data for k, v in self.buf.items()})
        self.load_history(alg.history)
        self._sref = ctypes.byref(S)

    def load_history(self, history: list) -> None:
        """The accepted (t, z, z as floats) into C (the last three)."""
        S, hz = self.S, self.buf["hist_z"]
        S.n_hist = len(history)
        for i, (t, _, z) in enumerate(history):
            S.hist_t[i] = t
            hz[i * self.nz:(i + 1) * self.nz] = z

    def _callback(self, what: int, h: float) -> int:
        """What C asks Python for: CB_HAS_JACOBIAN whether the algorithm has an interface
        Jacobian for a substep of h (1 or 0), CB_NEWTON the Newton update zn = z - Jinv @ r,
        CB_INVERT the inverse of the new Jacobian J. -1 if Python raised (re-raised after the C
        step returns)."""
        try:
            if what == CB_HAS_JACOBIAN:
                return int(self.alg.has_jacobian(h))
            if what == CB_NEWTON:
                self.alg.newton_update(h, self.z, self.r, self.zn)
            else:
                self.alg.new_inverse(h, self.J)
            return 0
        except BaseException as e:     # noqa: BLE001 (raised again in __call__)
            self._error = e
            return -1

    def __call__(self, t0: float, t1: float) -> int:
        """The macro step [t0, t1]: -1, or the index (in the checks' instances) whose check failed."""
        if not self._fn(self._sref, t0, t1):
            return -1
        S = self.S
        if S.fail_kind == IF_CHECK:
            return S.fail_index
        self._raise(S)

    def _raise(self, S: ImplicitState) -> NoReturn:
        """Raise what the Python step raises at the failure C reports."""
        from fmpy.fmi1 import FMICallException

        from ..errors import InternalError, RunFailure
        kind, cs = S.fail_kind, self.cosim
        if kind == IF_CALLBACK:
            e, self._error = self._error, None
            raise e
        if kind == IF_PASS:
            P = self.cpass.P
            cs.current = self.cpass.rts[P.fail_plan]
            raise FMICallException(function=_FUNCTION_NAMES.get(P.fail_fid), status=P.fail_status)
        if kind == IF_STATES:
            if S.fail_what == 1:
                cs.current = self.batches[S.fail_set].rts[S.fail_index]
            raise FMICallException(function=_STATE_FUNCTIONS[S.fail_what], status=S.fail_status)
        if kind == IF_FETCH:
            raise FMICallException(function=_FUNCTION_NAMES.get(S.fail_what), status=S.fail_status)
        if kind == IF_NO_CONVERGENCE:
            a = self.alg
            raise RunFailure(None, S.fail_t, f"implicit coupling did not converge in {a.max_iter} "
                             f"iterations (max |r| = {S.fail_rn:.3e} > tol = {a.tol:g})")
        if kind == IF_LEVEL:
            raise OverflowError("cannot convert float infinity to integer")
        raise InternalError(f"sasa_implicit_step failed: fail_kind = {kind} (allowed: the IF_* codes)")

    def sync(self) -> None:
        """The counters, level and history kept in C into the algorithm's objects."""
        S, st, alg = self.S, self.alg.stats, self.alg
        for k in _COUNTERS:
            st[k] += getattr(S, k)
            setattr(S, k, 0)
        st["max_residual"], st["finest_level"] = S.max_residual, S.finest_level
        alg.level = S.level
        hz = self.buf["hist_z"]
        alg.history = [(S.hist_t[i], hz[i * self.nz:(i + 1) * self.nz].copy(),
                        hz[i * self.nz:(i + 1) * self.nz].tolist()) for i in range(S.n_hist)]


def implicit_steps(alg, cpass: ImplicitPass | None, checks: CompiledPlan | None,
                   rolled: StateBatch | None, every: StateBatch | None,
                   copy_prev: BlockCopy | None) -> ImplicitSteps | None:
    """The C macro step of an :class:`sasa.cosim.implicit.Implicit` algorithm with tear values
    from its compiled pass, checks, FMU-state batches (rolled-back instances, every instance)
    and snapshot copy; None (its Python step) when one of them is missing."""
    lib = load()
    if lib is None or alg.nz == 0 or None in (cpass, checks, rolled, every, copy_prev):
        return None
    return ImplicitSteps(lib, alg, cpass, checks, rolled, every, copy_prev)
