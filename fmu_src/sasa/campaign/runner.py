"""Run a campaign on Dask distributed: a LocalCluster of worker processes, or an existing cluster.

Execution
    Default: ``distributed.LocalCluster`` with ``workers`` worker processes (default: the number of
    CPUs), one thread each (pythonfmu FMUs run inside the worker's interpreter and share its GIL, so
    threads do not scale), each under a nanny that restarts it if it dies. ``scheduler`` instead
    connects to a running scheduler (``tcp://host:8786``); its workers must have sasa installed and
    see the campaign's scenario and FMU paths (a shared filesystem), and should run one thread each.

    Every run is one task, :func:`sasa.campaign.worker.run_task`. The client keeps at most as many
    tasks in flight as the cluster has worker threads (re-evaluated as runs finish), so a worker
    never holds a second, queued run: when a worker process dies, the scheduler fails only the run
    it was executing. On a LocalCluster the scheduler's ``allowed-failures`` is 0, so that run is
    not retried on another worker (it would crash that one too) but comes back at once as
    ``KilledWorker``, recorded with status ``crashed``; the nanny restarts the worker and the
    campaign goes on. (On an external cluster the scheduler's own setting applies: with its default
    of 3 a crashing run is tried on up to 4 workers before it is recorded.)

Outputs in ``out_dir``
    ``runs.csv`` (:mod:`sasa.campaign.table`), appended as each run finishes; ``campaign.json``
    (what was planned); ``summary.json`` and ``summary.txt`` (printed at the end); ``plots/``
    (:mod:`sasa.campaign.plots`); ``runs.parquet`` when pyarrow is installed.

Resume
    A run already in ``runs.csv`` with the planned parameter values is not run again (failed and
    crashed runs too, unless ``retry_failed``); a recorded run whose values differ from the plan
    means the directory holds another campaign: an error, unless ``fresh`` (start over).
"""
from __future__ import annotations

import json
import logging
import math
import os
import statistics
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from ..errors import MissingDependency
from ..progress import ProgressBar
from .spec import Campaign, CampaignError, Run, evaluate
from .table import FIXED_HEAD, FIXED_TAIL, RunTable

__all__ = ["run_campaign", "CampaignOutcome", "MissingDependency", "table_columns", "summarize_campaign",
           "format_summary", "DISTRIBUTED_HINT"]

DISTRIBUTED_HINT = ("sasa sweep needs Dask distributed, an optional dependency: "
                    "pip install 'sasa[distributed]' (or pip install 'dask[distributed]')")


def _import_distributed():
    try:
        import dask  # noqa: F401
        import distributed  # noqa: F401
    except ImportError as e:
        raise MissingDependency(f"{DISTRIBUTED_HINT}; import failed: {e}") from None
    return dask, distributed


def table_columns(campaign: Campaign) -> list[str]:
    return (["run"] + [p.name for p in campaign.parameters] + list(FIXED_HEAD) + campaign.metric_columns()
            + list(FIXED_TAIL))


@dataclass
class CampaignOutcome:
    out_dir: Path
    rows: list[dict[str, Any]]  # the latest row of every planned run, by run id
    summary: dict[str, Any]
    skipped: int  # runs found finished in runs.csv and not run again
    executed: int  # runs executed now
    plots: list[Path] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        return self.summary["recorded"] == self.summary["planned"]


# ----------------------------------------------------------------------------------------------
# summary


def summarize_campaign(campaign: Campaign, rows: list[dict[str, Any]], extra: dict | None = None) -> dict[str, Any]:
    """Counts, criteria failures and metric statistics over the latest rows of the planned runs."""
    planned = campaign.n_runs
    status = [r.get("status") for r in rows]
    passed = sum(1 for r in rows if r.get("passed"))
    crit: dict[str, int] = {}
    for r in rows:
        if r.get("status") == "completed":
            for c in (r.get("failed_criteria") or "").split(";"):
                if c:
                    crit[c] = crit.get(c, 0) + 1
    metrics = {}
    for m in campaign.metric_columns():
        if m == "saturated":
            vals = [r.get(m) for r in rows if r.get("status") == "completed" and r.get(m) is not None]
            metrics[m] = {"true": sum(1 for v in vals if v), "false": sum(1 for v in vals if not v)}
            continue
        vals = [float(r[m]) for r in rows if r.get("status") == "completed" and r.get(m) is not None
                and math.isfinite(float(r[m]))]
        if vals:
            metrics[m] = {"n": len(vals), "min": min(vals), "median": statistics.median(vals), "max": max(vals)}
    walls = [r["wall_time"] for r in rows if r.get("wall_time") is not None]
    errors: dict[str, int] = {}
    for r in rows:
        if r.get("status") in ("failed", "crashed"):
            msg = (r.get("error") or "")[:160]
            errors[msg] = errors.get(msg, 0) + 1
    out = {
        "campaign": campaign.name,
        "file": str(campaign.path),
        "scenario": str(campaign.scenario_path),
        "description": campaign.description,
        "fingerprint": campaign.fingerprint,
        "planned": planned,
        "recorded": len(rows),
        "completed": status.count("completed"),
        "failed": status.count("failed"),
        "crashed": status.count("crashed"),
        "passed": passed,
        "not_passed": len(rows) - passed,
        "criteria": [c.label() for c in campaign.criteria],
        "criteria_failures": crit,
        "errors": errors,
        "metrics": metrics,
        "parameters": {p.name: {"kind": p.kind, "targets": [f"{i}.{v}" for i, v in p.targets],
                                "min": min((r[p.name] for r in rows if r.get(p.name) is not None), default=None),
                                "max": max((r[p.name] for r in rows if r.get(p.name) is not None), default=None)}
                       for p in campaign.parameters},
        "run_wall_time": {"mean": statistics.fmean(walls), "max": max(walls)} if walls else None,
    }
    if extra:
        out.update(extra)
    return out


def format_summary(s: dict[str, Any]) -> str:
    lines = [f"campaign {s['campaign']}: {s['recorded']}/{s['planned']} runs recorded: {s['passed']} passed, "
             f"{s['completed'] - s['passed']} completed but failed a criterion, {s['failed']} failed, "
             f"{s['crashed']} crashed (worker died)"]
    if s.get("executed") is not None:
        rate = s.get("runs_per_min")
        lines.append(f"  this session: {s['executed']} runs executed, {s['skipped']} skipped (already in runs.csv)"
                     + (f", {s['session_wall_time']:.1f} s wall, {rate:.1f} runs/min on {s['workers']} worker(s)"
                        if rate else ""))
    if s["criteria"]:
        lines.append("  criteria: " + "; ".join(s["criteria"]))
    for c, n in sorted(s["criteria_failures"].items(), key=lambda kv: -kv[1]):
        lines.append(f"    {n:5d} runs fail  {c}")
    if s["metrics"]:
        lines.append(f"  {'metric (completed runs)':34s} {'min':>11s} {'median':>11s} {'max':>11s}")
        for m, st in s["metrics"].items():
            if "median" in st:
                lines.append(f"  {m:34s} {st['min']:11.4g} {st['median']:11.4g} {st['max']:11.4g}")
            else:
                lines.append(f"  {m:34s} true in {st['true']} runs, false in {st['false']}")
    for msg, n in sorted(s["errors"].items(), key=lambda kv: -kv[1])[:5]:
        lines.append(f"  {n:5d} x error: {msg}")
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------------------------
# the campaign


def _check_recorded(campaign: Campaign, plan: list[Run], recorded: dict[int, dict], table: Path) -> None:
    for rid, row in recorded.items():
        if rid >= len(plan):
            continue
        for name, v in plan[rid].values.items():
            got = row.get(name)
            if got is None or float(got) != float(v):
                raise CampaignError(table, "", f"run {rid} was recorded with {name} = {got!r} but this campaign "
                                    f"plans {name} = {v!r}: the directory holds results of another campaign",
                                    "--fresh to start over, or another --out")


def _finish_row(campaign: Campaign, run: Run, row: dict[str, Any]) -> dict[str, Any]:
    row = dict(row)
    row["run"] = run.id
    row.update(run.values)
    ok, failed = evaluate(campaign.criteria, row)
    row["passed"] = ok
    row["failed_criteria"] = ";".join(c for c in failed if c != "completed")
    return row


def run_campaign(campaign: Campaign, out_dir: Path | str, workers: int | None = None,
                 scheduler: str | None = None, progress: bool | None = None, retry_failed: bool = False,
                 fresh: bool = False, plots: bool = True, build_dir: Path | None = None,
                 quiet: bool = False, on_row: Callable[[dict], None] | None = None,
                 stream=None) -> CampaignOutcome:
    """Run every planned run not yet in ``out_dir/runs.csv``; write the table, summary and plots.

    ``on_row(row)`` is called in the client after each row is written (tests, progress hooks).
    Raises :class:`MissingDependency` without Dask distributed (only when runs remain to execute).
    """
    stream = stream or sys.stdout
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    table_path = out / "runs.csv"
    if fresh:
        for name in ("runs.csv", "runs.parquet", "summary.json", "summary.txt", "campaign.json"):
            try:
                (out / name).unlink()
            except FileNotFoundError:
                pass
    columns = table_columns(campaign)
    table = RunTable(table_path, columns)
    header = table.header_on_disk()
    if header is not None and header != columns:
        raise CampaignError(table_path, "", "its columns differ from this campaign's: the directory holds results "
                            "of another campaign", "--fresh to start over, or another --out")
    plan = campaign.plan()
    recorded = table.latest()
    _check_recorded(campaign, plan, recorded, table_path)
    done = {rid for rid, r in recorded.items()
            if rid < len(plan) and (r.get("status") == "completed" or not retry_failed)}
    todo = [r for r in plan if r.id not in done]

    meta_path = out / "campaign.json"
    if meta_path.is_file():
        try:
            old = json.loads(meta_path.read_text())
            if old.get("fingerprint") != campaign.fingerprint and not quiet:
                print(f"sasa sweep: note: {campaign.path.name} or its base scenario changed since {meta_path} was "
                      "written; runs already recorded with the planned values are kept", file=sys.stderr)
        except (OSError, ValueError):
            pass
    from sasa.cosim.results import write_json

    write_json(meta_path, {
        "campaign": campaign.name, "file": str(campaign.path), "scenario": str(campaign.scenario_path),
        "fingerprint": campaign.fingerprint, "samples": campaign.samples, "seed": campaign.seed,
        "planned": campaign.n_runs, "columns": columns,
        "parameters": [{"name": p.name, "kind": p.kind, "targets": [f"{i}.{v}" for i, v in p.targets],
                        "relative": p.relative, "base": p.base, "values": list(p.values), "a": p.a, "b": p.b,
                        "log": p.log} for p in campaign.parameters],
        "criteria": [c.label() for c in campaign.criteria],
    })
    table.start()

    session: dict[str, Any] = {"executed": 0, "skipped": len(plan) - len(todo), "workers": None,
                               "session_wall_time": 0.0, "runs_per_min": None}
    if todo:
        t0 = time.perf_counter()
        n_workers = _execute(campaign, todo, table, workers, scheduler, progress, build_dir, on_row, quiet)
        session["session_wall_time"] = time.perf_counter() - t0
        session["executed"] = len(todo)
        session["workers"] = n_workers
        session["runs_per_min"] = 60.0 * len(todo) / session["session_wall_time"]

    latest = table.latest()
    rows = [latest[r.id] for r in plan if r.id in latest]
    summary = summarize_campaign(campaign, rows, session)
    write_json(out / "summary.json", summary)
    text = format_summary(summary)
    (out / "summary.txt").write_text(text)
    made: list[Path] = []
    if plots and rows:
        from .plots import plot_campaign

        try:
            made = plot_campaign(campaign, rows, out / "plots")
        except Exception as e:  # a plot must never lose the table
            print(f"sasa sweep: plots failed: {type(e).__name__}: {e}", file=sys.stderr)
    _write_parquet(table_path)
    if not quiet:
        stream.write(text)
        stream.write(f"  results: {table_path}" + (f", plots: {out / 'plots'}" if made else "") + "\n")
    return CampaignOutcome(out, rows, summary, session["skipped"], session["executed"], made)


def _write_parquet(csv_path: Path) -> None:
    try:
        import pyarrow.csv as pacsv
        import pyarrow.parquet as pq
    except ImportError:
        return
    try:
        pq.write_table(pacsv.read_csv(str(csv_path)), str(csv_path.with_suffix(".parquet")))
    except Exception as e:  # pragma: no cover - the CSV stays the record
        print(f"sasa sweep: runs.parquet not written: {e}", file=sys.stderr)


BATCH_SECONDS = 0.2
"""Short runs go to the workers several per task, about this long [s] of runs each: a Dask task
costs several milliseconds of scheduling and messages, as long as a 100 Hz run of the native
FMUs (docs/measurements/campaign-throughput.md). Rows are still written run by run."""
BATCH_MAX = 16


def worker_start_method() -> str:
    """How a LocalCluster starts its worker processes: ``$SASA_WORKER_START`` if set (spawn,
    forkserver or fork), else ``forkserver`` on Linux, ``spawn`` elsewhere.

    Measured on a 2-core machine (docs/measurements/campaign-throughput.md): starting two workers takes
    2-3 s with spawn (each imports Python, Dask, numpy, sasa afresh), about 1.6 s with forkserver
    (forked from a clean server process that has imported Dask) and 0.2-0.4 s with fork (a copy of
    the client process). fork is not the default: forking the client, which runs threads (Dask's
    event loop, the scheduler), hung once in about a dozen runs of the crash tests (a worker restarted
    by its nanny after a crash never came back)."""
    m = os.environ.get("SASA_WORKER_START", "").strip()
    if m in ("spawn", "forkserver", "fork"):
        return m
    return "forkserver" if sys.platform.startswith("linux") else "spawn"


def _execute(campaign: Campaign, todo: list[Run], table: RunTable, workers: int | None, scheduler: str | None,
             progress: bool | None, build_dir: Path | None, on_row, quiet: bool) -> int:
    dask, distributed = _import_distributed()
    from distributed import Client, LocalCluster, as_completed
    from distributed.client import FutureCancelledError
    from distributed.scheduler import KilledWorker

    from .worker import run_task, run_tasks

    metric_cols = campaign.metric_columns()
    tasks = {r.id: {"run": r.id, "scenario": str(campaign.scenario_path),
                    "build_dir": str(build_dir) if build_dir else None,
                    "overrides": r.overrides(campaign), "columns": metric_cols} for r in todo}
    runs = {r.id: r for r in todo}
    cluster = None
    config = {"distributed.scheduler.allowed-failures": 0,
              "distributed.scheduler.worker-saturation": 1.0,
              "distributed.worker.daemon": False,
              # the worker's statistical profiler keeps an hour of call trees: its memory grows with
              # every run for an hour (measured 1.5 MiB per 100 runs); campaigns do not need it
              "distributed.worker.profile.enabled": False,
              # per-task event logs, capped at this length (default 1000 events of a few KiB)
              "distributed.admin.low-level-log-length": 100,
              # how the LocalCluster starts its worker processes (see worker_start_method)
              "distributed.worker.multiprocessing-method": worker_start_method()}
    with dask.config.set(config):
        if scheduler:
            try:
                client = Client(scheduler, timeout="20s")
            except Exception as e:
                raise MissingDependency(f"cannot connect to the Dask scheduler {scheduler}: {e}") from None
        else:
            n = workers or os.cpu_count() or 1
            env = {"OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS", "1"), "MPLBACKEND": "Agg"}
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                                   silence_logs=logging.CRITICAL, env=env)
            client = Client(cluster)
        try:
            nthreads = client.nthreads()
            n_workers = len(nthreads)
            if not quiet and any(v > 1 for v in nthreads.values()):
                print("sasa sweep: note: workers with several threads: pythonfmu FMUs share the GIL, so "
                      "threads add no speed; use one thread per worker", file=sys.stderr)
            bar = ProgressBar(len(todo), campaign.name, "runs", progress, width=24, interval=0.2,
                              per_minute=True)
            pending = list(todo)
            pending.reverse()
            inflight: dict[str, list[int]] = {}
            singles: set[int] = set()   # runs of a batch whose worker died: re-run one per task
            run_walls: list[float] = []
            ac = as_completed()
            done = failed = crashed = 0

            cap_cache = [0.0, 1]   # (time asked, threads): the scheduler asked at most once a second

            def capacity() -> int:
                now = time.perf_counter()
                if now - cap_cache[0] >= 1.0:
                    try:
                        cap_cache[1] = max(1, sum(client.nthreads().values()))
                    except Exception:
                        cap_cache[1] = 1
                    cap_cache[0] = now
                return cap_cache[1]

            last_sync = [time.perf_counter()]

            def batch_size(cap: int) -> int:
                """Runs per task: one until runs have been timed, then about BATCH_SECONDS of
                runs (at most BATCH_MAX, and no more than an even share of what is left)."""
                if not run_walls:
                    return 1
                mean = statistics.fmean(run_walls[-50:])
                want = int(BATCH_SECONDS / max(mean, 1e-6))
                return max(1, min(BATCH_MAX, want, -(-len(pending) // (2 * cap))))

            def top_up() -> None:
                cap = capacity()
                while pending and len(inflight) < cap:
                    if pending[-1].id in singles:
                        batch = [pending.pop()]
                    else:
                        batch = []
                        size = batch_size(cap)
                        while pending and len(batch) < size and pending[-1].id not in singles:
                            batch.append(pending.pop())
                    if len(batch) == 1:
                        r = batch[0]
                        fut = client.submit(run_task, tasks[r.id], key=f"sasa-run-{campaign.fingerprint}-{r.id}",
                                            pure=False, retries=0)
                    else:
                        fut = client.submit(run_tasks, [tasks[r.id] for r in batch],
                                            key=f"sasa-runs-{campaign.fingerprint}-{batch[0].id}-{len(batch)}",
                                            pure=False, retries=0)
                    inflight[fut.key] = [r.id for r in batch]
                    ac.add(fut)

            top_up()
            try:
                for fut in ac:
                    rids = inflight.pop(fut.key)
                    try:
                        result = fut.result()
                        rows = result if len(rids) > 1 else [result]
                    except KilledWorker as e:
                        cap_cache[0] = -1.0   # a worker is gone: ask the scheduler again before submitting
                        if len(rids) > 1:   # which run killed it is unknown: each again on its own
                            fut.release()
                            singles.update(rids)
                            pending.extend(runs[rid] for rid in reversed(rids))
                            top_up()
                            continue
                        rows = [{"status": "crashed", "error": f"the worker process died while running this "
                                                               f"run (KilledWorker: {e})"}]
                    except FutureCancelledError as e:
                        rows = [{"status": "crashed", "error": f"cancelled: {e}"}] * len(rids)
                    except Exception as e:
                        rows = [{"status": "failed", "error": f"{type(e).__name__}: {e}"}] * len(rids)
                    fut.release()
                    run_walls.extend(r["wall_time"] for r in rows if "wall_time" in r)
                    top_up()    # the next runs first: the worker need not wait for the writing
                    # every row reaches the file at once; fsync at most twice a second (and at
                    # the last row): an fsync per row cost about 5 ms of the client's time a run
                    now = time.perf_counter()
                    sync = now - last_sync[0] >= 0.5 or (not pending and not inflight)
                    for rid, row in zip(rids, rows):
                        row = _finish_row(campaign, runs[rid], dict(row))
                        table.append([row], sync=sync and rid == rids[-1])
                        done += 1
                        failed += row["status"] != "completed"
                        crashed += row["status"] == "crashed"
                        bar.update(done, f"{failed} failed" + (f" ({crashed} crashed)" if crashed else ""),
                                   force=not pending and not inflight)
                        if on_row is not None:
                            on_row(row)
                    if sync:
                        last_sync[0] = now
            finally:
                bar.close()
        finally:
            try:
                client.close()
            finally:
                if cluster is not None:
                    cluster.close()
    return n_workers
