"""The native (C) SasaPlant with discretisation = fem: the Hermite finite-element beam truncated to
fem_modes clamped modes, assembled and eigen-analysed in C (fem.c, eigen.c, fem_plant.c), against
sasa.plant.Plant (numpy + scipy.linalg.eigh) and the pythonfmu FE plant."""
from __future__ import annotations

import ctypes
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("fmpy")
from fmpy.fmi1 import FMICallException  # noqa: E402

from sasa.fmi import cbuild  # noqa: E402
from sasa.ccompiler import C_DIR  # noqa: E402
from test_native_fmus import PLANT_OUTPUTS, Fmu, _run  # noqa: E402

pytestmark = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                                reason="no C compiler")

CNATIVE = C_DIR / "models"
FEM = {"discretisation": 1}


@pytest.fixture(scope="module")
def native_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("native_fem")
    cbuild.build_native_fmus(out, quiet=True)
    return out


def _plant(native_dir, tmp_path, params=None, name="fem"):
    return Fmu(native_dir / "SasaPlant.fmu", tmp_path, name=name, params={**FEM, **(params or {})})


# ---------------------------------------------------------------------------------------------
# The eigensolver against LAPACK (numpy / scipy), and by its own residuals
@pytest.fixture(scope="module")
def eigen_lib(tmp_path_factory):
    out = tmp_path_factory.mktemp("eigen") / "libeigen.so"
    cc = shutil.which("cc") or shutil.which("gcc")
    subprocess.run([cc, "-O2", "-shared", "-fPIC", "-std=gnu99", str(CNATIVE / "eigen.c"), "-o",
                    str(out), "-lm"], check=True)
    lib = ctypes.CDLL(str(out))
    for f in (lib.sasa_sym_eigen, lib.sasa_gen_eigen_largest):
        f.restype = ctypes.c_int
    return lib


def _p(a: np.ndarray):
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


@pytest.mark.parametrize("n", [1, 2, 7, 40])
def test_symmetric_eigen_against_lapack_and_residuals(eigen_lib, n):
    rng = np.random.default_rng(n)
    X = rng.standard_normal((n, n))
    A = X + X.T
    A[: n // 2, : n // 2] *= 1e3          # a spread spectrum
    A = 0.5 * (A + A.T)
    V = np.ascontiguousarray(A.copy())
    d, e = np.zeros(n), np.zeros(n)
    assert eigen_lib.sasa_sym_eigen(n, _p(V), _p(d), _p(e)) == 0
    scale = np.abs(A).max() * n
    assert np.all(np.diff(d) >= 0)                                      # ascending
    assert np.max(np.abs(d - np.linalg.eigvalsh(A))) <= 1e-13 * scale
    assert np.max(np.abs(A @ V - V * d[None, :])) <= 1e-13 * scale      # A v = lambda v
    assert np.max(np.abs(V.T @ V - np.eye(n))) <= 1e-13 * n             # orthonormal


def test_generalized_eigen_largest_against_scipy(eigen_lib):
    """A u = lam E u, the K largest, u^T E u = 1: against scipy.linalg.eigh(A, E)."""
    import scipy.linalg
    rng = np.random.default_rng(3)
    n, K = 30, 6
    X, Y = rng.standard_normal((n, n)), rng.standard_normal((n, n))
    A = X @ X.T + n * np.eye(n)
    E = Y @ Y.T + 0.5 * n * np.eye(n)
    lam, U = np.zeros(K), np.zeros((n, K))
    assert eigen_lib.sasa_gen_eigen_largest(n, _p(A), _p(E), K, _p(lam), _p(U)) == 0
    w, W = scipy.linalg.eigh(A, E, subset_by_index=[n - K, n - 1])
    assert np.allclose(lam, w[::-1], rtol=1e-13, atol=0)
    W = W[:, ::-1] * np.sign(np.sum(W[:, ::-1] * U, axis=0))[None, :]
    assert np.max(np.abs(U - W)) <= 1e-11 * np.abs(W).max()
    assert np.max(np.abs(U.T @ E @ U - np.eye(K))) <= 1e-13
    assert np.max(np.abs(A @ U - E @ U * lam[None, :])) <= 1e-12 * np.abs(A @ U).max()
    E[0, 0] = -1.0                                                       # not positive definite
    assert eigen_lib.sasa_gen_eigen_largest(n, _p(A), _p(E), K, _p(lam), _p(U)) == 1


# ---------------------------------------------------------------------------------------------
# The FMU against sasa.plant.Plant
def test_fem_initial_outputs_equal_the_numpy_plant(native_dir, tmp_path):
    """The Galerkin eta_0, eta_dot_0 mapped to the modes and the outputs mapped back (projections
    both ways), the tip, markers, root strain and angular momentum of the initial state."""
    from sasa.params import table1
    from sasa.plant import Plant
    eta0, etad0 = [2e-5, -3e-6, 1e-6, 4e-7], [1e-4, 2e-5, -1e-5, 3e-6]
    params = {"theta_0": 0.01, "theta_dot_0": 1e-3}
    params.update({f"eta_0[{j + 1}]": x for j, x in enumerate(eta0)})
    params.update({f"eta_dot_0[{j + 1}]": x for j, x in enumerate(etad0)})
    f = _plant(native_dir, tmp_path, params)
    got = np.array(f.get(PLANT_OUTPUTS))
    f.free()
    p = Plant(table1(), 4, discretisation="fem", fem_modes=8, fem_elements=60)
    p.reset(0.01, 1e-3, eta0, etad0)
    want = p.output_vector()
    assert np.all(np.abs(got - want) <= 1e-9 * np.maximum(np.abs(want), 1e-12)), \
        np.abs(got - want) / np.maximum(np.abs(want), 1e-12)
    assert not np.allclose(got[2:6], eta0, rtol=1e-6, atol=0)   # eta is the projection's round trip


@pytest.mark.parametrize("h,ramp,clamped", [(0.01, False, False), (5e-5, False, False),
                                            (0.01, True, False), (0.003, False, True)])
def test_fem_plant_matches_numpy_plant(native_dir, tmp_path, h, ramp, clamped):
    """1 s open loop against sasa.plant.Plant with the FE plant (8 modes, 60 elements). The modes
    come from two eigensolvers (tql2 after a long double reduction here, LAPACK there), whose
    lowest clamped frequencies differ by about 1e-10 relative, and the modal stiffness U^T E U
    amplifies the mode shapes' round-off through the ill-conditioned E of the fine mesh; the
    open-loop attitude is ill-conditioned too (test_native_fmus), so theta is compared to 1e-10
    rad and the outputs to 1e-6 relative."""
    from sasa.params import table1
    from sasa.plant import Plant
    f = _plant(native_dir, tmp_path, {"eta_0[1]": 1e-5, "theta_dot_0": 1e-4, "clamped": clamped},
               name=f"p{h}{ramp}{clamped}")
    p = Plant(table1(), 4, discretisation="fem", fem_modes=8, fem_elements=60, clamped=clamped)
    p.reset(0.0, 1e-4, [1e-5, 0, 0, 0], None)
    t = 0.0
    for _ in range(int(round(1.0 / h))):
        V = np.array([100.0 * math.sin(3.0 * t), -40.0])
        R = np.array([300.0 * math.cos(3.0 * t), 5.0]) if ramp else None
        f.slave.setReal([f.vr["V[1]"], f.vr["V[2]"]], V.tolist())
        if ramp:
            f.slave.setRealInputDerivatives([f.vr["V[1]"], f.vr["V[2]"]], [1, 1], R.tolist())
        f.slave.doStep(t, h)
        p.do_step(V, h, R)
        t += h
    got = np.array(f.get(PLANT_OUTPUTS))
    want = p.output_vector()
    f.free()
    assert abs(got[0] - want[0]) <= 1e-10
    scale = np.maximum(np.abs(want), 1e-12)
    assert np.all(np.abs(got - want) <= 1e-6 * scale), np.abs(got - want) / scale
    if clamped:
        assert got[0] == want[0] == 0.0
    else:
        assert abs(want[0]) > 1e-5          # the bus turned


@pytest.mark.parametrize("discretisation", [0, 1])
def test_plant_echoes_the_held_voltage_in_V_applied_for_both_discretisations(
        native_dir, fmu_dir, tmp_path, discretisation):
    """V_applied is the voltage the plant held over its last step (the V set before the first),
    for the Galerkin and the finite-element plant alike, as the pythonfmu SasaPlant's."""
    got = {}
    for kind, d in (("native", native_dir), ("pythonfmu", fmu_dir)):
        f = Fmu(d / "SasaPlant.fmu", tmp_path, name=f"{kind}{discretisation}",
                params={"discretisation": discretisation, "V[1]": 12.5, "V[2]": -3.0})
        rows = [f.get(["V_applied[1]", "V_applied[2]"])]
        t = 0.0
        for V in ([50.0, -20.0], [-75.0, 10.0]):
            f.slave.setReal([f.vr["V[1]"], f.vr["V[2]"]], V)
            f.slave.doStep(t, 0.01)
            t += 0.01
            rows.append(f.get(["V_applied[1]", "V_applied[2]"]))
        f.free()
        got[kind] = rows
    assert got["native"] == [[12.5, -3.0], [50.0, -20.0], [-75.0, 10.0]] == got["pythonfmu"]


@pytest.mark.parametrize("modes,elements", [(4, 20), (12, 90)])
def test_fem_modes_and_elements_are_set_at_run_time(native_dir, tmp_path, modes, elements):
    from sasa.params import table1
    from sasa.plant import Plant
    f = _plant(native_dir, tmp_path, {"fem_modes": modes, "fem_elements": elements, "theta_dot_0": 1e-3},
               name=f"m{modes}")
    p = Plant(table1(), 4, discretisation="fem", fem_modes=modes, fem_elements=elements)
    p.reset(0.0, 1e-3, None, None)
    V = np.array([80.0, -30.0])
    f.slave.setReal([f.vr["V[1]"], f.vr["V[2]"]], V.tolist())
    for k in range(50):
        f.slave.doStep(0.01 * k, 0.01)
        p.do_step(V, 0.01)
    got, want = np.array(f.get(PLANT_OUTPUTS)), p.output_vector()
    f.free()
    assert abs(got[0] - want[0]) <= 1e-10
    assert np.all(np.abs(got - want) <= 1e-6 * np.maximum(np.abs(want), 1e-12))


def test_fem_rollback_and_serialize_bit_identical(native_dir, tmp_path):
    f = _plant(native_dir, tmp_path, {"eta_0[2]": 2e-6})
    vV = [f.vr["V[1]"], f.vr["V[2]"]]
    f.slave.setReal(vV, [50.0, 0.0])
    f.slave.doStep(0.0, 0.01)
    state = f.slave.getFMUstate()
    ser = f.slave.serializeFMUstate(state)
    before = f.get(PLANT_OUTPUTS)
    f.slave.setReal(vV, [50.0, -20.0])
    f.slave.doStep(0.01, 0.01)
    f.slave.doStep(0.02, 0.0137)
    after = f.get(PLANT_OUTPUTS)
    f.slave.setFMUstate(state)
    assert f.get(PLANT_OUTPUTS) == before
    f.slave.setReal(vV, [50.0, -20.0])      # the state holds the inputs of its time
    f.slave.doStep(0.01, 0.01)
    f.slave.doStep(0.02, 0.0137)
    assert f.get(PLANT_OUTPUTS) == after
    g = Fmu(native_dir / "SasaPlant.fmu", tmp_path, name="other")   # a Galerkin instance
    s2 = g.slave.deSerializeFMUstate(ser)
    g.slave.setFMUstate(s2)                 # becomes the FE plant of the state's parameters
    g.slave.setReal(vV, [50.0, -20.0])
    g.slave.doStep(0.01, 0.01)
    g.slave.doStep(0.02, 0.0137)
    assert g.get(PLANT_OUTPUTS) == after
    f.slave.freeFMUstate(state)
    g.slave.freeFMUstate(s2)
    f.free()
    g.free()


def _n_coordinates(elements: int) -> int:
    from sasa.fem import fem_model
    from sasa.params import table1
    return fem_model(table1(), elements).n


@pytest.mark.parametrize("params,text", [
    ({"fem_modes": 33}, "invalid parameter fem_modes = 33: allowed an integer with 1 <= fem_modes <= 32"),
    ({"fem_modes": 0}, "invalid parameter fem_modes = 0"),
    ({"fem_elements": 501}, "invalid parameter fem_elements = 501: allowed an integer with 2 <= "
                            "fem_elements <= 500"),
    ({"fem_elements": 2, "fem_modes": 30}, "invalid parameter fem_modes = 30: allowed an integer "
                                           "with 1 <= fem_modes <= {n} (the coordinates of fem_elements = 2)"),
])
def test_fem_invalid_parameter_names_field_and_range(native_dir, tmp_path, params, text):
    f = Fmu(native_dir / "SasaPlant.fmu", tmp_path, name="bad", init=False)
    f.slave.setupExperiment(startTime=0.0)
    f.slave.enterInitializationMode()
    for k, v in {**FEM, **params}.items():
        f.set(k, v)
    with pytest.raises(FMICallException) as e:
        f.slave.exitInitializationMode()
    assert e.value.status == 3
    text = text.format(n=_n_coordinates(2))
    assert any(text in m for _, m in f.messages), f.messages
    f.slave.reset()
    f.initialise(FEM)
    f.slave.doStep(0.0, 0.01)
    f.free()


# ---------------------------------------------------------------------------------------------
# Closed loop against the pythonfmu FE plant; FMI 3.0 against FMI 2.0
def test_fem_testbed_slew_agrees_with_pythonfmu(native_dir, fmu_dir):
    """The testbed slew with the FE plant (markers at 100 Hz, Galerkin-4 controller), first 1 s:
    theta and the tip deflection within 1e-12 of the pythonfmu FMUs (measured 3.8e-14 rad and
    1.4e-14 m over 1 s, 8.3e-14 rad over the 20 s: benchmarks/agreement_native_fem.py)."""
    a = _run("testbed/slew_fem.toml", fmu_dir, 1.0)
    b = _run("testbed/slew_fem.toml", native_dir, 1.0)
    assert np.array_equal(a.column("time"), b.column("time"))
    for c in ("plant.theta", "plant.tip_deflection"):
        assert np.max(np.abs(a.column(c) - b.column(c))) <= 1e-12, c
    assert np.max(np.abs(a.column("plant.theta"))) > 1e-5       # the slew moved the bus


@pytest.mark.parametrize("scenario,horizon", [("testbed/slew_fem.toml", 1.0),
                                              ("openloop/bus_sine_100V.toml", 1.0),
                                              ("openloop/cantilever_step_100V.toml", 1.0)])
def test_fem_fmi3_bit_identical_to_fmi2(native_dir, scenario, horizon):
    a = _run(scenario, native_dir, horizon)
    b = _run(scenario, native_dir / "fmi3", horizon)
    assert a.columns == b.columns
    for c in a.columns:
        assert np.array_equal(a.column(c), b.column(c)), c
