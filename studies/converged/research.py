"""The design-model study, second round: static feasibility of the 1 mrad slew, and metrics not tried yet.

Physics level (plain numpy/scipy and the machinery of study.py); Table 1, configuration 1
(patch 1 driven on both beams), lambda 3, K_theta = K_xi = 0.5, slew to 1 mrad.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python studies/converged/research.py --static   # static_table.md
    OPENBLAS_NUM_THREADS=1 .venv/bin/python studies/converged/research.py --linear   # research_linear.md
    OPENBLAS_NUM_THREADS=1 .venv/bin/python studies/converged/research.py --runs --subset --out research_runs
    (also --zeros, --screen, --locus, --report, --candidate; studies/converged/RESULTS.md, section
    "Second round", lists every command and its output file)

Static feasibility: with no external torque (bearing_friction = 0 in Table 1) the angular momentum
m11 theta_dot + 2 C eta_dot is conserved (zero from rest), so to first order J0 theta + 2 C eta = 0
along the slew; at rest after it, the beam equation is E eta = Phi diag(c) V (the centrifugal
terms carry theta_dot^2 and vanish). One driven patch: eta = V E^-1 b, b = Phi[:, 0] c_0, hence
the holding voltage V_hold = -J0 theta_f / (2 C^T E^-1 b). C^T E^-1 b = int m_R (x + r) w_1(x) dx
with w_1 the clamped static deflection per volt: a static quantity, which converges.

Metrics (``spectral:p``): W = A U diag(omega^p) U^T A with E U = A U diag(omega^2), U^T A U = I,
i.e. in the design's clamped modal coordinates W = diag(omega^p). p = 0 is the mass metric,
p = 2 the stiffness (strain-energy) metric W = E, p = 4 is E A^-1 E, p = -1 an inverse-frequency
weighting and p = -2 the compliance metric A E^-1 A. The law uses W^-1 for the alignment of a
generalised force: with W = E, B^T W^-1 C = B^T E^-1 C is the static coupling above.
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
import scipy.linalg

sys.path.insert(0, str(Path(__file__).resolve().parent))
import study  # noqa: E402
from sasa.control import SasaController  # noqa: E402
from sasa.dynamics import EquationsOfMotion, bus_inertia_with_free_beams  # noqa: E402
from sasa.fem import fem_model, modal_truncation  # noqa: E402
from sasa.galerkin import galerkin_model  # noqa: E402
from sasa.params import ControlGains, table1  # noqa: E402
from sasa.plant import basis_change  # noqa: E402

HERE = Path(__file__).resolve().parent
THETA_F = 1e-3


def spectral_metric(model, power: float) -> np.ndarray:
    """W = A U diag(omega^power) U^T A (U: A-normalised clamped modes of the model, all n)."""
    w2, U = scipy.linalg.eigh(model.E, model.A)
    AU = model.A @ U
    W = (AU * (np.sqrt(w2) ** power)[None, :]) @ AU.T
    return 0.5 * (W + W.T)


_study_metric_for = study.metric_for


def metric_for(name: str, design, p=None):
    if name.startswith("spectral:"):
        return spectral_metric(design, float(name.split(":")[1]))
    return _study_metric_for(name, design, p)


study.metric_for = metric_for      # run_gs / linear_growth / alignment of study.py use it


def structural(name: str, p=None):
    """study.structural plus femK with K up to 16 and "femfullNE" (all dof of NE elements)."""
    p = p or table1()
    if name.startswith("femfull"):
        return fem_model(p, int(name[7:]))
    return study.structural(name, p)


# -- 1. static feasibility ------------------------------------------------------------------

def holding(model, theta_f: float = THETA_F) -> dict:
    b = model.Phi[:, 0] * model.c[0]
    w = np.linalg.solve(model.E, b)                 # static eta per volt on patch 1 (each beam)
    cEb = float(model.C @ w)
    V = -model.J0 * theta_f / (2.0 * cEb)
    eta = V * w
    n = model.n
    y = np.concatenate([[theta_f], eta, [0.0], np.zeros(n)])
    f = EquationsOfMotion(model).forces(y, np.array([V, 0.0]))   # generalised forces at the held state
    scale = np.abs(model.input_matrix()[:, 0] * V).max()
    tip = float(model.tip_map() @ eta)
    return dict(V=V, cEb=cEb, tip=tip, J0=model.J0, residual=float(np.abs(f).max() / scale),
                momentum=float(model.J0 * theta_f + 2.0 * model.C @ eta))


STATIC_MODELS = ["galerkin4", "galerkin8", "galerkin12", "fem1", "fem2", "fem3", "fem4", "fem8",
                 "fem16", "femfull60", "femfull120", "femfull240"]


def static_table() -> list[str]:
    lines = ["| model | n | C^T E^-1 b [kg m^2 per V] | V_hold for 1 mrad [V] | tip deflection held [m] "
             "| residual force at the held state / abs(B V) | J0 theta + 2 C eta [kg m^2] |",
             "|---|---|---|---|---|---|---|"]
    for name in STATIC_MODELS:
        m = structural(name)
        h = holding(m)
        lines.append(f"| {name} | {m.n} | {h['cEb']:.6g} | {h['V']:.5g} | {h['tip']:.4g} | "
                     f"{h['residual']:.2g} | {h['momentum']:.1g} |")
        print(lines[-1], flush=True)
    return lines


# -- 2. metrics not tried yet ----------------------------------------------------------------

DESIGNS = ("galerkin4", "fem1", "fem2", "fem3", "fem4", "fem8")
METRICS = ("euclidean", "spectral:2", "spectral:4", "spectral:-1", "spectral:-2")
PLANTS = ("fem8", "fem16")
DELTAS = (1.0, 0.5, 0.0)


def configs(designs=DESIGNS, metrics=METRICS):
    for d, m in itertools.product(designs, metrics):
        if d == "fem1" and m != "euclidean":
            continue          # one coordinate: every metric gives the same law (W scale-free)
        if d.startswith("fem") and m == "spectral:0":
            continue
        yield d, m


def _lin_job(args):
    pl, d, m, de = args
    ev = continuous_poles(pl, d, m, de)
    return pl, d, m, de, study.alignment(d, m), rightmost_pole(ev)


def linear_table(a) -> list[str]:
    """cos(B, C) in W^-1 and the rightmost pole of the continuous linearised loop at the paper's gains."""
    cases = [(pl, d, m, de) for pl in a.plants for d, m in configs(a.designs, a.metrics)
             for de in a.deltas]
    lines = ["| plant | design model | metric | delta | cos(B, C) in W^-1 | "
             "rightmost pole, linear loop [1/s] |", "|---|---|---|---|---|---|"]
    with ProcessPoolExecutor(a.jobs) as ex:
        for pl, d, m, de, cos, p in ex.map(_lin_job, cases):
            lines.append(f"| {pl} | {d} | {m} | {study.fmt(de)} | {cos:.3g} | {pole(p)} |")
            print(lines[-1], flush=True)
    return lines


def pole(p: complex) -> str:
    return f"{p.real:.4g}" + ("" if abs(p.imag) < 1e-9 else f" +- {abs(p.imag):.3g}i")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--static", action="store_true")
    ap.add_argument("--linear", action="store_true")
    ap.add_argument("--runs", action="store_true")
    ap.add_argument("--candidate-radau", action="store_true",
                    help="CANDIDATE as the continuous law, monolithic Radau (study.run), on fem8 and fem16")
    ap.add_argument("--candidate", action="store_true",
                    help="rightmost poles of CANDIDATE, continuous and Gauss-Seidel (candidate_poles.md)")
    ap.add_argument("--report", action="store_true",
                    help="research_runs.csv + research_candidate.csv with their poles (research_report.md)")
    ap.add_argument("--locus", action="store_true", help="rightmost pole against K_theta (locus_table.md)")
    ap.add_argument("--subset", action="store_true", help="--runs over SUBSET instead of the grid")
    ap.add_argument("--rest", action="store_true", help="--runs over the grid without the SUBSET rows")
    ap.add_argument("--zeros", action="store_true", help="zeros of V_1 -> theta (zeros_table.md)")
    ap.add_argument("--screen", action="store_true", help="linear gain screen (research_screen.md)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--t-final", type=float, default=10.0)
    ap.add_argument("--plants", nargs="*", default=list(PLANTS))
    ap.add_argument("--designs", nargs="*", default=list(DESIGNS))
    ap.add_argument("--metrics", nargs="*", default=list(METRICS))
    ap.add_argument("--deltas", nargs="*", type=float, default=list(DELTAS))
    ap.add_argument("--out", default=None)
    ap.add_argument("--gains", nargs=3, type=float, default=None, metavar=("LAMBDA", "K_THETA", "K_XI"),
                    help="gains of --runs (default the paper's 3, 0.5, 0.5)")
    a = ap.parse_args(argv)
    if a.static:
        lines = static_table()
        (HERE / (a.out or "static_table") ).with_suffix(".md").write_text("\n".join(lines) + "\n")
    if a.linear:
        lines = linear_table(a)
        (HERE / (a.out or "research_linear")).with_suffix(".md").write_text("\n".join(lines) + "\n")
    if a.report:
        lines = report_table()
        (HERE / "research_report.md").write_text("\n".join(lines) + "\n")
        print("\n".join(lines))
    if a.candidate:
        lines = candidate_table()
        (HERE / "candidate_poles.md").write_text("\n".join(lines) + "\n")
        print("\n".join(lines))
    if a.candidate_radau:
        d, m, de, g = CANDIDATE
        for pl in ("fem8", "fem16"):
            print(study.run(pl, d, m, de, g, t_final=a.t_final, wall_cap=400.0), flush=True)
    if a.locus:
        lines = locus_table()
        (HERE / "locus_table.md").write_text("\n".join(lines) + "\n")
    if a.zeros:
        lines = zeros_table()
        (HERE / "zeros_table.md").write_text("\n".join(lines) + "\n")
    if a.screen:
        lines = gain_screen(a)
        (HERE / (a.out or "research_screen")).with_suffix(".md").write_text("\n".join(lines) + "\n")
    if a.runs:
        g = None if a.gains is None else dict(zip(("lambda_theta", "K_theta", "K_xi"), a.gains))
        cases = [(pl, d, m, de, g, a.t_final) for pl in a.plants
                 for d, m in configs(a.designs, a.metrics) for de in a.deltas]
        if a.subset:
            cases = [(pl, d, m, de, g, a.t_final) for pl, d, m, de in SUBSET]
        elif a.rest:
            cases = [c for c in cases if tuple(c[:4]) not in SUBSET]
        rows = []
        with ProcessPoolExecutor(a.jobs) as ex:
            for r in ex.map(_run_job, cases):
                rows.append(r)
                print({k: study.fmt(v) for k, v in r.items()}, flush=True)
        print("\n".join(write(rows, a.out or "research")))
    return 0


def _run_job(args):
    study.metric_for = metric_for
    return study.run_gs(*args)


def write(rows: list[dict], stem: str) -> list[str]:
    keys = ["plant", "design", "metric", "delta", "lambda_theta", "K_theta", "K_xi", "settle_s", "final_err_rad", "peak_V", "final_V",
            "saturated", "diverged", "wall_s", "note"]
    with open(HERE / f"{stem}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in keys})
    cols = ["plant", "design", "metric", "delta", "lambda_theta", "K_theta", "K_xi", "settle_s", "final_err_rad", "peak_V", "final_V",
            "saturated", "diverged"]
    head = {"settle_s": "settling 2 % [s]", "final_err_rad": "error at t_final [rad]",
            "peak_V": "peak abs V [V]", "final_V": "V at t_final [V]", "design": "design model"}
    lines = ["| " + " | ".join(head.get(c, c) for c in cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        lines.append("| " + " | ".join(study.fmt(r.get(c, math.nan)) for c in cols) + " |")
    (HERE / (stem + "_table" + ".md")).write_text("\n".join(lines) + "\n")
    return lines



# -- the continuous linearised loop's poles ------------------------------------------------

def continuous_poles(plant: str, design: str, metric: str, delta: float, gains: dict | None = None
                     ) -> np.ndarray:
    """Eigenvalues [1/s] of the continuous loop linearised about rest (unclipped law), structural
    invariants removed: x = (y, eta_r_dot), y' = (A + B L_y) y + B L_e e, e' = G_c y (about rest
    Eq. 66 is affine in the inputs, so G_c = G(T)/T of the controller's exact advance), restricted
    to the kernel of the plant's and the controller's invariants (sasa.stability.reduced_spectrum)."""
    from sasa.stability import reduced_spectrum, sasa_loop
    pm, dm = study.structural(plant), study.structural(design)
    P = None if plant == design else basis_change(pm.deflection_basis, dm.deflection_basis,
                                                  pm.info["edges"])
    gains = dict(lambda_theta=3.0, K_theta=0.5, K_xi=0.5) | (gains or {})
    c = SasaController(dm, ControlGains(delta=delta, **gains), [True, False], 200.0,
                       metric=metric_for(metric, dm))
    L = sasa_loop(pm, c, to_galerkin=P)
    T = 1e-6
    F, G = L.advance(T)
    ny, ne = L.A.shape[0], L.Le.shape[1]
    Acl = np.zeros((ny + ne, ny + ne))
    Acl[:ny, :ny] = L.A + L.B @ L.Ly
    Acl[:ny, ny:] = L.B @ L.Le
    Acl[ny:, :ny] = G / T
    Acl[ny:, ny:] = (F - np.eye(ne)) / T
    # the plant's invariants written out (bearing_friction = 0): the angular momentum
    # h = J0 theta_dot + 2 C eta_dot and its integral J0 theta + 2 C eta (structural_invariants'
    # rank tolerance finds only one of them for the FE plants)
    n = pm.n
    assert pm.bearing_friction == 0.0
    Wp = np.zeros((2, ny))
    Wp[0, 0], Wp[0, 1:n + 1] = pm.J0, 2.0 * pm.C
    Wp[1, n + 1], Wp[1, n + 2:] = pm.J0, 2.0 * pm.C
    Wc = L.invariants(T)[L.W.shape[0]:]
    W = np.vstack([np.hstack([Wp, np.zeros((2, ne))]), Wc])
    return reduced_spectrum(Acl, W).eigenvalues


def locus_table() -> list[str]:
    """The rightmost pole as K_theta grows (delta 0.5, lambda 3, K_xi 0.5): where the fast loop goes."""
    kts = (0.05, 0.5, 5.0, 50.0, 500.0)
    lines = ["| plant | design model | metric | " + " | ".join(f"K_theta = {k:g}" for k in kts) + " |",
             "|---|---|---|" + "---|" * len(kts)]
    for d, m in (("fem8", "spectral:-2"), ("galerkin4", "spectral:-2"), ("fem4", "spectral:-1"),
                 ("galerkin4", "euclidean")):
        for pl in ("fem8", "fem16"):
            ps = [pole(rightmost_pole(continuous_poles(pl, d, m, 0.5, dict(K_theta=k)))) for k in kts]
            lines.append(f"| {pl} | {d} | {m} | " + " | ".join(ps) + " |")
            print(lines[-1], flush=True)
    return lines


def report_table(stems=("research_runs", "research_rest", "research_candidate")) -> list[str]:
    """The runs of the csv files ``stems`` (those that exist) with the rightmost pole of their
    continuous linear loop."""
    cols = ["plant", "design", "metric", "delta", "lambda_theta", "K_theta", "K_xi"]
    lines = ["| plant | design model | metric | delta | lambda_theta | K_theta | K_xi | settling 2 % [s] | "
             "error at t_final [rad] | peak abs V [V] | V at t_final [V] | saturated | diverged | "
             "rightmost pole, linear loop [1/s] | note |", "|" + "---|" * 15]
    for stem in stems:
        if not (HERE / f"{stem}.csv").exists():
            continue
        with open(HERE / f"{stem}.csv") as f:
            for r in csv.DictReader(f):
                g = {k: float(r[k]) for k in cols[4:]}
                p = rightmost_pole(continuous_poles(r["plant"], r["design"], r["metric"], float(r["delta"]), g))
                num = lambda k: study.fmt(float(r[k]))  # noqa: E731
                lines.append("| " + " | ".join([r["plant"], r["design"], r["metric"], num("delta")]
                                               + [num(k) for k in cols[4:]]
                                               + [num("settle_s"), num("final_err_rad"), num("peak_V"),
                                                  num("final_V"), r["saturated"], r["diverged"], pole(p),
                                                  r.get("note", "").replace("|theta|", "abs(theta)")]) + " |")
    return lines


# the nonlinear runs (the full grid at 25-40 s a run on the shared machine does not fit; the linear
# screen covers it): representatives of every metric family and truncation, and the deltas of
# the stiffness metric and of the 1-mode design
SUBSET = [("fem8", d, m, de) for d, m, de in (
    ("galerkin4", "spectral:2", 0.5), ("galerkin4", "spectral:-1", 0.5), ("galerkin4", "spectral:-2", 0.5),
    ("fem1", "euclidean", 1.0), ("fem1", "euclidean", 0.5), ("fem1", "euclidean", 0.0),
    ("fem2", "spectral:2", 0.5), ("fem3", "euclidean", 0.5), ("fem3", "spectral:-2", 0.5),
    ("fem8", "spectral:2", 1.0), ("fem8", "spectral:2", 0.5), ("fem8", "spectral:2", 0.0),
    ("fem8", "spectral:4", 0.5), ("fem8", "spectral:-1", 0.5), ("fem8", "spectral:-2", 0.5))] + \
    [("fem16", d, m, 0.5) for d, m in (("fem1", "euclidean"), ("fem8", "spectral:2"), ("fem8", "spectral:-2"))]


def gauss_seidel_poles(plant: str, design: str, metric: str, delta: float, gains: dict | None,
                       T: float) -> np.ndarray:
    """log(mu)/T [1/s] of the eigenvalues mu of the Gauss-Seidel one-step matrix at period T
    (sasa.stability.LinearLoop.phi), the plant's two momentum invariants written out."""
    from sasa.stability import reduced_spectrum, sasa_loop
    pm, dm = study.structural(plant), study.structural(design)
    P = None if plant == design else basis_change(pm.deflection_basis, dm.deflection_basis,
                                                  pm.info["edges"])
    gains = dict(lambda_theta=3.0, K_theta=0.5, K_xi=0.5) | (gains or {})
    c = SasaController(dm, ControlGains(delta=delta, **gains), [True, False], 200.0,
                       metric=metric_for(metric, dm))
    L = sasa_loop(pm, c, to_galerkin=P)
    n, ny, ne = pm.n, 2 * pm.n + 2, dm.n
    Wp = np.zeros((2, ny))
    Wp[0, 0], Wp[0, 1:n + 1] = pm.J0, 2.0 * pm.C
    Wp[1, n + 1], Wp[1, n + 2:] = pm.J0, 2.0 * pm.C
    W = np.vstack([np.hstack([Wp, np.zeros((2, ne))]), L.invariants(T)[L.W.shape[0]:]])
    return np.log(reduced_spectrum(L.phi(T), W).eigenvalues.astype(complex)) / T


CANDIDATE = ("fem8", "euclidean", 1.0, dict(lambda_theta=1.0, K_theta=0.05, K_xi=5.0))


def candidate_table() -> list[str]:
    """The screen's one linearly stable law: continuous poles, and those of Gauss-Seidel at T."""
    d, m, de, g = CANDIDATE
    lines = ["| plant | continuous loop | Gauss-Seidel T = 1e-6 s | 1e-5 s | 5e-5 s |", "|---|---|---|---|---|"]
    for pl in ("fem8", "fem16"):
        ps = [pole(rightmost_pole(continuous_poles(pl, d, m, de, g)))]
        ps += [pole(rightmost_pole(gauss_seidel_poles(pl, d, m, de, g, T))) for T in (1e-6, 1e-5, 5e-5)]
        lines.append(f"| {pl} | " + " | ".join(ps) + " |")
    return lines


def rightmost_pole(ev: np.ndarray) -> complex:
    """The eigenvalue of largest real part [1/s]."""
    return complex(ev[np.argmax(ev.real)])


GAIN_GRID = dict(lambda_theta=(0.5, 1.0, 3.0), K_theta=(0.5, 0.05, 5e-3, 5e-4, 5e-5, 5e-6),
                 K_xi=(5.0, 0.5, 0.05, 0.005))


def _screen_job(args):
    pl, d, m, de, g = args
    ev = continuous_poles(pl, d, m, de, g)
    return pl, d, m, de, g, rightmost_pole(ev), float(np.sort(ev.real)[-2])


def gain_screen(a) -> list[str]:
    """For each configuration, the gains of GAIN_GRID whose linear loop has the leftmost rightmost pole."""
    cases = [(pl, d, m, de, dict(zip(GAIN_GRID, g))) for pl in a.plants
             for d, m in configs(a.designs, a.metrics) for de in a.deltas
             for g in itertools.product(*GAIN_GRID.values())]
    best: dict = {}
    with ProcessPoolExecutor(a.jobs) as ex:
        for pl, d, m, de, g, p, nz in ex.map(_screen_job, cases, chunksize=16):
            k = (pl, d, m, de)
            if k not in best or p.real < best[k][1].real:
                best[k] = (g, p, nz)
    lines = ["| plant | design model | metric | delta | best lambda_theta | best K_theta | best K_xi | "
             "rightmost pole [1/s] | next real part [1/s] |", "|---|---|---|---|---|---|---|---|---|"]
    for (pl, d, m, de), (g, p, nz) in best.items():
        lines.append(f"| {pl} | {d} | {m} | {study.fmt(de)} | {study.fmt(g['lambda_theta'])} | "
                     f"{study.fmt(g['K_theta'])} | {study.fmt(g['K_xi'])} | {p.real:.4g}"
                     f"{'' if abs(p.imag) < 1e-9 else f' +- {abs(p.imag):.3g}i'} | {nz:.4g} |")
        print(lines[-1], flush=True)
    return lines


# -- the zeros of the patch-1 -> bus-angle transfer -----------------------------------------

def transfer_zeros(model) -> np.ndarray:
    """Values of s^2 at the transmission zeros of V_1 -> theta of the undamped (mu = 0) linearised
    free spacecraft: det [[K + s^2 M, -G_1], [e_theta^T, 0]] = 0 (sasa.dynamics.linearised). A
    positive s^2 is a real pair +-s: a right-half-plane zero (non-minimum phase). The double zero
    at s = 0 (no net torque: theta follows V without a rigid-body integration) shows up as values
    near 0 of round-off size."""
    from sasa.dynamics import linearised
    lin = linearised(model)
    N = lin.M.shape[0]
    a = np.zeros((N + 1, N + 1))
    b = np.zeros((N + 1, N + 1))
    a[:N, :N], a[:N, N:], a[N, 0] = lin.K, -lin.G[:, :1], 1.0
    b[:N, :N] = -lin.M
    w = scipy.linalg.eig(a, b, right=False)
    return w[np.isfinite(w)]


def zeros_table() -> list[str]:
    lines = ["| model | n | RHP real zeros s > 1 1/s, mu = 0 [1/s] | lowest RHP real zero with the Kelvin-Voigt mu [1/s] | lowest imaginary zeros, mu = 0 [Hz] | "
             "theta/V at s -> 0, -2 C E^-1 b / J0 [rad/V] | theta_ddot/V at s -> inf, -C A^-1 B / m_s [rad/s^2/V] |",
             "|---|---|---|---|---|---|---|"]
    for name in STATIC_MODELS:
        m = structural(name)
        w = transfer_zeros(m)
        rhp = np.sort(np.sqrt(w.real[(w.real > 1.0) & (np.abs(w.imag) < 1e-6 * np.abs(w.real))]))
        osc = np.sort(np.sqrt(-w.real[(w.real < -1.0) & (np.abs(w.imag) < 1e-6 * np.abs(w.real))])) / (2 * np.pi)
        b = m.input_matrix()[:, 0]
        lo = -m.C @ np.linalg.solve(m.E, b) / m.J0          # (2 C E^-1 (B/2)) with B = 2 Phi c
        hi = -m.C @ np.linalg.solve(m.A, b) / bus_inertia_with_free_beams(m)
        damped = "-"
        if m.n <= 120:       # the state-space pencil of the stiff full models is ill-conditioned beyond
            from sasa.dynamics import linearised
            A, B = linearised(m).state_space()
            k = A.shape[0]
            pa = np.zeros((k + 1, k + 1))
            pa[:k, :k], pa[:k, k], pa[k, 0] = A, B[:, 0], 1.0
            pb = np.zeros_like(pa)
            pb[:k, :k] = np.eye(k)
            z = scipy.linalg.eig(pa, pb, right=False)
            z = np.sort(z[np.isfinite(z) & (z.real > 1.0) & (np.abs(z.imag) < 1e-6 * np.abs(z.real))].real)
            damped = f"{z[0]:.5g}" if z.size else "none"
        show = lambda v, k: ", ".join(f"{x:.5g}" for x in v[:k]) + (f" (+{v.size - k} more)" if v.size > k else "")  # noqa: E731
        lines.append(f"| {name} | {m.n} | {show(rhp, 3) or 'none'} | {damped} | {show(osc, 3)} | {lo:.4g} | {hi:.4g} |")
        print(lines[-1], flush=True)
    return lines


if __name__ == "__main__":
    sys.exit(main())
