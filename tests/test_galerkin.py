"""Galerkin model (Eqs. 55, 59, 63) against analytic beam theory and the converged FE model."""
import numpy as np
import pytest

from sasa.beam import beam_mass_per_length, bending_rigidity_bare
from sasa.dynamics import (EquationsOfMotion, admissible_deflection_bound, clamped_frequencies, coriolis_matrix, free_modes,
                           mass_matrix, mass_matrix_rate)
from sasa.fem import clamped_frequencies as fem_clamped_frequencies, fem_model
from sasa.galerkin import (centrifugal_tension, comparison_curvatures, comparison_functions,
                           comparison_slopes, galerkin_model)
from sasa.beam import beam_layout
from sasa import params as P
from sasa.params import PointMass, table1

testbed_preset = P.testbed
testbed_preset.__test__ = False  # a preset, not a test

BETA_L = np.array([1.875104069, 4.694091133, 7.854757438, 10.99554073])


def test_comparison_functions_satisfy_clamped_free_boundary_conditions():
    l, N = 0.297, 8
    assert np.allclose(comparison_functions(np.array([0.0]), N, l), 0.0)
    assert np.allclose(comparison_slopes(np.array([0.0]), N, l), 0.0)
    assert np.allclose(comparison_curvatures(np.array([l]), N, l), 0.0, atol=1e-9)
    # phi''' = -(j pi / l)^3 sin(j pi x / l) vanishes at the tip
    h = 1e-6
    third = (comparison_curvatures(np.array([l]), N, l) - comparison_curvatures(np.array([l - h]), N, l)) / h
    assert np.allclose(third, 0.0, atol=1e-2 * np.abs(comparison_curvatures(np.array([0.0]), N, l)).max())


def test_uniform_beam_first_cantilever_mode_within_one_percent():
    p = table1(patches=())
    f_exact = BETA_L**2 / (2 * np.pi * p.l**2) * np.sqrt(bending_rigidity_bare(p) / beam_mass_per_length(p))
    f = clamped_frequencies(galerkin_model(p, 4), 4)
    print("Galerkin N=4 uniform beam [Hz]:", f, "exact:", f_exact, "rel:", f / f_exact - 1)
    assert abs(f[0] / f_exact[0] - 1) < 0.01


@pytest.mark.parametrize("preset", [table1, testbed_preset])
def test_patched_beam_frequencies_against_converged_fem(preset):
    p = preset()
    f_fine = fem_clamped_frequencies(fem_model(p, 160), 4)
    f_coarse = fem_clamped_frequencies(fem_model(p, 80), 4)
    rows = [f"{'model':>12} " + " ".join(f"{'f%d [Hz]' % (k + 1):>11}" for k in range(4))]
    rows.append(f"{'FE 80':>12} " + " ".join(f"{v:11.5f}" for v in f_coarse))
    rows.append(f"{'FE 160':>12} " + " ".join(f"{v:11.5f}" for v in f_fine))
    errs = {}
    for N in (4, 8, 12):
        f = clamped_frequencies(galerkin_model(p, N), 4)
        errs[N] = f / f_fine - 1
        rows.append(f"{'Galerkin %d' % N:>12} " + " ".join(f"{v:11.5f}" for v in f)
                    + "   rel. err " + " ".join(f"{e:+.3f}" for e in errs[N]))
    print(f"\n{preset.__name__} clamped frequencies:\n" + "\n".join(rows))
    assert np.all(np.abs(f_coarse / f_fine - 1) < 1e-4), "FE model not converged"
    # Rayleigh-Ritz: every Galerkin model is stiffer than the converged FE model, and more
    # functions bring it closer (docs/model.md section 4: the smooth functions cannot localise curvature)
    for N in (4, 8, 12):
        assert np.all(errs[N] > -1e-6)
    assert np.all(errs[12] <= errs[8] + 1e-12) and np.all(errs[8] <= errs[4] + 1e-12)


@pytest.mark.parametrize("N", [1, 4, 8])
def test_matrices_symmetric_and_definite(N):
    m = galerkin_model(testbed_preset(), N)
    for name in ("A", "E", "D_f"):
        M = getattr(m, name)
        assert np.allclose(M, M.T, rtol=1e-13, atol=0), name
        assert np.linalg.eigvalsh(M).min() > 0, name
    assert np.allclose(m.B, m.B.T, rtol=1e-13, atol=0)
    assert np.linalg.eigvalsh(m.B).min() > -1e-12 * np.abs(m.B).max()


def test_centrifugal_tension_is_exact_integral():
    p = testbed_preset()
    lay = beam_layout(p)
    x = np.linspace(0, p.l, 7)[:-1] + 0.013
    # independent: fine trapezoid of the piecewise-constant mass, point masses added by hand
    from sasa.galerkin import mass_per_length_at
    for xi in x:
        ss = np.linspace(xi, p.l, 200001)
        num = np.trapezoid(mass_per_length_at(lay, ss) * (p.r + ss), ss)
        num += sum(mv * (p.r + pos) for pos, mv in lay.masses if pos > xi)
        assert centrifugal_tension(lay, np.array([xi]))[0] == pytest.approx(num, rel=1e-5)


def test_mass_matrix_definite_exactly_inside_the_admissible_envelope():
    m = galerkin_model(table1(), 4)
    bound = admissible_deflection_bound(m)
    S = m.A - m.B
    w, v = np.linalg.eigh(S)
    worst = v[:, 0]
    assert np.linalg.eigvalsh(mass_matrix(m, 0.999 * bound * worst)).min() > 0
    assert np.linalg.eigvalsh(mass_matrix(m, 1.001 * bound * worst)).min() < 0
    rng = np.random.default_rng(2)
    for _ in range(50):
        eta = rng.standard_normal(4)
        eta *= 0.99 * bound * rng.random() / np.linalg.norm(eta)
        assert np.linalg.eigvalsh(mass_matrix(m, eta)).min() > 0


def test_mdot_minus_2c_skew_symmetric_along_random_states():
    m = galerkin_model(table1(), 4)
    rng = np.random.default_rng(1)
    for _ in range(50):
        eta = 1e-3 * rng.standard_normal(4)
        etad, thd = 1e-2 * rng.standard_normal(4), rng.standard_normal()
        M = mass_matrix(m, eta)
        assert np.allclose(M, M.T)
        K = mass_matrix_rate(m, eta, etad) - 2 * coriolis_matrix(m, eta, thd, etad)
        assert np.abs(K + K.T).max() <= 1e-14 * np.abs(K).max()


def test_point_masses_add_to_inertia_and_lower_frequencies():
    base = table1()
    loaded = table1(point_masses=(PointMass(base.l, 2e-3),))
    mb, ml = galerkin_model(base, 6), galerkin_model(loaded, 6)
    assert ml.J0 - mb.J0 == pytest.approx(2 * 2e-3 * (base.l + base.r) ** 2, rel=1e-12)
    assert clamped_frequencies(ml, 1)[0] < clamped_frequencies(mb, 1)[0]


def test_free_system_has_one_rigid_mode_and_stiffer_flexible_modes():
    m = galerkin_model(table1(), 4)
    f, _ = free_modes(m)
    assert abs(f[0]) < 1e-6 and np.all(f[1:] > clamped_frequencies(m, 4)[:4] * 0.99)


def test_eom_rhs_matches_dense_solve():
    m = galerkin_model(table1(), 4)
    eom = EquationsOfMotion(m)
    rng = np.random.default_rng(3)
    y = np.concatenate([[0.1], 1e-3 * rng.standard_normal(4), [0.3], 1e-2 * rng.standard_normal(4)])
    V = np.array([120.0, -40.0])
    eta, thd, etad = y[1:5], y[5], y[6:]
    qd = np.concatenate([[thd], etad])
    f = -coriolis_matrix(m, eta, thd, etad) @ qd
    f[1:] += -2 * m.E @ (eta + m.mu * etad) + m.input_matrix() @ V
    qdd = np.linalg.solve(mass_matrix(m, eta), f)
    assert np.allclose(eom.rhs(0, y, V)[5:], qdd, rtol=1e-9, atol=1e-12 * np.abs(qdd).max())
