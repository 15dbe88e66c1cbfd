"""A per-process cache of FMU instances, reused across runs (the master's ``pool`` hook).

Each FMU file is extracted once per process (keyed by its path, size and modification time) and
each instance is instantiated once: at the end of a run the master hands it back
(:meth:`InstancePool.release`), the pool calls ``fmi2Terminate`` and ``fmi2Reset`` and keeps it for
the next run of the same FMU under the same instance name. FMI 2.0: after fmi2Reset an instance is
in the state of a fresh fmi2Instantiate (pythonfmu re-creates the Python slave object, so every
parameter is back at its start value; a reused instance gives bit-identical results, tested).

An instance that returned fmi2Error or fmi2Fatal (``broken``) is *quarantined*: kept referenced
but never called again, not even fmi2FreeInstance, and the next run instantiates a new one from the
same extracted directory. Why: an FMU without the status shim (built without a C compiler, or
any other pythonfmu 0.7.0 FMU) reports such failures as fmi2Fatal through pythonfmu's exception
path, which leaves its reference counts unbalanced: measured before the workaround in
:mod:`sasa.fmi.shells`, fmi2FreeInstance or fmi2Reset after a failed fmi2ExitInitializationMode
segfaulted the process. With the status shim (the default build) such a failure is a plain
fmi2Error and reset/free are safe (tests/test_fmus.py cycles them), but an unexpected Python
exception would still be fmi2Fatal, and the master hands back only ``broken``, not the status:
so every broken instance stays quarantined. Quarantine costs the memory of one instance per
FMI-level failure (bound violations and non-finite values are not FMI failures: those instances
are reset and reused).

One process-wide pool (:func:`process_pool`) serves a Dask worker's runs: a worker loads each FMU
once however many runs it executes.
"""
from __future__ import annotations

import collections
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

__all__ = ["InstancePool", "process_pool"]


class InstancePool:
    """Extracted FMUs and idle instances, keyed by FMU file and instance name."""

    def __init__(self, tmp_root: str | None = None):
        self.tmp_root = tmp_root
        self._dirs: dict[tuple, str] = {}  # (path, size, mtime) -> unzip directory
        self._idle: dict[tuple, list] = {}  # (file key, instance name) -> idle slaves
        self._logs: dict[str, collections.deque] = {}
        self.stats = {"extractions": 0, "instantiations": 0, "reuses": 0, "frees": 0, "quarantined": 0}
        self.quarantine: list = []  # broken instances: never called again (see the module doc)
        self._callbacks = None

    # -- FMI logger shared by every instance of this pool (messages routed by instance name)

    def _make_callbacks(self):
        from ..cosim.master import logging_callbacks

        self._callbacks, self._logger = logging_callbacks(self._logs)
        return self._callbacks

    @staticmethod
    def _file_key(path: Path) -> tuple:
        st = Path(path).stat()
        return (str(Path(path).resolve()), st.st_size, st.st_mtime_ns)

    def _unzipped(self, key: tuple) -> str:
        d = self._dirs.get(key)
        if d is None:
            from fmpy import extract

            tmp = tempfile.mkdtemp(prefix=f"sasa-pool-{Path(key[0]).stem}-", dir=self.tmp_root)
            d = self._dirs[key] = str(extract(key[0], tmp))
            self.stats["extractions"] += 1
        return d

    # -- the master's pool protocol

    def acquire(self, spec) -> tuple[Any, collections.deque]:
        """An instance of ``spec.fmu`` named ``spec.name`` in the just-instantiated state, and the
        (emptied) deque its log messages go to."""
        from fmpy.fmi2 import FMU2Slave

        key = self._file_key(spec.fmu)
        logs = self._logs.setdefault(spec.name, collections.deque(maxlen=20))
        logs.clear()
        idle = self._idle.get((key, spec.name))
        if idle:
            self.stats["reuses"] += 1
            return idle.pop(), logs
        cb = self._callbacks or self._make_callbacks()
        slave = FMU2Slave(guid=spec.guid, unzipDirectory=self._unzipped(key),
                          modelIdentifier=spec.model_identifier, instanceName=spec.name)
        slave.instantiate(callbacks=cb, loggingOn=True)
        self.stats["instantiations"] += 1
        slave._sasa_pool_key = (key, spec.name)
        return slave, logs

    def release(self, spec, slave, broken: bool) -> None:
        """Take an instance back after a run: terminate + reset and keep it; quarantine it when
        broken; free it when terminate/reset fails."""
        key = getattr(slave, "_sasa_pool_key", None)
        if broken:
            self.quarantine.append(slave)
            self.stats["quarantined"] += 1
            return
        if key is not None:
            try:
                try:
                    slave.terminate()
                except Exception:
                    pass  # e.g. a run that failed before initialisation ended: reset still allowed
                slave.reset()
                self._idle.setdefault(key, []).append(slave)
                return
            except Exception:
                pass
        self._free(slave)

    def _free(self, slave) -> None:
        self.stats["frees"] += 1
        try:
            slave.freeInstance()
        except Exception:
            pass

    def close(self) -> None:
        """Free every idle instance and delete the extracted directories."""
        for slaves in self._idle.values():
            for s in slaves:
                try:
                    s.terminate()
                except Exception:
                    pass
                self._free(s)
        self._idle.clear()
        for d in self._dirs.values():
            shutil.rmtree(Path(d), ignore_errors=True)
        self._dirs.clear()


_PROCESS_POOL: InstancePool | None = None
_PROCESS_PID: int | None = None


def process_pool() -> InstancePool:
    """The pool of this process (created on first use; a forked child gets its own)."""
    global _PROCESS_POOL, _PROCESS_PID
    if _PROCESS_POOL is None or _PROCESS_PID != os.getpid():
        _PROCESS_POOL = InstancePool()
        _PROCESS_PID = os.getpid()
    return _PROCESS_POOL
