"""Shared fixtures: the sasa FMUs (sasa.fmi.build.build_fmus) and the toy FMUs (tests/fmus) are
built once per test session; every FMU instance a test creates is freed before the process exits.

Markers: ``slow`` (a test that takes more than about 20 s: valgrind, many processes, whole
builds); ``pytest -m "not slow"`` leaves them out (CI runs them all)."""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: see sasa/__init__.py

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def fmus(tmp_path_factory) -> dict[str, Path]:
    """The toy FMUs of tests/fmus (a first-order plant, a P controller, a failing FMU), by name."""
    from fmus.toyfmus import build_toy_fmus

    return build_toy_fmus(tmp_path_factory)


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory) -> Path:
    """A directory holding the six pythonfmu FMUs (SasaPlant, SasaController, SasaReference,
    SasaMarkers, SasaVoltage, SasaRobustController; N=4, n=2, M=6)."""
    from sasa.fmi.build import build_fmus

    out = tmp_path_factory.mktemp("fmus")
    build_fmus(out, quiet=True)
    return out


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
