"""Build the pythonfmu FMUs of the registry (:mod:`sasa.fmi.registry`), FMI 2.0 or 3.0 CS.

:func:`build_fmus` generates one small slave script per FMU, lets pythonfmu's
``FmuBuilder.build_FMU`` package it, then post-processes the FMU:

* the physics package is embedded in ``resources/`` under a content-addressed name
  (``sasa_fmu_<hash>``), so the FMU runs on any host Python with numpy and scipy, and always
  runs its own copy of the code even if another ``sasa`` is imported in the same process;
* each slave script has a unique module name (``sasaplant_<hash>``: pythonfmu FMUs share the
  host's ``sys.modules``), which also encodes the sizes N, n, M;
* modelDescription.xml gets ``unit`` attributes, <UnitDefinitions>, ``min``/``max`` of the
  parameters, descriptions, ModelStructure (Outputs with their input dependencies,
  InitialUnknowns), a <DefaultExperiment> (the registry's: the paper slew),
  canGetAndSetFMUstate/canSerializeFMUstate, a GUID derived from the content and no generation
  time stamp;
* FMI 2.0: the linux64 binary is the status shim (:mod:`sasa.fmi.native`, compiled once per
  build with the system C compiler), which forwards to pythonfmu's library shipped as
  ``binaries/linux64/<modelIdentifier>_pythonfmu.so`` and lets the shells return fmi2Error
  (without a C compiler: pythonfmu's library as the binary, and a warning);
* the zip is rewritten with sorted entries and fixed time stamps to a temporary file that is
  renamed into place: rebuilding with the same inputs gives a byte-identical FMU.

Command line: ``python -m sasa.fmi.build [--out build] [--N 4] [--n 2] [--M 6]``.
"""
from __future__ import annotations

import argparse
import hashlib
import shutil
import sys
import tempfile
import uuid
import zipfile
from pathlib import Path
from typing import BinaryIO
from xml.dom import minidom
from xml.etree import ElementTree as ET

from ..ccompiler import NO_COMPILER, find_compiler
from ..errors import BuildError, InternalError, InvalidValue, MissingDependency
from ..files import atomic_write
from . import native, registry
from .interface import UNITS, Interface, fmi3_variables, rate_input_name

PACKAGE_DIR = Path(__file__).resolve().parents[1]          # .../fmu_src/sasa
EXCLUDED = {"cosim", "interop", "study", "campaign", "cli.py", "__pycache__", "build.py", "cbuild.py",
            "c", "docs.py"}
"""Parts of the package the FMUs do not need at run time (the engine, the adapters, the study,
the builders, the reference page's writer, the C tree)."""
EMBEDDED_ANYWAY = {Path("cosim", "__init__.py"), Path("cosim", "conventions.py"),
                   Path("c", "kernel", "stepper_kernel.c"), Path("c", "include", "stepper_kernel.h")}
"""The engine's naming conventions, which the FMU interfaces follow (:mod:`sasa.cosim.conventions`),
and the plant kernel's C source and header, which :mod:`sasa.stepper_kernel` compiles or finds by
hash."""

_ZIP_DATE = (2020, 1, 1, 0, 0, 0)
_GUID_NAMESPACE = uuid.UUID("6f1c2a7e-5a5a-4c1e-9d2b-5a5a0c0ffee0")


def _package_files() -> list[Path]:
    """The package's sources embedded in an FMU: every .py, .c and .h file (the C sources name
    their compiled libraries by hash, see :mod:`sasa.stepper_kernel`)."""
    files = []
    for f in sorted([*PACKAGE_DIR.rglob("*.py"), *PACKAGE_DIR.rglob("*.c"),
                     *PACKAGE_DIR.rglob("*.h")]):
        rel = f.relative_to(PACKAGE_DIR)
        if any(part in EXCLUDED for part in rel.parts) and rel not in EMBEDDED_ANYWAY:
            continue
        files.append(f)
    return files


def package_digest() -> str:
    """Hash of the embedded package sources (names the embedded copy)."""
    h = hashlib.sha256()
    for f in _package_files():
        h.update(str(f.relative_to(PACKAGE_DIR)).encode())
        h.update(b"\0")
        h.update(f.read_bytes())
        h.update(b"\0")
    return h.hexdigest()[:12]


def _check_relative_imports(files: list[Path]) -> None:
    """The embedded copy is renamed, so the package must import itself relatively."""
    bad = []
    for f in files:
        for k, line in enumerate(f.read_text().splitlines(), start=1):
            s = line.strip()
            if s.startswith(("import sasa", "from sasa ", "from sasa.")):
                bad.append(f"{f.relative_to(PACKAGE_DIR)}:{k}: {s}")
    if bad:
        raise BuildError("absolute imports of sasa cannot be embedded in an FMU:\n" + "\n".join(bad))


def _stage_package(stage: Path, name: str, warn: bool = True) -> Path:
    files = _package_files()
    _check_relative_imports(files)
    root = stage / name
    for f in files:
        dst = root / f.relative_to(PACKAGE_DIR)
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(f, dst)
    _stage_kernel(root, warn)
    return root


def _stage_kernel(root: Path, warn: bool = True) -> None:
    """Put the compiled plant kernel into the staged package (compiled now if missing); warn:
    say on stderr when it cannot be compiled."""
    from .. import stepper_kernel
    try:
        lib = stepper_kernel.find_library() or stepper_kernel.compile_kernel()
    except RuntimeError as e:
        if warn:
            print(f"sasa build: warning: {e}; the plant FMU will step in numpy (slower)",
                  file=sys.stderr)
        return
    dest = root / stepper_kernel.SOURCE.resolve().parent.relative_to(PACKAGE_DIR)
    shutil.copyfile(lib, dest / lib.name)


_SCRIPT_HEAD = {
    2: ("FMU slave", "pythonfmu's loader", "shells", "Fmi2Slave",
        ["# pythonfmu 0.7.0 drops a reference to this module's globals at each instantiation before",
         "# the shell can give it back: keep a margin so the dict is never freed in between"],
        ["    # logged at fmi2Error by the status shim; pythonfmu's fmi2Instantiate returns NULL",
         "    _native.report_import_failure(_RESOURCES, {component!r}, _error)",
         "    raise"]),
    3: ("FMI 3.0 FMU slave", "pythonfmu3's builder", "shells3", "Fmi3Slave",
        ["# as for FMI 2.0 (pythonfmu 0.7.0): a margin of references to this module's globals"],
        ["    # pythonfmu3 logs the stand-in's ImportError and returns NULL (a failed import of this",
         "    # module would crash it)",
         "    from pythonfmu3.fmi3slave import Fmi3Slave as _Base",
         "    Fmi3Slave = _native.unavailable_slave(",
         "        _Base, _native.import_failure_message({component!r}, _error))"]),
}
"""Per FMI version: the script's title, who finds the class, the shells module, the base class
name pythonfmu looks for, the comment on the globals margin, what the script does when the
shell cannot be imported (:mod:`sasa.fmi.native`, "the first lines of every slave script")."""


def _script(component: str, pkg: str, dims: dict, fmi_version: int = 2) -> str:
    """The slave script of ``component``: its registry shell (FMI 2.0 or 3.0) with the sizes."""
    entry = registry.component(component)
    title, finder, module, base, margin, on_failure = _SCRIPT_HEAD[fmi_version]
    shell = entry.shell if fmi_version == 2 else entry.shell3
    lines = [
        f'"""{component} {title}, generated by sasa.fmi.build: do not edit."""',
        "# first, with the standard library only: pythonfmu's exit-time repair; then the shell",
        "# (numpy, scipy, the physics), whose import failure is logged with the missing module",
        f"from {pkg}.fmi import native as _native",
        "",
        f"_RESOURCES = _native.prepare_slave(__file__, {component!r})",
        f"# {finder} finds the class by the text 'class <Name>({base}):'",
        "try:",
        f"    from {pkg}.fmi.{module} import {shell} as {base}",
        "except Exception as _error:",
        *(line.format(component=component) for line in on_failure),
        "",
        *margin,
        "_GLOBALS_MARGIN = [globals()] * 64",
        "",
        f"class {component}({base}):",
        f'    """{component} with N = {dims["N"]}, n = {dims["n"]}, M = {dims["M"]}."""',
        "",
    ]
    for k in ("N", "n", "M"):
        lines.append(f"    {k} = {dims[k]}")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------------
def _unit_definitions(units) -> ET.Element:
    """<UnitDefinitions> with the SI base-unit exponents of each unit name (sorted)."""
    ud = ET.Element("UnitDefinitions")
    for name in sorted(units):
        u = ET.SubElement(ud, "Unit", {"name": name})
        ET.SubElement(u, "BaseUnit", {k: str(e) for k, e in UNITS[name].items()})
    return ud


def _type_definitions(iface: Interface, fmi_version: int) -> ET.Element | None:
    """<TypeDefinitions> with one enumeration type per integer-code parameter: FMI 2.0
    ``SimpleType/Enumeration/Item``, FMI 3.0 ``EnumerationType/Item``; item values are the codes."""
    specs = {}
    for spec in iface:
        if spec.items is not None:
            specs.setdefault(spec.declared_type, spec)
    if not specs:
        return None
    td = ET.Element("TypeDefinitions")
    for name, spec in specs.items():
        desc = spec.description.split(":")[0]
        if fmi_version == 2:
            enum = ET.SubElement(ET.SubElement(td, "SimpleType", {"name": name, "description": desc}),
                                 "Enumeration")
        else:
            enum = ET.SubElement(td, "EnumerationType", {"name": name, "description": desc})
        for code, (item, label) in enumerate(zip(spec.items, spec.range.labels)):
            ET.SubElement(enum, "Item", {"name": item, "value": str(code), "description": label})
    return td


def _insert_type_definitions(root: ET.Element, iface: Interface, fmi_version: int) -> None:
    """Replace any <TypeDefinitions> by :func:`_type_definitions`, after <UnitDefinitions> (or
    after <CoSimulation> when there is none), as the schemas order them."""
    for old in root.findall("TypeDefinitions"):
        root.remove(old)
    td = _type_definitions(iface, fmi_version)
    if td is None:
        return
    anchor = root.find("UnitDefinitions")
    if anchor is None:
        anchor = root.find("CoSimulation")
    root.insert(list(root).index(anchor) + 1, td)


def _number(x: float) -> str:
    """A float as the shortest text that reads back to it (``10.0`` -> ``10``)."""
    r = repr(float(x))
    return r[:-2] if r.endswith(".0") else r


def _insert_default_experiment(root: ET.Element, iface: Interface) -> None:
    """Replace any <DefaultExperiment> by the component's (:mod:`sasa.fmi.registry`), in schema
    order: after <LogCategories> (or what precedes it), before <VendorAnnotations> and
    <ModelVariables> (FMI 2.0 and 3.0 alike)."""
    for old in root.findall("DefaultExperiment"):
        root.remove(old)
    de = registry.component(iface.model_name).default_experiment
    node = ET.Element("DefaultExperiment", {"startTime": _number(de.start),
                                            "stopTime": _number(de.stop),
                                            "stepSize": _number(de.step)})
    children = list(root)
    for tag in ("VendorAnnotations", "ModelVariables"):
        anchor = root.find(tag)
        if anchor is not None:
            root.insert(children.index(anchor), node)
            return
    raise InternalError(f"{iface.model_name}: modelDescription without <ModelVariables>")


def _xml_booleans(start: str) -> str:
    """pythonfmu's Python-style Boolean start value(s) ("True", "1", ...) as XML "true"/"false"."""
    return " ".join("true" if x in ("True", "true", "1") else "false" for x in start.split())


def _serialise(root: ET.Element) -> bytes:
    """The model description as indented UTF-8 XML (whitespace of the input dropped)."""
    for el in root.iter():
        el.text = None
        el.tail = None
    text = ET.tostring(root, encoding="unicode")
    return minidom.parseString(text).toprettyxml(indent="  ", encoding="UTF-8")


def _common_header(xml: bytes, iface: Interface, token: str, guid: str | None,
                   state: str) -> tuple[ET.Element, ET.Element]:
    """Parse pythonfmu's XML; drop the time stamp; set the description, the GUID (FMI 2.0
    ``guid``, FMI 3.0 ``instantiationToken``) and the CoSimulation capabilities (``state``:
    ``FMUstate`` in FMI 2.0, ``FMUState`` in FMI 3.0). Returns (root, CoSimulation element)."""
    root = ET.fromstring(xml)
    root.attrib.pop("generationDateAndTime", None)
    root.set("description", iface.description)
    if guid is not None:
        root.set(token, guid)
    cs = root.find("CoSimulation")
    cs.set(f"canGetAndSet{state}", "true")
    cs.set(f"canSerialize{state}", "true")
    cs.set("canHandleVariableCommunicationStepSize", "true")
    return root, cs


def _annotate(node: ET.Element, spec, used_units: list[str]) -> None:
    """The attributes of one variable's element (FMI 2.0: the type element; FMI 3.0: the
    variable): unit (collected in ``used_units``), min/max of a parameter, XML Boolean starts."""
    if spec.unit is not None:
        node.set("unit", spec.unit)
        if spec.unit not in used_units:
            used_units.append(spec.unit)
    if spec.causality == "parameter" and spec.range is not None and spec.type != "Boolean":
        for k, val in spec.range.xml_min_max().items():
            node.set(k, val)
    if spec.type == "Boolean" and "start" in node.attrib:
        node.set("start", _xml_booleans(node.get("start")))
    if spec.type == "Real" and "start" in node.attrib:   # xs:double spells not-a-number NaN
        node.set("start", " ".join("NaN" if x.lower() == "nan" else x
                                   for x in node.get("start").split()))


def postprocess_model_description(xml: bytes, iface: Interface, guid: str | None = None,
                                  interpolate_inputs: bool = False) -> bytes:
    """Add units, UnitDefinitions, ranges, ModelStructure and capability flags to pythonfmu's XML."""
    root, cs = _common_header(xml, iface, "guid", guid, "FMUstate")
    if interpolate_inputs:   # fmi2SetRealInputDerivatives through the status shim's rate table
        cs.set("canInterpolateInputs", "true")

    mv = root.find("ModelVariables")
    svs = mv.findall("ScalarVariable")
    if [sv.get("name") for sv in svs] != [v.name for v in iface]:
        raise BuildError(f"{iface.model_name}: modelDescription variables differ from the interface")
    used_units = []
    for sv, spec in zip(svs, iface):
        sv.set("description", spec.description)
        tnode = sv.find(spec.type)
        if tnode is None:
            raise BuildError(f"{spec.name}: expected a <{spec.type}> element")
        _annotate(tnode, spec, used_units)
        if spec.items is not None:   # an integer code: <Enumeration declaredType=...>
            attrs = {"declaredType": spec.declared_type, **tnode.attrib}
            tnode.tag = "Enumeration"
            tnode.attrib.clear()
            tnode.attrib.update(attrs)
        # attribute order: name, valueReference, description, causality, variability, initial
        items = dict(sv.attrib)
        sv.attrib.clear()
        for key in ("name", "valueReference", "description", "causality", "variability", "initial"):
            if key in items:
                sv.set(key, items.pop(key))
        for key, val in items.items():
            sv.set(key, val)

    # UnitDefinitions right after CoSimulation (schema order)
    for old in root.findall("UnitDefinitions"):
        root.remove(old)
    root.insert(list(root).index(cs) + 1, _unit_definitions(used_units))
    _insert_type_definitions(root, iface, 2)
    _insert_default_experiment(root, iface)

    # ModelStructure: outputs with direct dependencies, and the initial unknowns
    ms = root.find("ModelStructure")
    root.remove(ms)
    ms = ET.SubElement(root, "ModelStructure")
    index = {spec.name: k + 1 for k, spec in enumerate(iface)}
    outputs = [spec for spec in iface if spec.causality == "output"]
    if outputs:
        on = ET.SubElement(ms, "Outputs")
        for spec in outputs:
            deps = " ".join(str(index[d]) for d in spec.depends_on)
            ET.SubElement(on, "Unknown", {"index": str(index[spec.name]), "dependencies": deps})
        iu = ET.SubElement(ms, "InitialUnknowns")
        for spec in outputs:   # all outputs are initial="calculated"; depend on all knowns
            ET.SubElement(iu, "Unknown", {"index": str(index[spec.name])})
    return _serialise(root)


_FMI3_TAGS = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}


def postprocess_model_description3(xml: bytes, iface: Interface, guid: str | None = None) -> bytes:
    """The FMI 3.0 counterpart of :func:`postprocess_model_description` for pythonfmu3's XML.

    pythonfmu3 0.3.4 writes ``unit`` attributes (passed from the interface) but no
    <UnitDefinitions>, no ``min``/``max``, Outputs without dependencies, a random
    instantiationToken, a time stamp, and sets canHandleVariableCommunicationStepSize from an
    unrelated option. Variables are :func:`~sasa.fmi.interface.fmi3_variables` (the indexed
    groups as arrays with a <Dimension>) followed by ``time``.
    """
    root, cs = _common_header(xml, iface, "instantiationToken", guid, "FMUState")

    mv = root.find("ModelVariables")
    svs = list(mv)
    names = [sv.get("name") for sv in svs]
    vars3 = fmi3_variables(iface)
    if names != [v.name for v in vars3] + ["time"]:
        raise BuildError(f"{iface.model_name}: FMI 3 modelDescription variables differ from the "
                         "interface")
    used_units = []
    for sv, v3 in zip(svs, vars3):
        spec = v3.spec
        tag = "Enumeration" if spec.items is not None else _FMI3_TAGS[spec.type]
        if sv.tag != tag:
            raise BuildError(f"{spec.name}: expected <{tag}>, got <{sv.tag}>")
        if spec.items is not None:
            sv.set("declaredType", spec.declared_type)
        dims = [d.get("start") for d in sv.findall("Dimension")]
        if dims != ([str(len(v3.positions))] if v3.is_array else []):
            raise BuildError(f"{v3.name}: expected dimensions {len(v3.positions)}, got {dims}")
        sv.set("description", v3.description)
        _annotate(sv, spec, used_units)

    svs[-1].set("unit", "s")   # the independent variable
    if "s" not in used_units:
        used_units.append("s")
    for old in root.findall("UnitDefinitions"):
        root.remove(old)
    if used_units:
        root.insert(list(root).index(cs) + 1, _unit_definitions(used_units))
    _insert_type_definitions(root, iface, 3)
    _insert_default_experiment(root, iface)

    # ModelStructure: Outputs with their direct dependencies (value references), InitialUnknowns
    ms = root.find("ModelStructure")
    root.remove(ms)
    ms = ET.SubElement(root, "ModelStructure")
    # value reference of the FMI 3 variable holding each interface element (an array as a whole)
    vr = {iface.variables[p].name: k for k, v3 in enumerate(vars3) for p in v3.positions}
    outputs = [(k, v3) for k, v3 in enumerate(vars3) if v3.spec.causality == "output"]
    for k, v3 in outputs:
        deps = list(dict.fromkeys(vr[d] for d in v3.spec.depends_on))
        ET.SubElement(ms, "Output", {"valueReference": str(k),
                                     "dependencies": " ".join(str(d) for d in deps)})
    for k, _ in outputs:
        ET.SubElement(ms, "InitialUnknown", {"valueReference": str(k)})
    return _serialise(root)


def _install_shim(entries: dict[str, bytes], model_identifier: str, shim: bytes) -> None:
    """Make the status shim the FMU's linux64 binary; pythonfmu's library moves next to it."""
    plat = native.SHIM_PLATFORM
    binary = f"binaries/{plat}/{model_identifier}.so"
    if binary not in entries:
        raise BuildError(f"{model_identifier}: pythonfmu wrote no {binary}")
    entries[f"binaries/{plat}/{model_identifier}{native.TARGET_SUFFIX}.so"] = entries.pop(binary)
    entries[binary] = shim


def rate_input_pairs(iface: Interface) -> list[tuple[int, int]]:
    """(value reference of an input, value reference of its rate input) for every input X with
    an input X_rate (``V[1]`` and ``V_rate[1]``: the first-order hold of SasaPlant)."""
    pairs = []
    for vr, spec in enumerate(iface):
        if spec.causality != "input" or spec.type != "Real":
            continue
        rate = iface.by_name.get(rate_input_name(spec.name))
        if rate is not None and iface.variables[rate].causality == "input":
            pairs.append((vr, rate))
    return pairs


def _rewrite_zip(src: Path, dst: BinaryIO, iface: Interface,
                 postprocess=postprocess_model_description, shim: bytes | None = None) -> None:
    with zipfile.ZipFile(src) as zin:
        entries = {i.filename: zin.read(i.filename) for i in zin.infolist() if not i.is_dir()}
    extra = {}
    if shim is not None:
        _install_shim(entries, iface.model_name, shim)
        pairs = rate_input_pairs(iface)
        if pairs:   # the shim maps fmi2SetRealInputDerivatives onto the rate inputs
            entries["resources/sasa_input_rates.txt"] = "".join(
                f"{a} {b}\n" for a, b in pairs).encode()
            extra["interpolate_inputs"] = True
    md = entries.pop("modelDescription.xml")
    h = hashlib.sha256()
    for name in sorted(entries):
        h.update(name.encode())
        h.update(hashlib.sha256(entries[name]).digest())
    provisional = postprocess(md, iface, guid="{00000000-0000-0000-0000-000000000000}", **extra)
    h.update(provisional)
    guid = "{" + str(uuid.uuid5(_GUID_NAMESPACE, h.hexdigest())) + "}"
    entries["modelDescription.xml"] = postprocess(md, iface, guid=guid, **extra)
    with zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for name in ["modelDescription.xml"] + sorted(n for n in entries if n != "modelDescription.xml"):
            info = zipfile.ZipInfo(name, date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zout.writestr(info, entries[name])


def build_fmus(out_dir: Path = Path("build"), N: int = 4, n: int = 2, M: int = 6,
               fmi_version: int = 2, quiet: bool = False, status_shim: bool = True,
               compiler_warning: bool = True) -> list[Path]:
    """Build the FMUs of the registry into out_dir; return their paths in registry order
    (:data:`sasa.fmi.registry.NAMES`).

    N: Galerkin functions, n: patches, M: markers (they shape the variable lists).
    Idempotent: the same sources and sizes give byte-identical FMUs.
    fmi_version: 2 (pythonfmu, the default) or 3 (FMI 3.0 co-simulation with pythonfmu3, from the
    same interface descriptions and shell logic; see :mod:`sasa.fmi.shells3`). Write FMI 3.0
    FMUs to their own directory: the file names are the same.
    status_shim: FMI 2.0 only: compile the status shim (:mod:`sasa.fmi.native`) once and make it
    each FMU's linux64 binary, so that invalid parameters and non-finite inputs return fmi2Error.
    Without a C compiler the FMUs are built without it, with a warning on stderr (errors are then
    fmi2Fatal / fmi2Discard, see :mod:`sasa.fmi.shells`); False builds without it on purpose.
    The plant's compiled kernel is embedded too (found or compiled now; without it the plant steps
    in numpy). compiler_warning: with no C compiler at all, say so in one line on stderr (False:
    the caller says it) instead of a warning for the shim and one for the kernel.
    """
    if fmi_version not in (2, 3) or isinstance(fmi_version, bool):
        raise InvalidValue(f"fmi_version = {fmi_version!r}: allowed 2 or 3")
    for name, val, lo in (("N", N, 1), ("n", n, 1), ("M", M, 0)):
        if isinstance(val, bool) or not isinstance(val, int) or val < lo:
            raise InvalidValue(f"{name} = {val!r}: allowed an integer >= {lo}")
    if fmi_version == 3:
        try:
            from pythonfmu3.builder import FmuBuilder
        except ImportError as e:  # pragma: no cover - optional extra
            raise MissingDependency("FMI 3.0 FMUs need pythonfmu3: pip install 'sasa[fmi3]'") from e
        build_options = dict(canGetAndSetFMUState=True, canSerializeFMUState=True)
        postprocess = postprocess_model_description3
    else:
        from pythonfmu.builder import FmuBuilder
        build_options = dict(canGetAndSetFMUstate=True, canSerializeFMUstate=True)
        postprocess = postprocess_model_description

    shim = None
    have_cc = find_compiler() is not None
    if not have_cc and compiler_warning:
        print(f"sasa build: warning: {NO_COMPILER}: the FMUs are built without "
              + ("the status shim and " if fmi_version == 2 and status_shim else "")
              + "the plant kernel (unless compiled before)", file=sys.stderr)
    if fmi_version == 2 and status_shim and have_cc:
        try:
            shim = native.compile_status_shim()
        except native.ShimUnavailable as e:
            print(f"warning: building the FMI 2.0 FMUs without the status shim ({e}): an invalid "
                  "parameter will make fmi2ExitInitializationMode return fmi2Fatal and a "
                  "non-finite input make fmi2DoStep return fmi2Discard, instead of fmi2Error",
                  file=sys.stderr)

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    dims = {"N": N, "n": n, "M": M}
    digest = package_digest()
    # FMI 3.0 FMUs embed their copy under another name: an FMI 2.0 and an FMI 3.0 FMU of the
    # same sources in one process must not share sys.modules entries (the first one's extraction
    # directory may be gone when the second imports a module of its own, e.g. fmi.shells3)
    pkg = f"sasa_fmu_{digest}" if fmi_version == 2 else f"sasa_fmu3_{digest}"
    results = []
    saved_path = list(sys.path)
    saved_modules = set(sys.modules)
    try:
        with tempfile.TemporaryDirectory(prefix="sasa_fmu_build_") as tmp:
            tmp = Path(tmp)
            stage = tmp / "stage"
            stage.mkdir()
            pkg_dir = _stage_package(stage, pkg, warn=have_cc)
            for component in registry.NAMES:
                text = _script(component, pkg, dims, fmi_version)
                mod = f"{component.lower()}_{hashlib.sha256((pkg + text).encode()).hexdigest()[:10]}"
                script = stage / f"{mod}.py"
                script.write_text(text)
                raw = tmp / f"{component}.raw.fmu"
                if fmi_version == 3:   # pythonfmu3: dest is a directory
                    built = FmuBuilder.build_FMU(script, dest=tmp / "fmi3", project_files=[pkg_dir],
                                                 **build_options)
                    Path(built).replace(raw)
                else:
                    FmuBuilder.build_FMU(script, dest=raw, project_files=[pkg_dir], **build_options)
                final = out_dir / f"{component}.fmu"
                with atomic_write(final, "wb", file_mode=0o644) as f:
                    _rewrite_zip(raw, f, registry.interface(component, N, n, M), postprocess,
                                 shim=shim)
                results.append(final)
                if not quiet:
                    extra = "" if fmi_version == 3 else (", status shim" if shim else
                                                         ", WITHOUT the status shim")
                    print(f"built {final} (FMI {fmi_version}.0, N={N}, n={n}, M={M}, module {mod}, "
                          f"package {pkg}{extra})")
    finally:
        # the builder imports the staged scripts and package; forget them (the stage is gone)
        sys.path[:] = saved_path
        for name in set(sys.modules) - saved_modules:
            if name.startswith((pkg, *(f"{c.lower()}_" for c in registry.NAMES))):
                del sys.modules[name]
    return results


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sasa.fmi.build", description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path("build"))
    ap.add_argument("--N", type=int, default=4)
    ap.add_argument("--n", type=int, default=2)
    ap.add_argument("--M", type=int, default=6)
    ap.add_argument("--fmi", type=int, default=2, choices=(2, 3), help="FMI version (default 2)")
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    build_fmus(a.out, a.N, a.n, a.M, fmi_version=a.fmi, quiet=a.quiet)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
