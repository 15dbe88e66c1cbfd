"""sasa run's plot process (sasa.cosim.plotworker): the same plot.png as drawn in-process, and
a worker that dies costs the plot only, never the data."""
from __future__ import annotations

import json

import numpy as np

from sasa.cosim.plots import plot_run
from sasa.cosim.plotworker import PlotWorker


def _run_data():
    t = np.linspace(0.0, 10.0, 1001)
    # plant.eta[1] is not drawn: the worker is sent the drawn columns only (plot_columns)
    cols = ["time", "plant.eta[1]", "plant.theta", "reference.theta_d", "controller.V[1]"]
    data = np.column_stack([t, np.sin(t), 1e-3 * (1 - np.exp(-t)), np.full_like(t, 1e-3),
                            20 * np.exp(-t)])
    summary = {"scenario": "x", "status": "completed",
               "signals": {"attitude": "plant.theta", "desired": "reference.theta_d",
                           "voltages": ["controller.V[1]"]}}
    return cols, data, summary


def test_worker_draws_the_same_png_as_in_process(tmp_path):
    cols, data, summary = _run_data()
    plot_run(cols, data, summary, tmp_path / "here.png")
    with PlotWorker() as w:
        assert w.submit(cols, data, summary, tmp_path / "there.png")
        assert w.result() is None
        assert w.submit(cols, data, summary, tmp_path / "again.png")   # one process, many plots
        assert w.result() is None
    from sasa.cosim.plots import plot_columns
    assert plot_columns(cols, data, summary)[0] == [c for c in cols if c != "plant.eta[1]"]
    here = (tmp_path / "here.png").read_bytes()
    assert here == (tmp_path / "there.png").read_bytes() == (tmp_path / "again.png").read_bytes()


def test_a_dead_worker_costs_the_plot_at_most_never_the_data(tmp_path, fmu_dir):
    """A worker gone before the plot is sent: write_run draws it in-process. A worker that dies
    while it draws: the plot's error names it and write_run keeps the CSV and the summary."""
    from sasa.cosim.master import run_scenario
    from sasa.cosim.results import write_run
    from sasa.cosim.scenario import load_scenario_doc
    from sasa.study import matrix as mx
    doc = mx.cell_doc(mx.Cell("baseline", "G4", "nominal", "state", 0, 100.0, "slew"))
    doc["simulation"]["stop"] = 0.5
    r = run_scenario(load_scenario_doc(doc, tmp_path / "dead.toml", build_dir=fmu_dir),
                     progress=False)
    w = PlotWorker()
    w._proc.kill()
    w._proc.wait()
    paths = write_run(r, tmp_path / "before", plotter=w)
    w.close()
    assert paths["csv"].is_file() and paths["plot"].is_file()

    class Dying(PlotWorker):      # killed right after the request, long before it can draw
        def submit(self, *a):
            sent = super().submit(*a)
            self._proc.kill()
            self._proc.wait()
            return sent
    w = Dying()
    paths = write_run(r, tmp_path / "during", plotter=w)
    w.close()
    assert "plot" not in paths and paths["csv"].is_file()
    summary = json.loads(paths["summary"].read_text())
    assert "plot worker ended" in summary["plot_error"]


def test_a_one_thread_command_forks_the_worker_and_gets_the_same_png(tmp_path):
    """In a process that runs one thread (as ``sasa run``) the worker is a fork of it; with a
    second thread running it is a new interpreter; both draw the in-process PNG, and a fork
    that is killed reads as ended."""
    import subprocess
    import sys
    cols, data, summary = _run_data()
    plot_run(cols, data, summary, tmp_path / "here.png")
    np.save(tmp_path / "data.npy", data)
    script = f"""
import json, sys, threading, time
import numpy as np
from sasa.cosim.plotworker import PlotWorker
cols, summary = {cols!r}, json.loads({json.dumps(json.dumps(summary))})
data = np.load({str(tmp_path / "data.npy")!r})
kinds = []
w = PlotWorker()
kinds.append(w.kind)
assert w.submit(cols, data, summary, {str(tmp_path / "fork.png")!r}) and w.result() is None
w.close()
w = PlotWorker()
w._proc.kill()
w._proc.wait()
assert not w.alive and w._proc.poll() is not None
w.close()
stop = threading.Event()
t = threading.Thread(target=stop.wait)
t.start()
w = PlotWorker()
kinds.append(w.kind)
assert w.submit(cols, data, summary, {str(tmp_path / "spawn.png")!r}) and w.result() is None
w.close()
stop.set()
print(" ".join(kinds))
"""
    p = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.split() == ["fork", "spawn"]
    here = (tmp_path / "here.png").read_bytes()
    assert here == (tmp_path / "fork.png").read_bytes() == (tmp_path / "spawn.png").read_bytes()


def test_envelope_keeps_every_runs_extremes_in_time_order():
    """A long line is drawn through the first and last samples and each run's smallest and
    largest (sasa.cosim.plots.envelope); a short one through every sample."""
    from sasa.cosim.plots import envelope
    rng = np.random.default_rng(7)
    t = np.linspace(0.0, 100.0, 20001)
    y = np.cumsum(rng.normal(size=t.size))
    y[12345] = 1e3                                  # a single spike survives
    te, ye = envelope(t, y, buckets=512)
    assert te[0] == t[0] and te[-1] == t[-1] and np.all(np.diff(te) > 0)
    assert len(te) <= 2 * 512 + 2 + 40 and 1e3 in ye
    k = -(-len(y) // 512)
    kept = set(te.tolist())
    for a in range(0, len(y) - k + 1, k):
        run = slice(a, a + k)
        assert t[run][np.argmin(y[run])] in kept and t[run][np.argmax(y[run])] in kept
    np.testing.assert_array_equal(ye, np.interp(te, t, y))      # samples, not new values
    short_t, short_y = envelope(t[:1000], y[:1000], buckets=512)
    assert short_t is t[:1000] or np.array_equal(short_t, t[:1000])
    assert np.array_equal(short_y, y[:1000])
