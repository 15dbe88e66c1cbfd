"""Build the native (C) FMUs: no Python at run time.

Everything an FMU declares comes from the interface descriptions of the registry
(:mod:`sasa.fmi.registry`, the same ones the pythonfmu FMUs use): this module generates, per
component,

* ``config.h``: sizes, the value-reference enum and the ``ModelData`` struct (one field per
  variable, an array per indexed group): the same for FMI 2.0 and 3.0, so that the two versions
  share the objects of every unit but the layer and the variable table;
* ``variables.c``: the variable table (name, type, causality, start value, parameter range and
  its text for error messages, the rate input of an input), the FMI 3.0 array layout and the
  instantiation token;
* ``modelDescription.xml``: written like pythonfmu's and passed through the same post-processing
  (:func:`sasa.fmi.build.postprocess_model_description`), with <SourceFiles> for FMI 2.0.

The hand-written C sources are in the package's C tree (:data:`sasa.ccompiler.C_DIR`): the
shared FMI layers (``fmu/fmi2_layer.c``, ``fmu/fmi3_layer.c``), the common guards
(``fmu/sasa_common.c``), the shared headers (``include/``) and the model files each registry
entry names (:attr:`sasa.fmi.registry.Component.c_sources`, paths in the C tree, mostly
``models/``). Each FMU carries them side by side in ``sources/`` under their file names (no FMI
headers: they are compiled against FMPy's ``c-code/``); the binary is built with the system C
compiler, ``-O3`` (see :data:`OPT`), linked to libm only.

Command line: ``python -m sasa.fmi.cbuild [--out build/native] [--N 4] [--n 2] [--M 6]``.
"""
from __future__ import annotations

import argparse
import hashlib
import math
import os
import re
import subprocess
import sys
import tempfile
import uuid
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from ..ccompiler import C_DIR, NO_COMPILER
from ..errors import BuildError, InvalidValue
from ..files import atomic_write
from .interface import Interface, fmi3_variables, rate_input_name
from .registry import C_HOOKS, COMPONENTS, interface

INCLUDED = {"kernel/stepper_kernel.c": "stepper_kernel.inc"}
"""C files of the tree that a model file includes rather than compiles (the plant's substep loop,
included by ``models/plant_kernel.c``): shipped under these names, so an importer that compiles
every ``sources/*.c`` does not compile them twice."""

COMMON = ["include/sasa_model.h", "fmu/sasa_common.c"]
"""The C sources of every native FMU (paths in the C tree)."""
LAYERS = {2: ["fmu/fmi2_layer.c"], 3: ["fmu/fmi3_layer.c"]}
"""The FMI layer of each FMI version."""
NATIVE_COMPONENTS = tuple(name for name, c in COMPONENTS.items() if c.c_sources)
"""The components with a native FMU (registry entries with C sources), in registry order."""
_ZIP_DATE = (2020, 1, 1, 0, 0, 0)
OPT = "-O3"
"""Optimisation of the shipped binaries, as FMPy's CMake Release build of sources/: -O3 lets the
plant's column-stored matrix-vector loops vectorise. No -ffast-math: the operations and their order
are as written (and -ffp-contract=off, :data:`CFLAGS`: no multiply-add is fused even where the
target has FMA). The plant's substeps also have an AVX2 copy chosen at run time
(``plant_kernel_avx2.c``); docs/measurements/plant-dostep.md has the timings."""
CFLAGS = (OPT, "-ffp-contract=off")
_GUID_NAMESPACE = uuid.UUID("0b5e7c52-3f4c-4d0a-8a51-5a5a0c0ffee1")
_C_NAME = re.compile(r"^[A-Za-z_]\w*$")
_C_KEYWORDS = {"auto", "break", "case", "char", "const", "continue", "default", "do", "double",
               "else", "enum", "extern", "float", "for", "goto", "if", "int", "long", "register",
               "return", "short", "signed", "sizeof", "static", "struct", "switch", "typedef",
               "union", "unsigned", "void", "volatile", "while", "inline", "restrict"}


class NativeBuildError(BuildError):
    """No C compiler, or the native sources do not compile."""


def _c_double(x: float, nan_ok: bool = False) -> str:
    r = repr(float(x))
    if r == "nan" and nan_ok:
        return "NAN"
    if r in ("inf", "-inf", "nan"):
        raise InvalidValue(f"non-finite constant {r}")
    return r


def _c_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _fields(iface: Interface) -> list[tuple[str, str, int | None, int]]:
    """(C field name, C type, array length or None, first value reference) in interface order."""
    out = []
    k = 0
    specs = iface.variables
    while k < len(specs):
        spec = specs[k]
        ctype = "double" if spec.type == "Real" else "int"
        name = spec.group if spec.index is not None else spec.name
        if not _C_NAME.match(name) or name in _C_KEYWORDS:
            raise InvalidValue(f"{iface.model_name}: {name!r} is not usable as a C identifier")
        if spec.index is None:
            out.append((name, ctype, None, k))
            k += 1
            continue
        j = k
        while j < len(specs) and specs[j].group == spec.group and specs[j].index is not None:
            j += 1
        if [s.index for s in specs[k:j]] != list(range(j - k)):
            raise InvalidValue(f"{iface.model_name}: group {spec.group!r} is not contiguous from [1]")
        out.append((name, ctype, j - k, k))
        k = j
    return out


def _real_inputs(iface: Interface) -> list[int]:
    """Value references of the Real inputs that must be finite, ascending: all but those whose
    start value NaN means "unconnected" (SasaController's V_applied)."""
    return [vr for vr, spec in enumerate(iface.variables)
            if spec.causality == "input" and spec.type == "Real"
            and not (spec.start is not None and math.isnan(spec.start))]


def generate_config(iface: Interface) -> str:
    """config.h: sizes, value references, ModelData, the model's own header."""
    d = iface.dims or {}
    lines = [f"/* {iface.model_name}: generated by sasa.fmi.cbuild from sasa.fmi.interface; do not edit. */",
             "#ifndef SASA_CONFIG_H", "#define SASA_CONFIG_H", "",
             f"#define MODEL_NAME {_c_string(iface.model_name)}",
             f"#define N_FUN {d.get('N', 0)}      /* Galerkin functions N */",
             f"#define N_PATCH {d.get('n', 0)}    /* PZT patches n */",
             f"#define N_MARK {d.get('M', 0)}     /* markers M */",
             f"#define N_VARIABLES {len(iface)}",
             f"#define N_REAL_INPUTS {len(_real_inputs(iface))}   /* REAL_INPUTS: checked by each doStep */",
             f"#define N_VARIABLES3 {len(fmi3_variables(iface))}", "",
             "/* the optional model hooks this model file defines (sasa_model.h) */",
             *(f"#define HAS_{h} {int(h in COMPONENTS[iface.model_name].c_hooks)}" for h in C_HOOKS), "",
             "/* value references (FMI 2.0); an indexed group's elements follow its first */",
             "typedef enum {"]
    fields = _fields(iface)
    for name, _, length, vr in fields:
        note = f"  /* {name}[1..{length}] */" if length else ""
        lines.append(f"    vr_{name} = {vr},{note}")
    lines += ["} ValueReference;", "", "/* every variable's value, in interface order */",
              "typedef struct {"]
    for name, ctype, length, vr in fields:
        spec = iface.variables[vr]
        kind = {"Real": "", "Integer": "  /* Integer */", "Boolean": "  /* Boolean */"}[spec.type]
        arr = f"[{length}]" if length else ""
        lines.append(f"    {ctype} {name}{arr};{kind}")
    lines += ["} ModelData;", "",
              f"#include {_c_string(shipped_name(COMPONENTS[iface.model_name].c_sources[0]))}   /* State, Derived */", "",
              "#endif", ""]
    return "\n".join(lines)


def generate_variables(iface: Interface, token: str | None = None) -> str:
    """variables.c: the variable table and the FMI 3.0 array layout; with ``token``, the
    instantiation token too (INSTANTIATION_TOKEN)."""
    fields = {vr: (name, length) for name, _, length, vr in _fields(iface)}
    lines = [f"/* {iface.model_name}: generated by sasa.fmi.cbuild from sasa.fmi.interface; do not edit. */",
             "#include <math.h>", "#include <stddef.h>", "", '#include "sasa_model.h"', "",
             "const VarInfo VARIABLES[N_VARIABLES] = {"]
    first = fname = length = None
    for vr, spec in enumerate(iface):
        if vr in fields:
            first = vr
            fname, length = fields[vr]
        member = f"{fname}[{vr - first}]" if length else fname
        causality = {"parameter": "p", "input": "i", "output": "o"}[spec.causality]
        typ = "E" if spec.items is not None else {"Real": "R", "Integer": "I", "Boolean": "B"}[spec.type]
        start = spec.start if spec.start is not None else 0.0
        start = float(bool(start)) if spec.type == "Boolean" else float(start)
        rng = spec.range if spec.causality == "parameter" else None
        has_lo = int(rng is not None and rng.choices is None and rng.lo is not None)
        has_hi = int(rng is not None and rng.choices is None and rng.hi is not None)
        lo = float(rng.lo) if has_lo else 0.0
        hi = float(rng.hi) if has_hi else 0.0
        choices = [int(c) for c in rng.choices] if rng is not None and rng.choices is not None else []
        if len(choices) > 8:
            raise InvalidValue(f"{spec.name}: more than 8 choices")
        if rng is not None:
            text = rng.text(spec.unit)
        elif spec.causality == "parameter":
            text = "a finite number"
        else:
            text = ""
        rate = -1
        if spec.causality == "input" and spec.type == "Real":
            r = iface.by_name.get(rate_input_name(spec.name))
            if r is not None and iface.variables[r].causality == "input":
                rate = r
        ch = "{" + ", ".join(map(str, choices or [0])) + "}"
        lines.append(
            f"    /* {vr:3d} */ {{{_c_string(spec.name)}, '{typ}', '{causality}', "
            f"offsetof(ModelData, {member}), {_c_double(start, nan_ok=True)}, {has_lo}, "
            f"{int(bool(rng and rng.lo_open))}, {has_hi}, {int(bool(rng and rng.hi_open))}, "
            f"{_c_double(lo)}, {_c_double(hi)}, {len(choices)}, {ch}, {_c_string(text)}, {rate}}},")
    inputs = _real_inputs(iface)
    lines += ["};", "", "/* the Real inputs' value references (sasa_do_step's finiteness check) */",
              "const int REAL_INPUTS[N_REAL_INPUTS > 0 ? N_REAL_INPUTS : 1] = {"
              + ", ".join(map(str, inputs or [-1])) + "};",
              "", "const Var3Info VARIABLES3[N_VARIABLES3] = {"]
    for k, v3 in enumerate(fmi3_variables(iface)):
        lines.append(f"    /* {k:3d} */ {{{_c_string(v3.name)}, {v3.positions[0]}, {len(v3.positions)}}},")
    lines += ["};", ""]
    if token is not None:
        lines += ["/* the FMU's instantiation token (FMI 2.0 guid, FMI 3.0 instantiationToken) */",
                  f"const char INSTANTIATION_TOKEN[] = {_c_string(token)};", ""]
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
def _start_text(spec) -> str | None:
    if spec.start is None or spec.causality == "output":
        return None
    if spec.type == "Boolean":
        return "true" if spec.start else "false"
    if spec.type == "Integer":
        return str(int(spec.start))
    r = repr(float(spec.start))
    return r[:-2] if r.endswith(".0") else r


def raw_model_description2(iface: Interface, sources: list[str]) -> bytes:
    """An FMI 2.0 modelDescription.xml in pythonfmu's layout (before post-processing)."""
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": iface.model_name, "guid": "{}",
        "generationTool": "sasa.fmi.cbuild (native C)", "variableNamingConvention": "structured",
        "description": iface.description, "author": "sasa", "license": "MIT"})
    cs = ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": iface.model_name, "needsExecutionTool": "false",
        "canHandleVariableCommunicationStepSize": "true", "canInterpolateInputs": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "true",
        "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true"})
    sf = ET.SubElement(cs, "SourceFiles")
    for s in sources:
        if s.endswith(".c"):
            ET.SubElement(sf, "File", {"name": s})
    lc = ET.SubElement(root, "LogCategories")
    for name, desc in (("logStatusWarning", "Log messages with fmi2Warning status."),
                       ("logStatusError", "Log messages with fmi2Error status."),
                       ("logAll", "Log all messages.")):
        ET.SubElement(lc, "Category", {"name": name, "description": desc})
    mv = ET.SubElement(root, "ModelVariables")
    for vr, spec in enumerate(iface):
        attrs = {"name": spec.name, "valueReference": str(vr), "description": spec.description,
                 "causality": spec.causality, "variability": spec.variability}
        if spec.initial:
            attrs["initial"] = spec.initial
        sv = ET.SubElement(mv, "ScalarVariable", attrs)
        t = {}
        start = _start_text(spec)
        if start is not None:
            t["start"] = start
        ET.SubElement(sv, spec.type, t)
    ET.SubElement(root, "ModelStructure")
    return ET.tostring(root, encoding="utf-8")


def raw_model_description3(iface: Interface) -> bytes:
    """An FMI 3.0 modelDescription.xml in pythonfmu3's layout (before post-processing): the
    indexed groups as arrays (interface.fmi3_variables), then the independent variable time."""
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0", "modelName": iface.model_name, "instantiationToken": "{}",
        "generationTool": "sasa.fmi.cbuild (native C)", "variableNamingConvention": "structured",
        "description": iface.description, "author": "sasa", "license": "MIT"})
    ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": iface.model_name, "needsExecutionTool": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false", "canGetAndSetFMUState": "true",
        "canSerializeFMUState": "true", "canHandleVariableCommunicationStepSize": "true"})
    lc = ET.SubElement(root, "LogCategories")
    for name, desc in (("logStatusWarning", "Log messages with fmi3Warning status."),
                       ("logStatusError", "Log messages with fmi3Error status."),
                       ("logAll", "Log all messages.")):
        ET.SubElement(lc, "Category", {"name": name, "description": desc})
    mv = ET.SubElement(root, "ModelVariables")
    tags = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}
    vars3 = fmi3_variables(iface)
    for k, v3 in enumerate(vars3):
        spec = v3.spec
        attrs = {"name": v3.name, "valueReference": str(k), "description": v3.description,
                 "causality": spec.causality, "variability": spec.variability}
        if spec.initial:
            attrs["initial"] = spec.initial
        starts = [_start_text(iface.variables[p]) for p in v3.positions]
        if starts[0] is not None:
            attrs["start"] = " ".join(starts)
        el = ET.SubElement(mv, "Enumeration" if spec.items is not None else tags[spec.type], attrs)
        if v3.is_array:
            ET.SubElement(el, "Dimension", {"start": str(len(v3.positions))})
    ET.SubElement(mv, "Float64", {"name": "time", "valueReference": str(len(vars3)),
                                  "description": "simulation time [s]", "causality": "independent",
                                  "variability": "continuous"})
    ET.SubElement(root, "ModelStructure")
    return ET.tostring(root, encoding="utf-8")


def model_description3(iface: Interface, token: str) -> bytes:
    from .build import postprocess_model_description3
    return postprocess_model_description3(raw_model_description3(iface), iface, guid=token)


def build_description3(model_identifier: str, sources: list[str]) -> bytes:
    """sources/buildDescription.xml (FMI 3.0)."""
    root = ET.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    bc = ET.SubElement(root, "BuildConfiguration", {"modelIdentifier": model_identifier})
    fs = ET.SubElement(bc, "SourceFileSet", {"language": "C99"})
    for s in sources:
        ET.SubElement(fs, "SourceFile", {"name": s})
    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"


def model_description2(iface: Interface, token: str, sources: list[str]) -> bytes:
    from .build import postprocess_model_description, rate_input_pairs
    return postprocess_model_description(raw_model_description2(iface, sources), iface, guid=token,
                                         interpolate_inputs=bool(rate_input_pairs(iface)))


# --------------------------------------------------------------------------------------------
def fmi_headers() -> Path:
    """FMPy's copy of the FMI 2.0 / 3.0 headers (compiled against, never shipped)."""
    import fmpy
    d = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (d / "fmi2Functions.h").exists():
        raise NativeBuildError(f"no FMI headers in {d}")
    return d


def compiler() -> list[str]:
    """The C compiler command (:func:`sasa.ccompiler.find_compiler`: $CC, cc, gcc or clang)."""
    from ..ccompiler import find_compiler
    cc = find_compiler()
    if not cc:
        raise NativeBuildError(NO_COMPILER)
    return cc


def shipped_name(path: str) -> str:
    """The name under which the C tree's ``path`` is shipped in ``sources/``."""
    return INCLUDED.get(path, Path(path).name)


def _sources(component: str, fmi_version: int) -> dict[str, bytes]:
    return {shipped_name(path): (C_DIR / path).read_bytes()
            for path in COMMON + LAYERS[fmi_version] + list(COMPONENTS[component].c_sources)}


def stage_sources(component: str, N: int, n: int, M: int, fmi_version: int = 2
                  ) -> tuple[Interface, str, dict[str, bytes]]:
    """(interface, instantiation token, {file name: contents}) of a native FMU's sources/."""
    if M < 1:   # the model files address marker_position / marker_mass (and markers need M >= N)
        raise NativeBuildError(f"M = {M}: the native FMUs need at least one marker (M >= 1)")
    iface = interface(component, N, n, M)
    files = _sources(component, fmi_version)
    h = hashlib.sha256()
    h.update(f"{component} FMI {fmi_version} N={N} n={n} M={M}\0".encode())
    h.update(generate_variables(iface).encode())
    for name in sorted(files):
        h.update(name.encode() + b"\0" + files[name] + b"\0")
    token = "{" + str(uuid.uuid5(_GUID_NAMESPACE, h.hexdigest())) + "}"
    files["config.h"] = generate_config(iface).encode()
    files["variables.c"] = generate_variables(iface, token).encode()
    return iface, token, files


COMPILE_FLAGS = (*CFLAGS, "-fPIC", "-std=gnu99", "-Wall", "-Wno-unused-function")
"""Every translation unit's flags (with ``-I`` the staged sources and the FMI headers)."""


def compile_binary(source_dir: Path, out: Path, c_files: list[str],
                   object_dir: Path | None = None) -> None:
    """cc -O3 -shared -fPIC the sources into out (libm only; every symbol defined).

    Each source is compiled to an object in ``object_dir`` (default: a temporary directory),
    named after a hash of what makes it (:func:`object_key`), unless one is there already: the
    FMUs of one build share that directory and most of their translation units (FMI 2.0 and 3.0
    differ in the layer and the variable table). The linked binary is the same byte for byte
    whether its objects were reused or not (tests/test_c_tree.py)."""
    if object_dir is None:
        with tempfile.TemporaryDirectory(prefix="sasa_objects_") as tmp:
            return compile_binary(source_dir, out, c_files, Path(tmp))
    cc = compiler()
    include = ["-I", str(source_dir), "-I", str(fmi_headers())]
    salt = _object_salt(cc)
    objects = []
    for f in c_files:
        obj = Path(object_dir) / f"{Path(f).stem}-{object_key(source_dir / f, salt)}.o"
        if not obj.is_file():           # a concurrent build of the same object writes the same
            write = atomic_write(obj, "wb", file_mode=0o644)
            with write:                  # the compiler writes the temporary file write.tmp
                _run_compiler([*cc, *COMPILE_FLAGS, *include, "-c", str(source_dir / f),
                               "-o", write.tmp], f)
        objects.append(str(obj))
    _run_compiler([*cc, *COMPILE_FLAGS, "-shared", "-Wl,--no-undefined", *objects,
                   "-o", str(out), "-lm"], out.name)


def _object_salt(cc: list[str]) -> bytes:
    """What every object of a build depends on besides its own sources: the FMI headers, the
    compiler command and the flags."""
    h = hashlib.sha256()
    for hdr in sorted(fmi_headers().glob("*.h")):
        h.update(b"\0" + hdr.name.encode() + b"\0" + hdr.read_bytes())
    h.update("\0".join([*cc, *COMPILE_FLAGS]).encode())
    return h.digest()


def object_key(source: Path, salt: bytes) -> str:
    """Hash of what makes ``source``'s object: its text, the text of every file it includes
    with quotes from its directory (recursively), and ``salt`` (:func:`_object_salt`)."""
    from ..ccompiler import local_includes
    h = hashlib.sha256(salt + Path(source).read_bytes())
    for dep in local_includes(source):
        h.update(b"\0" + dep.name.encode() + b"\0" + dep.read_bytes())
    return h.hexdigest()[:16]


def _run_compiler(cmd: list[str], what: str) -> None:
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise NativeBuildError(f"compiling {what} failed:\n{' '.join(cmd)}\n{r.stderr}")
    if r.stderr.strip():
        print(r.stderr, file=sys.stderr)


def build_native_fmu(component: str, out_dir: Path, N: int = 4, n: int = 2, M: int = 6,
                     fmi_version: int = 2, object_dir: Path | None = None) -> Path:
    """Write out_dir/<component>.fmu (native, FMI 2.0 or 3.0) with its sources/ and its linux64
    (FMI 2.0) or x86_64-linux (FMI 3.0) binary (``object_dir``: as :func:`compile_binary`'s)."""
    if fmi_version not in (2, 3) or isinstance(fmi_version, bool):
        raise InvalidValue(f"fmi_version = {fmi_version!r}: allowed 2 or 3")
    iface, token, files = stage_sources(component, N, n, M, fmi_version)
    c_files = sorted(f for f in files if f.endswith(".c"))
    if fmi_version == 2:
        md = model_description2(iface, token, c_files)
        platform = "linux64"
    else:
        md = model_description3(iface, token)
        files["buildDescription.xml"] = build_description3(component, c_files)
        platform = "x86_64-linux"
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="sasa_native_") as tmp:
        src = Path(tmp) / "sources"
        src.mkdir()
        for name, data in files.items():
            (src / name).write_bytes(data)
        binary = Path(tmp) / f"{component}.so"
        compile_binary(src, binary, c_files, object_dir)
        entries = {"modelDescription.xml": md,
                   f"binaries/{platform}/{component}.so": binary.read_bytes()}
        for name, data in files.items():
            entries[f"sources/{name}"] = data
        final = out_dir / f"{component}.fmu"
        with atomic_write(final, "wb", file_mode=0o644) as f, \
                zipfile.ZipFile(f, "w", zipfile.ZIP_DEFLATED) as z:
            for name in ["modelDescription.xml"] + sorted(e for e in entries
                                                          if e != "modelDescription.xml"):
                info = zipfile.ZipInfo(name, date_time=_ZIP_DATE)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = (0o755 if name.endswith(".so") else 0o644) << 16
                z.writestr(info, entries[name])
    return final


def build_native_fmus(out_dir: Path = Path("build/native"), N: int = 4, n: int = 2, M: int = 6,
                      components=NATIVE_COMPONENTS, quiet: bool = False,
                      fmi_versions=(2, 3)) -> list[Path]:
    """Build the native FMUs of ``components``: FMI 2.0 into out_dir, FMI 3.0 into
    out_dir/fmi3 (the same file names); return their paths. The compilers run on every core
    at once (``SASA_BUILD_JOBS``, default the number of cores), and the FMUs share the objects
    of their common translation units (:func:`compile_binary`), so the result does not depend
    on the order."""
    from concurrent.futures import ThreadPoolExecutor
    jobs = [(component, Path(out_dir) if version == 2 else Path(out_dir) / "fmi3", version)
            for version in fmi_versions for component in components]
    workers = int(os.environ.get("SASA_BUILD_JOBS") or os.cpu_count() or 1)
    with tempfile.TemporaryDirectory(prefix="sasa_objects_") as objects, \
            ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        futures = [pool.submit(build_native_fmu, c, d, N, n, M, fmi_version=v,
                               object_dir=Path(objects)) for c, d, v in jobs]
        paths = []
        for (component, _, version), fut in zip(jobs, futures):
            p = fut.result()
            paths.append(p)
            if not quiet:
                print(f"built {p} (native C, FMI {version}.0, N={N}, n={n}, M={M})")
    return paths


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sasa.fmi.cbuild", description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path("build/native"))
    ap.add_argument("--N", type=int, default=4)
    ap.add_argument("--n", type=int, default=2)
    ap.add_argument("--M", type=int, default=6)
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    build_native_fmus(a.out, a.N, a.n, a.M, quiet=a.quiet)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
