"""Finite-element (Hermite cubic) beam model: cantilever physics, exact integrals, statics, modes, projection."""
import time

import numpy as np
import pytest

from sasa import beam, fem
from sasa import params as sasa_params
from sasa.params import ParameterError, Patch, table1

TESTBED = sasa_params.testbed  # not imported as `testbed`: pytest would collect it as a test
PRESETS = pytest.mark.parametrize("preset", [table1, TESTBED], ids=["table1", "testbed"])

BETA_L = np.array([1.875104069, 4.694091133, 7.854757438, 10.99554073])  # cantilever roots


def _table(header, rows):
    lines = [header] + ["  ".join(f"{v:>14.8g}" if isinstance(v, float) else f"{v:>6}" for v in r)
                        for r in rows]
    return "\n".join(lines)


def _quadratic_field(model):
    """eta of the field xi = x^2 (Hermite cubics represent it exactly): w_i = x_i^2, w'_i = 2 x_i."""
    x = model.info["edges"][1:]
    eta = np.empty(2 * x.size)
    eta[0::2], eta[1::2] = x**2, 2 * x
    return eta


def _galerkin_phi(x, l, N):
    """Comparison functions of docs/model.md section 4 (Eq. 55), shape (len(x), N)."""
    z = np.arange(1, N + 1)[None, :] * np.pi * np.asarray(x, float)[:, None] / l
    sign = (-1.0) ** (np.arange(1, N + 1) + 1)
    return 1 - np.cos(z) + 0.5 * sign[None, :] * z**2


def _gauss_on(breaks, f, n=10):
    """Composite Gauss-Legendre integral of f over [breaks[0], breaks[-1]] (exact for degree < 2n per piece)."""
    gs, gw = np.polynomial.legendre.leggauss(n)
    a, b = np.asarray(breaks[:-1]), np.asarray(breaks[1:])
    x = (a[:, None] + 0.5 * (b - a)[:, None] * (gs + 1)).ravel()
    w = (0.5 * (b - a)[:, None] * gw).ravel()
    return float(np.sum(w * f(x)))


def test_uniform_cantilever_frequencies_match_euler_bernoulli():
    p = table1(patches=())
    m = fem.fem_model(p, 60, clamped=True)
    EI, mass = beam.bending_rigidity_bare(p), beam.beam_mass_per_length(p)
    f_exact = BETA_L**2 / (2 * np.pi * p.l**2) * np.sqrt(EI / mass)
    f_fem = fem.clamped_frequencies(m, 4)
    rel = f_fem / f_exact - 1
    msg = _table("  mode    FE [Hz]   analytic [Hz]   rel. error",
                 [(k + 1, f_fem[k], f_exact[k], rel[k]) for k in range(4)])
    assert m.clamped and m.kind == "fem"
    assert np.all(np.abs(rel) < 1e-3), msg


@PRESETS
def test_patched_beam_clamped_frequencies_converge_with_mesh(preset):
    p = preset()
    f80 = fem.clamped_frequencies(fem.fem_model(p, 80), 4)
    f160 = fem.clamped_frequencies(fem.fem_model(p, 160), 4)
    rel = f80 / f160 - 1
    msg = _table("  mode   80 el. [Hz]   160 el. [Hz]   rel. diff",
                 [(k + 1, f80[k], f160[k], rel[k]) for k in range(4)])
    print(msg)
    assert np.all(np.abs(rel) < 1e-4), msg


@PRESETS
def test_nodes_sit_at_every_patch_end_and_point_mass(preset):
    p = preset()
    m = fem.fem_model(p, 60)
    edges = m.info["edges"]
    marks = [q.start for q in p.patches] + [q.end for q in p.patches] + [v.position for v in p.point_masses]
    gaps = [np.min(np.abs(edges - x)) for x in marks]
    assert max(gaps) < 1e-14, gaps
    assert edges[0] == 0.0 and edges[-1] == p.l and np.all(np.diff(edges) > 0)
    assert abs(m.info["n_elements"] - 60) <= 3 + len(marks), m.info["n_elements"]
    assert m.n == 2 * (edges.size - 1)


@PRESETS
def test_mass_stiffness_and_D_f_are_spd_and_B_symmetric_psd(preset):
    m = fem.fem_model(preset(), 60)
    for name in ("A", "E", "D_f"):
        M = getattr(m, name)
        eig = np.linalg.eigvalsh(M)
        assert np.array_equal(M, M.T), name
        assert eig.min() > 0, (name, eig.min(), eig.max())
    eig = np.linalg.eigvalsh(m.B)
    assert np.array_equal(m.B, m.B.T)
    assert eig.min() >= -1e-12 * eig.max(), (eig.min(), eig.max())


@PRESETS
def test_matrices_are_the_integrals_of_the_beam_equation(preset):
    """Quadratic forms on the exactly representable field xi = x^2 against direct integrals (Eq. 59).

    A: int m_R x^4 + sum m_v x_v^4;  D_f: l^5/5;  E: int 4 EI;  B: int p (2x)^2 with
    p(x) = int_x^l m_R (r + s) ds + sum_{x_v > x} m_v (r + x_v);  C: int m_R (x + r) x^2 (+ points);
    J0 = J_theta + 2 (int m_R (x + r)^2 + sum m_v (x_v + r)^2);  Phi^T eta = slope jump 2 (l2 - l1).
    """
    p = preset()
    lay = beam.beam_layout(p)
    m = fem.fem_model(p, 50)
    eta = _quadratic_field(m)
    r, l = p.r, p.l
    xv = np.array([a for a, _ in lay.masses])
    mv = np.array([b for _, b in lay.masses])
    breaks = np.unique(np.concatenate((lay.edges, xv)))

    def m_R(x):
        k = np.clip(np.searchsorted(lay.edges, x, side="right") - 1, 0, lay.mass.size - 1)
        return lay.mass[k]

    def EI(x):
        k = np.clip(np.searchsorted(lay.edges, x, side="right") - 1, 0, lay.EI.size - 1)
        return lay.EI[k]

    def tension(x):
        out = np.zeros_like(x)
        for a, b, mk in zip(lay.edges[:-1], lay.edges[1:], lay.mass):
            lo = np.clip(x, a, b)
            out += mk * (r * (b - lo) + 0.5 * (b**2 - lo**2))
        for pos, mass in zip(xv, mv):
            out += np.where(x < pos, mass * (r + pos), 0.0)
        return out

    expected = {
        "A": _gauss_on(breaks, lambda x: m_R(x) * x**4) + np.sum(mv * xv**4),
        "D_f": l**5 / 5,
        "E": _gauss_on(breaks, lambda x: 4 * EI(x)),
        "B": _gauss_on(breaks, lambda x: tension(x) * 4 * x**2),
    }
    got = {k: float(eta @ getattr(m, k) @ eta) for k in expected}
    C_exp = _gauss_on(breaks, lambda x: m_R(x) * (x + r) * x**2) + np.sum(mv * (xv + r) * xv**2)
    J_exp = p.J_theta + 2 * (_gauss_on(breaks, lambda x: m_R(x) * (x + r) ** 2) + np.sum(mv * (xv + r) ** 2))
    rows = [(k, got[k], expected[k], got[k] / expected[k] - 1) for k in expected]
    rows += [("C", float(m.C @ eta), C_exp, float(m.C @ eta) / C_exp - 1), ("J0", m.J0, J_exp, m.J0 / J_exp - 1)]
    msg = _table("  matrix   FE quadratic form   direct integral   rel. diff", rows)
    # E's quadratic form cancels terms of size ||E|| ||eta||^2 (cond ~ (l/h)^4): roundoff ~1e-11
    for name, a, b, _rel in rows:
        assert a == pytest.approx(b, rel=1e-9 if name == "E" else 1e-12), msg
    slope_jump = 2 * np.array([q.end - q.start for q in p.patches])
    np.testing.assert_allclose(m.Phi.T @ eta, slope_jump, rtol=1e-13)
    np.testing.assert_allclose(m.c, beam.actuator_constant(p))
    xs = np.linspace(0, l, 37)
    np.testing.assert_allclose(m.deflection_basis(xs) @ eta, xs**2, rtol=1e-12, atol=1e-16)
    np.testing.assert_allclose(m.curvature_basis(xs) @ eta, 2.0, rtol=1e-9)
    assert m.mu == p.mu and m.l == l and m.r == r and m.bearing_friction == p.bearing_friction


def test_static_deflection_under_patch_1_is_the_closed_form_bending_solution():
    """EI xi'' = c V on patch 1, 0 elsewhere, xi(0) = xi'(0) = 0: xi piecewise quadratic/linear."""
    p = table1()
    m = fem.fem_model(p, 60, clamped=True)
    V = 100.0
    eta = fem.static_deflection(m, np.array([V, 0.0]))
    l1, l2 = p.patches[0].start, p.patches[0].end
    kappa = beam.actuator_constant(p) * V / beam.bending_rigidity_composite(p)

    def exact(x):
        u = np.clip(x, l1, l2) - l1                      # length of patch left of x
        return kappa * (0.5 * u**2 + u * np.maximum(x - l2, 0.0))

    xs = np.array([0.005, l1, 0.03, 0.06, l2, 0.1, 0.2, p.l])
    fe = m.deflection_basis(xs) @ eta
    ex = exact(xs)
    msg = _table("    x [m]     FE xi [m]     exact xi [m]", [(a, b, c) for a, b, c in zip(xs, fe, ex)])
    np.testing.assert_allclose(fe, ex, rtol=1e-10, atol=1e-10 * abs(ex[-1]), err_msg=msg)
    assert float(m.tip_map() @ eta) == pytest.approx(ex[-1], rel=1e-10), msg


@pytest.mark.parametrize("K", [1, 4, 8])
def test_modal_truncation_keeps_the_lowest_clamped_modes_mass_normalised(K):
    full = fem.fem_model(TESTBED(), 60)
    red = fem.modal_truncation(full, K)
    U, omega = red.info["U"], red.info["omega"]
    f_full = fem.clamped_frequencies(full, K)
    f_red = fem.clamped_frequencies(red, K)
    msg = _table("  mode   full [Hz]   modal [Hz]", [(k + 1, f_full[k], f_red[k]) for k in range(K)])
    assert red.kind == "fem-modal" and red.n == K and U.shape == (full.n, K)
    np.testing.assert_allclose(f_red, f_full, rtol=1e-10, err_msg=msg)
    np.testing.assert_allclose(omega / (2 * np.pi), f_full, rtol=1e-10, err_msg=msg)
    np.testing.assert_allclose(U.T @ full.A @ U, np.eye(K), atol=1e-10)
    np.testing.assert_allclose(red.A, np.eye(K), atol=1e-10)
    np.testing.assert_allclose(red.E, np.diag(omega**2), rtol=1e-9, atol=1e-9 * omega[-1] ** 2)
    np.testing.assert_allclose(red.C, U.T @ full.C)
    np.testing.assert_allclose(red.Phi, U.T @ full.Phi)
    np.testing.assert_allclose(red.B, U.T @ full.B @ U)
    np.testing.assert_allclose(red.D_f, U.T @ full.D_f @ U)
    xs = np.linspace(0, full.l, 11)
    np.testing.assert_allclose(red.deflection_basis(xs), full.deflection_basis(xs) @ U)
    np.testing.assert_allclose(red.curvature_basis(xs), full.curvature_basis(xs) @ U)
    assert np.all(red.tip_map() >= 0) and red.J0 == full.J0


def test_galerkin_projection_is_exact_on_a_shared_polynomial_span():
    """Basis {x^2, x^3} is representable by the Hermite cubics: P must recover its coefficients."""
    p = table1()
    m = fem.fem_model(p, 40)
    x = m.info["edges"][1:]
    a, b = 0.7, -1.3
    eta = np.empty(m.n)
    eta[0::2], eta[1::2] = a * x**2 + b * x**3, 2 * a * x + 3 * b * x**2
    P = fem.galerkin_projection(m, lambda s: np.stack((s**2, s**3), axis=1), p.l)
    assert P.shape == (2, m.n)
    np.testing.assert_allclose(P @ eta, [a, b], rtol=1e-9)


def test_galerkin_projection_of_fe_modes_and_statics_onto_comparison_functions():
    """Uniform beam: 8 comparison functions (Eq. 55) reproduce the FE first mode to < 1e-3 (L2)."""
    xs = np.linspace(0, 0.297, 1201)

    def rel_l2(model, P, eta, N):
        f = model.deflection_basis(xs) @ eta
        g = _galerkin_phi(xs, model.l, N) @ (P @ eta)
        return np.sqrt(np.trapezoid((f - g) ** 2, xs) / np.trapezoid(f**2, xs))

    uni = fem.fem_model(table1(patches=()), 60)
    P8 = fem.galerkin_projection(uni, lambda s: _galerkin_phi(s, uni.l, 8), uni.l)
    mode1 = fem.modal_truncation(uni, 1).info["U"][:, 0]
    e_mode = rel_l2(uni, P8, mode1, 8)
    patched = fem.fem_model(table1(), 60)
    Pp = fem.galerkin_projection(patched, lambda s: _galerkin_phi(s, patched.l, 8), patched.l)
    e_static = rel_l2(patched, Pp, fem.static_deflection(patched, [100.0, 0.0]), 8)
    msg = f"uniform mode 1 rel. L2 error {e_mode:.3g}; patched static deflection rel. L2 error {e_static:.3g}"
    print(msg)
    assert e_mode < 1e-3, msg
    assert e_static < 5e-3, msg


def test_root_strain_map_is_outer_fibre_strain_of_root_curvature():
    """Bare root: eps = (t_b/2) xi''(0); patch at the root: distance from h_n to the far surface."""
    p = table1()
    m = fem.fem_model(p, 40)
    s = fem.root_strain_map(p, m)
    eta = _quadratic_field(m)                            # curvature 2 everywhere
    assert float(s @ eta) == pytest.approx(p.t_b, rel=1e-9)
    p2 = table1(patches=(Patch(0.0, 0.07),))
    m2 = fem.fem_model(p2, 40)
    hn = beam.neutral_axis(p2)
    y_o = max(hn, p2.t_b + p2.t_p - hn)
    assert float(fem.root_strain_map(p2, m2) @ _quadratic_field(m2)) == pytest.approx(2 * y_o, rel=1e-9)
    # the root slope is clamped (0): a root patch's input is the slope at its end only (Eq. 63)
    assert np.count_nonzero(m2.Phi[:, 0]) == 1 and m2.Phi[:, 0].sum() == 1.0


def test_root_strain_map_of_modal_model_composes_with_the_modes():
    p = TESTBED()
    full = fem.fem_model(p, 40)
    red = fem.modal_truncation(full, 4)
    np.testing.assert_allclose(fem.root_strain_map(p, red), fem.root_strain_map(p, full) @ red.info["U"])


@pytest.mark.parametrize("bad", [0, -5, 2.5, True, "60"])
def test_invalid_number_of_elements_is_refused(bad):
    with pytest.raises(ParameterError, match="n_elements"):
        fem.fem_model(table1(), bad)


@pytest.mark.parametrize("bad", [0, -1, 1000, 2.0, True])
def test_invalid_number_of_modes_is_refused(bad):
    m = fem.fem_model(table1(), 20)
    with pytest.raises(ParameterError, match="K"):
        fem.modal_truncation(m, bad)


@pytest.mark.serial
def test_assembly_is_fast():
    p = TESTBED()
    fem.fem_model(p, 60)
    t0 = time.perf_counter()
    for _ in range(5):
        fem.fem_model(p, 60)
    dt = (time.perf_counter() - t0) / 5
    assert dt < 0.05, f"fem_model(n_elements=60) took {dt * 1e3:.1f} ms"


def _transfer_matrix_det(omega, p):
    """Exact clamped-free piecewise-uniform Euler-Bernoulli beam: det of the free-end moment/shear block.

    State (w, w', EI w'', EI w''') carried across each uniform piece by the exact solution
    cos/sin/cosh/sinh(beta x), beta^4 = omega^2 m / EI; a point mass m_v adds m_v omega^2 w to the shear.
    """
    lay = beam.beam_layout(p)
    cuts = sorted(set(lay.edges.tolist()) | {x for x, _ in lay.masses})
    T = np.eye(4)
    for a, b in zip(cuts[:-1], cuts[1:]):
        k = min(np.searchsorted(lay.edges, 0.5 * (a + b)) - 1, lay.mass.size - 1)
        EI, be = lay.EI[k], (omega**2 * lay.mass[k] / lay.EI[k]) ** 0.25

        def Y(x):
            c, s, ch, sh = np.cos(be * x), np.sin(be * x), np.cosh(be * x), np.sinh(be * x)
            return np.array([[c, s, ch, sh], [-be * s, be * c, be * sh, be * ch],
                             [-EI * be**2 * c, -EI * be**2 * s, EI * be**2 * ch, EI * be**2 * sh],
                             [EI * be**3 * s, -EI * be**3 * c, EI * be**3 * sh, EI * be**3 * ch]])

        T = Y(b - a) @ np.linalg.inv(Y(0.0)) @ T
        for x, mv in lay.masses:
            if abs(x - b) < 1e-12:
                J = np.eye(4)
                J[3, 0] = mv * omega**2
                T = J @ T
    return np.linalg.det(T[2:, 2:])


@PRESETS
def test_clamped_frequencies_match_exact_transfer_matrix_solution(preset):
    """Independent check of the patched (and marker-loaded) cantilever: exact piecewise solution."""
    from scipy.optimize import brentq

    p = preset()
    f_fem = fem.clamped_frequencies(fem.fem_model(p, 120), 4)
    w = 2 * np.pi * f_fem
    f_exact = np.array([brentq(_transfer_matrix_det, 0.99 * wk, 1.01 * wk, args=(p,), xtol=1e-12)
                        for wk in w]) / (2 * np.pi)
    rel = f_fem / f_exact - 1
    msg = _table("  mode    FE [Hz]   exact [Hz]   rel. error", [(k + 1, f_fem[k], f_exact[k], rel[k]) for k in range(4)])
    print(msg)
    assert np.all(np.abs(rel) < 1e-6), msg
