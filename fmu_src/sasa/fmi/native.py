"""The status shim of the FMI 2.0 FMUs: build-time compilation and the run-time status channel.

pythonfmu 0.7.0's library cannot return fmi2Error for a recoverable error of the Python slave
(module doc of :mod:`sasa.fmi.shells`, "Errors"). The status shim (``sasa/c/shim/status_shim.c``)
is a small C library that becomes the FMU's linux64 binary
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
Run time, exit safety: :func:`make_exit_safe` repairs pythonfmu's (and pythonfmu3's) teardown
for one FMU binary in this process; every slave script calls it first (:func:`prepare_slave`,
before it imports numpy and scipy) and every shell when it is created (see its docstring).
Run time, a host that cannot import the shell (no scipy): :func:`report_import_failure` (FMI 2.0,
through the shim's ``sasa_shim_report_instantiate_error``) and :func:`unavailable_slave` (FMI
3.0) make instantiation fail with a message naming the missing module.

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

from ..ccompiler import C_DIR, find_compiler
from ..errors import SasaError

SHIM_SOURCE = C_DIR / "shim" / "status_shim.c"
SHIM_PLATFORM = "linux64"
"""The only FMU platform the shim is built for (pythonfmu's win64 binary stays as it is)."""
TARGET_SUFFIX = "_pythonfmu"
"""pythonfmu's library in the FMU: binaries/linux64/<modelIdentifier>_pythonfmu.so."""
CFLAGS = ("-O2", "-shared", "-fPIC", "-fvisibility=hidden", "-pthread", "-s", "-Wall",
          "-Wl,-z,nodelete")
"""Fixed compiler flags: no -g, stripped (-s): the output names neither the source path nor a
time stamp (the GNU build-id is a hash of the content). ``-z nodelete``: a host's dlclose never
unmaps the shim, so the pythonfmu library it opened (and never closes) stays reachable."""
BINARY_PLATFORMS = ("linux64", "x86_64-linux")
"""The Linux binary folders of FMI 2.0 and FMI 3.0 FMUs."""

# FMI status values (fmi2Status) a shell reports
OK, WARNING, DISCARD, ERROR, FATAL = range(5)


# --------------------------------------------------------------------------------------------
# build time

class ShimUnavailable(SasaError, RuntimeError):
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
    lib = _loaded_shim(resources, model_identifier)
    if lib is None:
        return None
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


def _loaded_shim(resources, model_identifier: str) -> ctypes.CDLL | None:
    """A new reference to the status shim next to ``resources`` if this process has it loaded
    (``RTLD_NOLOAD``: never loads it), else None (not Linux, no shim, or not loaded); the caller
    gives the reference back with :func:`_dlclose`."""
    if not sys.platform.startswith("linux") or not hasattr(os, "RTLD_NOLOAD"):
        return None
    path = shim_path(resources, model_identifier)
    if path is None or not path.is_file():
        return None
    try:
        return ctypes.CDLL(str(path), mode=os.RTLD_NOLOAD | os.RTLD_NOW | os.RTLD_LOCAL)
    except OSError:
        return None  # not loaded in this process


def _dlclose(lib: ctypes.CDLL) -> None:
    try:
        import _ctypes
        _ctypes.dlclose(lib._handle)
    except Exception:  # noqa: BLE001 - keeping the reference is harmless
        pass


# --------------------------------------------------------------------------------------------
# run time: exit safety of pythonfmu's library

_EXIT_SAFE: set[str] = set()
"""Real paths of the libraries :func:`make_exit_safe` has handled in this process."""


def pythonfmu_libraries(resources, model_identifier: str) -> list[Path]:
    """The files that may hold pythonfmu's C++ library for an FMU extracted with ``resources``.

    FMI 2.0 with the status shim: ``binaries/linux64/<id>_pythonfmu.so``; FMI 2.0 without it:
    ``binaries/linux64/<id>.so``; FMI 3.0 (pythonfmu3): ``binaries/x86_64-linux/<id>.so``.
    """
    if not resources:
        return []
    root = Path(resources).parent / "binaries"
    names = (f"{model_identifier}{TARGET_SUFFIX}.so", f"{model_identifier}.so")
    return [root / plat / name for plat in BINARY_PLATFORMS for name in names
            if (root / plat / name).is_file()]


def make_exit_safe(resources, model_identifier: str) -> bool:
    """Make pythonfmu's exit-time teardown of this FMU's binary safe; True if it was done.

    pythonfmu 0.7.0 and pythonfmu3 0.3.4 keep the interpreter guard in a namespace-scope
    ``std::shared_ptr<PyState> pyState`` and reset it again from a library destructor
    (``__attribute__((destructor))`` -> ``finalizePythonInterpreter``). At process exit the C++
    exit handlers destroy the shared_ptr first (freeing the PyState); ``_dl_fini`` then runs the
    destructor, which reads and may release the freed block again: an invalid read under
    valgrind on every run, and now and then heap corruption ("corrupted double-linked list").

    The repair, for each pythonfmu library of this FMU loaded in this process (found with
    ``RTLD_NOLOAD``, never loaded here):

    1. the library is pinned (``RTLD_NODELETE``): no dlclose can unmap it before exit;
    2. its exported ``finalizePythonInterpreter`` is registered with ``__cxa_atexit``. This
       registration comes after the library's static constructors registered the shared_ptr's
       destructor, and exit handlers run last-in first-out, so at exit ``pyState.reset()`` runs
       first, while the PyState is alive: it releases it once and leaves the pointer null. The
       shared_ptr's destructor and the library destructor then find null and do nothing.

    Run while an instance is being created (from the shell's ``__init__``, inside
    fmi2Instantiate / fmi3InstantiateCoSimulation), once per library and process. Harmless
    where there is nothing to repair (no such library, or a library without the symbol).
    ``SASA_EXIT_REPAIR=0`` in the environment turns the repair off (to show the fault, e.g.
    under valgrind: tests/test_host_safety.py).
    """
    if not sys.platform.startswith("linux") or not hasattr(os, "RTLD_NOLOAD"):
        return False
    if os.environ.get("SASA_EXIT_REPAIR", "1") == "0":   # diagnostics: see the fault unrepaired
        return False
    done = False
    for path in pythonfmu_libraries(resources, model_identifier):
        real = os.path.realpath(path)
        if real in _EXIT_SAFE:
            done = True
            continue
        try:
            lib = ctypes.CDLL(real, mode=os.RTLD_NOLOAD | os.RTLD_NODELETE | os.RTLD_NOW)
        except OSError:
            continue   # not loaded in this process (e.g. the shim's neighbour of another copy)
        try:
            fn = lib.finalizePythonInterpreter
        except AttributeError:
            _dlclose(lib)   # not pythonfmu's library (the status shim exports no such name)
            continue
        fn_addr = ctypes.cast(fn, ctypes.c_void_p).value
        libc = ctypes.CDLL(None)
        cxa_atexit = libc.__cxa_atexit
        cxa_atexit.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        cxa_atexit.restype = ctypes.c_int
        # dso_handle NULL: run at exit only (the library is pinned, so its code is still mapped)
        if cxa_atexit(fn_addr, None, None) == 0:
            _EXIT_SAFE.add(real)
            done = True
        _dlclose(lib)   # the pin (RTLD_NODELETE) outlives this reference
    return done


# --------------------------------------------------------------------------------------------
# run time: the first lines of every slave script

HOST_NEEDS = ("a pythonfmu FMU runs in the host's own Python, which must have numpy and scipy "
              "(sasa's native, C, FMUs need nothing)")
"""What the host of a pythonfmu FMU must provide (part of the import-failure message)."""


def prepare_slave(script: str, model_identifier: str) -> str:
    """Run by every slave script before it imports its shell; return the resources directory.

    script: the slave script's ``__file__`` (it lies in the FMU's ``resources/``). Makes this
    FMU's pythonfmu library exit-safe (:func:`make_exit_safe`) before anything that can fail
    (numpy, scipy, the physics), so that a host whose Python cannot import them still exits
    cleanly. Standard library only. Harmless when pythonfmu's builder imports the script.
    """
    resources = os.path.dirname(os.path.abspath(script))
    make_exit_safe(resources, model_identifier)
    return resources


def import_failure_message(model_identifier: str, error: BaseException) -> str:
    """The message for a slave script whose shell could not be imported (names the module)."""
    what = f"{type(error).__name__}: {error}"
    if isinstance(error, ModuleNotFoundError) and error.name:
        what = f"no module named '{error.name}' in this host's Python ({what})"
    return (f"{model_identifier}: the FMU's Python code cannot be imported: {what}; {HOST_NEEDS}; "
            f"this host runs Python {sys.version.split()[0]} with sys.prefix {sys.prefix}")


def report_import_failure(resources, model_identifier: str, error: BaseException) -> str:
    """FMI 2.0: make the host see why the slave script could not import its shell; return the
    message (:func:`import_failure_message`).

    With the status shim, inside the host's fmi2Instantiate: the shim logs the message at
    fmi2Error when pythonfmu returns no instance (pythonfmu 0.7.0 itself shows its reason only
    with debug logging on). Otherwise (an FMU without the shim, the builder): on stderr. The
    script then re-raises: pythonfmu's fmi2Instantiate returns NULL.
    """
    message = import_failure_message(model_identifier, error)
    if not _report_to_shim(resources, model_identifier, message):
        print(f"[ERROR] {message}", file=sys.stderr, flush=True)
    return message


def _report_to_shim(resources, model_identifier: str, message: str) -> bool:
    """True if the shim the host loaded for this FMU took the message (see
    :func:`report_import_failure`)."""
    lib = _loaded_shim(resources, model_identifier)
    if lib is None:
        return False
    try:
        fn = lib.sasa_shim_report_instantiate_error
    except AttributeError:
        _dlclose(lib)  # pythonfmu's own library, or a shim of version 1
        return False
    fn.argtypes = [ctypes.c_char_p]
    fn.restype = ctypes.c_int
    took = fn(message.encode("utf-8", "replace")) == 1
    _dlclose(lib)
    return took


class ShellUnavailable(SasaError, ImportError):
    """The FMU's shell cannot be imported in this host (the message names the missing module)."""


def unavailable_slave(base: type, message: str) -> type:
    """FMI 3.0: a stand-in for the shell that could not be imported: a subclass of pythonfmu3's
    ``base`` whose creation raises :class:`ShellUnavailable` (an ImportError) with message.

    pythonfmu3 0.3.4 dereferences the module it failed to import (the host segfaults), but it
    handles a slave class that raises: it logs "Fatal py exception encountered" with the
    exception at fmi3Fatal, without debug logging, and fmi3InstantiateCoSimulation returns NULL.
    """
    def __new__(cls, *args, **kwargs):   # before any abstract-class check of the base
        raise ShellUnavailable(message)

    return type("UnavailableSlave", (base,), {"__new__": __new__,
                                              "__doc__": f"Cannot be created: {message}"})
