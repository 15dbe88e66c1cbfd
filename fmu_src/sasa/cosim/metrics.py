"""Metrics of a run, as written to summary.json.

Signals come from the scenario's ``[metrics]`` table. Error e = attitude - desired [rad].

* ``max_abs_error_last_half``: max |e| over the recorded rows in the last half of the run
  (``t >= (t_start + t_end) / 2``, t_end the last recorded time).
* ``rms_error``: RMS of e over all recorded rows.
* ``settling_time_2pct`` (kind = "slew"): the time from the start after which
  |attitude - desired_final| stays within 2 % of |desired_final - attitude_0| for every recorded
  row; ``null`` if the last row is outside that band.
* ``peak_abs_voltage``: max |V| per voltage signal over every communication step (tracked by the
  master at each step, not only at recorded rows); ``max_abs_tip_deflection`` likewise.
* ``saturated``: the saturation signal was nonzero at some step, or some |V| reached ``v_limit``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .master import RunResult

__all__ = ["error_metrics", "settling_time", "summarize"]


def _finite_or_none(x: float | None) -> float | None:
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def error_metrics(t: np.ndarray, theta: np.ndarray, theta_d: np.ndarray) -> dict[str, float | None]:
    """max |e| over the last half and RMS of e over the whole record [rad]."""
    if len(t) == 0:
        return {"max_abs_error_last_half": None, "rms_error": None, "final_abs_error": None}
    e = theta - theta_d
    half = t >= 0.5 * (t[0] + t[-1])
    return {
        "max_abs_error_last_half": _finite_or_none(np.max(np.abs(e[half]))),
        "rms_error": _finite_or_none(np.sqrt(np.mean(e ** 2))),
        "final_abs_error": _finite_or_none(abs(e[-1])),
    }


def settling_time(t: np.ndarray, theta: np.ndarray, theta_d: np.ndarray, band: float = 0.02) -> float | None:
    """2 % settling time [s from the first row] of a step from theta[0] to theta_d[-1]."""
    if len(t) < 2:
        return None
    target = theta_d[-1]
    size = abs(target - theta[0])
    if size == 0 or not np.all(np.isfinite(theta)):
        return None
    outside = np.abs(theta - target) > band * size
    if outside[-1]:
        return None
    idx = np.nonzero(outside)[0]
    if len(idx) == 0:
        return 0.0
    return float(t[idx[-1] + 1] - t[0])


def summarize(result: RunResult) -> dict[str, Any]:
    """The summary.json content of a run (complete or failed)."""
    sc = result.scenario
    m = sc.metrics
    simulated = (result.data[-1, 0] - sc.start) if len(result.data) else 0.0
    out: dict[str, Any] = {
        "scenario": sc.stem,
        "file": str(sc.path),
        "description": sc.description,
        "status": result.status,
        "error": result.error,
        "failed_instance": result.failed_instance,
        "failed_time": result.failed_time,
        "algorithm": sc.algorithm,
        "start": sc.start,
        "stop": sc.stop,
        "step": sc.step,
        "instance_steps_size": {n: i.mult * sc.step for n, i in sc.instances.items()},
        "record_every": sc.record_every,
        "steps": result.steps,
        "instance_steps": result.instance_steps,
        "simulated_time": float(simulated),
        "wall_time": result.wall_time,
        "init_time": result.init_time,
        # simulated seconds per wall second (> 1: faster than real time)
        "real_time_factor": (simulated / result.wall_time) if result.wall_time > 0 else None,
        "fmu_time": result.fmu_time,
        "master_time": result.master_time,
        "kind": m.kind,
        "tags": m.tags,
        "signals": {"attitude": m.attitude, "desired": m.desired, "voltages": list(m.voltages),
                    "tip": m.tip, "saturated": m.saturated},
    }
    metrics: dict[str, Any] = {}
    t = result.data[:, 0] if len(result.data) else np.zeros(0)
    if m.attitude and m.desired:
        theta = result.column(m.attitude)
        theta_d = result.column(m.desired)
        metrics.update(error_metrics(t, theta, theta_d))
        if m.kind == "slew":
            metrics["settling_time_2pct"] = settling_time(t, theta, theta_d) if result.ok else None
    if m.voltages:
        metrics["peak_abs_voltage"] = {v: _finite_or_none(result.peaks.get(v)) for v in m.voltages}
    if m.tip:
        metrics["max_abs_tip_deflection"] = _finite_or_none(result.peaks.get(m.tip))
    if m.saturated or (m.voltages and m.v_limit):
        sat = bool(m.saturated and (result.peaks.get(m.saturated) or 0.0) > 0.0)
        if m.v_limit:
            sat = sat or any((result.peaks.get(v) or 0.0) >= m.v_limit * (1 - 1e-12) for v in m.voltages)
        metrics["saturated"] = sat
    out["metrics"] = metrics
    return out
