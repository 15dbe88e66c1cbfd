"""Linear analysis beside the robustness matrix (sasa.study.matrix_linear)."""
from __future__ import annotations

import control as ct
import numpy as np
import pytest

from sasa import linear as lin
from sasa.study import matrix_linear as ml
from sasa.study.matrix_axes import ROWS


def test_paper_zoh_loop_closes_as_the_plant_and_law_matrices_say():
    """The paper's law (zero-order hold, delta 0.5) on Galerkin-4 at 100 Hz, latency 0: the
    closed loop built by hand from the zero-order-hold plant and sasa_law_ss's matrices (numpy,
    V = C_k x_k + D_k y) has the spectral radius loop_figures reports (the sign convention of
    the loop broken at V)."""
    from sasa.galerkin import galerkin_model
    from sasa.params import ControlGains, table1
    dt = 0.01
    model = galerkin_model(table1(), 4)
    K = lin.sasa_law_ss(model, ControlGains(lambda_theta=3.0, K_theta=0.5, K_xi=0.5, delta=0.5),
                        drive=(True, False), dt=dt)
    meas = ["theta", "theta_dot"] + [f"eta{j}" for j in range(1, 5)] + \
        [f"eta_dot{j}" for j in range(1, 5)]
    P = lin.plant_ss(table1(), rigid_body=False)
    Pd = ct.c2d(P[meas, ["V1"]], dt, method="zoh")
    Kk = K[["V1"], meas]
    Ad, Bd, Cy = (np.asarray(X) for X in (Pd.A, Pd.B, Pd.C))
    Ak, Bk, Ck, Dk = (np.asarray(X) for X in (Kk.A, Kk.B, Kk.C, Kk.D))
    Acl = np.block([[Ad + Bd @ Dk @ Cy, Bd @ Ck], [Bk @ Cy, Ak]])
    rho = np.max(np.abs(np.linalg.eigvals(Acl)))
    fig = ml.loop_figures(ROWS["paper-zoh-d0.5"], "G4", {}, 100.0, 0)
    assert fig["spectral_radius"] == pytest.approx(rho, rel=1e-9)
    assert rho > 1 and not fig["stable"] and fig["disk_margin"] == 0.0


@pytest.mark.parametrize("row, plant, rate, latency", [
    ("baseline", "G4", 100.0, 0), ("robust", "FE-8", 200.0, 1), ("robust", "testbed", 50.0, 0)])
def test_disk_margin_on_the_reduced_grid_against_a_dense_sweep(row, plant, rate, latency):
    """loop_figures' disk margin (GRID_POINTS log points refined at the poles) against the numpy
    formula on a 50001-point linear sweep up to Nyquist, to 2e-3."""
    fig = ml.loop_figures(ROWS[row], plant, {}, rate, latency)
    L, _ = ml.row_loop(ROWS[row], plant, {}, rate, latency)
    w = np.linspace(1e-3, np.pi * rate * (1 - 1e-9), 50001)
    assert fig["stable"]
    assert fig["disk_margin"] == pytest.approx(lin.disk_margin_grid(L, w), rel=2e-3)


def test_rows_without_a_linearisation_have_no_figures():
    assert ml.loop_figures(ROWS["paper-sh1-d0.5"], "FE-8", {}, 100.0, 0) == {}
    assert ml.loop_figures({"fmu": "/x/My.fmu", "sampled": True}, "FE-8", {}, 100.0, 0) == {}


def test_linear_table_runs_the_damping_rates_for_the_robust_row_only():
    rows = ml.linear_table({"robust": ROWS["robust"], "paper-zoh-d1": ROWS["paper-zoh-d1"]},
                           plants=("G4",), latencies=(1,))
    got = {(r["row"], r["rate"]) for r in rows}
    assert got == {("robust", 100.0), ("robust", 50.0), ("robust", 200.0), ("robust", 1000.0),
                   ("paper-zoh-d1", 100.0), ("paper-zoh-d1", 50.0)}
    assert all("spectral_radius" in r for r in rows)
