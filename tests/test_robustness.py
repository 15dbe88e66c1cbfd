"""The integral baseline in the linear robustness cells of sasa.robustness (the calibration
point of the robustness matrix), and the cell machinery against independent computations."""
from __future__ import annotations

import numpy as np
import pytest

from sasa import linear as lin
from sasa import robustness as rb
from sasa.baseline import BaselineGains

# the weakest plants (d31 x0.8: least authority, the largest voltage), the least damped one
# (E_b x0.8) and the corner, on the Galerkin and the converged beam
WORST_CASES = ("d31 x0.8", "E_b x0.8", "corner")


@pytest.mark.parametrize("rate", (100.0, 50.0))
def test_baseline_passes_the_worst_cells(rate):
    cells = rb.baseline_cells(rate, plants=("G4", "FE-8"), cases=WORST_CASES)
    assert len(cells) == 12
    for r in cells:
        assert rb.passes(r), r
    w = rb.worst(cells)
    # measured: worst settling 1.63 s (100 Hz) / 1.64 s (50 Hz) on FE-8 d31 x0.8; peak 40.8 V
    assert 1.4 < w["settling"]["value"] < 2.0
    assert "d31 x0.8" in w["settling"]["cell"] and "FE-8" in w["settling"]["cell"]
    assert w["peak_V"]["value"] == pytest.approx(40.8, abs=0.1)
    assert w["tracking"]["value"] < 2e-5


@pytest.mark.slow
@pytest.mark.parametrize("rate", (100.0, 50.0))
def test_baseline_passes_all_48_cells(rate):
    cells = rb.baseline_cells(rate)
    assert len(cells) == 48
    assert all(rb.passes(r) for r in cells)


def test_peak_voltage_is_the_holding_voltage_of_the_weakest_plant():
    """The slew ends on the holding voltage: FE-8 with d31 x0.8 needs 32.608 / 0.8 = 40.76 V
    (docs/model.md section 11), the peak the cells report."""
    r = rb.evaluate_cell(lambda dt: rb.BaselineLaw(BaselineGains(), dt), "FE-8", "d31 x0.8", 0,
                         100.0, noise=0.0)
    assert r.peak_V == pytest.approx(32.608 / 0.8, rel=2e-3)


def test_cell_simulation_is_the_closed_loop_of_the_linear_models():
    """Without noise and saturation the sampled simulation's attitude equals the step response
    of the closed loop assembled by python-control from the discretised plant and the law."""
    import control as ct
    dt = 0.01
    sys = rb.cell_plant("FE-8", "nominal")
    law = rb.BaselineLaw(BaselineGains(), dt)
    tr = rb.simulate(law, sys, dt, rb.SLEW, latency=1, noise=0.0)
    P = lin.discretise(sys, dt, 1)
    K = lin.integral_baseline_ss(dt=dt, drive=(True,))
    cl = ct.interconnect([ct.ss(P.A, P.B, P.C, P.D, dt, inputs=["V"], outputs=["theta"]),
                          ct.ss(K.A, K.B, K.C, K.D, dt, inputs=["theta_d", "theta"],
                                outputs=["V"])], inputs=["theta_d"], outputs=["theta"])
    t = np.arange(len(tr.t)) * dt
    _, y = ct.forced_response(cl, t, np.full_like(t, 1e-3))
    np.testing.assert_allclose(tr.theta, y, rtol=0, atol=1e-12)


def test_bad_cell_values_name_the_field():
    from sasa.params import ParameterError
    with pytest.raises(ParameterError, match="plant"):
        rb.cell_plant("FE-7", "nominal")
    with pytest.raises(ParameterError, match="case"):
        rb.perturbed_params("E_b x0.7")
