"""The design-model study's second round (studies/converged/research.py; docs/model.md section 11): the
static holding voltage of the 1 mrad slew converges, the converged patch-to-bus transfer has a
right-half-plane zero that the Galerkin-4 model lacks, and the spectral metrics are what they say."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def research():
    path = ROOT / "studies" / "converged" / "research.py"
    spec = importlib.util.spec_from_file_location("converged_research", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_holding_voltage_converges_and_galerkin4_gives_the_papers_26_V(research):
    V = {n: research.holding(research.structural(n))["V"] for n in ("galerkin4", "fem8", "femfull60", "femfull120")}
    assert V["fem8"] == pytest.approx(V["femfull120"], rel=1e-4)
    assert V["femfull60"] == pytest.approx(V["femfull120"], rel=1e-6)
    assert V["femfull120"] == pytest.approx(-32.608, abs=1e-3)
    assert V["galerkin4"] == pytest.approx(-26.333, abs=1e-3)
    h = research.holding(research.structural("fem8"))
    assert h["residual"] < 1e-12 and abs(h["momentum"]) < 1e-18


def test_converged_patch_to_bus_transfer_has_a_rhp_zero_that_galerkin4_lacks(research):
    def rhp(name):
        w = research.transfer_zeros(research.structural(name))
        keep = (w.real > 1.0) & (np.abs(w.imag) < 1e-6 * np.abs(w.real))
        return np.sort(np.sqrt(w.real[keep]))
    z60, z120 = rhp("femfull60"), rhp("femfull120")
    assert z60[0] == pytest.approx(1221.1, abs=0.1)
    assert z120[0] == pytest.approx(z60[0], rel=1e-5)
    assert rhp("fem8")[0] == pytest.approx(1208.7, abs=0.1)
    assert rhp("galerkin4").size == 0 and rhp("fem4").size == 0


def test_spectral_metrics_are_mass_and_stiffness_at_p_0_and_2(research):
    for name in ("galerkin4", "fem8"):
        m = research.structural(name)
        np.testing.assert_allclose(research.spectral_metric(m, 0.0), m.A, rtol=1e-9, atol=1e-12 * np.abs(m.A).max())
        np.testing.assert_allclose(research.spectral_metric(m, 2.0), m.E, rtol=1e-7, atol=1e-9 * np.abs(m.E).max())


def test_continuous_poles_reproduce_the_papers_loop_and_the_fe8_fast_pole(research):
    p = research.rightmost_pole(research.continuous_poles("galerkin4", "galerkin4", "euclidean", 0.5))
    assert p.real == pytest.approx(-0.6694, abs=1e-3)
    p = research.rightmost_pole(research.continuous_poles("fem8", "fem8", "spectral:2", 0.5))
    assert p.real > 1e4
