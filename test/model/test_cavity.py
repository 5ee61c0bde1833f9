"""Air cavity (Appendix A): cross-section derivative, sound speed, free and forced acoustic waves."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate

from helpers.paths import DEFAULT_CONFIG
from tyre_wave_ros.model import cavity, load_tyre_yaml

TYRE = load_tyre_yaml(DEFAULT_CONFIG)


@pytest.mark.parametrize('phi', [0.2, 0.68, 1.2])
def test_area_derivative_matches_finite_difference(phi):
    # dA/dw of A.4 against a central difference of A(phi)/w_s(phi) at constant l_s; h**2 error ~1e-10.
    ls, b, h = 0.1, 0.18, 1e-5
    area = cavity.cross_section_area(ls, np.array([phi - h, phi + h]), b)
    w_s = ls * np.sin([phi - h, phi + h]) / np.array([phi - h, phi + h])
    numeric = (area[1] - area[0]) / (w_s[1] - w_s[0])
    assert cavity.cross_section_area_derivative(ls, phi, b) == pytest.approx(numeric, rel=1e-7)


def test_area_flat_sidewall_limit():
    # phi_s -> 0: nearly straight side-walls; two shallow segments of area l_s**2 phi/6 each
    # (a_s**2 (2 phi)**3 / 12) and a rectangle of height l_s (1 - phi**2/6).
    phi = 1e-4
    expected = 0.1 ** 2 * phi / 3 + 0.1 * (1 - phi ** 2 / 6) * 0.18
    assert float(cavity.cross_section_area(0.1, phi, 0.18)) == pytest.approx(expected, rel=1e-9)


def test_sound_speed_absolute_and_gauge():
    air = cavity.cavity_air(TYRE)
    c_hand = np.sqrt(1.4 * 287.05 * 293.15)            # 343.2 m/s: gamma R T
    assert air.sound_speed_m_per_s == pytest.approx(c_hand, rel=1e-12)
    gauge = cavity.cavity_air(TYRE.replace(cavity__pressure_reference='gauge'))
    p_g, p_abs = TYRE.pressure_pa, TYRE.pressure_pa + 101325.0
    assert gauge.sound_speed_m_per_s == pytest.approx(c_hand * np.sqrt(p_g / p_abs), rel=1e-12)
    k = air.wavenumber(np.array([100.0]))
    assert k.imag[0] < 0 and k.real[0] == pytest.approx(2 * np.pi * 100 / c_hand, rel=1e-3)


def _corrected_ua(kappa, theta, ua0=1.0):
    alpha2 = np.exp(-2j * kappa * np.pi)
    return ua0 / (1 - alpha2) * (np.exp(-1j * kappa * theta) - alpha2 * np.exp(1j * kappa * theta))


def test_a14_sign_corrected():
    # A.11 gives u_ab = -alpha**2 u_aa: the corrected A.14 meets u_a(0) = u_a0 and u_a(pi a_a) = 0;
    # the printed '+' sign would not vanish at the far side.
    kappa = 0.7 - 0.01j
    assert abs(_corrected_ua(kappa, 0.0) - 1.0) < 1e-12
    assert abs(_corrected_ua(kappa, np.pi)) < 1e-12
    alpha2 = np.exp(-2j * kappa * np.pi)
    printed = (np.exp(-1j * kappa * np.pi) + alpha2 * np.exp(1j * kappa * np.pi)) / (1 - alpha2)
    assert abs(printed) > 0.1


@pytest.mark.parametrize('kappa', [0.3 - 0.01j, 0.98 - 0.02j, 2.4 - 0.05j])
def test_a18_integral_by_quadrature(kappa):
    alpha2 = np.exp(-2j * kappa * np.pi)

    def g(t):
        return (np.exp(-1j * kappa * t) + alpha2 * np.exp(1j * kappa * t)) * np.cos(t)
    re = integrate.quad(lambda t: g(t).real, 0, np.pi, epsabs=1e-13)[0]
    im = integrate.quad(lambda t: g(t).imag, 0, np.pi, epsabs=1e-13)[0]
    closed = 1j * kappa * (1 - alpha2) / (1 - kappa ** 2)        # A.18
    assert abs(re + 1j * im - closed) < 1e-10 * max(1.0, abs(closed))


def test_a19_by_pressure_integration():
    # F_a = 2 a_a b int_0^pi p(theta) cos(theta) d theta with p from A.15 on the corrected A.14 and u_a0 of A.12.
    f = np.array([150.0, 260.0])
    air = cavity.cavity_air(TYRE)
    a_a, b, l_ct = air.acoustic_radius_m, TYRE.belt.width_m, TYRE.contact.length_m
    frac = cavity.fractional_area_derivative(TYRE)
    ua0 = l_ct * frac / 2.0                                       # A.12 per w_0
    theta = np.linspace(0.0, np.pi, 20001)
    for i, k_a in enumerate(air.wavenumber(f)):
        kappa = k_a * a_a
        dua = np.gradient(_corrected_ua(kappa, theta, ua0), theta) / a_a
        p = -air.bulk_modulus_pa * dua                            # A.15
        force = 2 * a_a * b * integrate.simpson(p * np.cos(theta), x=theta)
        # 1e-5: gradient's O(h**2) error at the two end points dominates
        assert force == pytest.approx(cavity.free_acoustic_hub_force(TYRE, f)[i], rel=1e-5)


def test_free_acoustic_peak_fixed_by_geometry():
    # Paper: 'the acoustic frequency is only a matter of geometry and must appear at 230 Hz'.
    f = np.linspace(150.0, 320.0, 3401)
    peaks = []
    for p in (1.0e5, 2.0e5, 3.0e5):
        tyre = TYRE.replace(pressure_pa=p)
        peaks.append(f[np.argmax(np.abs(cavity.free_acoustic_hub_force(tyre, f)))])
    f_geom = cavity.cavity_air(TYRE).sound_speed_m_per_s / (2 * np.pi * TYRE.acoustic_radius_m)
    assert f_geom == pytest.approx(227.6, abs=0.1)
    # damping 0.04 moves the |.| peak by < 0.1 %; grid 0.05 Hz
    for fp in peaks:
        assert fp == pytest.approx(f_geom, rel=2e-3)
    assert peaks[0] == pytest.approx(230.0, rel=0.02)            # paper's value within 2 %
    gauge = TYRE.replace(cavity__pressure_reference='gauge')
    fg = f[np.argmax(np.abs(cavity.free_acoustic_hub_force(gauge, f)))]
    assert fg < 200.0                                             # gauge reading moves it to ~186 Hz


def test_forced_acoustic_stiffness_limits():
    f = np.array([100.0])
    air = cavity.cavity_air(TYRE)
    bd = TYRE.belt.width_m * cavity.fractional_area_derivative(TYRE)
    # k_p -> 0: uniform compression gamma P b dA/(A dw); k_p >> k_a: ~0
    k0 = cavity.forced_acoustic_stiffness(TYRE, f, np.array([[1e-9]]))
    assert k0[0, 0] == pytest.approx(air.bulk_modulus_pa * bd, rel=1e-9)
    assert abs(cavity.forced_acoustic_stiffness(TYRE, f, np.array([[1e3]]))[0, 0]) < 1e-3 * abs(k0[0, 0])


def test_forced_acoustic_from_full_pressure():
    # Solve A.8 for u_a with w = exp(-i k c), then p = -gamma P (w dA/(A dw) + du_a/dc) (A.5-A.6).
    f = np.array([80.0])
    air = cavity.cavity_air(TYRE)
    k_a = air.wavenumber(f)[0]
    frac = cavity.fractional_area_derivative(TYRE)
    k_p = 3.0 - 0.2j
    # A.8: -i k frac = -(-k**2) u + (-k_a**2) u  ->  u (k_a**2 - k**2) = i k frac
    u = 1j * k_p * frac / (k_a ** 2 - k_p ** 2)
    p = -air.bulk_modulus_pa * (frac + (-1j * k_p) * u)
    expected = -p * TYRE.belt.width_m
    assert cavity.forced_acoustic_stiffness(TYRE, f, np.array([[k_p]]))[0, 0] == pytest.approx(expected, rel=1e-12)
