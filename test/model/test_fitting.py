"""Section 5 fitting: least squares on dB level error recovers known perturbations."""

from __future__ import annotations

import numpy as np
import pytest

from tyre_wave_ros.model import quantities
from tyre_wave_ros.model.fitting import FitError, Measurement, fit_tyre, level_error_db
from tyre_wave_ros.model.parameters import default_tyre

TOY = 'test_fitting_toy_oscillator'


def _toy(tyre, f):
    """Return a one-degree-of-freedom oscillator built from side-wall parameters (not the paper's physics)."""
    sw = tyre.sidewall
    k = sw.shear_modulus_pa * sw.thickness_m * (1 + 1j * sw.loss_factor_shear)
    m = sw.mass_per_area_kg_per_m2 * sw.length_m  # resonance near 21 Hz, inside the fitted band
    return k - (2 * np.pi * f) ** 2 * m


@pytest.fixture(scope='module', autouse=True)
def toy_quantity():
    quantities.names()  # load the registry first, so the toy is added to a complete one
    quantities.register(TOY, 'N/m^2', 'test oscillator')(_toy)
    yield
    quantities._REGISTRY.pop(TOY)


F = np.geomspace(5.0, 500.0, 60)


def test_noise_free_fit_recovers_parameters():
    start = default_tyre()
    truth = start.replace(sidewall__shear_modulus_pa=3.2e6, sidewall__loss_factor_shear=0.17)
    measured = Measurement(TOY, F, _toy(truth, F))
    result = fit_tyre(start, [measured], ['sidewall.shear_modulus_pa', 'sidewall.loss_factor_shear'])
    assert result.success, result.message
    # Noise-free data and an exact model: the optimum is the truth to solver precision.
    assert result.fitted['sidewall.shear_modulus_pa'] == pytest.approx(3.2e6, rel=1e-5)
    assert result.fitted['sidewall.loss_factor_shear'] == pytest.approx(0.17, rel=1e-4)
    assert result.rms_level_error_db < 1e-4 < result.initial_rms_level_error_db
    assert result.tyre.sidewall.shear_modulus_pa == result.fitted['sidewall.shear_modulus_pa']


def test_noisy_fit_is_within_noise():
    rng = np.random.default_rng(7)
    start = default_tyre()
    truth = start.replace(sidewall__shear_modulus_pa=2.0e6)
    noise_db = rng.normal(0.0, 0.5, F.size)
    measured = Measurement(TOY, F, _toy(truth, F) * 10 ** (noise_db / 20))
    result = fit_tyre(start, [measured], ['sidewall.shear_modulus_pa'])
    # 60 points with 0.5 dB noise: the stiffness level is known to about 0.5/sqrt(60) dB = 0.8 %.
    assert result.fitted['sidewall.shear_modulus_pa'] == pytest.approx(2.0e6, rel=0.03)
    assert result.rms_level_error_db == pytest.approx(0.5, abs=0.15)


def test_bounds_respected():
    start = default_tyre()
    truth = start.replace(sidewall__shear_modulus_pa=5e6)
    result = fit_tyre(start, [Measurement(TOY, F, _toy(truth, F))], ['sidewall.shear_modulus_pa'],
                      bounds={'sidewall.shear_modulus_pa': (1e6, 3e6)})
    assert result.fitted['sidewall.shear_modulus_pa'] == pytest.approx(3e6, rel=1e-6)


def test_level_error_db():
    assert level_error_db(np.array([2.0]), np.array([1.0]))[0] == pytest.approx(20 * np.log10(2))


@pytest.mark.parametrize(('kwargs', 'match'), [
    ({'parameter_names': ['sidewall.nope']}, 'unknown parameter'),
    ({'parameter_names': ['sidewall.hub_end_condition']}, 'not a float parameter'),
    ({'parameter_names': []}, 'no parameters'),
])
def test_bad_setup(kwargs, match):
    m = Measurement(TOY, F, _toy(default_tyre(), F))
    with pytest.raises(FitError, match=match):
        fit_tyre(default_tyre(), [m], **kwargs)


def test_bad_measurement():
    with pytest.raises(FitError, match='frequencies but'):
        Measurement(TOY, F, np.ones(3))
    with pytest.raises(quantities.QuantityError, match='unknown quantity'):
        Measurement('nope', F, np.ones(F.size))
