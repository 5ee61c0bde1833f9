"""The parameter schema, its validation and the ROS 2 parameter-YAML loader."""

from __future__ import annotations

import dataclasses
import math

import pytest

from helpers.paths import DEFAULT_CONFIG, REPO, TABLE1_CONFIG
from tyre_wave_ros.model.parameters import (
    PARAMETER_SPECS,
    ParameterError,
    TyreParameters,
    default_tyre,
    load_tyre_yaml,
)


def test_default_config_equals_embedded_defaults():
    """config/default_tyre.yaml states exactly the schema defaults (the embedded default tyre)."""
    assert load_tyre_yaml(DEFAULT_CONFIG) == default_tyre()


def test_default_tyre_is_table_2_and_3():
    t = default_tyre()
    sw = t.sidewall
    assert (t.pressure_pa, sw.thickness_m, sw.length_m, sw.half_angle_rad, sw.contact_angle_rad) == (
        2e5, 0.0085, 0.1, 0.68, 0.36)
    assert (sw.shear_modulus_pa, sw.axial_stiffness_n_per_m, sw.mass_per_area_kg_per_m2) == (2.5e6, 4.5e6, 9.35)
    b = t.belt
    assert (b.radius_m, b.thickness_m, b.width_m, b.mass_per_area_kg_per_m2) == (0.3, 0.016, 0.18, 20.0)
    assert t.cavity.hub_radius_m == 0.18


def test_derived_sidewall_quantities_follow_table_1_formulas():
    sw = load_tyre_yaml(TABLE1_CONFIG).sidewall
    assert sw.radius_m == pytest.approx(0.1 / (2 * math.pi / 6), rel=1e-15)          # Eq. (1)
    assert sw.tension_n_per_m == pytest.approx(2e5 * sw.radius_m, rel=1e-15)         # N_s = P a_s
    assert sw.shear_stiffness_n_per_m == pytest.approx(3e6 * 0.007, rel=1e-15)       # S_s = G_s t_s
    assert sw.bending_stiffness_n_m == pytest.approx(3e6 * 0.007 ** 3 / 4, rel=1e-15)  # B_s = G_s t_s^3/4
    assert sw.rotational_inertia_kg == pytest.approx(7.7 * 0.007 ** 2 / 12, rel=1e-15)  # I_s = mu t^2/12
    # Symmetric reading of Table 1: phi_1 = phi_2.
    assert sw.hub_angle_rad == pytest.approx(sw.contact_angle_rad, abs=1e-12)


def test_flat_round_trip():
    t = load_tyre_yaml(TABLE1_CONFIG)
    assert TyreParameters.from_flat(t.to_flat()) == t
    assert set(t.to_flat()) == {s.name for s in PARAMETER_SPECS}


@pytest.mark.parametrize(('name', 'value', 'expected'), [
    ('pressure_pa', -1.0, "'pressure_pa': value -1.0 is not allowed; expected a finite number in [1000, 2e+06] Pa"),
    ('sidewall.thickness_m', float('nan'), "'sidewall.thickness_m'"),
    ('sidewall.loss_factor_shear', 'x', "'sidewall.loss_factor_shear'"),
    ('sidewall.hub_end_condition', 'glued', "one of 'clamped', 'pinned', 'elastic'"),
    ('sidewall.width_fluctuation_samples', 2.5, 'an integer in [1, 64]'),
    ('coupling.include_circumferential_term', 1, 'true or false'),
])
def test_bad_value_names_parameter_and_range(name, value, expected):
    with pytest.raises(ParameterError) as info:
        TyreParameters.from_flat({name: value})
    assert expected in str(info.value)


def test_inconsistent_angles_rejected():
    with pytest.raises(ParameterError, match='phi_2'):
        TyreParameters.from_flat({'sidewall.half_angle_rad': 1.5, 'sidewall.contact_angle_rad': 0.5})


def test_hub_radius_must_be_inside_belt():
    with pytest.raises(ParameterError, match='cavity.hub_radius_m'):
        TyreParameters.from_flat({'cavity.hub_radius_m': 0.35})


def test_unknown_key_is_an_error():
    with pytest.raises(ParameterError, match="unknown parameter 'sidewall.thicknes_m'"):
        TyreParameters.from_flat({'sidewall.thicknes_m': 0.01})


def test_integer_for_float_accepted():
    assert TyreParameters.from_flat({'pressure_pa': 200000}).pressure_pa == 2e5


def test_replace_validates():
    t = default_tyre()
    assert t.replace(pressure_pa=1e5).pressure_pa == 1e5
    assert t.replace(sidewall__thickness_m=0.01).sidewall.thickness_m == 0.01
    with pytest.raises(ParameterError):
        t.replace(sidewall__thickness_m=5.0)


def test_dataclasses_are_frozen_and_hashable():
    t = default_tyre()
    with pytest.raises(dataclasses.FrozenInstanceError):
        t.sidewall.thickness_m = 1.0  # type: ignore[misc]
    assert hash(t) == hash(default_tyre())


def test_yaml_exponent_without_sign_is_a_float(tmp_path):
    p = tmp_path / 't.yaml'
    p.write_text('tyre_wave_node:\n  ros__parameters:\n    pressure_pa: 1.5e5\n')
    assert load_tyre_yaml(p).pressure_pa == 1.5e5


@pytest.mark.parametrize(('text', 'expected'), [
    ('not: [valid', 'not valid YAML'),
    ('other_node:\n  ros__parameters:\n    pressure_pa: 1.0\n', 'no "tyre_wave_node: ros__parameters:" block'),
    ('tyre_wave_node:\n  ros__parameters:\n    belt:\n      radius_m: 9.0\n', "'belt.radius_m'"),
])
def test_bad_files_name_the_file(tmp_path, text, expected):
    p = tmp_path / 'bad.yaml'
    p.write_text(text)
    with pytest.raises(ParameterError) as info:
        load_tyre_yaml(p)
    assert str(p) in str(info.value) and expected in str(info.value)


def test_missing_file():
    with pytest.raises(ParameterError, match='cannot read'):
        load_tyre_yaml(REPO / 'config' / 'nope.yaml')


def test_parameter_docs_list_every_parameter():
    text = (REPO / 'docs' / 'parameters.md').read_text()
    missing = [s.name for s in PARAMETER_SPECS if f'`{s.name}`' not in text]
    assert not missing, f'docs/parameters.md does not document {missing}'


def test_parameter_docs_table_is_current():
    import subprocess
    import sys

    result = subprocess.run([sys.executable, str(REPO / 'tools' / 'gen_parameter_docs.py'), '--check'],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


def test_dump_and_load_round_trip(tmp_path):
    from tyre_wave_ros.model.parameters import dump_tyre_yaml

    t = load_tyre_yaml(TABLE1_CONFIG).replace(pressure_pa=1.23456789e5, sidewall__thickness_m=0.0071)
    path = tmp_path / 'fitted.yaml'
    dump_tyre_yaml(t, path, header='fitted\nby a test')
    assert path.read_text().startswith('# fitted\n# by a test\n')
    assert load_tyre_yaml(path) == t


@pytest.mark.parametrize('path', sorted((REPO / 'config').glob('*.yaml')), ids=lambda p: p.name)
def test_every_shipped_config_loads(path):
    tyre = load_tyre_yaml(path)
    assert tyre.name


def test_wheel_configs_are_the_default_tyre_at_their_pressure():
    for wheel, pressure in [('front_left', 2.2e5), ('front_right', 2.2e5), ('rear_left', 2e5), ('rear_right', 2e5)]:
        tyre = load_tyre_yaml(REPO / 'config' / f'{wheel}.yaml')
        assert tyre.pressure_pa == pressure and wheel in tyre.name
        assert tyre.replace(pressure_pa=2e5, tyre_name=default_tyre().name) == default_tyre()
