"""The causal damping law (model/damping.py, docs/damping.md) and where it enters the model.

Checks of the law itself: passive (Im X >= 0 at every f > 0), real at 0 Hz, Kramers-Kronig
consistent (the real part recomputed from the imaginary part by a numerical Hilbert transform,
1e-6 of |X|), loss factor within damping.loss_factor_tolerance of eta over the band, real part the
paper's X at the reference frequency.  Then the model: every lossy modulus follows the law, the
static side-wall and hub force are real, the paper's law leaves every number as it was, and bad
parameters give one line naming them.
"""

from __future__ import annotations

import numpy as np
import pytest

from helpers.paths import DEFAULT_CONFIG, TABLE1_CONFIG
from tyre_wave_ros.model import belt as bm
from tyre_wave_ros.model import cavity, damping, hubforce, strip
from tyre_wave_ros.model.parameters import DampingParameters, ParameterError, load_tyre_yaml
from tyre_wave_ros.model.sidewall import sidewall_moduli, sidewall_stiffness_matrices

CAUSAL = DampingParameters(law='causal')
TYRE = load_tyre_yaml(DEFAULT_CONFIG, overrides={'damping.law': 'causal'})
TABLE1 = load_tyre_yaml(TABLE1_CONFIG, overrides={'damping.law': 'causal'})
#: The loss factors of the two tyres of the repository, and more.
ETAS = (0.04, 0.1, 0.15, 0.2, 0.5)


def _law(eta: float, tension: bool = False) -> damping.RelaxationSpectrum:
    return damping.certified_spectrum(eta, CAUSAL, tension=tension)


@pytest.mark.parametrize('eta', ETAS)
def test_passive_at_every_positive_frequency(eta):
    f = np.geomspace(1e-6, 1e7, 4001)
    x = _law(eta).factor(f)
    assert np.all(x.imag > 0)
    assert np.all(x.real > 0)


@pytest.mark.parametrize('eta', ETAS)
def test_real_at_zero_hz(eta):
    x0 = _law(eta).factor(0.0)
    assert x0.imag == 0.0
    assert x0.real == pytest.approx(_law(eta).static_factor, rel=1e-15)
    assert damping.damped_modulus(2.5e6 * (1 + 1j * eta), np.array([0.0]), CAUSAL)[0].imag == 0.0


@pytest.mark.parametrize('eta', ETAS)
def test_loss_factor_within_tolerance_over_the_band(eta):
    # The certificate (CHECK_POINTS log-spaced points) and, independently, 20000 other points of 1 Hz-3 kHz.
    law = _law(eta)
    assert law.max_loss_factor_error <= CAUSAL.loss_factor_tolerance
    f = np.geomspace(CAUSAL.band_min_hz, CAUSAL.band_max_hz, 20000)
    x = law.factor(f)
    assert np.max(np.abs(x.imag / x.real / eta - 1)) <= CAUSAL.loss_factor_tolerance
    # and it falls to 0 below the band, as it must for a real static value
    low = law.factor(np.array([1e-3, 1e-4]))
    assert np.all(low.imag / low.real < 0.01 * eta)


@pytest.mark.parametrize('eta', ETAS)
def test_real_part_is_the_paper_modulus_at_the_reference_frequency(eta):
    x_paper = 3.0e7
    for tension, f_ref in ((False, CAUSAL.reference_frequency_hz), (True, CAUSAL.tension_reference_frequency_hz)):
        x = damping.damped_modulus(x_paper * (1 + 1j * eta), np.array([f_ref]), CAUSAL, tension=tension)[0]
        assert x.real == pytest.approx(x_paper, rel=1e-13)
        if f_ref > 0:
            assert x.imag / x.real == pytest.approx(eta, rel=CAUSAL.loss_factor_tolerance)


def _hilbert_real_part(law: damping.RelaxationSpectrum, f_hz: np.ndarray) -> np.ndarray:
    """Re X(omega) from Im X alone (Kramers-Kronig), relative to the static value X(0).

    ``Re X(w) - X(0) = -(2/pi) PV int_0^inf Im X(w') w^2 / (w' (w'^2 - w^2)) dw'``: the singular part
    is subtracted (``PV int_0^inf dw' / (w'^2 - w^2) = 0``), the rest integrated by the trapezoidal
    rule in ``ln w'`` over 1e-9..1e11 Hz at 400 points per decade, with both tails in closed form.
    """
    grid = 2 * np.pi * np.geomspace(1e-9, 1e11, 8001)
    im = law.factor_omega(grid).imag
    out = np.empty(f_hz.size)
    for i, w in enumerate(2 * np.pi * f_hz):
        im_w = law.factor_omega(w).imag
        g = w * w * (im / grid - im_w / w) / (grid * grid - w * w)
        body = np.trapezoid(g * grid, np.log(grid))
        lower = g[0] * grid[0]                     # g is constant below the grid (Im X ~ omega there)
        upper = -w * im_w / grid[-1]               # g ~ -w Im X(w) / w'^2 above it
        out[i] = -2.0 / np.pi * (body + lower + upper)
    return out


@pytest.mark.parametrize('eta', (0.04, 0.2))
def test_kramers_kronig_consistent(eta):
    # Targets between the grid points, inside and outside the band; tolerance 1e-6 of |X|.
    law = _law(eta)
    f = np.geomspace(0.013, 2.9e4, 60)
    x = law.factor(f)
    predicted = law.static_factor + _hilbert_real_part(law, f)
    np.testing.assert_allclose(predicted, x.real, rtol=0, atol=1e-6 * np.abs(x).max())


def test_the_paper_law_changes_nothing():
    # loss_factor: the very same complex number, whatever the frequency; the moduli are not rebound.
    paper = DampingParameters()
    value = 2.5e6 * (1 + 0.1j)
    assert damping.damped_modulus(value, np.array([0.0, 10.0]), paper) is value
    m = sidewall_moduli(TYRE.replace(damping__law='loss_factor').sidewall)
    assert m.at(np.array([1.0, 2.0])) is m
    ring = bm.ring_properties(TYRE.belt, TYRE.sidewall)
    assert ring.at(np.array([1.0, 2.0])) is not ring          # the causal tyre's ring is bound ...
    paper_ring = bm.ring_properties(TYRE.replace(damping__law='loss_factor').belt, TYRE.sidewall)
    assert paper_ring.at(np.array([1.0, 2.0])) is paper_ring  # ... the paper's is not


def test_every_lossy_modulus_follows_the_law():
    f = np.array([0.0, 1.0, 100.0, 1000.0])
    sw = TYRE.sidewall
    m = sidewall_moduli(sw).at(2 * np.pi * f)
    for value, paper, eta, tension in (
            (m.shear, sw.shear_stiffness_n_per_m, sw.loss_factor_shear, False),
            (m.bending, sw.bending_stiffness_n_m, sw.loss_factor_bending, False),
            (m.axial, sw.axial_stiffness_n_per_m, sw.loss_factor_axial, False),
            (m.tension, sw.tension_n_per_m, sw.loss_factor_tension, True)):
        np.testing.assert_allclose(value, paper * _law(eta, tension).factor(f), rtol=1e-14)
    ring = bm.ring_properties(TYRE.belt, sw).at(f)
    bt = TYRE.belt
    np.testing.assert_allclose(ring.shear_n_per_m, bt.shear_stiffness_circumferential_n_per_m
                               * _law(bt.loss_factor_bending_shear).factor(f), rtol=1e-14)
    np.testing.assert_allclose(ring.axial_n_per_m, bt.axial_stiffness_circumferential_n_per_m
                               * _law(bt.loss_factor_axial).factor(f), rtol=1e-14)
    np.testing.assert_allclose(ring.tension_n_per_m, bm.belt_tension_n_per_m(bt, sw)
                               * _law(bt.loss_factor_tension, True).factor(f), rtol=1e-14)
    air = cavity.cavity_air(TYRE)
    np.testing.assert_allclose(air.bulk_modulus_at(f), air.bulk_modulus_pa.real
                               * _law(TYRE.cavity.loss_factor).factor(f), rtol=1e-14)


def test_static_values_are_real():
    # The side-wall matrices, the strip, the belt foundation and the hub force at 0 Hz (the paper's law:
    # Im H(0) = 28715 N/m for this tyre).
    f = np.array([0.0])
    for tyre in (TYRE, TABLE1):
        s = sidewall_stiffness_matrices(tyre.sidewall, f)
        assert np.all(np.abs(s.input_n_per_m2.imag) <= 1e-12 * np.abs(s.input_n_per_m2).max())
        assert np.all(np.abs(s.transfer_n_per_m2.imag) <= 1e-12 * np.abs(s.transfer_n_per_m2).max())
        k0, kt = strip.sidewall_circumferential_stiffness(tyre.sidewall, f)
        assert k0[0].imag == 0.0 and kt[0].imag == 0.0
    found = bm.belt_foundation(TYRE, f)
    assert abs(found.radial_input[0].imag) <= 1e-12 * abs(found.radial_input[0])
    h = hubforce.hub_force_transfer(TYRE, f)
    for name in ('total', 'contact_patch', 'free_belt', 'free_acoustic', 'forced_acoustic', 'circumferential'):
        value = getattr(h, name)[0]
        assert abs(value.imag) <= 1e-12 * abs(h.total[0]), name
    paper = hubforce.hub_force_transfer(TYRE.replace(damping__law='loss_factor'), f).total[0]
    assert paper.imag > 0.05 * paper.real                    # what the causal law removes


def test_passive_sidewall_input_stiffness():
    # A passive driving-point stiffness has Im K >= 0 (exp(+i omega t)).
    f = np.geomspace(0.01, 3000, 400)
    s = sidewall_stiffness_matrices(TABLE1.sidewall, f)
    assert np.all(s.vertical_input.imag > 0) and np.all(s.horizontal_input.imag > 0)


@pytest.mark.parametrize(('overrides', 'expected'), [
    ({'damping.law': 'viscous'}, "'damping.law': value 'viscous' is not allowed; expected one of 'loss_factor', "
                                 "'causal'"),
    ({'damping.band_min_hz': 500.0, 'damping.band_max_hz': 400.0}, 'damping.band_min_hz (500 Hz) and '
                                                                   'damping.band_max_hz (400 Hz)'),
    ({'damping.law': 'causal', 'sidewall.loss_factor_axial': 2.0}, 'parameter sidewall.loss_factor_axial = 2 '
                                                                   'with damping.law causal'),
    ({'damping.law': 'causal', 'damping.terms_per_decade': 1, 'damping.loss_factor_tolerance': 1e-4},
     'raise damping.terms_per_decade'),
])
def test_bad_damping_parameters_one_line(overrides, expected):
    with pytest.raises(ParameterError) as info:
        load_tyre_yaml(DEFAULT_CONFIG, overrides=overrides)
    message = str(info.value)
    assert expected in message and '\n' not in message


def test_flat_round_trip_keeps_the_law():
    t = TYRE.replace(damping__reference_frequency_hz=50.0)
    assert t.sidewall.damping == t.damping == t.belt.damping
    assert t.to_flat()['damping.reference_frequency_hz'] == 50.0
    assert type(t).from_flat(t.to_flat()) == t
