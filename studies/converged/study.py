"""Design-model study: the SASA law's design model x metric x delta on the converged (FE) and Galerkin plants.

Continuous law, approximated by Gauss-Seidel zero-order hold at
5e-5 s (:func:`run_gs`; the monolithic Radau reference sasa.simulate.simulate_closed_loop,
:func:`run`, reproduces the paper's Galerkin-4 case but stalls once the clipped law chatters at
+-V_max). The plant's deflection is L2 least-squares fitted onto the controller's basis (sasa.plant.basis_change), as the marker chain
does (Eq. 71). Configuration 1 (patch 1 driven), Table 1, slew 0 -> 1 mrad (step), 10 s.
Outcome per run: 2 % settling time, final error, peak |V|, saturation, divergence.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python studies/converged/study.py [--jobs 2] [--t-final 10]

writes studies/converged/study.csv and study_table.md (another stem with ``--out``),
the tables that studies/converged/RESULTS.md discusses (docs/model.md section 11).
"""
from __future__ import annotations

import argparse
import csv
import itertools
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from sasa.control import SasaController, pullback_metric
from sasa.dynamics import EquationsOfMotion
from sasa.fem import fem_model, modal_truncation
from sasa.galerkin import galerkin_model, quadrature_edges
from sasa.beam import beam_layout
from sasa.params import ControlGains, table1
from sasa.plant import basis_change
from sasa.simulate import simulate_closed_loop

HERE = Path(__file__).resolve().parent
TARGET = 1e-3            # rad, the slew
BAND = 0.02 * TARGET     # 2 % settling band [rad]
DIVERGED = 0.05          # rad: |theta| beyond 50 x the slew counts as divergence
DESIGNS = ("galerkin4", "galerkin8", "galerkin12", "fem4", "fem8")
METRICS = ("euclidean", "mass", "pullback-g4")
PLANTS = ("fem8", "galerkin4")
DELTAS = (1.0, 0.5, 0.0)


def structural(name: str, p=None):
    """A structural model by name: galerkinN (N comparison functions) or femK (K clamped FE modes,
    60 elements)."""
    p = p or table1()
    if name.startswith("galerkin"):
        return galerkin_model(p, int(name[8:]))
    return modal_truncation(fem_model(p, 60), int(name[3:]))


def metric_for(name: str, design, p=None):
    if name != "pullback-g4":
        return name
    g4 = galerkin_model(p or table1(), 4)
    return pullback_metric(design, g4, quadrature_edges(beam_layout(p or table1())))


def step(t: float) -> tuple[float, float, float]:
    return TARGET, 0.0, 0.0


class WallCap(RuntimeError):
    """An integration exceeded its wall-time budget (the clipped law chatters at +-V_max)."""


def capped_step(limit_s: float):
    """The step reference, raising :class:`WallCap` once ``limit_s`` [s] of wall time have passed."""
    t0 = time.perf_counter()

    def f(t: float) -> tuple[float, float, float]:
        if time.perf_counter() - t0 > limit_s:
            raise WallCap(f"wall time > {limit_s} s at t = {t:.3g} s")
        return TARGET, 0.0, 0.0
    return f


def outcome(t: np.ndarray, err: np.ndarray, V: np.ndarray, sat: np.ndarray) -> dict:
    """Settling (2 %), final error, peak |V|, saturation from sampled results."""
    out = np.abs(err) > BAND
    if not np.isfinite(err).all():
        settle = math.nan
    elif out[-1]:
        settle = math.inf
    else:
        idx = np.nonzero(out)[0]
        settle = 0.0 if idx.size == 0 else float(t[min(idx[-1] + 1, t.size - 1)])
    return dict(settle_s=settle, final_err_rad=float(err[-1]), peak_V=float(np.abs(V).max()),
                saturated=bool(sat.any()))


def run(plant: str, design: str, metric: str, delta: float, gains: dict | None = None,
        t_final: float = 10.0, plant_params=None, ctrl_params=None, sample_period=None,
        wall_cap: float = 60.0) -> dict:
    """One closed-loop run; returns the row of the table (plant_params perturb the truth)."""
    from sasa.sampled import SampledController
    pp, cp = plant_params or table1(), ctrl_params or table1()
    pm = structural(plant, pp)
    dm = structural(design, cp)
    gains = dict(lambda_theta=3.0, K_theta=0.5, K_xi=0.5) | (gains or {})
    ctl = SasaController(dm, ControlGains(delta=delta, **gains), [True, False], cp.V_max,
                         metric=metric_for(metric, dm, cp))
    P = None if (plant == design and plant_params is None and ctrl_params is None) else \
        basis_change(pm.deflection_basis, dm.deflection_basis, pm.info["edges"])
    row = dict(plant=plant, design=design, metric=metric, delta=delta, **gains)
    t0 = time.perf_counter()
    o = None
    for method, rtol, atol in (("Radau", 1e-8, 1e-13), ("LSODA", 1e-6, 1e-11)):
        try:
            if sample_period:
                res = simulate_closed_loop(EquationsOfMotion(pm), ctl, capped_step(wall_cap), t_final,
                                           to_galerkin=P, sampled=SampledController(ctl, sample_period),
                                           rtol=rtol, atol=atol, method=method)
            else:
                res = simulate_closed_loop(EquationsOfMotion(pm), ctl, capped_step(wall_cap), t_final,
                                           to_galerkin=P, rtol=rtol, atol=atol, method=method)
        except Exception as exc:      # noqa: BLE001 - a failed integration is an outcome
            o = dict(settle_s=math.nan, final_err_rad=math.nan, peak_V=math.nan, saturated="",
                     diverged="", note=f"{method}: {type(exc).__name__}: {str(exc)[:60]}")
            continue
        res.theta_d[:] = TARGET
        o = outcome(res.t, res.error, res.V, res.saturated)
        o["diverged"] = bool(np.abs(res.theta).max() > DIVERGED or not np.isfinite(res.theta).all())
        o["note"] = method if method != "Radau" else ""
        break
    row.update(o)
    row["wall_s"] = round(time.perf_counter() - t0, 1)
    return row


def run_gs(plant: str, design: str, metric: str, delta: float, gains: dict | None = None,
           t_final: float = 10.0, plant_params=None, ctrl_params=None, h: float = 5e-5,
           every: int = 20) -> dict:
    """One run of the continuous law approximated by Gauss-Seidel zero-order hold at h [s] (the
    plant, sasa.stepper.PlantStepper, stepped before the controller; controller states advanced
    exactly, SasaController.advance), as the study's FMU scenarios; stops once |theta| > 0.05 rad."""
    from sasa.stepper import PlantStepper
    pp, cp = plant_params or table1(), ctrl_params or table1()
    pm, dm = structural(plant, pp), structural(design, cp)
    gains = dict(lambda_theta=3.0, K_theta=0.5, K_xi=0.5) | (gains or {})
    ctl = SasaController(dm, ControlGains(delta=delta, **gains), [True, False], cp.V_max,
                         metric=metric_for(metric, dm, cp))
    P = np.eye(dm.n) if (plant == design and plant_params is None and ctrl_params is None) else \
        basis_change(pm.deflection_basis, dm.deflection_basis, pm.info["edges"])
    stepper = PlantStepper(pm)
    n = pm.n
    y = np.zeros(2 * n + 2)
    steps = int(round(t_final / h))
    ts, es, Vs, sat = [], [], [], []
    diverged = False
    t0 = time.perf_counter()
    for k in range(steps + 1):
        out = ctl.compute(y[0], y[n + 1], P @ y[1:n + 1], P @ y[n + 2:], TARGET, 0.0, 0.0)
        if k % every == 0 or out.saturated:
            ts.append(k * h), es.append(y[0] - TARGET), Vs.append(out.V.copy()), sat.append(out.saturated)
        if not np.isfinite(y).all() or abs(y[0]) > DIVERGED:
            diverged = True
            break
        if k == steps:
            break
        y = stepper.step(y, out.V, h)
        ctl.advance(h)
    row = dict(plant=plant, design=design, metric=metric, delta=delta, **gains)
    row.update(outcome(np.array(ts), np.array(es), np.array(Vs), np.array(sat)))
    row["diverged"] = diverged
    row["final_V"] = float(Vs[-1][0])
    if diverged:
        row["settle_s"] = math.inf
        row["note"] = f"|theta| > {DIVERGED} rad at t = {ts[-1]:.3g} s"
    row["wall_s"] = round(time.perf_counter() - t0, 1)
    return row


def _job(args):
    return run(*args)


def _job_gs(args):
    return run_gs(*args)


def fmt(v) -> str:
    if isinstance(v, float):
        if math.isinf(v):
            return "not settled"
        if math.isnan(v):
            return "-"
        return f"{v:.3g}"
    return str(v)


def linear_growth(plant: str, design: str, metric: str, delta: float, gains: dict | None = None,
                  T: float = 1e-7) -> float:
    """Largest growth rate [1/s] of the continuous loop linearised about rest (unclipped law):
    log(rho)/T of the Gauss-Seidel one-step matrix at T [s] (sasa.stability.sasa_loop, structural
    invariants removed); > 0 means the continuous law is unstable on that plant."""
    from sasa.stability import sasa_loop
    pm, dm = structural(plant), structural(design)
    P = None if plant == design else basis_change(pm.deflection_basis, dm.deflection_basis,
                                                  pm.info["edges"])
    gains = dict(lambda_theta=3.0, K_theta=0.5, K_xi=0.5) | (gains or {})
    c = SasaController(dm, ControlGains(delta=delta, **gains), [True, False], 200.0,
                       metric=metric_for(metric, dm))
    return float(np.log(sasa_loop(pm, c, to_galerkin=P).spectral_radius(T)) / T)


def alignment(design: str, metric: str) -> float:
    """cos of the angle between patch 1's input column B and the coupling C in the metric W^-1."""
    m = structural(design)
    B, C = m.input_matrix()[:, 0], m.C
    W = metric_for(metric, m)
    if isinstance(W, str):
        W = np.eye(m.n) if W == "euclidean" else m.A
    WiB, WiC = np.linalg.solve(W, B), np.linalg.solve(W, C)
    return float(B @ WiC / np.sqrt((B @ WiB) * (C @ WiC)))


def bus_gain(model) -> tuple[float, float]:
    """(from the equations of motion, closed form) theta_ddot per volt on patch 1 at rest [rad/s^2/V]:
    the bus's immediate response with the beam free, -C A^-1 B / m_s; it sets the sign of the
    law's fast loop (docs/model.md section 6)."""
    from sasa.dynamics import bus_inertia_with_free_beams
    a = EquationsOfMotion(model).accelerations(np.zeros(2 * model.n + 2), np.array([1.0, 0.0]))
    B = model.input_matrix()[:, 0]
    return float(a[0]), float(-model.C @ np.linalg.solve(model.A, B) / bus_inertia_with_free_beams(model))


def gain_table() -> list[str]:
    p = table1()
    models = [(d, structural(d, p)) for d in DESIGNS]
    models += [("fem, 60 elements, all 120 dof", fem_model(p, 60)),
               ("fem, 120 elements, all 240 dof", fem_model(p, 120))]
    lines = ["| model | theta_ddot per volt, equations of motion [rad/s^2/V] | -C A^-1 B / m_s |",
             "|---|---|---|"]
    for name, m in models:
        a, b = bus_gain(m)
        lines.append(f"| {name} | {a:.4g} | {b:.4g} |")
    return lines


SWEEP = dict(lambda_theta=(1.0, 3.0), K_theta=(0.05, 0.5), K_xi=(0.05, 0.5, 5.0))


def _write(rows: list[dict], stem: str, gains: bool) -> list[str]:
    keys = ["plant", "design", "metric", "delta", "lambda_theta", "K_theta", "K_xi", "settle_s",
            "final_err_rad", "peak_V", "saturated", "diverged", "wall_s", "note"]
    with open(HERE / f"{stem}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in keys})
    cols = ["plant", "design", "metric", "delta"] + (["lambda_theta", "K_theta", "K_xi"] if gains else [])
    cols += ["settle_s", "final_err_rad", "peak_V", "saturated", "diverged"]
    head = {"settle_s": "settling 2 % [s]", "final_err_rad": "error at t_final [rad]",
            "peak_V": "peak abs V [V]", "design": "design model"}
    lines = ["| " + " | ".join(head.get(c, c) for c in cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        lines.append("| " + " | ".join(fmt(r[c]) for c in cols) + " |")
    (HERE / (stem + "_table" + ".md")).write_text("\n".join(lines) + "\n")
    return lines


def sweep(a) -> int:
    cases = [("fem8", d, m, de, dict(lambda_theta=lt, K_theta=kt, K_xi=kx), a.t_final)
             for d in a.designs for m in a.metrics for de in a.deltas
             for lt, kt, kx in itertools.product(*SWEEP.values())
             if not (d == "galerkin4" and m == "pullback-g4")]
    rows = []
    with ProcessPoolExecutor(a.jobs) as ex:
        for r in ex.map(_job_gs, cases):
            rows.append(r)
            print({k: fmt(v) for k, v in r.items()}, flush=True)
    print("\n".join(_write(rows, a.out or "sweep", True)))
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--t-final", type=float, default=10.0)
    ap.add_argument("--plants", nargs="*", default=list(PLANTS))
    ap.add_argument("--designs", nargs="*", default=list(DESIGNS))
    ap.add_argument("--metrics", nargs="*", default=list(METRICS))
    ap.add_argument("--radau", action="store_true",
                    help="monolithic Radau (sasa.simulate) instead of Gauss-Seidel at 5e-5 s; it "
                         "stalls once the clipped law chatters at +-V_max (60 s wall cap per run)")
    ap.add_argument("--sweep", action="store_true",
                    help="gain sweep (lambda_theta, K_theta, K_xi) on the FE-8 truth plant instead of "
                         "the grid; writes sweep.csv / sweep_table.md")
    ap.add_argument("--deltas", nargs="*", type=float, default=list(DELTAS))
    ap.add_argument("--out", default=None, help="output stem (default study / sweep)")
    ap.add_argument("--linear", action="store_true",
                    help="growth rate of the linearised continuous loop and the B-C alignment for "
                         "the grid (linear_table.md)")
    ap.add_argument("--gain", action="store_true",
                    help="the bus's immediate acceleration per volt of each model (gain_table.md)")
    a = ap.parse_args(argv)
    if a.gain:
        lines = gain_table()
        (HERE / "gain_table.md").write_text("\n".join(lines) + "\n")
        print("\n".join(lines))
        return 0
    if a.linear:
        lines = ["| plant | design model | metric | delta | cos(B, C) in W^-1 | "
                 "max growth rate, linear loop [1/s] |", "|---|---|---|---|---|---|"]
        for pl, d, m, de in itertools.product(a.plants, a.designs, a.metrics, a.deltas):
            if d == "galerkin4" and m == "pullback-g4":
                continue
            lines.append(f"| {pl} | {d} | {m} | {fmt(de)} | {alignment(d, m):.3g} | "
                         f"{linear_growth(pl, d, m, de):.4g} |")
            print(lines[-1], flush=True)
        (HERE / "linear_table.md").write_text("\n".join(lines) + "\n")
        return 0
    if a.sweep:
        return sweep(a)
    job = _job if a.radau else _job_gs
    cases = [(pl, d, m, de, None, a.t_final) for pl, d, m, de in
             itertools.product(a.plants, a.designs, a.metrics, a.deltas)
             if not (d == "galerkin4" and m == "pullback-g4")]   # = euclidean there
    rows = []
    with ProcessPoolExecutor(a.jobs) as ex:
        for r in ex.map(job, cases):
            rows.append(r)
            print({k: fmt(v) for k, v in r.items()}, flush=True)
    print("\n".join(_write(rows, a.out or "study", False)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
