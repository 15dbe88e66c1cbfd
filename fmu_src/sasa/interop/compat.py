"""FMI 2.0 FMUs for importers that ignore Enumeration variables: the codes as plain Integers.

The sasa FMUs declare their integer codes (``discretisation``, ``profile``, ``actuator_reading``,
``sample_delay``) as FMI ``<Enumeration>`` types, so an importer can offer a drop-down list
Two hosts this project supports skip such variables:

* libcosim 0.0.6 (libcosimpy) logs "FMI 2.0 Enumeration variable type not supported, variable
  with name profile will be ignored": the parameter cannot be set;
* Ecos (ecospy 0.7.2) registers no variable for it ("No variable named 'profile' of type int").

FMI 2.0 reads and writes an Enumeration with fmi2GetInteger/fmi2SetInteger, so the same binary
serves both declarations. :func:`integer_coded_fmu` rewrites only ``modelDescription.xml``: every
``<Enumeration declaredType=...>`` becomes ``<Integer>`` with the same start, min and max (the
description keeps the meaning of each code), and the enumeration types are dropped. Value
references, GUID, binaries and sources are unchanged. ``sasa build --integer-codes`` writes such
FMUs; :mod:`sasa.interop.libcosim` and :mod:`sasa.interop.ecos` make them on the fly
(:func:`integer_coded_copy`).
"""
from __future__ import annotations

import hashlib
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from ..errors import InvalidValue
from ..files import atomic_write

__all__ = ["has_enumerations", "integer_coded_model_description", "integer_coded_fmu",
           "integer_coded_copy"]


def has_enumerations(fmu: Path | str) -> bool:
    """True if the FMU's modelDescription.xml declares an Enumeration variable."""
    with zipfile.ZipFile(fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    return any(sv.find("Enumeration") is not None for sv in root.iter("ScalarVariable")) or \
        root.find("ModelVariables/Enumeration") is not None


def integer_coded_model_description(xml: bytes) -> bytes:
    """An FMI 2.0 modelDescription.xml with every Enumeration variable declared as an Integer."""
    root = ET.fromstring(xml)
    if root.get("fmiVersion") != "2.0":
        raise InvalidValue(f"fmiVersion = {root.get('fmiVersion')!r}: integer codes are written for FMI 2.0 "
                           "only (allowed: '2.0')")
    for sv in root.iter("ScalarVariable"):
        el = sv.find("Enumeration")
        if el is not None:
            el.tag = "Integer"
            el.attrib.pop("declaredType", None)
            el.attrib.pop("quantity", None)
    td = root.find("TypeDefinitions")
    if td is not None:
        for st in list(td):
            if st.find("Enumeration") is not None:
                td.remove(st)
        if len(td) == 0:
            root.remove(td)
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def integer_coded_fmu(src: Path | str, dst: Path | str) -> Path:
    """Write a copy of the FMU ``src`` to ``dst`` with :func:`integer_coded_model_description`
    (atomically: a failure leaves no partial file)."""
    src, dst = Path(src), Path(dst)
    with zipfile.ZipFile(src) as zin:
        entries = [(info, zin.read(info.filename)) for info in zin.infolist()]
    with atomic_write(dst, "wb") as f, zipfile.ZipFile(f, "w", zipfile.ZIP_DEFLATED) as zout:
        for info, data in entries:
            if info.filename == "modelDescription.xml":
                data = integer_coded_model_description(data)
            zout.writestr(info, data)
    return dst


def integer_coded_copy(src: Path | str) -> Path:
    """``src`` itself if it declares no Enumeration, else its integer-coded copy, made once per
    FMU content in ``$TMPDIR/sasa-intcodes-<sha256>/``."""
    src = Path(src)
    if not has_enumerations(src):
        return src
    digest = hashlib.sha256(src.read_bytes()).hexdigest()[:20]
    dst = Path(tempfile.gettempdir()) / f"sasa-intcodes-{digest}" / src.name
    if not dst.exists():
        integer_coded_fmu(src, dst)
    return dst
