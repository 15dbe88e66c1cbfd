"""The compiled plant kernel (sasa.stepper_kernel) against the numpy stepper it accelerates."""
from __future__ import annotations

import numpy as np
import pytest

from sasa import stepper_kernel
from sasa.dynamics import bus_inertia, momentum_invariant
from sasa.fem import fem_model, modal_truncation
from sasa.galerkin import galerkin_model
from sasa import params as P
from sasa.stepper import PlantStepper


def test_the_kernel_is_built_on_this_machine():
    # the Makefile's setup compiles it; a machine without a C compiler falls back to numpy,
    # but the project's own machines have one, so a missing kernel here is a build bug
    assert stepper_kernel.load() is not None
    assert stepper_kernel.find_library().name == stepper_kernel.library_name()


def test_the_library_name_changes_with_the_header(tmp_path):
    """The kernel's struct declarations are in c/include/stepper_kernel.h: a changed header is a
    new library name (a stale library compiled against the old structs is never loaded)."""
    from sasa import ccompiler
    kernel = tmp_path / "kernel"
    kernel.mkdir()
    (kernel / "stepper_kernel.c").write_bytes(stepper_kernel.SOURCE.read_bytes())
    header = kernel / "stepper_kernel.h"          # found beside the source before include/
    header.write_bytes((ccompiler.INCLUDE_DIR / "stepper_kernel.h").read_bytes())
    before = ccompiler.library_name(kernel / "stepper_kernel.c", "stepper_kernel")
    assert before == stepper_kernel.library_name()
    header.write_text(header.read_text() + "/* changed */\n")
    assert ccompiler.library_name(kernel / "stepper_kernel.c", "stepper_kernel") != before


def test_the_fmu_package_finds_its_own_kernel(tmp_path):
    """The package copy a pythonfmu FMU embeds (sasa.fmi.build) carries the kernel's source,
    header and library, and its own sasa.stepper_kernel finds that library (not numpy)."""
    import os
    import subprocess
    import sys
    from sasa.fmi import build
    root = build._stage_package(tmp_path, "sasa_fmu_kernel_test")
    assert (root / "c" / "include" / "stepper_kernel.h").is_file()
    code = ("import sasa_fmu_kernel_test.stepper_kernel as k; "
            "print(k.find_library()); print(k.load() is not None)")
    env = dict(os.environ, PYTHONPATH=str(tmp_path), SASA_CACHE_DIR=str(tmp_path / "cache"))
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True,
                         text=True, check=True).stdout.split()
    assert out == [str(root / "c" / "kernel" / stepper_kernel.library_name()), "True"]


MODELS = {
    "galerkin4": lambda: galerkin_model(P.table1(), 4),
    "galerkin4_clamped": lambda: galerkin_model(P.table1(), 4, clamped=True),
    "galerkin6_friction": lambda: galerkin_model(P.table1(bearing_friction=1e-3), 6),
    "fem_modal8_testbed": lambda: modal_truncation(fem_model(P.testbed(), 30), 8),
}


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("h", [1e-2, 1e-3, 5e-5])   # ETDRK4 substeps, one ETDRK4 step, ETD2RK
def test_kernel_agrees_with_numpy_to_round_off(name, h):
    model = MODELS[name]()
    fast = PlantStepper(model, max_substep=1e-3, use_kernel=True)
    ref = PlantStepper(model, max_substep=1e-3, use_kernel=False)
    assert fast.uses_kernel and not ref.uses_kernel
    n = model.n
    rng = np.random.default_rng(3)
    y = np.zeros(2 * n + 2)
    y[1:n + 1] = 2e-5 * rng.standard_normal(n)       # deflections large enough that the
    y[n + 1] = 0.05                                   # nonlinear terms matter at round-off
    y[n + 2:] = 1e-3 * rng.standard_normal(n)
    a, b = y.copy(), y.copy()
    steps = 200 if h < 1e-3 else 50
    for k in range(steps):
        V = np.array([150.0 * np.sin(0.37 * k), -80.0 * np.cos(0.21 * k)])[:model.n_patches]
        a = fast.step(a, V, h)
        b = ref.step(b, V, h)
    scale = np.abs(b) + np.abs(b).max() * 1e-6
    assert np.max(np.abs(a - b) / scale) < 1e-10
    assert not np.array_equal(b, y)


def test_the_nonlinear_terms_are_in_the_kernel():
    # the same step without the remainder g (linear part only) differs: the kernel keeps g
    model = galerkin_model(P.table1(), 4)
    fast = PlantStepper(model, max_substep=1e-3, use_kernel=True)
    y = np.zeros(10)
    y[1], y[5], y[6] = 1e-4, 0.5, 1e-2
    V = np.zeros(2)
    c = fast.coefficients(1e-3)
    linear = y.copy()
    for _ in range(10):
        linear = c.E @ linear
    nonlinear = fast.step(y, V, 1e-2)
    assert abs(nonlinear[0] - linear[0]) > 1e-9


def test_a_non_finite_result_raises_and_leaves_the_input_unchanged():
    model = galerkin_model(P.table1(), 4)
    fast = PlantStepper(model, use_kernel=True)
    y = np.zeros(10)
    before = y.copy()
    with pytest.raises(FloatingPointError, match="non-finite"):
        fast.step(y, np.array([np.inf, 0.0]), 1e-3)
    assert np.array_equal(y, before)


@pytest.mark.parametrize("use_kernel", [True, False])
@pytest.mark.parametrize("h", [1e-2, 5e-5])
def test_a_voltage_ramp_is_integrated_exactly_in_the_linear_regime(use_kernel, h):
    # at rest and with small voltages the plant is linear: y(h) from the augmented exponential
    # of [[A, B, 0], [0, 0, I], [0, 0, 0]] over (y, V, V_rate) is the exact first-order-hold answer
    from scipy.linalg import expm
    from sasa.dynamics import linearised
    model = galerkin_model(P.table1(), 4)
    stepper = PlantStepper(model, max_substep=1e-3, use_kernel=use_kernel)
    A, B = linearised(model).state_space()
    m, p = A.shape[0], B.shape[1]
    big = np.zeros((m + 2 * p, m + 2 * p))
    big[:m, :m], big[:m, m:m + p], big[m:m + p, m + p:] = A, B, np.eye(p)
    V0, rate = np.array([1e-3, -2e-3]), np.array([0.3, 0.1])
    exact = (expm(big * h) @ np.concatenate([np.zeros(m), V0, rate]))[:m]
    got = stepper.step(np.zeros(m), V0, h, rate)
    held = stepper.step(np.zeros(m), V0, h)
    assert np.max(np.abs(got - exact)) <= 1e-9 * np.max(np.abs(exact))
    assert np.max(np.abs(held - exact)) > 1e-3 * np.max(np.abs(exact))   # the ramp matters


def test_kernel_and_numpy_agree_with_a_ramp():
    model = galerkin_model(P.table1(), 4)
    fast = PlantStepper(model, max_substep=1e-3, use_kernel=True)
    ref = PlantStepper(model, max_substep=1e-3, use_kernel=False)
    y = np.zeros(10)
    y[1], y[5], y[6] = 2e-5, 0.05, 1e-3
    a, b = y.copy(), y.copy()
    for k in range(50):
        V, rate = np.array([100.0 * np.sin(k), 20.0]), np.array([3e3 * np.cos(k), -1e3])
        a, b = fast.step(a, V, 1e-2, rate), ref.step(b, V, 1e-2, rate)
    assert np.max(np.abs(a - b) / (np.abs(b) + np.abs(b).max() * 1e-6)) < 1e-10


def test_sasa_no_kernel_forces_the_numpy_stepper():
    import os
    import subprocess
    import sys
    code = ("from sasa.galerkin import galerkin_model; from sasa.params import table1; "
            "from sasa.stepper import PlantStepper; "
            "print(PlantStepper(galerkin_model(table1(), 4)).uses_kernel)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ, "SASA_NO_KERNEL": "1"}).stdout.strip()
    assert out == "False"


@pytest.mark.parametrize("use_kernel", [True, False])
@pytest.mark.parametrize("name", ["galerkin4", "galerkin6_friction", "fem_modal8_testbed"])
def test_each_step_conserves_the_momentum_invariant(name, use_kernel):
    """I = m11 theta_dot + 2 C . eta_dot + b theta is constant along every solution (the patches'
    moments are internal, Eq. 30 with the bearing friction's impulse): the stepper's projection
    keeps it to round-off over 400 steps of ramped voltages at 5 ms: measured 4e-15 .. 3.6e-14 of
    the size of its terms, where the substeps alone (the projection removed) drift by 2.8e-6
    (Galerkin 4), 1e-5 (Galerkin 6, friction) and 1.3e-2 (FE, 8 modes) at these large rates: the
    truncation error of the nonlinear remainder, besides the biased round-off of the paper slew."""
    model = MODELS[name]()
    st = PlantStepper(model, max_substep=1e-3, use_kernel=use_kernel)
    n = model.n
    rng = np.random.default_rng(5)
    y = np.zeros(2 * n + 2)
    y[1:n + 1] = 1e-5 * rng.standard_normal(n)
    y[n + 1] = 1e-3
    y[n + 2:] = 1e-4 * rng.standard_normal(n)
    I0, m11 = momentum_invariant(model, y), bus_inertia(model, y[1:n + 1])
    scale = m11 * abs(y[n + 1]) + np.abs(2.0 * model.C) @ np.abs(y[n + 2:])   # [kg m^2/s]
    worst = 0.0
    for k in range(400):
        V = np.array([150.0 * np.sin(7.0 * k * 5e-3), -80.0])
        y = st.step(y, V, 5e-3, V_rate=np.array([30.0, -10.0]))
        worst = max(worst, abs(momentum_invariant(model, y) - I0))
    assert worst <= 1e-13 * scale, (worst, scale)
    assert abs(y[0]) > 0 and np.all(np.isfinite(y))


def test_a_clamped_plant_is_not_projected():
    """theta held (clamped): the bus is not free, I is not conserved, the stepper leaves it alone."""
    model = MODELS["galerkin4_clamped"]()
    st = PlantStepper(model, max_substep=1e-3, use_kernel=False)
    y = np.zeros(10)
    y[1] = 1e-5
    y2 = st.conserve_momentum(123.0, y)
    assert np.array_equal(y2, y)
