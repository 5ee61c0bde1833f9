"""Hub force of the loaded tyre (Section 4, Eqs. 49-55): integrals, signs, static limit, API, Fig. 21 claims."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy import integrate
from scipy.signal import find_peaks

from helpers.paths import DEFAULT_CONFIG
from tyre_wave_ros.model import belt as bm
from tyre_wave_ros.model import hubforce as hf
from tyre_wave_ros.model import load_tyre_yaml, quantities, sidewall
from tyre_wave_ros.model.evaluation import HubForceCache

TYRE = load_tyre_yaml(DEFAULT_CONFIG)
F = np.arange(1.0, 1001.0, 1.0)


def _quad(fun, lo, hi):
    re = integrate.quad(lambda t: fun(t).real, lo, hi, limit=400, epsabs=1e-13)[0]
    im = integrate.quad(lambda t: fun(t).imag, lo, hi, limit=400, epsabs=1e-13)[0]
    return re + 1j * im


@pytest.mark.parametrize('kappa', [0.4 - 0.02j, 1.3 - 0.1j, 6.0 - 0.3j, 0.2 - 4.0j])
@pytest.mark.parametrize('theta_ct', [0.0, 0.1667, 0.6])
def test_eq53_and_sine_integral_by_quadrature(kappa, theta_ct):
    i_cos, j_sin = hf.free_belt_integrals(np.array([kappa]), theta_ct)

    def wave(t):
        return np.exp(-1j * kappa * (t - theta_ct))
    lo, hi = theta_ct, 2 * np.pi - theta_ct
    # quad reaches ~1e-13 absolute; 1e-10 relative leaves margin
    assert abs(i_cos[0] - _quad(lambda t: wave(t) * np.cos(t), lo, hi)) < 1e-10 * max(1, abs(i_cos[0]))
    assert abs(j_sin[0] - _quad(lambda t: wave(t) * np.sin(t), lo, hi)) < 1e-10 * max(1, abs(j_sin[0]))
    # backward wave referenced at the far edge: same I, opposite J (docstring)
    def back(t):
        return np.exp(-1j * kappa * (hi - t))
    assert abs(i_cos[0] - _quad(lambda t: back(t) * np.cos(t), lo, hi)) < 1e-10 * max(1, abs(i_cos[0]))
    assert abs(j_sin[0] + _quad(lambda t: back(t) * np.sin(t), lo, hi)) < 1e-10 * max(1, abs(j_sin[0]))
    if theta_ct == 0.0:       # Eq. (54)
        assert abs(i_cos[0] - 1j * kappa * (1 - np.exp(-2j * np.pi * kappa)) / (1 - kappa ** 2)) < 1e-12


def test_free_belt_force_by_direct_quadrature():
    # Eq. (50) evaluated directly: w(theta) from the six waves on a fine grid, -2 K_r a int w cos(theta),
    # against the module's wave sum with Eq. (53).  This fixes the sign of Eq. (55) against Eq. (50).
    f = np.array([30.0, 82.0, 230.0, 700.0])
    tyre = TYRE
    found = bm.belt_foundation(tyre, f)
    k_r, k_c = found.per_area(tyre.belt.width_m)
    ring = bm.ring_properties(tyre.belt, tyre.sidewall)
    th_ct = tyre.contact_half_angle_rad
    waves = bm.free_belt_waves(ring, f, k_r, k_c, th_ct, tyre.contact.edge_condition)
    theta = np.linspace(th_ct, 2 * np.pi - th_ct, 40001)
    c = tyre.belt.radius_m * (theta - th_ct)
    ef = np.exp(-1j * waves.k[:, None, :] * c[None, :, None])
    eb = np.exp(-1j * waves.k[:, None, :] * (waves.length_m - c)[None, :, None])
    w_out = -np.sum(waves.forward[:, None, :] * ef + waves.backward[:, None, :] * eb, axis=-1)  # patch w_0 = 1 in
    u = -np.sum(waves.ratio_u[:, None, :] * (waves.forward[:, None, :] * ef - waves.backward[:, None, :] * eb), axis=-1)
    a = tyre.belt.radius_m
    direct = -2 * found.radial_transfer * a * integrate.simpson(w_out * np.cos(theta), x=theta)
    direct_c = 2 * found.circumferential_transfer * a * integrate.simpson(u * np.sin(theta), x=theta)
    h = hf.hub_force_transfer(tyre, f)
    # Simpson on 40001 points: ~1e-9 relative
    np.testing.assert_allclose(h.free_belt, direct, rtol=1e-7)
    np.testing.assert_allclose(h.circumferential, direct_c, rtol=1e-7)
    # Static check of the sign: a patch pushed in drags the neighbouring free belt in (w_out < 0 near
    # the edges), which pushes the hub up: positive free-belt force at low frequency.
    assert h.free_belt[0].real > 0


def test_static_contact_patch_by_hand():
    # Section 5.4 (i): static stiffness ~ 2 K_r l_ct; K_r the side-wall's exact static (0 Hz)
    # transfer stiffness towards the hub.  Plain side-wall: STATIC_FREQUENCY_HZ = 1e-3 Hz -> < 1e-6
    # relative.  The default width-averaged model averages the static stiffness over nine side-wall
    # lengths (0.3 % spread), which moves it by 4e-5 (measured): 1e-4 for that one.
    k_static = -sidewall.sidewall_stiffness_matrices(TYRE.sidewall, np.array([0.0])).transfer_n_per_m2[0, 0, 0]
    plain = TYRE.replace(coupling__hub_sidewall_stiffness='plain', coupling__belt_sidewall_stiffness='plain')
    hp = hf.hub_force_transfer(plain, np.array([0.0]))
    assert hp.contact_patch[0] == pytest.approx(2 * k_static * TYRE.contact.length_m, rel=1e-6)
    h = hf.hub_force_transfer(TYRE, np.array([0.0]))
    assert h.contact_patch[0] == pytest.approx(2 * k_static * TYRE.contact.length_m, rel=1e-4)
    assert k_static.real > 0
    assert np.all(np.isfinite(h.total))
    assert h.free_acoustic[0] == 0 and abs(h.forced_acoustic[0]) < 1e-6 * abs(h.total[0])


def test_hub_stiffness_signs_are_positive_statically():
    found = bm.belt_foundation(TYRE, np.array([0.0]))
    for k in (found.radial_input, found.radial_transfer, found.circumferential_input, found.circumferential_transfer):
        assert k[0].real > 0


def test_zero_hz_is_static_limit():
    h0 = hf.hub_force_transfer(TYRE, np.array([0.0]))
    h1 = hf.hub_force_transfer(TYRE, np.array([0.05]))
    # quasi-static: the structural terms change as (f/f_1)**2 ~ 4e-7 at 0.05 Hz
    assert h0.total[0] == pytest.approx(h1.total[0], rel=1e-5)


def test_total_is_sum_of_included_components():
    f = np.array([0.0, 50.0, 230.0, 600.0])
    for include in (False, True):
        tyre = TYRE.replace(coupling__include_circumferential_term=include)
        h = hf.hub_force_transfer(tyre, f)
        expected = h.contact_patch + h.free_belt + h.free_acoustic + h.forced_acoustic
        if include:
            expected = expected + h.circumferential
        np.testing.assert_allclose(h.total, expected, rtol=1e-14)
        assert all(getattr(h, fl.name).shape == f.shape for fl in dataclasses.fields(h)
                   if fl.name != 'includes_circumferential')
        assert h.includes_circumferential is include


def test_cache_and_spectrum():
    cache = HubForceCache(maxsize=2)
    f = np.linspace(0.0, 500.0, 64)
    first = cache.get(TYRE, f)
    assert cache.get(TYRE, f.copy()) is first and cache.hits == 1
    other = TYRE.replace(pressure_pa=1.5e5)
    cache.get(other, f)
    cache.get(TYRE, f[:10])
    assert len(cache) == 2 and cache.misses == 3
    x = np.exp(1j * f / 100.0) * 1e-3
    spec = hf.hub_force_spectrum(first, x)
    np.testing.assert_allclose(spec.total, first.total * x)
    np.testing.assert_allclose(spec.free_belt, first.free_belt * x)
    with pytest.raises(ValueError):
        hf.hub_force_spectrum(first, x[:3])
    with pytest.raises(ValueError):
        hf.hub_force_transfer(TYRE, np.array([-1.0]))


def test_registered_quantities():
    names = ['hub_force_per_displacement', 'hub_force_contact_patch', 'hub_force_free_belt',
             'hub_force_free_acoustic', 'hub_force_forced_acoustic', 'hub_force_circumferential',
             'belt_radial_line_input_mobility',
             'belt_radial_line_transfer_mobility_180deg', 'belt_tangential_line_input_mobility']
    f = np.array([0.0, 80.0, 230.0])
    h = hf.hub_force_transfer(TYRE, f)
    for name in names:
        values, unit = quantities.evaluate(name, TYRE, f)
        assert values.shape == (3,) and np.all(np.isfinite(values))
        assert unit == ('N/m' if name.startswith('hub') else 'm^2/(N s)')
    np.testing.assert_allclose(quantities.evaluate('hub_force_per_displacement', TYRE, f)[0], h.total)
    for name, field in [('hub_force_contact_patch', 'contact_patch'), ('hub_force_free_belt', 'free_belt'),
                        ('hub_force_free_acoustic', 'free_acoustic'), ('hub_force_forced_acoustic', 'forced_acoustic'),
                        ('hub_force_circumferential', 'circumferential')]:
        np.testing.assert_allclose(quantities.evaluate(name, TYRE, f)[0], getattr(h, field), err_msg=name)


# --- Fig. 21 claims (Section 5.4), default tyre, l_ct = 0.1 m ---

@pytest.fixture(scope='module')
def hub():
    return hf.hub_force_transfer(TYRE, F)


def _peak_freqs(y):
    idx, _ = find_peaks(np.abs(y))
    return F[idx]


def test_contact_zone_is_the_largest_component_except_below_90hz(hub):
    # Paper (i): 'The largest single component is the force transmitted directly through the contact zone'.
    # The model gives: largest at 70 % of 1-1000 Hz and in the rms over 300-1000 Hz; below 90 Hz the
    # free belt is larger (1.80x statically), because the clamped, tensioned belt next to the patch
    # follows it over ~1/|Im k| = 0.4 m (docs/reconstruction_choices.md).
    comps = np.abs([hub.contact_patch, hub.free_belt, hub.free_acoustic, hub.forced_acoustic])
    largest = np.argmax(comps, axis=0)
    assert np.mean(largest == 0) > 0.6
    high = F >= 300
    rms = np.sqrt(np.mean(comps[:, high] ** 2, axis=1))
    assert np.argmax(rms) == 0
    low = F < 90
    assert np.all(comps[1, low] > comps[0, low])


def test_free_acoustic_peak_near_230hz(hub):
    # Paper (ii): resonance around 230 Hz from the n = 1 acoustic wave; the model: 228 Hz, within 2 %.
    f_peak = F[np.argmax(np.abs(hub.free_acoustic))]
    assert f_peak == pytest.approx(230.0, rel=0.02)
    near = (F > 220) & (F < 236)
    assert np.max(np.abs(hub.free_acoustic[near])) > 1.0 * np.max(np.abs(hub.contact_patch[near]))


def test_free_belt_n1_near_80hz_and_modes_below_150hz(hub):
    # Paper (iii): the free belt contributes the n = 1 mode at about 80 Hz and other belt resonances
    # below 150 Hz; first peak within 10 % of 80 Hz and at least two more peaks in 90-150 Hz.
    peaks = _peak_freqs(hub.free_belt)
    assert peaks[0] == pytest.approx(80.0, rel=0.10)
    assert np.sum((peaks > 90) & (peaks < 150)) >= 2


def test_forced_acoustic_near_80_and_200hz(hub):
    # Paper (iv): significant only near the n = 1 belt mode (~80 Hz) and the ring frequency (~200 Hz).
    # The model gives local maxima at 82 and 198 Hz; there |forced/total| is 0.04 and 0.41.  The
    # 200 Hz contribution is significant (> 20 %); the 80 Hz one is present but small (> 2 %), and the
    # belt modes between (105-160 Hz) also show maxima (ratios 0.08-0.34): recorded, not hidden.
    peaks = _peak_freqs(hub.forced_acoustic)
    p80 = peaks[np.argmin(np.abs(peaks - 80))]
    p200 = peaks[np.argmin(np.abs(peaks - 200))]
    assert abs(p80 - 80) <= 8 and abs(p200 - 200) <= 10
    ratio = np.abs(hub.forced_acoustic / hub.total)
    assert ratio[F == p200][0] > 0.2
    assert ratio[F == p80][0] > 0.02
    assert np.max(ratio[F < 60]) < 0.03


def test_circumferential_term_size(hub):
    # Paper: 'neglected here as being less than the radial term'.  The model: its rms over 1-1000 Hz is
    # 10 % of the total and 22 % of the radial free-belt term's rms (it exceeds the contact term near
    # 80 Hz, though: see docs/reconstruction_choices.md).
    rms = lambda x: np.sqrt(np.mean(np.abs(x) ** 2))  # noqa: E731
    assert rms(hub.circumferential) < rms(hub.free_belt)
    assert 0.02 < rms(hub.circumferential) / rms(hub.total) < 0.3


def test_line_contact_limit_is_continuous():
    # l_ct -> 0 (line contact, theta_ct = 0, Eq. 54): no contact-patch or free-acoustic force; those two
    # are exactly linear in l_ct (A.19, 2 K_r l_ct); the free-belt parts tend to their line-contact value
    # linearly: the change from 0 to 1 mm is twice that from 0 to 0.5 mm (measured 1.994-2.005; 2 %
    # allowed for the O(l_ct**2) remainder).
    f = np.array([0.0, 80.0, 230.0, 600.0])

    def run(length):
        return hf.hub_force_transfer(TYRE.replace(contact__length_m=length), f)
    h0, h1, h2 = run(0.0), run(0.0005), run(0.001)
    assert np.all(h0.contact_patch == 0) and np.all(h0.free_acoustic == 0)
    np.testing.assert_allclose(h2.contact_patch, 2 * h1.contact_patch, rtol=1e-12)
    np.testing.assert_allclose(h2.free_acoustic[1:], 2 * h1.free_acoustic[1:], rtol=1e-12)

    def belt(h):
        return h.free_belt + h.forced_acoustic
    np.testing.assert_allclose(np.abs((belt(h2) - belt(h0)) / (belt(h1) - belt(h0))), 2.0, rtol=0.02)
