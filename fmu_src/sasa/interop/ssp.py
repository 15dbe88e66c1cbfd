"""SSP 1.0 export and import of scenarios (System Structure and Parameterization, Modelica Association).

``sasa export-ssp SCENARIO -o FILE.ssp`` (:func:`export_ssp`) writes a zip holding

* ``SystemStructure.ssd``: one ``ssd:System`` whose ``ssd:Elements`` are the scenario's instances
  as ``ssd:Component`` (``source="resources/<FMU file>"``), each with ``ssd:Connectors`` for its
  inputs and outputs (``ssc:Real`` with the FMU's ``unit``, ``ssc:Integer``, ``ssc:Boolean``) and
  an inline ``ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterValues/ssv:ParameterSet``
  with the scenario's parameter values (and the values of unconnected inputs, which SSP and
  libcosim accept in a parameter set); ``ssd:Connections`` (scalar, one per connected input);
  ``ssd:Units`` with the SI base-unit exponents from the FMUs' UnitDefinitions; and
  ``ssd:DefaultExperiment`` (start, stop) with two annotations: ``com.opensimulationplatform``
  (``osp:FixedStepAlgorithm baseStepSize``, read by libcosim's SSP loader) and
  ``org.sasa.scenario`` (the scenario TOML the package was exported from, for what SSP cannot
  express: algorithm, Gauss-Seidel order, recorded signals, metrics, bounds);
* ``resources/<FMU>.fmu``: each FMU the scenario uses, once.

The SSD validates against the SSP 1.0 XML schemas (FMPy ships them: fmpy/ssp/schema, used by
:func:`validate_ssd`).

``sasa run FILE.ssp`` (:func:`load_ssp`, via :func:`sasa.interop.loader.load_run_spec`) reads a
package back into a :class:`~sasa.cosim.scenario.Scenario`: the SSD is authoritative for the
components, parameter values, input values and connections; the sasa annotation, when present,
supplies the rest (without it: step from the OSP annotation, Jacobi, every output recorded). The
FMUs are extracted once per package content into ``$TMPDIR/sasa-ssp-<hash>/``.
"""
from __future__ import annotations

import hashlib
import tempfile
import tomllib
import zipfile
from dataclasses import replace
from pathlib import Path
from typing import Callable

from lxml import etree

from ..cosim.scenario import ScenarioError, load_scenario_doc
from ..errors import InvalidValue
from ..files import atomic_directory, atomic_write

__all__ = ["export_ssp", "validate_ssd", "load_ssp", "read_default_experiment", "SSD_NAME", "NS"]

SSD_NAME = "SystemStructure.ssd"
NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "sasa": "urn:sasa:scenario:1",
}
OSP_ANNOTATION = "com.opensimulationplatform"
SASA_ANNOTATION = "org.sasa.scenario"
_TYPE_TAG = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean"}
_ZIP_DATE = (2020, 1, 1, 0, 0, 0)


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _num(x: float) -> str:
    return repr(float(x))


def _value_text(value, type_: str) -> str:
    if type_ == "Boolean":
        return "true" if value else "false"
    if type_ == "Integer":
        return str(int(value))
    return _num(value)


# ----------------------------------------------------------------------------------------------
# export


def build_ssd(scenario, fmu_sources: dict[str, str], source_text: str | None = None,
              integer_codes: bool = False) -> bytes:
    """The SystemStructure.ssd of a validated scenario (bytes, UTF-8); ``fmu_sources``: the
    package path of each instance's FMU. Enumeration parameters are ``ssv:Enumeration`` item
    names, or ``ssv:Integer`` codes with ``integer_codes``."""
    sc = scenario
    E = etree.Element
    S = etree.SubElement
    root = E(_q("ssd", "SystemStructureDescription"), nsmap=dict(NS))
    # every namespace is declared on the root: libcosim's SSP parser (boost property_tree) reads an
    # xmlns attribute on osp:Algorithm as a child "<xmlattr>" and rejects it as an unknown algorithm
    root.set("version", "1.0")
    root.set("name", sc.stem)
    root.set("generationTool", "sasa export-ssp")
    if sc.description:
        root.set("description", sc.description)
    system = S(root, _q("ssd", "System"), name=sc.stem)
    elements = S(system, _q("ssd", "Elements"))
    units: dict[str, object] = {}
    for name, inst in sc.instances.items():
        comp = S(elements, _q("ssd", "Component"), name=name, type="application/x-fmu-sharedlibrary",
                 source=fmu_sources[name])
        md = inst.model_description
        for ud in (md.unitDefinitions or []):
            units.setdefault(ud.name, ud)
        conns = S(comp, _q("ssd", "Connectors"))
        for mv in md.modelVariables:
            if mv.causality not in ("input", "output") or mv.type not in _TYPE_TAG:
                continue
            c = S(conns, _q("ssd", "Connector"), name=mv.name, kind=mv.causality)
            if mv.description:
                c.set("description", mv.description)
            t = S(c, _q("ssc", _TYPE_TAG[mv.type]))
            if mv.type == "Real" and mv.unit:
                t.set("unit", mv.unit)
        values = [(p, inst.variables[p], v) for p, v in inst.parameters.items()]
        values += [(v, inst.variables[v], val) for (i, v), val in sc.inputs.items() if i == name]
        if values:
            pb = S(S(comp, _q("ssd", "ParameterBindings")), _q("ssd", "ParameterBinding"))
            pv = S(pb, _q("ssd", "ParameterValues"))
            ps = S(pv, _q("ssv", "ParameterSet"), version="1.0", name=f"{name}_parameters")
            params = S(ps, _q("ssv", "Parameters"))
            for pname, var, val in values:
                p = S(params, _q("ssv", "Parameter"), name=pname)
                if var.items is not None and not integer_codes:   # ssv:Enumeration: the item name
                    S(p, _q("ssv", "Enumeration"),
                      value=next(n for n, code in var.items if code == val))
                    continue
                tag = _TYPE_TAG[var.type]
                S(p, _q("ssv", tag), value=_value_text(val, tag))
    conn_el = S(system, _q("ssd", "Connections"))
    for c in sc.connections:
        S(conn_el, _q("ssd", "Connection"), startElement=c.src, startConnector=c.src_var,
          endElement=c.dst, endConnector=c.dst_var)
    if units:
        ue = S(root, _q("ssd", "Units"))
        for uname in sorted(units):
            ud = units[uname]
            u = S(ue, _q("ssc", "Unit"), name=uname)
            bu = S(u, _q("ssc", "BaseUnit"))
            base = ud.baseUnit
            if base is not None:
                for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"):
                    v = getattr(base, k, 0)
                    if v:
                        bu.set(k, str(int(v)))
                if getattr(base, "factor", 1.0) != 1.0:
                    bu.set("factor", _num(base.factor))
                if getattr(base, "offset", 0.0) != 0.0:
                    bu.set("offset", _num(base.offset))
    de = S(root, _q("ssd", "DefaultExperiment"), startTime=_num(sc.start), stopTime=_num(sc.stop))
    ann = S(de, _q("ssd", "Annotations"))
    osp = S(ann, _q("ssc", "Annotation"), type=OSP_ANNOTATION)
    alg = S(S(osp, _q("osp", "Algorithm")), _q("osp", "FixedStepAlgorithm"))
    alg.set("baseStepSize", _num(sc.step))
    sa = S(ann, _q("ssc", "Annotation"), type=SASA_ANNOTATION)
    se = S(sa, _q("sasa", "Scenario"), step=_num(sc.step), algorithm=sc.algorithm)
    if source_text is not None:
        se.text = etree.CDATA(source_text)
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def validate_ssd(ssd: bytes | Path | str) -> None:
    """Validate a SystemStructure.ssd against the SSP 1.0 schema (raises ValueError with the errors)."""
    import fmpy

    xsd = Path(fmpy.__file__).resolve().parent / "ssp" / "schema" / "SystemStructureDescription.xsd"
    schema = etree.XMLSchema(file=str(xsd))
    if isinstance(ssd, (bytes, bytearray)):
        doc = etree.fromstring(bytes(ssd)).getroottree()
    else:
        doc = etree.parse(str(ssd))
    if not schema.validate(doc):
        errors = "\n".join(f"line {e.line}: {e.message}" for e in schema.error_log)
        raise InvalidValue(f"SystemStructure.ssd does not validate against the SSP 1.0 schema:\n{errors}")


def instance_values(scenario, name: str) -> dict:
    """The values a scenario gives instance ``name``: its parameters and its unconnected inputs."""
    inst = scenario.instances[name]
    values = dict(inst.parameters)
    values.update({v: val for (i, v), val in scenario.inputs.items() if i == name})
    return values


NATIVE_GENERATION_TOOL = "sasa.fmi.cbuild (native C)"


def starts_ignored(scenario) -> list[str]:
    """The instances given values whose FMU does not read its declared start values (the native
    FMUs compile theirs in): in a host that ignores the parameter bindings they run their
    defaults."""
    return [name for name, inst in scenario.instances.items()
            if instance_values(scenario, name) and inst.model_description is not None
            and inst.model_description.generationTool == NATIVE_GENERATION_TOOL]


def export_ssp(scenario, out: Path | str, integer_codes: bool = False) -> Path:
    """Write the SSP package of a validated scenario to ``out`` (.ssp); returns the path.

    An instance the scenario gives values (parameters, unconnected inputs) gets its own copy of
    its FMU whose modelDescription.xml declares those values as start values
    (:func:`sasa.fmi.start_values.with_start_values`; nothing else in the FMU changes, and the sasa
    FMUs run their declared start values), so a host that reads the connections but not the
    parameter bindings (FMPy's ``simulate_ssp``, fmu-manipulation-toolbox's containers) runs the
    scenario; the bindings stay for the hosts that read them. Instances without values share the
    FMU as it is. The native FMUs compile their start values in and do not read a copy's
    (:func:`starts_ignored` names such instances; ``sasa export-ssp`` warns).

    ``integer_codes``: for hosts that know no FMI 2.0 Enumeration nor ``ssv:Enumeration``
    (Ecos 0.7's ``ecos`` refuses the package: "Unknown XML node in ssv:Parameter"): the FMUs go in
    as their integer-coded copies (:mod:`sasa.interop.compat`) and the values as ``ssv:Integer``."""
    sc = scenario
    out = Path(out)
    fmu_sources: dict[str, str] = {}            # instance -> package path
    contents: dict[str, tuple[Path, dict]] = {}  # package path -> (FMU, start values)
    used: set[str] = set()
    shared: dict[Path, str] = {}
    for iname, inst in sc.instances.items():
        values = instance_values(sc, iname) if inst.fmu.suffix == ".fmu" else {}
        if not values and inst.fmu in shared:
            fmu_sources[iname] = shared[inst.fmu]
            continue
        name = f"{inst.fmu.stem}_{iname}.fmu" if values else inst.fmu.name
        k = 1
        while name in used:
            k += 1
            name = f"{inst.fmu.stem}_{k}.fmu"
        used.add(name)
        arc = f"resources/{name}"
        fmu_sources[iname] = arc
        contents[arc] = (inst.fmu, values)
        if not values:
            shared[inst.fmu] = arc
    try:
        source_text = Path(sc.path).read_text()
    except OSError:
        source_text = None
    ssd = build_ssd(sc, fmu_sources, source_text, integer_codes=integer_codes)
    validate_ssd(ssd)
    with (atomic_write(out, "wb", file_mode=0o644) as f,
          zipfile.ZipFile(f, "w", zipfile.ZIP_DEFLATED) as z):
        info = zipfile.ZipInfo(SSD_NAME, date_time=_ZIP_DATE)
        info.compress_type = zipfile.ZIP_DEFLATED
        z.writestr(info, ssd)
        for arc, (fmu, values) in sorted(contents.items()):
            info = zipfile.ZipInfo(arc, date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_STORED  # an FMU is a zip already
            if integer_codes and fmu.suffix == ".fmu":
                from .compat import integer_coded_copy
                fmu = integer_coded_copy(fmu)
            z.writestr(info, _with_starts(fmu, values) if values else fmu.read_bytes())
    return out


def _with_starts(fmu: Path, values: dict) -> bytes:
    """The bytes of a copy of ``fmu`` whose modelDescription.xml declares ``values`` as start
    values (entries, their order and time stamps kept)."""
    import io

    from ..fmi.start_values import with_start_values
    buf = io.BytesIO()
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            data = zin.read(info.filename)
            if info.filename == "modelDescription.xml":
                data = with_start_values(data, values)
            zout.writestr(info, data)
    return buf.getvalue()


# ----------------------------------------------------------------------------------------------
# import


def _read_ssd_bytes(ssp: Path) -> bytes:
    if ssp.is_dir():
        return (ssp / SSD_NAME).read_bytes()
    if ssp.suffix.lower() == ".ssd":
        return ssp.read_bytes()
    with zipfile.ZipFile(ssp) as z:
        return z.read(SSD_NAME)


def read_default_experiment(ssp: Path | str) -> tuple[float, float | None, float | None]:
    """(start, stop, step) of a package: DefaultExperiment and the OSP fixed-step annotation."""
    root = etree.fromstring(_read_ssd_bytes(Path(ssp)))
    de = root.find("ssd:DefaultExperiment", NS)
    start, stop, step = 0.0, None, None
    if de is not None:
        start = float(de.get("startTime", 0.0))
        stop = float(de.get("stopTime")) if de.get("stopTime") is not None else None
        alg = de.find("ssd:Annotations/ssc:Annotation/osp:Algorithm/osp:FixedStepAlgorithm", NS)
        if alg is not None:
            step = float(alg.get("baseStepSize"))
    return start, stop, step


def _extract(ssp: Path) -> Path:
    """Extract a package once per content into $TMPDIR/sasa-ssp-<hash>/ (kept for the run)."""
    h = hashlib.sha256(ssp.read_bytes()).hexdigest()[:16]
    d = Path(tempfile.gettempdir()) / f"sasa-ssp-{h}"
    if not (d / ".complete").is_file():
        with atomic_directory(d) as tmp, zipfile.ZipFile(ssp) as z:   # or another process's, if first
            z.extractall(tmp)
            (tmp / ".complete").write_text("")
    return d


def _typed(el) -> object:
    tag = etree.QName(el).localname
    v = el.get("value")
    if tag == "Real":
        return float(v)
    if tag == "Integer":
        return int(v)
    if tag == "Boolean":
        return v.strip() in ("true", "1")
    return v


def ssp_document(ssp: Path | str) -> tuple[dict, Path]:
    """The scenario document (as a TOML file would hold it) of an SSP package, and its base dir."""
    ssp = Path(ssp)
    try:
        base = ssp if ssp.is_dir() else (ssp.parent if ssp.suffix.lower() == ".ssd" else _extract(ssp))
        raw = (base / SSD_NAME).read_bytes() if ssp.suffix.lower() != ".ssd" else ssp.read_bytes()
        root = etree.fromstring(raw)
    except (OSError, zipfile.BadZipFile, KeyError, etree.XMLSyntaxError) as e:
        raise ScenarioError(ssp, "", f"cannot read the SSP package: {e}")
    try:
        validate_ssd(raw)
    except ValueError as e:
        raise ScenarioError(ssp, SSD_NAME, str(e))
    doc: dict = {}
    sasa = root.find("ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation/sasa:Scenario", NS)
    if sasa is not None and sasa.text and sasa.text.strip():
        try:
            src = tomllib.loads(sasa.text)
        except tomllib.TOMLDecodeError as e:
            raise ScenarioError(ssp, f"annotation {SASA_ANNOTATION}", f"not valid TOML: {e}")
        for k in ("description", "simulation", "output", "metrics", "bounds"):
            if k in src:
                doc[k] = src[k]
    sim = dict(doc.get("simulation", {}))
    start, stop, step = read_default_experiment(ssp if ssp.suffix.lower() == ".ssd" else base)
    sim["start"] = start
    if stop is not None:
        sim["stop"] = stop
    if sasa is not None and sasa.get("step"):
        sim["step"] = float(sasa.get("step"))
        sim["algorithm"] = sasa.get("algorithm", sim.get("algorithm", "jacobi"))
    elif step is not None:
        sim["step"] = step
        sim.setdefault("algorithm", "jacobi")  # libcosim's fixed-step algorithm is a Jacobi scheme
    doc["simulation"] = sim
    if "description" not in doc and root.get("description"):
        doc["description"] = root.get("description")

    system = root.find("ssd:System", NS)
    instances: dict = {}
    comp_inputs: dict[str, set[str]] = {}
    for comp in system.findall("ssd:Elements/ssd:Component", NS):
        name = comp.get("name")
        src = comp.get("source")
        fmu = (base / src).resolve()
        table: dict = {"fmu": str(fmu), "parameters": {}}
        comp_inputs[name] = {c.get("name") for c in comp.findall("ssd:Connectors/ssd:Connector", NS)
                             if c.get("kind") == "input"}
        for p in comp.findall("ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterValues/"
                              "ssv:ParameterSet/ssv:Parameters/ssv:Parameter", NS):
            val_el = next(iter(p), None)
            if val_el is None:
                continue
            pname = p.get("name")
            if pname in comp_inputs[name]:
                doc.setdefault("inputs", {})[f"{name}.{pname}"] = _typed(val_el)
            else:
                table["parameters"][pname] = _typed(val_el)
        instances[name] = table
    doc["instances"] = instances
    doc["connections"] = [
        f"{c.get('startElement')}.{c.get('startConnector')} -> {c.get('endElement')}.{c.get('endConnector')}"
        for c in system.findall("ssd:Connections/ssd:Connection", NS)]
    return doc, base


def load_ssp(ssp: Path | str, build_missing: Callable[[Path], None] | None = None):
    """Read an SSP package into a validated Scenario (see the module docstring)."""
    ssp = Path(ssp)
    doc, base = ssp_document(ssp)
    sc = load_scenario_doc(doc, base / f"{ssp.stem}.ssp.toml")
    return replace(sc, path=ssp)
