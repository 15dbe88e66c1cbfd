"""Whether the FMUs of a build directory were built from the current sources.

``sasa build --if-stale`` (what ``make all`` runs) skips the build when the directory's stamp,
written by the last build, holds the fingerprint of what a build now would use: every .py, .c
and .h file of the sasa package, the build options, the interpreter, the pythonfmu version and
the C compiler; and every FMU it lists is still there.
"""
from __future__ import annotations

import hashlib
import json
import sys
from importlib import metadata
from pathlib import Path
from typing import Any, Iterable

__all__ = ["STAMP", "fingerprint", "up_to_date", "write_stamp"]

STAMP = ".sasa-build.json"
"""The stamp's file name in the build directory."""

_SOURCES = {".py", ".c", ".h"}


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "-"


def fingerprint(options: dict[str, Any]) -> str:
    """SHA-256 (hex) of the package's sources, ``options`` (JSON-able), the interpreter, the
    pythonfmu / pythonfmu3 versions and the C compiler found (:func:`sasa.ccompiler.find_compiler`)."""
    from ..ccompiler import find_compiler
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.suffix in _SOURCES and p.is_file() and "__pycache__" not in p.parts:
            h.update(p.relative_to(root).as_posix().encode() + b"\0")
            h.update(p.read_bytes() + b"\0")
    h.update(json.dumps(options, sort_keys=True).encode())
    h.update(sys.version.encode())
    h.update(f"{_version('pythonfmu')} {_version('pythonfmu3')} {find_compiler()!r}".encode())
    return h.hexdigest()


def up_to_date(out_dir: Path, fp: str) -> list[Path] | None:
    """The FMUs of the last build in ``out_dir`` if its stamp holds ``fp`` and they all exist,
    else None."""
    try:
        data = json.loads((Path(out_dir) / STAMP).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("fingerprint") != fp:
        return None
    files = [Path(out_dir) / f for f in data.get("files", [])]
    return files if files and all(f.is_file() for f in files) else None


def write_stamp(out_dir: Path, fp: str, paths: Iterable[Path]) -> None:
    """Record ``fp`` and the FMUs just built (paths under ``out_dir``) in ``out_dir``'s stamp."""
    import os
    from ..files import atomic_write
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = [Path(os.path.relpath(p, out_dir)).as_posix() for p in paths]
    with atomic_write(out_dir / STAMP, "w") as f:
        json.dump({"fingerprint": fp, "files": files}, f, indent=1)
