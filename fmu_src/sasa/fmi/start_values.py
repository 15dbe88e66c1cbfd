"""Start values as the modelDescription declares them: read by the FMU, rewritten in copies.

An FMU's start values are those of its modelDescription.xml: a host that sets nothing runs
them. The pythonfmu shells read the parameters' and inputs' start values from the
modelDescription.xml next to their ``resources/`` directory when they are instantiated
(:func:`declared_starts`), so a copy of an FMU whose modelDescription declares other start values
(:func:`with_start_values`, what ``sasa export-ssp`` packs: a scenario's parameters) runs with
those, in any host. Without that file (a host that extracts only ``resources/``) the interface's
defaults stand, which the builds declare too.

FMI 2.0: one ScalarVariable per interface variable, value reference = position. FMI 3.0: the
indexed groups as arrays (:func:`sasa.fmi.interface.fmi3_variables`), ``start`` a list.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping
from xml.etree import ElementTree as ET

from ..errors import InvalidValue, UnknownName
from .interface import Interface, fmi3_variables

__all__ = ["declared_starts", "with_start_values", "parse_start", "start_text"]

STARTS_MARK = "(start values: sasa.fmi.start_values)"
"""Appended to the generationTool of a modelDescription whose start values
:func:`with_start_values` rewrote; the FMU parses only such a modelDescription (a build's own
declares the interface's starts, which the FMU holds already)."""

_FMI3_TYPES = {"Float64": "Real", "Int32": "Integer", "Int64": "Integer", "Boolean": "Boolean",
               "Enumeration": "Integer"}


def parse_start(text: str, type_: str):
    """One start value of an FMI type ("Real", "Integer", "Boolean") from its XML text."""
    if type_ == "Boolean":
        if text not in ("true", "false", "1", "0"):
            raise InvalidValue(f"not an xs:boolean: {text!r}")
        return text in ("true", "1")
    if type_ == "Integer":
        return int(text)
    return float(text)     # xs:double: NaN, INF, -INF read as Python does


def start_text(value, type_: str) -> str:
    """The XML text of a start value (shortest round trip for Real; NaN for not-a-number)."""
    if type_ == "Boolean":
        return "true" if value else "false"
    if type_ == "Integer":
        return str(int(value))
    x = float(value)
    if math.isnan(x):
        return "NaN"
    if math.isinf(x):
        return "INF" if x > 0 else "-INF"
    r = repr(x)
    return r[:-2] if r.endswith(".0") else r


def declared_starts(xml: bytes, iface: Interface) -> dict[int, Any]:
    """{interface position: start value} of the parameters and inputs that ``xml`` (the FMU's
    modelDescription, FMI 2.0 or 3.0) declares. Raises ValueError if its variables are not
    ``iface``'s."""
    root = ET.fromstring(xml)
    out: dict[int, Any] = {}
    mv = root.find("ModelVariables")
    if root.get("fmiVersion", "").startswith("3"):
        vars3 = fmi3_variables(iface)
        els = list(mv)
        if [e.get("name") for e in els[:len(vars3)]] != [v.name for v in vars3]:
            raise InvalidValue(f"{iface.model_name}: the modelDescription's variables differ")
        for el, v3 in zip(els, vars3):
            if v3.spec.causality not in ("parameter", "input") or el.get("start") is None:
                continue
            texts = el.get("start").split()
            if len(texts) != len(v3.positions):
                raise InvalidValue(f"{v3.name}: {len(texts)} start values, {len(v3.positions)} elements")
            for p, t in zip(v3.positions, texts):
                out[p] = parse_start(t, iface.variables[p].type)
        return out
    svs = mv.findall("ScalarVariable")
    if [sv.get("name") for sv in svs] != [v.name for v in iface]:
        raise InvalidValue(f"{iface.model_name}: the modelDescription's variables differ")
    for p, (sv, spec) in enumerate(zip(svs, iface)):
        if spec.causality not in ("parameter", "input"):
            continue
        el = next(iter(sv), None)
        if el is not None and el.get("start") is not None:
            out[p] = parse_start(el.get("start"), spec.type)
    return out


def read_declared_starts(resources: str | Path | None, iface: Interface) -> dict[int, Any]:
    """:func:`declared_starts` of the modelDescription.xml beside ``resources`` (the FMU's
    extracted resources directory); {} when there is none."""
    if not resources:
        return {}
    path = Path(resources).parent / "modelDescription.xml"
    if not path.is_file():
        return {}
    xml = path.read_bytes()
    if STARTS_MARK.encode() not in xml:
        return {}      # the build's own modelDescription: it declares the interface's starts
    return declared_starts(xml, iface)


def with_start_values(xml: bytes, values: Mapping[str, Any]) -> bytes:
    """``xml`` (a modelDescription, FMI 2.0 or 3.0) with the start values of the named scalar
    variables (``eta_0[2]``: an element of an FMI 3.0 array) replaced; nothing else changes.
    Raises KeyError for a name that is not a parameter or input with a start value."""
    root = ET.fromstring(xml)
    mv = root.find("ModelVariables")
    todo = dict(values)
    if root.get("fmiVersion", "").startswith("3"):
        for el in mv:
            name = el.get("name")
            if el.get("start") is None or el.get("causality") not in ("parameter", "input"):
                continue
            texts = el.get("start").split()
            type_ = _FMI3_TYPES.get(el.tag, "Real")
            changed = False
            for k in range(len(texts)):
                key = f"{name}[{k + 1}]" if el.find("Dimension") is not None else name
                if key in todo:
                    texts[k] = start_text(todo.pop(key), type_)
                    changed = True
            if changed:
                el.set("start", " ".join(texts))
    else:
        for sv in mv.findall("ScalarVariable"):
            name = sv.get("name")
            if name not in todo or sv.get("causality") not in ("parameter", "input"):
                continue
            el = next(iter(sv))
            type_ = {"Enumeration": "Integer"}.get(el.tag, el.tag)
            el.set("start", start_text(todo.pop(name), type_))
    if todo:
        raise UnknownName(f"no parameter or input with a start value named {sorted(todo)}")
    tool = root.get("generationTool", "")
    if STARTS_MARK not in tool:
        root.set("generationTool", f"{tool} {STARTS_MARK}".strip())
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)
