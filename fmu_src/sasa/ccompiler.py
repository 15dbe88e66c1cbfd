"""The system C compiler, for the small C libraries sasa builds (the plant kernel,
:mod:`sasa.stepper_kernel`, the master's fixed-step loop, :mod:`sasa.cosim.fixedstep`, and the
FMU status shim, :mod:`sasa.fmi.native`), and the cache of the libraries compiled on first use.

A library compiled from ``source`` is named after a hash of the source and of the headers it
includes (``_<stem>-<hash>.so``), so a stale library is never loaded; it lives beside the source
or, where the package directory is not writable, in ``$SASA_CACHE_DIR`` (default
``~/.cache/sasa``).
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import re
import shlex
import shutil
import subprocess
from pathlib import Path

from .files import atomic_write

C_DIR = Path(__file__).parent / "c"
"""The package's C sources, one tree by purpose:

* ``include/``: the headers shared by more than one part (``stepper_kernel.h``: the plant
  kernel's types and entry points, for the kernel and the native plant; ``sasa_model.h``: the
  model interface of the native FMUs, for their FMI layers and model files);
* ``kernel/``: the plant's substep loop (``stepper_kernel.c``), compiled at run time by
  :mod:`sasa.stepper_kernel`, embedded in the pythonfmu FMUs and included by the native plant;
* ``loop/``: the master's fixed-step loop (``fixedstep_loop.c``), compiled at run time by
  :mod:`sasa.cosim.fixedstep`;
* ``shim/``: the pythonfmu FMUs' status shim (``status_shim.c``), :mod:`sasa.fmi.native`;
* ``fmu/``: the native FMUs' shared FMI 2.0 and 3.0 layers and common guards;
* ``models/``: one model file (and header) per native FMU, with the numerics they share
  (Galerkin, linear algebra), :mod:`sasa.fmi.cbuild`.
"""
INCLUDE_DIR = C_DIR / "include"
"""The shared headers (``#include "..."`` finds them beside the source, then here)."""
NO_COMPILER = "no C compiler ($CC, cc, gcc or clang) found"
"""What the messages say when :func:`find_compiler` finds none."""
_LOCAL_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"', re.M)


def find_compiler() -> list[str] | None:
    """The C compiler command: $CC if set, else the first of cc, gcc, clang on PATH (or None)."""
    cc = os.environ.get("CC", "").strip()
    if cc:
        cmd = shlex.split(cc)
        if shutil.which(cmd[0]):
            return cmd
        return None
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return [path]
    return None


def cache_dir() -> Path:
    """Where libraries are compiled when the package directory is not writable."""
    return Path(os.environ.get("SASA_CACHE_DIR", Path.home() / ".cache" / "sasa"))


def local_includes(source: Path) -> list[Path]:
    """The files ``source`` includes with quotes, and those they include, found beside the
    including file or in :data:`INCLUDE_DIR` (in the order first included; one not found there
    is left to the compiler)."""
    found: list[Path] = []
    todo = [Path(source)]
    while todo:
        including = todo.pop(0)
        for name in _LOCAL_INCLUDE.findall(including.read_text()):
            for d in (including.parent, INCLUDE_DIR):
                path = d / name
                if path.is_file() and path not in found:
                    found.append(path)
                    todo.append(path)
                    break
    return found


def library_name(source: Path, stem: str) -> str:
    """File name of the library compiled from the current ``source`` and the headers it includes
    (:func:`local_includes`): ``_<stem>-<hash>.so``."""
    h = hashlib.sha256(Path(source).read_bytes())
    for path in local_includes(source):
        h.update(b"\0" + path.name.encode() + b"\0" + path.read_bytes())
    return f"_{stem}-{h.hexdigest()[:12]}.so"


def compile_library(source: Path, stem: str, cflags, what: str,
                    dest_dir: Path | None = None) -> Path:
    """Compile ``source`` (with ``cflags``, linked to libm) into dest_dir (default: beside the
    source) and return the library's path; ``what`` names it in errors.

    The compiler runs in the source directory on the bare file name (the shared headers by a
    relative ``-I``), so the output does not depend on where the package lives (byte-identical
    FMU rebuilds); the library appears atomically (concurrent compilers never see half a file).
    Raises RuntimeError if no compiler is found or the compilation fails.
    """
    source = Path(source)
    cc = find_compiler()
    if cc is None:
        raise RuntimeError(f"{NO_COMPILER} to build {what}")
    dest_dir = Path(dest_dir) if dest_dir is not None else source.parent
    dest_dir.mkdir(parents=True, exist_ok=True)
    target = dest_dir / library_name(source, stem)
    write = atomic_write(target, "wb", file_mode=0o755)
    with write:               # the compiler writes the temporary file write.tmp
        include = os.path.relpath(INCLUDE_DIR, source.parent)
        proc = subprocess.run([*cc, *cflags, "-I", include, source.name, "-o", write.tmp, "-lm"],
                              cwd=source.parent, capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"compiling {source.name} failed:\n{proc.stderr}")
        os.chmod(write.tmp, 0o755)
    return target


def find_library(source: Path, stem: str) -> Path | None:
    """The library compiled from the current ``source``, beside it or in :func:`cache_dir`."""
    name = library_name(source, stem)
    for d in (Path(source).parent, cache_dir()):
        if (d / name).is_file():
            return d / name
    return None


def find_or_compile(source: Path, stem: str, cflags, what: str) -> Path | None:
    """:func:`find_library`, else a compilation beside the source, else in the cache; None if
    neither works (no compiler, no writable place)."""
    path = find_library(source, stem)
    if path is not None:
        return path
    for d in (Path(source).parent, cache_dir()):
        try:
            return compile_library(source, stem, cflags, what, d)
        except (OSError, RuntimeError):
            continue
    return None


class Library:
    """A C library of the package, found or compiled on first use (:func:`find_or_compile`) and
    opened with the ctypes signatures of its entry points: ``signatures`` maps each name to
    (restype, argtypes). :meth:`load` tries once per process; the environment variable
    ``disable_env`` set to anything but "" or "0" makes it return None (the Python path)."""

    def __init__(self, source: Path, stem: str, cflags, what: str, signatures: dict,
                 disable_env: str):
        self.source, self.stem, self.cflags, self.what = source, stem, cflags, what
        self.signatures, self.disable_env = signatures, disable_env
        self._lib: ctypes.CDLL | None = None
        self._tried = False

    def load(self) -> ctypes.CDLL | None:
        """The opened library, or None (disabled, no compiler, no writable place, no source)."""
        if os.environ.get(self.disable_env, "") not in ("", "0"):
            return None
        if self._tried:                # one attempt per process: no compiler run per caller
            return self._lib
        self._tried = True
        try:
            path = find_or_compile(self.source, self.stem, self.cflags, self.what)
        except OSError:                # the source is gone (an FMU's extraction directory)
            return None
        if path is None:
            return None
        lib = ctypes.CDLL(str(path))
        for name, (restype, argtypes) in self.signatures.items():
            fn = getattr(lib, name)
            fn.restype, fn.argtypes = restype, argtypes
        self._lib = lib
        return lib

    def setup(self, label: str, without: str) -> int:
        """Find or compile the library now (the Makefile's setup: ``python -m`` of its module) and
        print where it is after ``label``; without a compiler say so, with ``without`` (what
        runs instead), on stderr. Returns 0 either way."""
        import sys

        try:
            path = find_library(self.source, self.stem) or compile_library(
                self.source, self.stem, self.cflags, self.what)
        except (OSError, RuntimeError) as e:
            print(f"sasa: {self.what} not built ({e}); {without}", file=sys.stderr)
            return 0
        print(f"{label}: {path}")
        return 0
