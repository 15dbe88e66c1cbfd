"""The ctypes mirrors of the C tree's headers: the structures, constants and entry points that
:mod:`sasa.stepper_kernel` (plant kernel, ``c/include/stepper_kernel.h``),
:mod:`sasa.closedloop_kernel` (the reference's right-hand side,
``c/include/closedloop_kernel.h``) and
:mod:`sasa.cosim.fixedstep` (master's loop, ``c/loop/fixedstep_loop.h``) declare in Python again.

The headers are the declarations; these tests read them (a small parser of the C subset they use:
typedef'd structs, function-pointer typedefs, prototypes, enums and ``#define`` constants) and
compare each mirror field by field (name, order, type) and each entry point argument by argument.
With a C compiler, the compiler's sizeof and offsetof of every field are compared with ctypes'.
"""
from __future__ import annotations

import ctypes
import re
import subprocess
from dataclasses import dataclass
from pathlib import Path

import pytest

from sasa import closedloop_kernel, stepper_kernel
from sasa.ccompiler import C_DIR, find_compiler
from sasa.cosim import fixedstep

KERNEL_H = C_DIR / "include" / "stepper_kernel.h"
CLOSEDLOOP_H = C_DIR / "include" / "closedloop_kernel.h"
LOOP_H = C_DIR / "loop" / "fixedstep_loop.h"

MIRRORS = {
    KERNEL_H: {"sasa_plant_terms": stepper_kernel.PlantTerms,
               "sasa_step_matrices": stepper_kernel.StepMatrices},
    CLOSEDLOOP_H: {"sasa_closed_loop": closedloop_kernel.ClosedLoop},
    LOOP_H: {"sasa_group": fixedstep.Group, "sasa_watch": fixedstep.Watch,
             "sasa_inst": fixedstep.Inst, "sasa_loop": fixedstep.Loop,
             "sasa_item": fixedstep.Item, "sasa_plan": fixedstep.PassPlan,
             "sasa_pass": fixedstep.Pass, "sasa_state_set": fixedstep.StateSet,
             "sasa_implicit": fixedstep.ImplicitState},
}
"""Each header's structs and the ctypes Structure that mirrors each."""
MODULES = {KERNEL_H: stepper_kernel, CLOSEDLOOP_H: closedloop_kernel, LOOP_H: fixedstep}
"""The module whose SIGNATURES and constants mirror each header."""

_SCALARS = {"int": ctypes.c_int, "unsigned int": ctypes.c_uint, "double": ctypes.c_double,
            "long long": ctypes.c_longlong, "size_t": ctypes.c_size_t, "char": ctypes.c_char}


# ---- the header parser ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Decl:
    """One declarator: ``base`` type (qualifiers dropped), ``depth`` pointer levels, ``length``
    of an array (or None), ``name`` (empty for an unnamed parameter)."""

    name: str
    base: str
    depth: int = 0
    length: int | None = None


@dataclass
class Header:
    structs: dict[str, list[Decl]]
    functions: dict[str, tuple[Decl, list[Decl]]]       # name -> (return type, parameters)
    callbacks: dict[str, tuple[Decl, list[Decl]]]       # function-pointer typedefs
    constants: dict[str, int]


_TYPE_WORDS = {"const", "unsigned", "signed", "long", "short", "int", "char", "double", "void"}


def _declarators(decl: str) -> list[Decl]:
    """``const double *a, *b`` -> the declarators a and b (base type double, depth 1)."""
    tokens = re.findall(r"\w+|\*|\[\d+\]|,", decl)
    k = 0
    while k < len(tokens) and tokens[k] in _TYPE_WORDS:
        k += 1
    if all(t == "const" for t in tokens[:k]):      # a typedef name: one identifier
        k += 1
    base = " ".join(t for t in tokens[:k] if t != "const")
    out, depth, name, length = [], 0, "", None
    for t in tokens[k:] + [","]:
        if t == ",":
            out.append(Decl(name, base, depth, length))
            depth, name, length = 0, "", None
        elif t == "*":
            depth += 1
        elif t.startswith("["):
            length = int(t[1:-1])
        elif t != "const":
            name = t
    return out


def _parameters(text: str) -> list[Decl]:
    text = text.strip()
    if text in ("", "void"):
        return []
    return [_declarators(p)[0] for p in text.split(",")]


def parse_header(path: Path) -> Header:
    """The structs, prototypes, function-pointer typedefs and integer constants of a header."""
    text = re.sub(r"/\*.*?\*/", " ", path.read_text(), flags=re.S)
    text = re.sub(r"//[^\n]*", " ", text)
    constants = {}
    for name, value in re.findall(r"^\s*#\s*define\s+(\w+)\s+\(?\s*(-?\d+)\s*\)?\s*$", text, re.M):
        constants[name] = int(value)
    text = re.sub(r"^\s*#[^\n]*", " ", text, flags=re.M)
    for body in re.findall(r"\benum\s*\{(.*?)\}\s*;", text, re.S):
        value = -1
        for item in body.split(","):
            if item.strip():
                name, _, v = item.partition("=")
                value = int(v) if v.strip() else value + 1
                constants[name.strip()] = value
    text = re.sub(r"\benum\s*\{.*?\}\s*;", " ", text, flags=re.S)
    structs = {}
    for body, name in re.findall(r"typedef\s+struct\s*\{(.*?)\}\s*(\w+)\s*;", text, re.S):
        structs[name] = [d for decl in body.split(";") if decl.strip() for d in _declarators(decl)]
    text = re.sub(r"typedef\s+struct\s*\{.*?\}\s*\w+\s*;", " ", text, flags=re.S)
    callbacks = {}
    for ret, name, params in re.findall(r"typedef\s+([^;(]+?)\(\s*\*\s*(\w+)\s*\)\s*\(([^)]*)\)\s*;",
                                        text):
        callbacks[name] = (_declarators(ret)[0], _parameters(params))
    text = re.sub(r"typedef[^;]*;", " ", text)
    functions = {}
    for ret, name, params in re.findall(r"([\w\s\*]+?)\b(\w+)\s*\(([^)]*)\)\s*;", text):
        functions[name] = (_declarators(ret)[0], _parameters(params))
    return Header(structs, functions, callbacks, constants)


# ---- comparing a ctypes type with a declaration ----------------------------------------------------
def mismatch(ctype, decl: Decl, header: Header, mirrors: dict) -> str | None:
    """Why ``ctype`` (None: void) does not mirror ``decl``, or None if it does."""
    want = f"{decl.base}{'*' * decl.depth}{f'[{decl.length}]' if decl.length else ''}"
    if decl.length is not None:
        if not (isinstance(ctype, type) and issubclass(ctype, ctypes.Array)) \
                or ctype._length_ != decl.length:
            return f"{ctype} for {want}"
        return mismatch(ctype._type_, Decl(decl.name, decl.base, decl.depth), header, mirrors)
    if decl.base == "void" and decl.depth == 0:
        return None if ctype is None else f"{ctype} for void"
    if decl.depth == 0 and decl.base in header.callbacks:
        if ctype is ctypes.c_void_p:
            return None
        ret, params = header.callbacks[decl.base]
        if not (isinstance(ctype, type) and issubclass(ctype, ctypes._CFuncPtr)):
            return f"{ctype} for the function pointer {decl.base}"
        return _signature_mismatch(ctype._restype_, list(ctype._argtypes_), ret, params, header,
                                   mirrors)
    if decl.depth > 0:
        if ctype is ctypes.c_void_p:
            return None                                  # an untyped pointer passes any pointer
        if not (isinstance(ctype, type) and issubclass(ctype, ctypes._Pointer)):
            return f"{ctype} for {want}"
        return mismatch(ctype._type_, Decl(decl.name, decl.base, decl.depth - 1), header, mirrors)
    if decl.base in mirrors:
        return None if ctype is mirrors[decl.base] else f"{ctype} for {want}"
    if decl.base not in _SCALARS:
        return f"unknown C type {want}"
    return None if ctype is _SCALARS[decl.base] else f"{ctype} for {want}"


def _signature_mismatch(restype, argtypes, ret: Decl, params: list[Decl], header, mirrors):
    problems = []
    if (p := mismatch(restype, ret, header, mirrors)) is not None:
        problems.append(f"returns {p}")
    if len(argtypes) != len(params):
        problems.append(f"{len(argtypes)} argtypes for {len(params)} parameters")
    else:
        for i, (a, d) in enumerate(zip(argtypes, params)):
            if (p := mismatch(a, d, header, mirrors)) is not None:
                problems.append(f"parameter {i} ({d.name}): {p}")
    return "; ".join(problems) or None


def struct_problems(cls, fields: list[Decl], header: Header, mirrors: dict) -> list[str]:
    """Each difference between a ctypes Structure and the struct's fields (names without the
    trailing underscore that a Python keyword needs)."""
    names = [name.rstrip("_") for name, *_ in cls._fields_]
    if names != [d.name for d in fields]:
        return [f"fields {names}, header {[d.name for d in fields]}"]
    return [f"{d.name}: {p}" for (_, ctype, *_), d in zip(cls._fields_, fields)
            if (p := mismatch(ctype, d, header, mirrors)) is not None]


HEADERS = [KERNEL_H, CLOSEDLOOP_H, LOOP_H]


@pytest.fixture(scope="module", params=HEADERS, ids=lambda p: p.name)
def header(request):
    return request.param, parse_header(request.param)


def test_the_parser_reads_the_declarations():
    """Known facts of the headers, as written there."""
    k = parse_header(KERNEL_H)
    assert [d.name for d in k.structs["sasa_plant_terms"]][:3] == ["n", "p", "clamped"]
    assert k.structs["sasa_plant_terms"][3] == Decl("S", "double", 1)
    assert [d.name for d in k.structs["sasa_step_matrices"]] == \
        ["E", "E2", "Q2", "F1", "F2", "F3", "P1", "P2"]
    assert set(k.functions) == {"sasa_plant_substeps", "sasa_plant_substeps_t"}
    ret, params = k.functions["sasa_plant_substeps"]
    assert ret == Decl("", "int") and params[0] == Decl("t", "sasa_plant_terms", 1)
    assert params[-1] == Decl("y", "double", 1) and len(params) == 8
    loop = parse_header(LOOP_H)
    assert loop.constants["FID_DOSTEP"] == -1 and loop.constants["IF_LEVEL"] == 7
    assert Decl("fns", "void", 2, 3) in loop.structs["sasa_state_set"]
    assert Decl("hist_t", "double", 0, 3) in loop.structs["sasa_implicit"]
    assert Decl("prev_saved", "void", 2) in loop.structs["sasa_implicit"]
    assert loop.callbacks["sasa_callback"] == (Decl("", "int"),
                                              [Decl("what", "int"), Decl("h", "double")])
    assert set(loop.functions) == {"sasa_fixed_step_run", "sasa_count_and_check", "sasa_states",
                                   "sasa_copy_blocks", "sasa_record_row", "sasa_implicit_pass",
                                   "sasa_implicit_step"}


def test_every_struct_of_the_header_has_its_mirror(header):
    path, h = header
    assert set(h.structs) == set(MIRRORS[path])


def test_each_mirror_has_the_fields_of_its_struct(header):
    path, h = header
    problems = {name: struct_problems(cls, h.structs[name], h, MIRRORS[path])
                for name, cls in MIRRORS[path].items()}
    assert not {k: v for k, v in problems.items() if v}


def test_each_signature_is_the_prototype_of_the_header(header):
    """Every entry point Python declares is in the header with the same return and parameter
    types; the loop's and the closed loop's headers declare no entry point that Python does not
    set up (the kernel's
    header also declares the native plant's sasa_plant_substeps_t, which Python never calls)."""
    path, h = header
    signatures = MODULES[path].SIGNATURES
    assert set(signatures) <= set(h.functions)
    if path in (LOOP_H, CLOSEDLOOP_H):
        assert set(signatures) == set(h.functions)
    problems = {name: _signature_mismatch(restype, argtypes, *h.functions[name], h, MIRRORS[path])
                for name, (restype, argtypes) in signatures.items()}
    assert not {k: v for k, v in problems.items() if v}


def test_the_constants_are_those_of_the_header():
    h = parse_header(LOOP_H)
    assert h.constants
    for name, value in h.constants.items():
        assert getattr(fixedstep, name) == value, name


def test_a_changed_mirror_is_caught():
    """The comparison fails for a swapped field, a wrong scalar type, a wrong pointee, a wrong
    array length and a wrong argument count."""
    h = parse_header(LOOP_H)
    mirrors = MIRRORS[LOOP_H]

    class Swapped(ctypes.Structure):
        _fields_ = [(n, t) for n, t in fixedstep.Watch._fields_]
        _fields_[1], _fields_[2] = _fields_[2], _fields_[1]

    class Narrow(ctypes.Structure):
        _fields_ = [(n, ctypes.c_int if n == "n_steps" else t) for n, t in fixedstep.Inst._fields_]

    class WrongPointee(ctypes.Structure):
        _fields_ = [(n, ctypes.POINTER(ctypes.c_int) if n == "vrs" else t)
                    for n, t in fixedstep.Group._fields_]

    class ShortArray(ctypes.Structure):
        _fields_ = [(n, ctypes.c_void_p * 2 if n == "fns" else t)
                    for n, t in fixedstep.StateSet._fields_]

    assert struct_problems(Swapped, h.structs["sasa_watch"], h, mirrors)
    assert struct_problems(Narrow, h.structs["sasa_inst"], h, mirrors)
    assert struct_problems(WrongPointee, h.structs["sasa_group"], h, mirrors)
    assert struct_problems(ShortArray, h.structs["sasa_state_set"], h, mirrors)
    restype, argtypes = fixedstep.SIGNATURES["sasa_record_row"]
    assert _signature_mismatch(restype, argtypes[:-1], *h.functions["sasa_record_row"], h, mirrors)
    assert _signature_mismatch(ctypes.c_int, argtypes, *h.functions["sasa_record_row"], h, mirrors)


@pytest.mark.skipif(find_compiler() is None, reason="no C compiler")
def test_the_compiler_lays_out_each_struct_as_ctypes_does(header, tmp_path):
    """sizeof of every struct and offsetof of every field, from the compiler, equal ctypes'."""
    path, h = header
    lines = ["#include <stddef.h>", "#include <stdio.h>", f'#include "{path.name}"',
             "int main(void) {"]
    for name, fields in h.structs.items():
        lines.append(f'    printf("{name} %zu\\n", sizeof({name}));')
        for d in fields:
            lines.append(f'    printf("{name}.{d.name} %zu\\n", offsetof({name}, {d.name}));')
    lines += ["    return 0;", "}"]
    (tmp_path / "layout.c").write_text("\n".join(lines) + "\n")
    subprocess.run([*find_compiler(), "-std=c99", "-I", str(path.parent), "layout.c", "-o",
                    "layout"], cwd=tmp_path, check=True)
    compiled = dict(line.rsplit(" ", 1) for line in
                    subprocess.run([str(tmp_path / "layout")], capture_output=True, text=True,
                                   check=True).stdout.splitlines())
    mirrored = {}
    for name, cls in MIRRORS[path].items():
        mirrored[name] = str(ctypes.sizeof(cls))
        for field, *_ in cls._fields_:
            mirrored[f"{name}.{field.rstrip('_')}"] = str(getattr(cls, field).offset)
    assert compiled == mirrored
