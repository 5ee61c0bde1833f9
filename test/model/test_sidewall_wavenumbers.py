"""Wavenumbers of the side-wall wave equation (paper Eq. 2, Section 2.2, Fig. 2)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from helpers.paths import DEFAULT_CONFIG, TABLE1_CONFIG
from tyre_wave_ros.model import load_tyre_yaml
from tyre_wave_ros.model.sidewall import sidewall_moduli, sidewall_wavenumbers
from tyre_wave_ros.model.strip import dominant_belt_wavenumber
from tyre_wave_ros.model.wave_equation import (
    amplitude_ratio_u_w,
    normalised_constants,
    solve_cubic,
    solve_wavenumbers,
    wave_equation_coefficients,
)

F_SWEEP = np.geomspace(0.1, 1e4, 2001)


@pytest.fixture(scope='module')
def table1():
    return load_tyre_yaml(TABLE1_CONFIG)


def _constants(sw, f):
    m = sidewall_moduli(sw)
    return m, normalised_constants(m.radius_m, m.shear, m.tension, m.pressure_radius, m.axial, m.bending,
                                   m.mass_per_area, m.rotational_inertia, 2 * np.pi * np.asarray(f))


def test_cubic_roots_are_backward_stable(table1):
    # Backward error |p(x)| / sum|c_i x^i| at the level of rounding (1e-13, i.e. a few hundred eps for
    # cubics whose terms span ~10 decades) guarantees relative accuracy of each simple root.
    _, c = _constants(table1.sidewall, F_SWEEP)
    coef = wave_equation_coefficients(c)
    x = solve_cubic(coef)
    powers = np.stack([x ** 3, x ** 2, x, np.ones_like(x)], axis=-1)
    terms = coef[:, None, :] * powers
    backward = np.abs(terms.sum(-1)) / np.abs(terms).sum(-1)
    assert backward.max() < 1e-13


def test_cubic_matches_numpy_roots_per_frequency(table1):
    # Independent method: companion-matrix eigenvalues (np.roots) frequency by frequency. 1e-9 relative:
    # np.roots is only backward stable, so its small root near the static limit carries ~1e-10 error.
    f = np.array([0.5, 10.0, 400.0, 4000.0, 1e4])
    _, c = _constants(table1.sidewall, f)
    coef = wave_equation_coefficients(c)
    x = solve_cubic(coef)
    for i in range(f.size):
        ref = np.roots(coef[i])
        for r in ref:
            assert np.min(np.abs(x[i] - r)) <= 1e-9 * abs(r)


def test_static_limit_roots_are_hand_derived(table1):
    # At omega = 0, Eq. (2) reduces to x [ (S+N) x^2 - (Pa - N R + S + N) x - R (N + Pa) ] = 0 (A-normalised);
    # the root 2 is exactly 0 and roots 1, 3 solve the quadratic. Rounding-level tolerance.
    sw = table1.sidewall
    m, c = _constants(sw, [0.0])
    k = sidewall_wavenumbers(sw, [0.0])[0]
    assert k[1] == 0
    sn = c.s_bar[0] + c.n_bar[0]
    q = np.roots([sn, -(c.pa_bar[0] - c.n_bar[0] * c.r_bar[0] + sn), -c.r_bar[0] * (c.n_bar[0] + c.pa_bar[0])])
    z2 = (k[[0, 2]] * m.radius_m) ** 2
    for r in q:
        assert np.min(np.abs(z2 - r)) < 1e-10 * abs(r)


def test_static_root1_is_sqrt2_not_half_pi(table1):
    # Paper 2.2.1: |k a_s| = pi/2 at low frequency. The static limit of the printed Eq. (2) gives
    # z^2 -> (N + Pa)/N = 2 as R = a^2 S/B -> infinity (N = P a): |z| = sqrt(2) = 1.414, not 1.571.
    # Table 1 (R = 744): |z| = 1.411, within 0.5 % of sqrt(2) (the O(1/R) correction), 10 % below pi/2.
    sw = table1.sidewall
    z1 = abs(sidewall_wavenumbers(sw, [1.0])[0, 0]) * sw.radius_m
    assert z1 == pytest.approx(np.sqrt(2), rel=5e-3)
    assert abs(z1 - np.pi / 2) / (np.pi / 2) > 0.09
    # Large R (bending negligible): sqrt(2) to 1e-4 (the error is O(1/R) with R = 1e7 here).
    a = 0.1
    k = solve_wavenumbers(a, 2e4, 2e4, 2e4, 5e5, 2e4 * a ** 2 / 1e7, 7.7, 1e-6, np.array([0.0]))
    assert abs(k[0, 0]) * a == pytest.approx(np.sqrt(2), rel=1e-4)


def test_root1_flat_then_tension_dominated(table1):
    # Paper 2.2.1: root 1 constant at low frequency, u/w "about 2/3"; at higher frequency |k| grows in
    # proportion to frequency with a small negative phase (tension-dominated travelling wave).
    sw = table1.sidewall
    k = sidewall_wavenumbers(sw, np.array([0.1, 30.0, 1000.0, 2000.0]))[:, 0]
    assert abs(k[1]) == pytest.approx(abs(k[0]), rel=0.05)      # "constant until 100 Hz": flat to 5 % at 30 Hz
    _, c = _constants(sw, [0.1])
    ratio = abs(amplitude_ratio_u_w(k[:1, None], sw.radius_m, c.zl2)[0, 0])
    assert ratio == pytest.approx(2 / 3, rel=0.1)                 # "about 2/3": model 0.709 (6 %)
    assert abs(k[3]) / abs(k[2]) == pytest.approx(2.0, rel=0.1)  # proportional to frequency (bending adds 8 %)
    assert -0.2 < np.angle(k[2]) < 0 and -0.2 < np.angle(k[3]) < 0


def test_root2_ring_frequency_near_400_hz(table1):
    # Paper 2.2.2: root 2 evanescent (phase -pi/2) below the ring frequency at 400 Hz, longitudinal
    # travelling wave above. Ring frequency c_L/(2 pi a_s) = sqrt(A/mu)/(2 pi a_s) = 411 Hz (hand).
    sw = table1.sidewall
    f_ring = np.sqrt(sw.axial_stiffness_n_per_m / sw.mass_per_area_kg_per_m2) / (2 * np.pi * sw.radius_m)
    assert f_ring == pytest.approx(400, rel=0.05)
    k2 = sidewall_wavenumbers(sw, F_SWEEP)[:, 1]
    phase = np.angle(k2)
    low = F_SWEEP < 250
    assert np.all(np.abs(phase[low] + np.pi / 2) < 0.1)          # damping tilts the phase by < 0.1 rad
    cross = F_SWEEP[np.argmax(phase > -np.pi / 4)]
    assert cross == pytest.approx(f_ring, rel=0.1)                # phase change at the ring frequency
    # Above it: longitudinal wavenumber omega sqrt(mu/A) within 5 % at 2 kHz (curvature correction).
    i = np.searchsorted(F_SWEEP, 2000)
    k_l = 2 * np.pi * F_SWEEP[i] * np.sqrt(sw.mass_per_area_kg_per_m2 / sw.axial_stiffness_n_per_m)
    assert abs(k2[i]) == pytest.approx(k_l, rel=0.05)


def test_root3_rotational_cut_on_near_4_khz(table1):
    # Paper 2.2.3: root 3 phase -pi/2 until the rotational cut-on at 4 kHz, where z_s^2 = R, i.e.
    # f = sqrt(S/I)/(2 pi) = 4114 Hz (hand).
    sw = table1.sidewall
    f_cut = np.sqrt(sw.shear_stiffness_n_per_m / sw.rotational_inertia_kg) / (2 * np.pi)
    assert f_cut == pytest.approx(4000, rel=0.05)
    k3 = sidewall_wavenumbers(sw, F_SWEEP)[:, 2]
    phase = np.angle(k3)
    assert np.all(np.abs(phase[F_SWEEP < 3000] + np.pi / 2) < 0.1)
    cross = F_SWEEP[np.argmax(phase > -np.pi / 4)]
    assert cross == pytest.approx(f_cut, rel=0.1)


def test_roots_are_towards_plus_s():
    # With damping every root has Im k < 0; lossless: real roots have Re k > 0, others Im k < 0.
    for cfg in (TABLE1_CONFIG, DEFAULT_CONFIG):
        t = load_tyre_yaml(cfg)
        assert np.all(sidewall_wavenumbers(t.sidewall, F_SWEEP).imag < 0)
        lossless = t.replace(sidewall__loss_factor_shear=0.0, sidewall__loss_factor_bending=0.0,
                             sidewall__loss_factor_axial=0.0, sidewall__loss_factor_tension=0.0)
        k = sidewall_wavenumbers(lossless.sidewall, F_SWEEP)
        assert np.all((k.imag < 0) | ((np.abs(k.imag) <= 1e-12 * np.abs(k)) & (k.real > 0)))


@pytest.mark.parametrize('which', ['table1', 'table2', 'belt'])
def test_root_labels_follow_continuity(which):
    # The per-frequency labelling rule (largest |u/w| = root 2, then largest |E| = root 3) must equal a
    # continuity tracking on a fine grid: at each step the permutation minimising the jump in k.
    f = np.geomspace(0.1, 1e4, 4001)
    if which == 'belt':
        t = load_tyre_yaml(DEFAULT_CONFIG)
        b = t.belt
        eb = 1 + 0.1j
        k = solve_wavenumbers(b.radius_m, b.shear_stiffness_circumferential_n_per_m * eb,
                              t.pressure_pa * b.radius_m * 1.04, t.pressure_pa * b.radius_m,
                              b.axial_stiffness_circumferential_n_per_m * 1.2, b.bending_stiffness_circumferential_n_m
                              * eb, b.mass_per_area_kg_per_m2, b.rotational_inertia_kg, 2 * np.pi * f)
    else:
        t = load_tyre_yaml(TABLE1_CONFIG if which == 'table1' else DEFAULT_CONFIG)
        k = sidewall_wavenumbers(t.sidewall, f)
    perms = list(itertools.permutations(range(3)))
    for i in range(1, f.size):        # loop over frequencies is fine in a test
        jumps = [np.sum(np.abs(k[i, list(p)] - k[i - 1])) for p in perms]
        assert int(np.argmin(jumps)) == 0, f'labels swap at {f[i]:.1f} Hz'


def test_vectorised_equals_per_frequency(table1):
    sw = table1.sidewall
    f = np.array([0.0, 0.1, 5.0, 220.0, 3000.0, 1e4])
    k = sidewall_wavenumbers(sw, f)
    for i, fi in enumerate(f):
        np.testing.assert_array_equal(sidewall_wavenumbers(sw, [fi])[0], k[i])


def test_dominant_belt_wavenumber_between_roots(table1):
    # Section 3.3: the belt wavenumber is greater only than the side-wall's longitudinal root 2.
    f = np.geomspace(500, 3000, 50)
    kb = dominant_belt_wavenumber(table1.belt, table1.pressure_pa, f)
    k = np.abs(sidewall_wavenumbers(table1.sidewall, f))
    assert np.all(kb > k[:, 1]) and np.all(kb < k[:, 0]) and np.all(kb < k[:, 2])
