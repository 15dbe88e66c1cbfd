"""Parameter validation: every invalid value is refused with the field and the allowed range."""
import pytest

from sasa.params import ControlGains, ParameterError, Patch, PointMass, table1, validate_n_functions
from sasa import params as sasa_params


@pytest.mark.parametrize("name", ["l", "w", "t_b", "t_p", "E_b", "E_p", "rho_b", "rho_p", "J_theta"])
@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan")])
def test_non_positive_geometry_and_material_is_refused(name, bad):
    with pytest.raises(ParameterError) as err:
        table1(**{name: bad})
    assert err.value.field == name and "> 0" in str(err.value)


def test_patch_outside_beam_is_refused():
    with pytest.raises(ParameterError, match=r"patches\[2\].*<= l = 0.297"):
        table1(patches=(Patch(0.011, 0.08), Patch(0.2, 0.31)))


def test_patch_with_end_before_start_is_refused():
    with pytest.raises(ParameterError, match=r"patches\[1\]"):
        table1(patches=(Patch(0.08, 0.011),))


def test_overlapping_patches_are_refused():
    with pytest.raises(ParameterError, match=r"no overlap with patches\[1\]"):
        table1(patches=(Patch(0.011, 0.09), Patch(0.08, 0.15)))


def test_point_mass_outside_beam_is_refused():
    with pytest.raises(ParameterError, match=r"point_masses\[1\].position"):
        table1(point_masses=(PointMass(0.4, 1e-3),))


@pytest.mark.parametrize("bad", [0, -3, 2.5, True])
def test_number_of_galerkin_functions_below_one_is_refused(bad):
    with pytest.raises(ParameterError, match="N = .*integer >= 1"):
        validate_n_functions(bad)


@pytest.mark.parametrize("bad", [-0.1, 1.01, float("nan")])
def test_delta_outside_unit_interval_is_refused(bad):
    with pytest.raises(ParameterError, match="delta"):
        ControlGains(delta=bad)


@pytest.mark.parametrize("name", ["lambda_theta", "K_theta", "K_xi"])
@pytest.mark.parametrize("bad", [0.0, -0.5])
def test_non_positive_gain_is_refused(name, bad):
    with pytest.raises(ParameterError, match=name):
        ControlGains(**{name: bad})


@pytest.mark.parametrize("bad", [0.0, -200.0])
def test_non_positive_saturation_voltage_is_refused(bad):
    with pytest.raises(ParameterError, match="V_max"):
        table1(V_max=bad)


def test_unknown_actuator_reading_is_refused():
    with pytest.raises(ParameterError, match="actuator"):
        table1(actuator="magic")


def test_testbed_preset_matches_the_authors_code():
    p = sasa_params.testbed()
    assert p.E_b == 70e9 and p.E_p == 52e9 and p.m_b_override == 0.040426488
    assert p.patches[1].start == pytest.approx(0.011 + 0.0724 + 0.0047)
    assert len(p.point_masses) == 6 and p.point_masses[-1].position == p.l


def test_parameters_are_immutable():
    p = table1()
    with pytest.raises(Exception):
        p.l = 1.0  # type: ignore[misc]
