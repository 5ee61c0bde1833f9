"""Rational models of the hub force (model/rational.py) and the non-causal finding (model/fir.py).

The tyre: the measured tyre of Tables 2-3 with the causal damping law and the plain side-wall
coupling (its causal twin).  The rational model's certificate is checked again here on 20 000
random frequencies of the band, none of them a fit or check frequency.  The belt-wavenumber
side-wall coupling of Section 3.3 is not causal: neither a rational model nor FIR taps come within
10 % of it, which is tested too.  A vector fit takes tens of seconds: a long module.
"""

from __future__ import annotations

import numpy as np
import pytest

from helpers.paths import DEFAULT_CONFIG
from tyre_wave_ros.model.fir import design_fir
from tyre_wave_ros.model.hubforce import hub_force_transfer
from tyre_wave_ros.model.parameters import load_tyre_yaml
from tyre_wave_ros.model.rational import RationalFitError, fit_hub_force_model, fit_rational
from tyre_wave_ros.model.time_domain import causal_twin

pytestmark = pytest.mark.long

PLAIN = {'coupling.belt_sidewall_stiffness': 'plain', 'coupling.hub_sidewall_stiffness': 'plain'}
TYRE = load_tyre_yaml(DEFAULT_CONFIG, overrides={'damping.law': 'causal', **PLAIN})
RNG = np.random.default_rng(20060133)


@pytest.fixture(scope='module')
def model():
    return fit_hub_force_model(TYRE)


def _errors(m, f):
    exact = hub_force_transfer(m.tyre, f)
    fitted = m.transfer(f)
    scale = np.abs(exact.total)
    return {name: np.max(np.abs(fitted[name] - getattr(exact, name)) / scale) for name in (*m.components, 'total')}


def test_certified_on_a_dense_grid_not_used_in_the_fit(model):
    assert model.certified and model.band_hz == (0.0, 3000.0)
    assert max(model.max_relative_error.values()) <= TYRE.time_domain.tolerance
    f = np.sort(RNG.uniform(0.0, 3000.0, 20000))
    errors = _errors(model, f)
    assert max(errors.values()) <= TYRE.time_domain.tolerance, errors
    # and near 0 Hz, where the relaxation of the causal law lives
    assert max(_errors(model, np.geomspace(1e-4, 5.0, 2000)).values()) <= TYRE.time_domain.tolerance


def test_stable_real_conjugate_pairs(model):
    m = model.model
    assert np.all(m.poles.real < 0)
    real = m.poles.imag == 0
    assert np.all(m.residues[real].imag == 0)
    assert np.all(np.isreal(m.constant))
    f = RNG.uniform(1.0, 3000.0, 50)
    np.testing.assert_allclose(m.evaluate(-f), m.evaluate(f).conj(), rtol=1e-10)
    t = np.linspace(1e-4, 0.05, 30)
    p = np.concatenate([m.poles, m.poles[~real].conj()])
    r = np.concatenate([m.residues[:, 0], m.residues[~real, 0].conj()])
    h = np.exp(np.outer(t, p)) @ r
    assert np.max(np.abs(h.imag)) <= 1e-9 * np.max(np.abs(h))


def test_static_gain_is_exact_and_total_is_the_sum(model):
    fitted = model.transfer(np.array([0.0, 100.0]))
    exact = hub_force_transfer(TYRE, np.array([0.0]))
    assert fitted['total'][0].imag == 0.0
    assert fitted['total'][0].real == pytest.approx(exact.total[0].real, rel=1e-12)
    total = fitted['contact_patch'] + fitted['free_belt'] + fitted['free_acoustic'] + fitted['forced_acoustic']
    assert np.array_equal(fitted['total'], total + fitted['circumferential'])


def test_modes_include_the_acoustic_resonance(model):
    # Appendix A: the free acoustic wave, 230 Hz, damped by eta_a = 0.04: a pole pair with zeta = eta/2 = 0.02.
    fn, zeta = model.modes()
    near = (np.abs(fn - 230.0) < 5.0) & (zeta < 0.5)
    assert near.any()
    assert np.any(np.abs(zeta[near] - 0.02) < 0.005), (fn[near], zeta[near])
    assert np.all(np.diff(fn) >= 0) and np.all(zeta > 0)


def test_the_default_tyre_is_fitted_as_its_causal_twin():
    default = load_tyre_yaml(DEFAULT_CONFIG)
    assert causal_twin(default) == TYRE and causal_twin(TYRE) is TYRE
    assert fit_hub_force_model(default).tyre == TYRE


def test_belt_wavenumber_coupling_is_not_causal():
    # Section 3.3's coupling (dominant belt wavenumber chosen per frequency) with the causal law: no stable
    # rational model and no causal FIR comes within 10 %; one clear error naming the coupling.
    tyre = load_tyre_yaml(DEFAULT_CONFIG, overrides={'damping.law': 'causal'})
    with pytest.raises(RationalFitError) as info:
        fit_rational(tyre)
    message = str(info.value)
    assert 'coupling.hub_sidewall_stiffness' in message and '\n' not in message
    best = fit_rational(tyre, allow_uncertified=True)
    assert not best.certified and max(best.max_relative_error.values()) > 0.1
    fir = design_fir(tyre, 10000.0)
    assert not fir.certified and fir.max_relative_error > 0.1
    # the same design of the causal twin is certified on the whole 3 kHz band
    twin = design_fir(TYRE, 10000.0)
    assert twin.certified and twin.band_hz == (0.0, 3000.0)


def test_bad_arguments_one_line():
    with pytest.raises(RationalFitError, match='max_frequency_hz must be a finite frequency > 0 Hz'):
        fit_hub_force_model(TYRE, max_frequency_hz=float('nan'))
