"""The defaults test: SasaReference + SasaPlant + SasaController with no parameter set track the
default reference (the paper's 1 mrad, 0.02 Hz sine, Fig. 5) at every fixed communication step
1e-4..2e-2 s under Gauss-Seidel in either order and under Jacobi (sasa.study.host_defaults).

The pass mark is independent of the FMUs: |theta - theta_d| over the second half of 10 s within
1e-6 rad (0.1 % of the amplitude) and |V| below the 200 V clip. The continuous law at the
paper's gains, which these defaults replaced, fails it at every step (the "before" row of
docs/interop.md); so does the Jacobi loop with the plant's echo left unconnected.
"""
from __future__ import annotations

from pathlib import Path

import pytest

from sasa.fmi import cbuild
from sasa.study import host_defaults as hd


@pytest.fixture(scope="module")
def native_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("native_defaults")
    cbuild.build_native_fmus(out, components=("SasaPlant", "SasaController", "SasaReference",
                                              "SasaRobustController"),
                             quiet=True, fmi_versions=(2,))
    return out


@pytest.mark.parametrize("step", hd.STEPS)
@pytest.mark.parametrize("scheme", list(hd.SCHEMES))
def test_native_fmus_track_at_their_defaults(native_dir, scheme, step):
    r = hd.run(native_dir, step, scheme)
    assert r["status"] == "completed", r["error"]
    assert r["max_e_second_half"] <= hd.TRACKING_BOUND
    assert r["peak_V"] < 200.0
    assert r["ok"]


@pytest.mark.parametrize("step", [1e-2, 2e-2])
@pytest.mark.parametrize("scheme", list(hd.SCHEMES))
def test_pythonfmu_fmus_track_at_their_defaults(fmu_dir, scheme, step):
    r = hd.run(fmu_dir, step, scheme)
    assert r["ok"], r


def test_native_and_pythonfmu_defaults_agree(native_dir, fmu_dir):
    a = hd.run(native_dir, 1e-2, "Jacobi")
    b = hd.run(fmu_dir, 1e-2, "Jacobi")
    assert a["max_e_second_half"] == pytest.approx(b["max_e_second_half"], rel=1e-3)
    assert a["peak_V"] == pytest.approx(b["peak_V"], rel=1e-9)


@pytest.mark.parametrize("scheme,ok", [("GS, plant first", True), ("Jacobi", False)])
def test_without_the_echo_the_delay_is_assumed_none(native_dir, scheme, ok):
    """An unconnected V_applied (a third-party plant) reads as no delay: right under Gauss-Seidel,
    one step short under Jacobi, where the loop then chatters at the clip."""
    r = hd.run(native_dir, 1e-2, scheme, echo=False)
    assert r["ok"] is ok, r
    if not ok:
        assert r["peak_V"] == 200.0


@pytest.mark.parametrize("kind", ["pythonfmu", "native"])
@pytest.mark.parametrize("step", [1e-2, 2e-2])
@pytest.mark.parametrize("scheme", list(hd.SCHEMES))
def test_robust_controller_tracks_at_its_defaults_without_a_time_stamp(request, kind, scheme,
                                                                        step):
    """SasaRobustController with a plant whose echo it does not read (it has no V_applied input),
    in every scheme, pythonfmu and native FMUs: within its own tracking figure, far below the
    clip."""
    build = request.getfixturevalue("fmu_dir" if kind == "pythonfmu" else "native_dir")
    r = hd.run(build, step, scheme, controller="SasaRobustController")
    assert r["status"] == "completed", r["error"]
    assert r["max_e_second_half"] <= hd.CONTROLLERS["SasaRobustController"][0]
    assert r["peak_V"] < 30.0
    assert r["ok"]
