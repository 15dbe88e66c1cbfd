"""What a campaign worker process executes: one run of the base scenario with parameter overrides.

:func:`run_task` is the Dask task. It keeps, per process, the validated base scenario (keyed by its
path and modification time) and the :class:`~sasa.campaign.pool.InstancePool` that holds every
FMU extracted once and its instances reused across runs (fmi2Reset between runs). It never raises
for a failing run: the returned row says ``status = "failed"`` with the message. Only a dying
process loses its run (the client records it as ``crashed``).
"""
from __future__ import annotations

import dataclasses
import os
import socket
import time
from pathlib import Path
from typing import Any

__all__ = ["run_task", "run_tasks", "apply_overrides", "row_from_result", "rss_mb"]

_SCENARIOS: dict[tuple[str, str], tuple[int, Any]] = {}


def rss_mb() -> float:
    """Resident set size of this process now [MiB] (Linux /proc; else peak RSS from getrusage)."""
    try:
        with open("/proc/self/statm") as f:
            pages = int(f.read().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError):  # pragma: no cover - not Linux
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _scenario(path: str, build_dir: str | None):
    from sasa.cosim.scenario import load_scenario

    key = (path, build_dir or "")
    mtime = Path(path).stat().st_mtime_ns
    hit = _SCENARIOS.get(key)
    if hit is None or hit[0] != mtime:
        sc = load_scenario(path, build_dir=Path(build_dir) if build_dir else None)
        _SCENARIOS[key] = hit = (mtime, sc)
    return hit[1]


def apply_overrides(scenario, overrides: dict[str, dict[str, Any]]):
    """A copy of ``scenario`` with instance parameters replaced: {instance: {variable: value}}."""
    instances = dict(scenario.instances)
    for name, values in overrides.items():
        inst = instances[name]
        params = dict(inst.parameters)
        for var, v in values.items():
            t = inst.variables[var].value_type
            params[var] = int(v) if t == "Integer" else float(v)
        instances[name] = dataclasses.replace(inst, parameters=params)
    return dataclasses.replace(scenario, instances=instances)


def row_from_result(result, columns: list[str]) -> dict[str, Any]:
    """Status, error, run figures and the metric columns of a RunResult."""
    from sasa.cosim.metrics import summarize

    s = summarize(result)
    m = s["metrics"]
    row: dict[str, Any] = {"status": result.status, "error": result.error or ""}
    for c in columns:
        if c.startswith("peak_abs_voltage:"):
            row[c] = (m.get("peak_abs_voltage") or {}).get(c.split(":", 1)[1])
        elif c == "peak_abs_voltage":
            vals = [v for v in (m.get("peak_abs_voltage") or {}).values() if v is not None]
            row[c] = max(vals) if vals else None
        else:
            row[c] = m.get(c)
    row["sim_time"] = result.wall_time
    row["init_time"] = result.init_time
    row["steps"] = result.steps
    return row


def run_task(task: dict[str, Any]) -> dict[str, Any]:
    """Run one campaign run in this process; return its result row (never raises for a failed run).

    ``task``: run (id), scenario (path), build_dir, overrides ({instance: {variable: value}}),
    columns (metric columns).
    """
    t0 = time.perf_counter()
    from sasa.campaign.pool import process_pool
    from sasa.cosim.master import run_scenario

    pool = process_pool()
    before = dict(pool.stats)
    row: dict[str, Any] = {"run": task["run"]}
    try:
        sc = apply_overrides(_scenario(task["scenario"], task.get("build_dir")), task["overrides"])
        result = run_scenario(sc, progress=False, pool=pool)
        row.update(row_from_result(result, task["columns"]))
    except Exception as e:  # a broken scenario override, a bug: recorded, the campaign goes on
        row.update(status="failed", error=f"{type(e).__name__}: {e}")
    row["wall_time"] = time.perf_counter() - t0
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    row["rss_mb"] = rss_mb()
    row["instantiations"] = pool.stats["instantiations"] - before["instantiations"]
    row["extractions"] = pool.stats["extractions"] - before["extractions"]
    return row



def run_tasks(tasks: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Several runs in one Dask task (short runs: the scheduling of a task costs as much as a
    run), one after the other; their rows in order."""
    return [run_task(t) for t in tasks]
