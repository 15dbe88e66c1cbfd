"""sasa.files: an atomic write replaces the file whole or leaves it as it was."""
from __future__ import annotations

import ast
import os
import stat
import zipfile
from pathlib import Path

import pytest

import sasa
from sasa.files import atomic_directory, atomic_write

PACKAGE = Path(sasa.__file__).resolve().parent


def test_a_write_replaces_the_file_and_leaves_no_temp_file(tmp_path):
    p = tmp_path / "sub" / "a.txt"
    with atomic_write(p) as f:
        f.write("new")
        assert not p.exists()               # nothing at the destination before the rename
    assert p.read_text() == "new"
    assert sorted(x.name for x in p.parent.iterdir()) == ["a.txt"]
    mask = os.umask(0o022)
    os.umask(mask)
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~mask   # as open() would make it


def test_a_failing_write_leaves_the_old_file_intact(tmp_path):
    p = tmp_path / "a.csv"
    p.write_text("old,content\n")
    with pytest.raises(ZeroDivisionError):
        with atomic_write(p) as f:
            f.write("half a fi")
            f.flush()
            1 / 0
    assert p.read_text() == "old,content\n"
    assert [x.name for x in tmp_path.iterdir()] == ["a.csv"]    # the temp file is gone


def test_a_failing_zip_write_leaves_the_old_fmu_intact(tmp_path):
    """The way build and SSP export write an archive: ZipFile on the atomic file object."""
    p = tmp_path / "X.fmu"
    with atomic_write(p, "wb", file_mode=0o644) as f, zipfile.ZipFile(f, "w") as z:
        z.writestr("modelDescription.xml", "<old/>")
    old = p.read_bytes()
    assert stat.S_IMODE(p.stat().st_mode) == 0o644
    with pytest.raises(KeyError):
        with atomic_write(p, "wb") as f, zipfile.ZipFile(f, "w") as z:
            z.writestr("modelDescription.xml", "<new/>")
            {}["missing source"]
    assert p.read_bytes() == old
    with zipfile.ZipFile(p) as z:
        assert z.read("modelDescription.xml") == b"<old/>"


def test_a_directory_appears_whole_or_not_at_all(tmp_path):
    d = tmp_path / "cache"
    with pytest.raises(OSError):
        with atomic_directory(d) as tmp:
            (tmp / "a").write_text("1")
            raise OSError("disk full")
    assert list(tmp_path.iterdir()) == []
    with atomic_directory(d) as tmp:
        (tmp / "a").write_text("1")
        assert not d.exists()
    assert (d / "a").read_text() == "1" and [x.name for x in tmp_path.iterdir()] == ["cache"]
    with atomic_directory(d) as tmp:        # made meanwhile by another process: that one is kept
        (tmp / "a").write_text("2")
    assert (d / "a").read_text() == "1" and [x.name for x in tmp_path.iterdir()] == ["cache"]
    with atomic_directory(tmp_path / "other") as tmp:
        tmp.rmdir()                         # the caller removed it: nothing is kept
    assert [x.name for x in tmp_path.iterdir()] == ["cache"]


_REPLACE_ALLOWED = {"files.py"}
"""Modules that may call os.replace / Path.rename themselves."""


def _renames(source: str) -> list[int]:
    """Lines of the ``os.replace(...)``, ``os.rename(...)`` and ``x.rename(...)`` calls."""
    return [node.lineno for node in ast.walk(ast.parse(source))
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
            and (node.func.attr == "rename" or node.func.attr == "replace"
                 and isinstance(node.func.value, ast.Name) and node.func.value.id == "os")]


def test_no_module_renames_a_file_itself():
    """Temp file then rename is written once, in sasa.files."""
    assert _renames("import os\nos.replace(a, b)\np.rename(q)\ns.replace('a', 'b')\n") == [2, 3]
    found = []
    for f in sorted(PACKAGE.rglob("*.py")):
        rel = f.relative_to(PACKAGE).as_posix()
        lines = _renames(f.read_text())
        if rel in _REPLACE_ALLOWED:
            assert lines, f"{rel} renames nothing: remove it from _REPLACE_ALLOWED"
        else:
            found += [f"{rel}:{n}" for n in lines]
    assert not found, "write through sasa.files.atomic_write / atomic_directory:\n" + "\n".join(found)
