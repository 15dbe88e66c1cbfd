"""The robustness matrix through the FMUs: every controller row against the plants it will meet.

A cell is (row, plant, model error, sensing, latency, rate, task) and one co-simulation on the
master (:func:`cell_doc` writes its scenario document; the files of ``scenarios/robust/`` are
written by the same function, ``scenarios/robust/generate.py``):

* rows (:data:`ROWS`): the paper's law in each realisation (zero-order hold ``sample_period = 0``;
  the sampled-data realisation ``sample_hold`` 0 and 1), delta 1, 0.5, 0, the paper's simulation
  gains, configuration 1; the integral baseline (SasaIntegralController); SasaRobustController
  with the tuning `sasa design` produces for the cell's rate (``robust``); and any controller FMU
  with SasaController's interface (:func:`check_controller_fmu`);
* plants (:data:`PLANTS`): Galerkin-4, finite elements with 8 and 16 modes (Table 1), the testbed
  set on 8 finite-element modes;
* model error (:data:`ERRORS`): the plant's E_b, d31 or rho_b at x0.8 / x1.2 (for the testbed
  its fixed mass per length follows rho_b), or the worst corner of that box
  (:func:`sasa.robustness.worst_corner`, a search on the baseline's linearised loop); the
  controller keeps the nominal set it was designed for;
* sensing: the plant state; SasaMarkers (40 rad/s rate filter) without noise, or with 1 um
  deflection and 1 urad attitude noise;
* latency 0 (Gauss-Seidel, plant first) or 1 sample (:func:`host_scheme`): the controller is
  not told;
* rate 100 or 50 Hz, and 200 or 1000 Hz for the rows that damp the beam
  (:func:`sasa.study.matrix_axes.rates_of`; communication step = the controller's and markers'
  sample period);
* task: slew 0 -> 1 mrad (10 s), tracking 1e-3 sin(2 pi 0.02 t) (100 s), ring-down (theta_d = 0,
  the beam released at rest from its first mode with a 0.1 mm tip deflection and the bus at the
  mode's own rotation, so that the momentum integral starts at 0; 10 s; :func:`ringdown_start`).

Columns (:func:`cell_figures`, the linear ones :func:`linear_figures`, :func:`outcome`) and the
pass rule (:func:`passes`) are those of docs/robustness.md section 5; a row's worst cell is
:func:`worst_cells`. The baseline's feedforward is used on the tracking task only (its slew and
ring-down run without it, as in its linear calibration).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SasaError
from .loops import closed_loop

ROOT = Path(__file__).resolve().parents[3]
SCENARIO_DIR = ROOT / "scenarios" / "robust"


class MatrixError(SasaError, ValueError):
    """A bad axis value or a controller FMU without SasaController's interface (names it)."""

    exit_status = 2


from .matrix_axes import (ERRORS, FF_GAIN, ISSUE_CORNER, LATENCIES, PLANTS, RATES,  # noqa: E402
                          ROWS, SENSING, TASKS, TESTBED_PLANT, rates_of, DAMPING_FMUS,
                          SEARCHED_CORNER, REPORT_ROWS, REPORT_CELLS, base_params, parameter_set)

TIP_RINGDOWN = 1e-4
"""Initial tip deflection of the ring-down [m] (inside the admissible envelope of every plant)."""
NOISE = {"noise_std": 1e-6, "theta_noise_std": 1e-6}
V_MAX = 200.0


def _check(axis: str, value, allowed) -> None:
    if value not in allowed:
        raise MatrixError(f"{axis} = {value!r}: allowed one of {', '.join(map(str, allowed))}")


@dataclass(frozen=True)
class Cell:
    """One cell of the matrix (see the module docstring)."""

    row: str
    plant: str
    error: str
    sensing: str
    latency: int
    rate: float
    task: str

    def __post_init__(self) -> None:
        _check("plant", self.plant, PLANTS)
        _check("error", self.error, ERRORS)
        _check("sensing", self.sensing, SENSING)
        _check("latency", self.latency, LATENCIES)
        _check("rate", self.rate, RATES)
        _check("task", self.task, TASKS)

    @property
    def name(self) -> str:
        return (f"{self.row}_{self.plant}_{self.error}_{self.sensing}_lat{self.latency}_"
                f"{self.rate:g}hz_{self.task}")


def multipliers(cell: Cell, corner: dict[str, float] | None = None) -> dict[str, float]:
    m = ERRORS[cell.error]
    return dict(corner or ISSUE_CORNER) if m is None else dict(m)


def plant_parameters(cell: Cell, corner: dict[str, float] | None = None) -> dict[str, Any]:
    """SasaPlant's parameters of the cell: the plant's set with the model error applied."""
    p = base_params(cell.plant)
    params = dict(PLANTS[cell.plant])
    for name, f in multipliers(cell, corner).items():
        params[name] = float(getattr(p, name) * f)
        if name == "rho_b" and "m_b" in params:      # the testbed's fixed mass per length
            params["m_b"] = float(params["m_b"] * f)
    return params


def ringdown_start(cell: Cell, corner: dict[str, float] | None = None) -> tuple[float, list[float]]:
    """The ring-down's release: the plant's first flexible mode (free bus, linearised about
    rest), scaled to a tip deflection of :data:`TIP_RINGDOWN`, as (theta_0 [rad], its Galerkin-4
    coordinates eta_0 [m]). theta_0 = -2 C.v / J0 is the mode's own bus rotation, so the momentum
    integral J0 theta + 2 C.eta starts at 0 and theta_d = 0 is the rest the beam returns to with
    no deflection: the task measures the damping, not an attitude move against that integral."""
    from .. import linear as lin
    from ..plant import plant_model
    from ..fmi.registry import component_values
    from ..fmi.reader import model_params, plant_options
    vals = component_values("SasaPlant", plant_parameters(cell, corner))
    params, _ = model_params(vals)
    o = plant_options(vals)
    model = plant_model(params, 4, o["discretisation"], o["fem_modes"], o["fem_elements"])
    Meff = 2 * model.A - 4 * np.outer(model.C, model.C) / model.J0
    w2, V = np.linalg.eig(np.linalg.solve(Meff, 2 * model.E))
    v = np.real(V[:, np.argmin(np.real(w2))])
    v = v / (model.tip_map() @ v) * TIP_RINGDOWN
    theta_0 = float(-2.0 * (model.C @ v) / model.J0)
    return theta_0, [float(x) for x in lin.galerkin_output_map(model, 4) @ v]


def passive_decay_time(cell: Cell, corner: dict[str, float] | None = None) -> float:
    """Time [s] for the passive first mode's envelope to fall to 10 %: ln(10) / (zeta w) of the
    linearised plant (sasa.linear.passive_modes)."""
    from .. import linear as lin
    from ..fmi.registry import component_values
    from ..fmi.reader import model_params, plant_options
    vals = component_values("SasaPlant", plant_parameters(cell, corner))
    params, _ = model_params(vals)
    o = plant_options(vals)
    sys = lin.plant_ss(params, o["discretisation"], 4, o["fem_modes"], o["fem_elements"],
                       rigid_body=False)
    w, z = lin.passive_modes(sys, 1)
    return float(math.log(10.0) / (z[0] * w[0]))


def feedforward(plant: str) -> float:
    key = parameter_set(plant)
    if FF_GAIN.get(key) is None:
        from ..robustness import baseline_feedforward
        FF_GAIN[key] = baseline_feedforward(base_params(plant))
    return float(FF_GAIN[key])


def host_scheme(markers: bool, latency: int) -> dict[str, Any]:
    """The master's ``algorithm`` (and ``order``) that give the controller ``latency`` samples of
    delay: 0 is Gauss-Seidel with the plant first (then the markers); 1 is Jacobi for the plant
    state, and Gauss-Seidel with the controller stepped before the markers behind the marker
    chain (it reads the estimate of the previous step). Jacobi behind the marker chain would
    delay by two samples, one per FMU between the plant and the controller."""
    if latency == 0:
        return {"algorithm": "gauss-seidel",
                "order": ["reference", "plant"] + (["markers"] if markers else []) + ["controller"]}
    if not markers:
        return {"algorithm": "jacobi"}
    return {"algorithm": "gauss-seidel", "order": ["reference", "plant", "controller", "markers"]}


def cell_doc(cell: Cell, controller: dict[str, Any] | None = None,
             corner: dict[str, float] | None = None) -> dict[str, Any]:
    """The scenario document of a cell. ``controller``: the row's entry (default
    :data:`ROWS`[cell.row]): ``fmu``, ``sampled`` (its ``sample_period`` is the step),
    ``parameters``."""
    row = controller if controller is not None else ROWS.get(cell.row)
    if row is None:
        raise MatrixError(f"row = {cell.row!r}: allowed one of {', '.join(ROWS)} or a controller "
                          "FMU given with --controller")
    dt = 1.0 / cell.rate
    markers = cell.sensing != "state"
    duration = 100.0 if cell.task == "tracking" else 10.0
    sim = {"start": 0.0, "stop": duration, "step": dt}
    sim.update(host_scheme(markers, cell.latency))
    ref = {"profile": 1, "amplitude": 1e-3} if cell.task == "slew" else \
        {"profile": 0, "amplitude": 1e-3, "frequency": 0.02} if cell.task == "tracking" else \
        {"profile": 1, "amplitude": 0.0}
    plant = plant_parameters(cell, corner)
    if cell.task == "ringdown":
        theta_0, eta_0 = ringdown_start(cell, corner)
        plant["theta_0"] = theta_0
        plant.update({f"eta_0[{j + 1}]": x for j, x in enumerate(eta_0)})
    ctl = dict(row.get("parameters", {}))
    if row.get("sampled"):
        ctl["sample_period"] = dt
    if row["fmu"] == "SasaController":
        ctl.update({"drive[1]": True, "drive[2]": False, "V_max": V_MAX})
        if cell.plant == "testbed":     # the controller's own model: the testbed set it is for
            ctl.update(TESTBED_PLANT)
    if row.get("design"):       # the tuning `sasa design` produces for the rate and the set
        from .matrix_linear import robust_tuning
        ctl.update(robust_tuning(parameter_set(cell.plant), cell.rate).as_dict())
        ctl.update({"first_period": dt, "V_max": V_MAX})
        if cell.plant == "testbed":
            ctl.update(TESTBED_PLANT)
    if row["fmu"] == "SasaIntegralController" and cell.task == "tracking":
        ctl["ff_gain"] = feedforward(cell.plant)
    instances: dict[str, Any] = {
        "reference": {"fmu": "SasaReference", "parameters": ref},
        "plant": {"fmu": "SasaPlant", "parameters": plant},
        "controller": {"fmu": row["fmu"], "parameters": ctl},
    }
    if markers:
        mk = {"sample_period": dt, "cutoff": 40.0, "seed": 1, "latency": 0}
        if cell.sensing == "markers-noise":
            mk.update(NOISE)
        instances["markers"] = {"fmu": "SasaMarkers", "parameters": mk}
    doc = {
        "description": f"Robustness matrix cell {cell.name} (sasa.study.matrix)",
        "connections": closed_loop("markers" if markers else "state"),
        "simulation": sim,
        "output": {"every": 1},
        "instances": instances,
        "metrics": {"kind": "slew" if cell.task == "slew" else "tracking",
                    "attitude": "plant.theta", "desired": "reference.theta_d",
                    "voltages": ["controller.V"], "tip": "plant.tip_deflection",
                    "saturated": "controller.saturated", "v_limit": V_MAX},
        "bounds": {"plant.theta": [-0.05, 0.05]},
    }
    return doc


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x * x))) if len(x) else math.nan


def cell_figures(cell: Cell, t: np.ndarray, theta: np.ndarray, theta_d: np.ndarray,
                 V: np.ndarray, tip: np.ndarray, saturated: np.ndarray, ok: bool,
                 passive: float | None = None) -> dict[str, Any]:
    """The matrix's columns of one run (docs/robustness.md section 5). A run that did not
    complete (``ok`` false: it left the |theta| bound, read a non-finite value or failed) keeps
    its peak voltage and saturation only; the other figures are None."""
    from ..cosim.metrics import settling_time
    dt = 1.0 / cell.rate
    out: dict[str, Any] = {"completed": bool(ok)}
    half = t >= t[-1] / 2
    out["settling"] = (settling_time(t, theta, theta_d) if cell.task == "slew" else None)
    out["max_err_last_half"] = float(np.max(np.abs(theta - theta_d)[half])) if len(t) else None
    out["peak_V"] = float(np.max(np.abs(V))) if V.size else 0.0
    out["saturated"] = bool(np.any(saturated)) or out["peak_V"] >= V_MAX * (1 - 1e-12)
    first = t <= 2.0
    k = max(1, int(round(0.1 / dt)))
    mov = np.convolve(tip, np.ones(k) / k, mode="same")
    out["tip_ringing"] = _rms((tip - mov)[first]) if cell.task == "slew" else None
    last = t >= t[-1] - 2.0
    out["residual_vibration"] = _rms(tip[last] - np.mean(tip[last]))
    if cell.task == "ringdown":
        # about the final deflection (0 when the loop brings theta to 0, as the release's zero
        # momentum integral allows; a loop that stops elsewhere holds a static one); envelope:
        # the largest deviation from each sample on
        dev = np.abs(tip - np.mean(tip[last]))
        a0 = dev[0] if dev[0] > 0 else TIP_RINGDOWN
        env = np.maximum.accumulate(dev[::-1])[::-1]
        above = np.nonzero(env > 0.1 * a0)[0]
        if not len(above):
            out["decay_time"] = 0.0
        else:
            out["decay_time"] = float(t[above[-1] + 1]) if above[-1] + 1 < len(t) else None
        out["passive_decay_time"] = passive
    if not ok:      # a run that diverged or failed has no figures: its last values are not one
        for k in ("settling", "max_err_last_half", "tip_ringing", "residual_vibration",
                  "decay_time"):
            out[k] = None
    return out


def passes(cell: Cell, fig: dict[str, Any]) -> bool:
    """The pass rule: completed (nothing diverged), never saturated (|V| <= 200 V), and the
    task's criterion: slew settled within 2 s; tracking max |e| over the last half <= 2e-5 rad;
    ring-down decay no slower than passive."""
    if not fig.get("completed") or fig.get("saturated"):
        return False
    if cell.task == "slew":
        return fig["settling"] is not None and fig["settling"] <= 2.0
    if cell.task == "tracking":
        return fig["max_err_last_half"] is not None and fig["max_err_last_half"] <= 2e-5
    d, p = fig.get("decay_time"), fig.get("passive_decay_time")
    return d is not None and p is not None and d <= p


def check_controller_fmu(path: Path) -> dict[str, Any]:
    """The row entry of a controller FMU given on the command line, after checking that it has
    SasaController's inputs (theta, theta_dot, eta[j], eta_dot[j], theta_d, theta_d_dot,
    theta_d_ddot) and outputs (V[i], saturated) with the same units and causality; a
    :class:`MatrixError` naming the FMU and the first missing or different variable."""
    from fmpy import read_model_description
    from ..fmi.registry import interface
    path = Path(path)
    if not path.is_file():
        raise MatrixError(f"controller FMU {path}: no such file")
    try:
        md = read_model_description(str(path))
    except Exception as e:  # noqa: BLE001
        raise MatrixError(f"controller FMU {path}: not a readable FMU ({e})") from None
    have = {}
    for v in md.modelVariables:
        unit = getattr(v, "unit", None) or (v.declaredType.unit if getattr(v, "declaredType", None)
                                            is not None else None)
        have[v.name] = (v.causality, unit, v.type)
    ref = interface("SasaController")
    for spec in ref:
        # every input but the optional voltage echo V_applied (SasaController's sample_delay = 2)
        if (spec.causality == "input" and spec.group != "V_applied") or \
                spec.group in ("V", "saturated"):
            got = have.get(spec.name)
            want_type = "Real" if spec.type == "Real" else spec.type
            if got is None:
                raise MatrixError(f"controller FMU {path}: no {spec.causality} {spec.name!r} "
                                  "(SasaController's interface is required)")
            if got[0] != spec.causality or (spec.type == "Real" and got[1] != spec.unit) or \
                    got[2] not in (want_type, "Float64"):
                raise MatrixError(f"controller FMU {path}: {spec.name!r} is {got[0]} "
                                  f"[{got[1]}] {got[2]}, SasaController's is {spec.causality} "
                                  f"[{spec.unit}] {spec.type}")
    has_period = "sample_period" in have and have["sample_period"][0] == "parameter"
    return {"fmu": str(path.resolve()), "sampled": has_period, "parameters": {}}


__all__ = ["Cell", "MatrixError", "PLANTS", "ERRORS", "SENSING", "LATENCIES", "RATES", "TASKS",
           "ROWS", "cell_doc", "cell_figures", "passes", "check_controller_fmu", "run_matrix"]


# ----------------------------------------------------------------------------------------------
# running the matrix

COLUMNS = ("row", "plant", "error", "sensing", "latency", "rate", "task", "status", "pass",
           "settling", "max_err_last_half", "peak_V", "saturated", "tip_ringing",
           "residual_vibration", "decay_time", "passive_decay_time", "disk_margin",
           "zeta_passive", "zeta_closed", "wall_time", "error_message", "outcome", "gain_margin",
           "phase_margin", "spectral_radius", "fmu_kinds")


def run_cell(task: dict[str, Any]) -> dict[str, Any]:
    """Run one cell in this process (a worker of :func:`run_matrix`): the scenario document
    through the master, FMU instances reused across cells (sasa.campaign.pool); its row. Without
    ``build_dir`` (and unless ``native`` is False) the native FMUs of build/native where they
    serve the cell; the row's ``kinds`` (not a column) then says which kind each instance ran."""
    import time
    from ..campaign.pool import process_pool
    from ..cosim.master import run_scenario
    from ..cosim.scenario import load_scenario_doc
    t0 = time.perf_counter()
    cell: Cell = task["cell"]
    row: dict[str, Any] = {k: getattr(cell, k) for k in
                           ("row", "plant", "error", "sensing", "latency", "rate", "task")}
    try:
        path = SCENARIO_DIR / f"{cell.name}.toml"
        sc = load_scenario_doc(task["doc"], path, build_dir=task.get("build_dir"))
        if task.get("build_dir") is None and task.get("native", True):
            # the native FMUs of build/native where they can serve the cell (sasa.fmi.kinds)
            from ..cosim.scenario import default_build_dir
            from ..fmi.kinds import prefer_native
            sc, choice = prefer_native(sc, default_build_dir(path), doc=task["doc"])
            row["kinds"] = {name: kind for name, (kind, _, _) in choice.kinds.items()}
            row["fmu_kinds"] = " ".join(f"{k}={v}" for k, v in row["kinds"].items())
        r = run_scenario(sc, progress=False, pool=process_pool())
        t = r.column("time")
        V = np.column_stack([r.column(c) for c in r.columns if c.startswith("controller.V[")])
        sat = r.column("controller.saturated") if "controller.saturated" in r.columns else \
            np.zeros_like(t)
        fig = cell_figures(cell, t, r.column("plant.theta"), r.column("reference.theta_d"), V,
                           r.column("plant.tip_deflection"), sat, r.ok, task.get("passive"))
        row.update(fig)
        row["status"] = r.status
        row["error_message"] = (r.error or "").replace("\n", " ")[:300]
    except Exception as e:  # noqa: BLE001 -- a broken cell is recorded, the matrix goes on
        row.update(status="failed", completed=False, error_message=f"{type(e).__name__}: {e}")
    row["pass"] = passes(cell, row)
    row["wall_time"] = time.perf_counter() - t0
    return row


def linear_figures(cell: Cell, corner: dict[str, float] | None,
                   entry: dict[str, Any] | None = None) -> dict[str, Any]:
    """The linear columns of the cell's row on its plant and model error at its rate and latency
    (:func:`sasa.study.matrix_linear.loop_figures`: disk, gain and phase margins, spectral radius,
    first-mode damping passive and closed loop); empty for rows without a linearisation."""
    from .matrix_linear import loop_figures
    entry = ROWS.get(cell.row) if entry is None else entry
    if entry is None:
        return {}
    return loop_figures(entry, cell.plant, multipliers(cell, corner), cell.rate, cell.latency)


def run_matrix(cells: list[Cell], controllers: dict[str, dict[str, Any]], out: Path,
               jobs: int = 2, build_dir: Path | None = None, corner: dict | None = None,
               progress: bool = True, native: bool = True) -> list[dict[str, Any]]:
    """Run ``cells`` (rows resolved in ``controllers``) ``jobs`` processes at once; write
    ``out``/robustness.csv, matrix.md (table) and robustness.png (pass/fail map). Without
    ``build_dir``, each instance runs the native FMU of build/native where one is built and
    serves it (:func:`sasa.fmi.kinds.prefer_native`; ``native = False``: the pythonfmu FMUs of
    build/ only)."""
    import sys
    import time
    from concurrent.futures import ProcessPoolExecutor, as_completed
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    passive: dict[tuple, float] = {}
    tasks = []
    for c in cells:
        extra = None
        if c.task == "ringdown":
            key = (c.plant, c.error)
            if key not in passive:
                passive[key] = passive_decay_time(c, corner)
            extra = passive[key]
        tasks.append({"cell": c, "doc": cell_doc(c, controllers[c.row], corner),
                      "build_dir": build_dir, "passive": extra, "native": native})
    rows: list[dict[str, Any]] = []
    import csv
    partial = out / "robustness.partial.csv"    # each cell as it finishes (a long run's trace)
    with ProcessPoolExecutor(max_workers=max(1, jobs)) as ex, open(partial, "w", newline="") as pf:
        pw = csv.writer(pf)
        pw.writerow(COLUMNS)
        futs = {ex.submit(run_cell, t): t for t in tasks}
        for k, f in enumerate(as_completed(futs), 1):
            rows.append(f.result())
            pw.writerow([_fmt(rows[-1].get(c)) for c in COLUMNS])
            pf.flush()
            if progress:
                print(f"\rsasa robustness: {k}/{len(tasks)} cells", end="", file=sys.stderr)
    if progress:
        print(file=sys.stderr)
    lin_cache: dict[tuple, dict] = {}
    for r in rows:
        c = Cell(r["row"], r["plant"], r["error"], r["sensing"], r["latency"], r["rate"],
                 r["task"])
        key = (c.row, c.plant, c.error, c.latency, c.rate)
        if key not in lin_cache:
            try:
                lin_cache[key] = linear_figures(c, corner, controllers[c.row])
            except Exception as e:  # noqa: BLE001
                lin_cache[key] = {"error_message": f"linear analysis: {e}"}
        r.update({k: v for k, v in lin_cache[key].items() if k not in r or r[k] is None})
        r["outcome"] = outcome(r)
    order = {c.name: i for i, c in enumerate(cells)}
    rows.sort(key=lambda r: order[Cell(r["row"], r["plant"], r["error"], r["sensing"],
                                       r["latency"], r["rate"], r["task"]).name])
    write_outputs(rows, out, wall=time.time() - t0, corner=corner)
    partial.unlink()
    return rows


def _fmt(v) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def outcome(r: dict[str, Any]) -> str:
    """The cell's verdict in words: "pass"; "diverged" (the run left the |theta| bound or read a
    non-finite value); "error" (the run failed otherwise); else the first failed criterion."""
    if r.get("status") != "completed":
        msg = (r.get("error_message") or "").lower()
        return "diverged" if ("bound exceeded" in msg or "non-finite" in msg
                              or "nan" in msg) else "error"
    if r.get("pass"):
        return "pass"
    if r.get("saturated"):
        return "saturated"
    if r["task"] == "slew":
        s = r.get("settling")
        return "not settled in 10 s" if s is None else f"settles in {s:.2f} s > 2 s"
    if r["task"] == "tracking":
        return f"max |e| {r.get('max_err_last_half'):.2g} rad > 2e-5"
    d = r.get("decay_time")
    return "no decay in 10 s" if d is None else "slower than passive"


def severity(r: dict[str, Any]) -> tuple[int, float, float]:
    """How badly a cell went, larger is worse: (level, ratio, -disk margin) with level 4 for a
    run that did not complete, 3 saturated, 2 another failure, 1 a pass, and ratio the task's
    figure over its limit (settling / 2 s, max |e| / 2e-5 rad, decay / passive decay; inf when
    the slew never settles or the tip never decays)."""
    if r.get("status") != "completed":
        level, ratio = 4, 0.0
    else:
        level = 1 if r.get("pass") else 3 if r.get("saturated") else 2
        if r["task"] == "slew":
            ratio = math.inf if r.get("settling") is None else r["settling"] / 2.0
        elif r["task"] == "tracking":
            e = r.get("max_err_last_half")
            ratio = math.inf if e is None else e / 2e-5
        else:
            d, p = r.get("decay_time"), r.get("passive_decay_time")
            ratio = math.inf if d is None or not p else d / p
        if level == 3:
            ratio = r.get("peak_V") or 0.0
    dm = r.get("disk_margin")
    return level, ratio, -(dm if dm is not None else 0.0)


def worst_cells(rs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """A row's worst cells: every cell of the largest :func:`severity` (ties kept)."""
    top = max(severity(r) for r in rs)
    return [r for r in rs if severity(r) == top]


def cell_key(r: dict[str, Any]) -> tuple[str, str, str, int, float, str]:
    """(plant, error, sensing, latency, rate, task) of a row of the matrix."""
    return (r["plant"], r["error"], r["sensing"], int(r["latency"]), float(r["rate"]), r["task"])


def _cell_label(r: dict[str, Any]) -> str:
    return (f"{r['plant']} {r['error']} {r['sensing']} lat {r['latency']} {r['rate']:g} Hz "
            f"{r['task']}")


def _worst(vals: list, spec: str, bad: int) -> str:
    txt = f"{max(vals):{spec}}" if vals else ""
    return (f"{txt}; {bad} diverged" if txt else f"{bad} diverged") if bad else txt


def _decay_parts(ringdowns: list[dict[str, Any]]) -> list[str]:
    """The worst decay / passive ratio and the count with no decay, of completed ring-downs."""
    dec = [r for r in ringdowns if r.get("passive_decay_time")]
    never = sum(1 for r in dec if r.get("decay_time") is None)
    ratios = [r["decay_time"] / r["passive_decay_time"] for r in dec
              if r.get("decay_time") is not None]
    return ([f"{max(ratios):.2f}"] if ratios else []) + ([f"{never} no decay"] if never else [])


def row_summary(rs: list[dict[str, Any]]) -> list[str]:
    """One row's line of the summary table (:data:`SUMMARY_HEAD`). A figure is taken over the
    cells that completed; cells that diverged are counted as such, never given a number."""
    def done(task):
        return [r for r in rs if r["task"] == task and r.get("status") == "completed"]

    def diverged(task):
        return sum(1 for r in rs if r["task"] == task and r.get("status") != "completed"
                   and outcome(r) == "diverged")
    slews = done("slew")
    st = [r["settling"] for r in slews]
    st_w = "never" if any(s is None for s in st) else _worst(st, ".3g", 0)
    if diverged("slew"):
        st_w = f"{st_w}; {diverged('slew')} diverged" if st_w else f"{diverged('slew')} diverged"
    tr = [r["max_err_last_half"] for r in done("tracking")]
    parts = _decay_parts(done("ringdown")) \
        + ([f"{diverged('ringdown')} diverged"] if diverged("ringdown") else [])
    dec_w = "; ".join(parts)
    lin = [r for r in rs if r.get("spectral_radius") is not None]
    stable = [r for r in lin if r["spectral_radius"] < 1.0]
    unstable = len(lin) - len(stable)
    dms = [r["disk_margin"] for r in stable if r.get("disk_margin") is not None]
    dm_w = "; ".join(([f"{min(dms):.3g}"] if dms else [])
                     + ([f"unstable in {unstable}"] if unstable else [])) if lin else "n/a"
    zr = [r["zeta_closed"] / r["zeta_passive"] for r in stable
          if r.get("zeta_closed") is not None and r.get("zeta_passive")]
    worst = worst_cells(rs)[0]
    ran = [r for r in rs if outcome(r) != "error"]
    errors = len(rs) - len(ran)
    peak = max((r.get("peak_V") or 0.0) for r in ran) if ran else None
    return [rs[0]["row"], str(len(rs)), str(sum(bool(r["pass"]) for r in rs)), st_w,
            _worst(tr, ".3g", diverged("tracking")), dec_w,
            "-" if peak is None else f"{peak:.1f}",
            str(sum(bool(r.get("saturated")) for r in rs)),
            dm_w, f"{min(zr):.2f}-{max(zr):.2f}" if zr else "n/a",
            f"{_cell_label(worst)}: {outcome(worst)}"
            + (f" ({errors} cells did not run: see error_message)" if errors else "")]


SUMMARY_HEAD = ["row", "cells", "passed", "worst settling [s]", "worst tracking [rad]",
                "worst ring-down decay / passive", "peak V [V]", "saturated cells",
                "min disk margin (stable loops)", "first-mode damping closed / passive (stable loops)",
                "worst cell (the first of its ties)"]


RATE_HEAD = ["row", "rate [Hz]", "passed / cells", "worst settling [s]", "worst tracking [rad]",
             "worst ring-down decay / passive", "peak V [V]",
             "slew tip ringing median / max [um]",
             "slew residual vibration median / max [um] (noiseless)"]


def _median_max(vals: list[float], scale: float = 1e6) -> str:
    return f"{scale * float(np.median(vals)):.3g} / {scale * max(vals):.3g}" if vals else "-"


def rate_summary(rs: list[dict[str, Any]]) -> list[str]:
    """One row's cells at one rate in the columns of :data:`RATE_HEAD`: the tip ringing over its
    completed slews and the residual vibration over its completed noiseless slews (with noise it
    measures the noise), median and largest, in micrometres."""
    done = [r for r in rs if r.get("status") == "completed"]
    slews = [r for r in rs if r["task"] == "slew"]
    st = [r.get("settling") for r in slews]
    st_w = "-" if not slews else "never" if any(v is None for v in st) else f"{max(st):.3g}"
    tr = [r["max_err_last_half"] for r in done if r["task"] == "tracking"
          and r.get("max_err_last_half") is not None]
    dec = "; ".join(_decay_parts([r for r in done if r["task"] == "ringdown"])) or "-"
    ring = [r["tip_ringing"] for r in done if r["task"] == "slew"
            and r.get("tip_ringing") is not None]
    resid = [r["residual_vibration"] for r in done if r["task"] == "slew"
             and r["sensing"] != "markers-noise" and r.get("residual_vibration") is not None]
    peak = max((r.get("peak_V") or 0.0) for r in rs)
    return [rs[0]["row"], f"{rs[0]['rate']:g}", f"{sum(bool(r['pass']) for r in rs)} / {len(rs)}",
            st_w, f"{max(tr):.3g}" if tr else "-", dec, f"{peak:.1f}",
            _median_max(ring), _median_max(resid)]


def by_row(rows: list[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    out: dict[str, list] = {}
    for r in rows:
        out.setdefault(r["row"], []).append(r)
    return out


def pass_map(rows: list[dict[str, Any]], path: Path, title: str) -> Path | None:
    """A figure: one line per row, one square per cell, green pass / red fail / black diverged,
    the cells labelled when there are few of them."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.colors import ListedColormap
    except Exception:  # noqa: BLE001 -- the figure is optional (no matplotlib)
        return None
    groups = by_row(rows)
    names = list(groups)
    keys: list[tuple] = []
    for r in rows:                      # the cells in order of first appearance
        if cell_key(r) not in keys:
            keys.append(cell_key(r))
    col = {k: j for j, k in enumerate(keys)}
    n = len(keys)
    grid = np.full((len(names), n), np.nan)
    for i, nm in enumerate(names):
        for r in groups[nm]:
            grid[i, col[cell_key(r)]] = 2.0 if r["pass"] else \
                0.0 if r.get("status") != "completed" else 1.0
    labels = n <= 60
    fig, ax = plt.subplots(figsize=(min(16, 4 + 0.3 * n), 1.5 + 0.45 * len(names)
                                    + (2.8 if labels else 0)))
    ax.imshow(grid, aspect="auto", cmap=ListedColormap(["black", "tab:red", "tab:green"]),
              vmin=0, vmax=2, interpolation="nearest")
    ax.set_yticks(range(len(names)), names)
    if labels:
        ax.set_xticks(range(n), [_cell_label(dict(zip(("plant", "error", "sensing", "latency",
                                                         "rate", "task"), k))) for k in keys],
                      rotation=90, fontsize=7)
    else:
        ax.set_xlabel("cell (plant x error x sensing x latency x rate x task, CSV order)")
    ax.set_title(title + "\npass (green), fail (red), diverged (black), not run (white)",
                 fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def write_outputs(rows: list[dict[str, Any]], out: Path, wall: float,
                  corner: dict | None = None) -> None:
    """robustness.csv (one line per cell), matrix.md (per row: cells passed, worst figures,
    the failing cells), robustness.png (pass/fail map)."""
    import csv
    with open(out / "robustness.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        for r in rows:
            w.writerow([_fmt(r.get(k)) for k in COLUMNS])
    lines = ["# Robustness matrix", "",
             f"{len(rows)} cells, wall time {wall:.1f} s. Model error `worst`: "
             f"{corner or ISSUE_CORNER}. Pass rule: docs/robustness.md section 5.", "",
             "| " + " | ".join(SUMMARY_HEAD) + " |", "|" + "---|" * len(SUMMARY_HEAD)]
    for rs in by_row(rows).values():
        lines.append("| " + " | ".join(row_summary(rs)) + " |")
    lines += ["", "By rate, with the beam's vibration during and after the slew "
              "(docs/robustness.md section 5):", "",
              "| " + " | ".join(RATE_HEAD) + " |", "|" + "---|" * len(RATE_HEAD)]
    for rs in by_row(rows).values():
        for rate in dict.fromkeys(r["rate"] for r in rs):
            lines.append("| " + " | ".join(rate_summary([r for r in rs if r["rate"] == rate]))
                         + " |")
    (out / "matrix.md").write_text("\n".join(lines) + "\n")
    pass_map(rows, out / "robustness.png", "Robustness matrix")


_INTS = ("latency",)
_BOOLS = ("pass", "saturated", "stable")
_TEXT = ("row", "plant", "error", "sensing", "task", "status", "error_message", "outcome",
         "fmu_kinds", "note")


def read_csv_rows(path: Path) -> list[dict[str, Any]]:
    """The rows of a robustness.csv or linear CSV with their types (empty: None)."""
    import csv
    out = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            d: dict[str, Any] = {}
            for k, v in r.items():
                if v == "" and k not in _TEXT:
                    d[k] = None
                elif k in _TEXT:
                    d[k] = v
                elif k in _BOOLS:
                    d[k] = v == "1"
                elif k in _INTS:
                    d[k] = int(v)
                else:
                    d[k] = float(v)
            out.append(d)
    return out


def cell_entry(r: dict[str, Any]) -> str:
    """A cell of one row in a few words: the outcome, the task's figure, peak |V|, disk margin."""
    o = r.get("outcome") or outcome(r)
    parts = [o]
    if r.get("status") == "completed":
        if r["task"] == "slew" and r.get("settling") is not None and o == "pass":
            parts.append(f"{r['settling']:.2f} s")
        if r["task"] == "tracking" and r.get("max_err_last_half") is not None and o == "pass":
            parts.append(f"{r['max_err_last_half']:.2g} rad")
        if r["task"] == "ringdown" and r.get("passive_decay_time"):
            d = r.get("decay_time")
            parts.append(("no decay" if d is None else f"{d:.2f} s")
                         + f" (passive {r['passive_decay_time']:.2f} s)")
    parts.append(f"{r.get('peak_V') or 0.0:.1f} V")
    if r.get("disk_margin") is not None:
        parts.append(f"DM {r['disk_margin']:.2f}" if r.get("spectral_radius") is None
                     or r["spectral_radius"] < 1 else
                     f"unstable (rho {r['spectral_radius']:.2f})")
    return ", ".join(parts)
