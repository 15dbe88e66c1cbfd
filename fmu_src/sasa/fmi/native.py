"""The status shim of the FMI 2.0 FMUs: build-time compilation and the run-time status channel.

pythonfmu 0.7.0's library cannot return fmi2Error for a recoverable error of the Python slave
(module doc of :mod:`sasa.fmi.shells`, "Errors"). The status shim (``status_shim.c``, next to this
module) is a small C library that becomes the FMU's linux64 binary
(``binaries/linux64/<modelIdentifier>.so``): it forwards every FMI 2.0 co-simulation function to
pythonfmu's library, shipped renamed as ``binaries/linux64/<modelIdentifier>_pythonfmu.so``, and
returns the worse of pythonfmu's status and a status the Python slave reported during the call.

Build time: :func:`compile_status_shim` compiles it with the system C compiler (``$CC``, else
``cc``, ``gcc`` or ``clang``) against FMPy's copy of the FMI 2.0 headers, with fixed flags and no
debug information or file names in the output, so a rebuild gives the same bytes.

Run time: :func:`status_reporter` finds, for one FMU instance, the shim the host loaded (the
binary next to the instance's ``resources/`` directory, opened with ``RTLD_NOLOAD``: never a
fresh copy) and returns a function ``report(status) -> bool``; True means the status will be
returned by the FMI call in progress on this thread, False (or no reporter at all) that the
caller must fall back to pythonfmu's own statuses (exception -> fmi2Fatal, False -> fmi2Discard).
This module is embedded in the FMUs (the shells import it); the compiler part is only used by
:mod:`sasa.fmi.build`.
"""
from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Callable

from ..ccompiler import find_compiler

SHIM_SOURCE = Path(__file__).with_name("status_shim.c")
SHIM_PLATFORM = "linux64"
"""The only FMU platform the shim is built for (pythonfmu's win64 binary stays as it is)."""
TARGET_SUFFIX = "_pythonfmu"
"""pythonfmu's library in the FMU: binaries/linux64/<modelIdentifier>_pythonfmu.so."""
CFLAGS = ("-O2", "-shared", "-fPIC", "-fvisibility=hidden", "-pthread", "-s", "-Wall")
"""Fixed compiler flags: no -g, stripped (-s): the output names neither the source path nor a
time stamp (the GNU build-id is a hash of the content)."""

# FMI status values (fmi2Status) a shell reports
OK, WARNING, DISCARD, ERROR, FATAL = range(5)


# --------------------------------------------------------------------------------------------
# build time

class ShimUnavailable(RuntimeError):
    """The shim cannot be built here (no C compiler, no FMI headers, a failing compiler)."""


def fmi2_header_dir() -> Path:
    """The directory holding fmi2Functions.h (FMPy's copy of the FMI 2.0 standard headers)."""
    try:
        import fmpy
    except ImportError as e:  # pragma: no cover - fmpy is a dependency
        raise ShimUnavailable("FMPy (which ships the FMI 2.0 headers) is not installed") from e
    d = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (d / "fmi2Functions.h").is_file():
        raise ShimUnavailable(f"no fmi2Functions.h in {d}")
    return d


def compile_status_shim() -> bytes:
    """Compile status_shim.c; return the shared library's bytes.

    Raises :class:`ShimUnavailable` when there is no C compiler, no FMI 2.0 headers, the platform
    is not Linux or the compiler fails (its output in the message).
    """
    if not sys.platform.startswith("linux"):
        raise ShimUnavailable(f"the status shim is built for {SHIM_PLATFORM} only "
                              f"(this is {sys.platform})")
    cc = find_compiler()
    if cc is None:
        raise ShimUnavailable("no C compiler found ($CC, cc, gcc or clang)")
    include = fmi2_header_dir()
    with tempfile.TemporaryDirectory(prefix="sasa_shim_") as tmp:
        # compile in the temporary directory with relative names: nothing of the path gets in
        shutil.copyfile(SHIM_SOURCE, Path(tmp) / "status_shim.c")
        cmd = [*cc, *CFLAGS, f"-I{include}", "status_shim.c", "-o", "status_shim.so", "-ldl"]
        env = dict(os.environ, LC_ALL="C")
        env.pop("SOURCE_DATE_EPOCH", None)
        try:
            p = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True, env=env, timeout=120)
        except (OSError, subprocess.TimeoutExpired) as e:
            raise ShimUnavailable(f"{' '.join(cmd)}: {e}") from e
        if p.returncode != 0:
            raise ShimUnavailable(f"{' '.join(cmd)} failed (exit {p.returncode}):\n"
                                  f"{(p.stderr or p.stdout).strip()}")
        return (Path(tmp) / "status_shim.so").read_bytes()


# --------------------------------------------------------------------------------------------
# run time (inside the FMU)

def shim_path(resources: str | os.PathLike | None, model_identifier: str) -> Path | None:
    """Where the shim of an FMU extracted with this resources directory is."""
    if not resources:
        return None
    return Path(resources).parent / "binaries" / SHIM_PLATFORM / f"{model_identifier}.so"


def status_reporter(resources, model_identifier: str) -> Callable[[int], bool] | None:
    """The status channel of the shim that the host loaded for this FMU, or None.

    None when the platform is not Linux, there is no shim next to ``resources`` or it is not the
    library loaded in this process (``RTLD_NOLOAD``: a library that is not loaded is never
    loaded here; a host that copied the binary elsewhere gets None). The reference taken by the
    look-up is given back at once (``dlclose``): the host keeps the shim loaded while the
    instance lives, and the reporter is only called inside the host's calls into it.
    """
    if not sys.platform.startswith("linux") or not hasattr(os, "RTLD_NOLOAD"):
        return None
    path = shim_path(resources, model_identifier)
    if path is None or not path.is_file():
        return None
    try:
        lib = ctypes.CDLL(str(path), mode=os.RTLD_NOLOAD | os.RTLD_NOW | os.RTLD_LOCAL)
    except OSError:
        return None  # not loaded in this process
    try:
        fn = lib.sasa_shim_report_status
        version = lib.sasa_shim_version
    except AttributeError:
        fn = None  # pythonfmu's own library (an FMU built without the shim)
    if fn is not None:
        version.restype = ctypes.c_int
        version.argtypes = []
        ok = version() >= 1
        addr = ctypes.cast(fn, ctypes.c_void_p).value
    _dlclose(lib)
    if fn is None or not ok:
        return None
    report = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_int)(addr)

    def reporter(status: int) -> bool:
        return bool(report(int(status)))

    return reporter


def _dlclose(lib: ctypes.CDLL) -> None:
    try:
        import _ctypes
        _ctypes.dlclose(lib._handle)
    except Exception:  # noqa: BLE001 - keeping the reference is harmless
        pass
