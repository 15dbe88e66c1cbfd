"""Shared fixtures: the sasa FMUs (sasa.fmi.build.build_fmus, sasa.fmi.cbuild.build_native_fmus)
and the toy FMUs (tests/fmus) are built once per test run; every FMU instance a test creates is
freed before the process exits.

The sasa FMU builds are shared by every process of the run: under pytest-xdist (``-n 2``) by the
workers of one run (in the run's common temporary directory), and by several runs when
``SASA_TEST_FMUS`` names a directory (``make test`` makes a fresh one for its two pytest runs and
removes it after). The first process to need a build makes it under an exclusive file lock; the
others wait for the lock and find it complete.

Markers: ``slow`` (a test that takes more than about 20 s: valgrind, many processes, whole
builds); ``pytest -m "not slow"`` leaves them out (CI runs them all). ``serial``: a test that
must not share the CPU with other tests (valgrind, wall-time assertions); ``make test`` runs
those in a second, serial pytest run after the parallel one (``-m "not serial"``)."""
from __future__ import annotations

import os
import shutil

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: see sasa/__init__.py

from pathlib import Path

import pytest

# Bind the installed pythonfmu / pythonfmu3 builders in every test process before any test runs
# an FMU in-process: a pythonfmu FMU carries its own copy of the pythonfmu package (without the
# builder's binaries) in its resources/, and once that copy is imported, a later build in the same
# process (a pytest-xdist worker that did not make the shared builds) writes FMUs with no binary.
for _builder in ("pythonfmu.builder", "pythonfmu3.builder"):
    try:
        __import__(_builder)
    except ImportError:   # pragma: no cover - pythonfmu3 is an optional extra
        pass


@pytest.fixture(scope="session")
def fmus(tmp_path_factory) -> dict[str, Path]:
    """The toy FMUs of tests/fmus (a first-order plant, a P controller, a failing FMU), by name."""
    from fmus.toyfmus import build_toy_fmus

    return build_toy_fmus(tmp_path_factory)


def _shared_build(tmp_path_factory, name: str, build) -> Path:
    """The directory ``name`` holding what ``build(directory)`` writes, built once for every
    process of the run (see the module docstring), then read only."""
    import fcntl

    if os.environ.get("SASA_TEST_FMUS"):
        root = Path(os.environ["SASA_TEST_FMUS"])
    elif os.environ.get("PYTEST_XDIST_WORKER"):
        root = tmp_path_factory.getbasetemp().parent   # the run's directory, common to its workers
    else:
        return _built_once(tmp_path_factory.mktemp(name), build)
    root.mkdir(parents=True, exist_ok=True)
    out = root / name
    with open(root / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            if not (out / ".complete").is_file():
                if out.exists():
                    shutil.rmtree(out)          # a build that did not finish
                _built_once(out, build)
                (out / ".complete").write_text("")
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    return out


def _built_once(out: Path, build) -> Path:
    """Run build(out); write the names of the files it returns, in order, to out/built.txt."""
    out.mkdir(parents=True, exist_ok=True)
    paths = build(out)
    (out / "built.txt").write_text("".join(f"{Path(p).relative_to(out)}\n" for p in paths))
    return out


def built_names(directory: Path) -> list[str]:
    """The files a shared build returned, in order (relative to its directory)."""
    return (directory / "built.txt").read_text().splitlines()


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory) -> Path:
    """A directory holding the pythonfmu FMUs of the registry (sasa.fmi.registry.NAMES: SasaPlant,
    SasaController, SasaReference, SasaMarkers, SasaVoltage, SasaRobustController,
    SasaIntegralController; N=4, n=2, M=6)."""
    from sasa.fmi.build import build_fmus

    return _shared_build(tmp_path_factory, "fmus", lambda out: build_fmus(out, quiet=True))


@pytest.fixture(scope="session")
def fmu3_dir(tmp_path_factory) -> Path:
    """The pythonfmu FMUs of fmu_dir as FMI 3.0 FMUs (pythonfmu3; N=4, n=2, M=6)."""
    pytest.importorskip("pythonfmu3")
    from sasa.fmi.build import build_fmus

    return _shared_build(tmp_path_factory, "fmus3",
                         lambda out: build_fmus(out, fmi_version=3, quiet=True))


@pytest.fixture(scope="session")
def fmu_noshim_dir(tmp_path_factory) -> Path:
    """The FMI 2.0 pythonfmu FMUs built without the status shim (what a machine without a C
    compiler gets)."""
    from sasa.fmi.build import build_fmus

    return _shared_build(tmp_path_factory, "fmus_noshim",
                         lambda out: build_fmus(out, quiet=True, status_shim=False))


@pytest.fixture(scope="session")
def native_dir(tmp_path_factory) -> Path:
    """The native (C) FMUs: FMI 2.0 in the directory, FMI 3.0 in its fmi3/ (N=4, n=2, M=6)."""
    from sasa.fmi import cbuild

    return _shared_build(tmp_path_factory, "native",
                         lambda out: cbuild.build_native_fmus(out, quiet=True))


def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist: the tests that use a module- or class-scoped fixture of their own test
    module share one xdist group (``--dist loadgroup``), so that fixture is set up once per run
    rather than once per worker; the other tests are spread one by one."""
    if not config.pluginmanager.hasplugin("xdist"):
        return
    for item in items:
        defs = getattr(getattr(item, "_fixtureinfo", None), "name2fixturedefs", {})
        mod = getattr(item, "module", None)
        if mod is None or item.get_closest_marker("xdist_group"):
            continue
        if any(d.scope in ("module", "class") and getattr(d.func, "__module__", None) == mod.__name__
               for fds in defs.values() for d in fds):
            item.add_marker(pytest.mark.xdist_group(mod.__name__))


# Every FMU instance a test process creates through FMPy is freed before the process exits
# (pythonfmu's exit handlers): a failing test must not leave a half-alive instance to the exit handlers. FMPy's
# FMU2Slave / FMU3Slave are wrapped to track live instances (freed by freeInstance or by a direct
# fmi2FreeInstance / fmi3FreeInstance call, all through FMPy's _call); the session-wide finaliser frees those still alive, in
# reverse order of creation, except instances that returned fmiFatal (the standard allows no
# further call to them; sasa.campaign.pool quarantines such instances on purpose).
_LIVE_INSTANCES: dict[int, object] = {}
_FATAL = 4   # fmi2Fatal == fmi3Fatal


def _track_fmpy_instances() -> None:
    """Wrap FMPy's one call path (``_FMU._call``) of FMU2Slave and FMU3Slave and their
    ``instantiate``: a created instance is tracked, a FreeInstance call untracks it, a fatal
    status marks it."""
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave
    for cls in (FMU2Slave, FMU3Slave):
        if getattr(cls, "_sasa_tracked", False):
            continue
        instantiate, call = cls.instantiate, cls._call

        def tracked_instantiate(self, *args, _orig=instantiate, **kwargs):
            result = _orig(self, *args, **kwargs)
            _LIVE_INSTANCES[id(self)] = self
            return result

        def tracked_call(self, fname, *args, _orig=call):
            if fname.endswith("FreeInstance"):
                _LIVE_INSTANCES.pop(id(self), None)
            try:
                return _orig(self, fname, *args)
            except FMICallException as e:
                if e.status == _FATAL:
                    self._sasa_fatal = True
                raise

        cls.instantiate, cls._call = tracked_instantiate, tracked_call
        cls._sasa_tracked = True


@pytest.fixture(scope="session", autouse=True)
def free_leftover_fmu_instances():
    """Session finaliser: free the FMU instances no test or fixture freed."""
    _track_fmpy_instances()
    yield
    left = list(_LIVE_INSTANCES.values())[::-1]
    freed = fatal = 0
    for slave in left:
        if getattr(slave, "_sasa_fatal", False):
            fatal += 1
            continue
        try:
            slave.freeInstance()
            freed += 1
        except Exception:  # noqa: BLE001 - freeing what is left must not stop the others
            pass
    _LIVE_INSTANCES.clear()
    if left:
        print(f"\nconftest: freed {freed} FMU instance(s) left alive by the tests"
              f" ({fatal} after fmiFatal left alone)")
