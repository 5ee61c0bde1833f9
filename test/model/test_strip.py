"""Edge-excited strip (Section 3.1-3.2, Figs. 10-11), belt-wavenumber correction and width average (3.3)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import solve_banded
from scipy.signal import argrelmax

from helpers.paths import DEFAULT_CONFIG, TABLE1_CONFIG
from tyre_wave_ros.model import load_tyre_yaml, quantities
from tyre_wave_ros.model.averaging import gauss_hermite_lengths, sidewall_stiffness, width_averaged_stiffness
from tyre_wave_ros.model.sidewall import sidewall_stiffness_matrices, sidewall_wavenumbers
from tyre_wave_ros.model.strip import (
    belt_wavenumber_modified_stiffness,
    dominant_belt_wavenumber,
    free_shear_wavenumber,
    modified_wavenumber,
    sidewall_circumferential_stiffness,
    strip_shear_stiffness,
)

F = np.geomspace(1.0, 1e4, 3000)


@pytest.fixture(scope='module')
def table1():
    return load_tyre_yaml(TABLE1_CONFIG)


# ---------------------------------------------------------------------------
# Eq. (38a) and its approximations (39)-(42)
# ---------------------------------------------------------------------------

def test_modified_wavenumber_branches():
    k = np.array([10.0 - 0.5j])
    assert modified_wavenumber(k, 0.0) == pytest.approx(k)                          # normal incidence
    assert modified_wavenumber(5.0, 3.0) == pytest.approx(4.0)                      # lossless, below coincidence
    assert modified_wavenumber(3.0, 5.0) == pytest.approx(-4.0j)                    # above: evanescent, Im < 0
    assert np.all(modified_wavenumber(10 * np.exp(-0.05j), np.linspace(0, 30, 31)).imag < 0)


@pytest.mark.parametrize('eta', [0.01, 0.15, 0.5])
@pytest.mark.parametrize('cot', [0.3, 1.0, 2.0])
def test_eq39_with_corrected_bracket_equals_eq38a(eta, cot):
    # Eq. (38c): kbar^2 = (kx^2 + ky^2)/(1 + i eta), kx = ky cot(theta). Eq. (39) with (1 + cot^2) is
    # Eq. (38a) exactly (rounding, 1e-13); the printed (1 + cot)^2 differs by > 1 %.
    ky = 10.0
    kx = ky * cot
    kbar = np.sqrt((kx ** 2 + ky ** 2) / (1 + 1j * eta))
    ref = modified_wavenumber(kbar, kx)
    fixed = ky / np.sqrt(1 + eta ** 2) * np.sqrt(1 - (eta * cot) ** 2 - 1j * eta * (1 + cot ** 2))
    printed = ky / np.sqrt(1 + eta ** 2) * np.sqrt(1 - (eta * cot) ** 2 - 1j * eta * (1 + cot) ** 2)
    assert fixed == pytest.approx(ref, rel=1e-13)
    assert abs(printed - ref) > 0.01 * abs(ref) * eta


def test_eq40_light_damping_expansion():
    # Corrected Eq. (40): ky (1 - i eta (1 + cot^2)/2); error O(eta^2 (1+cot^2)^2) = 4e-6 for eta = 1e-3.
    eta, ky, cot = 1e-3, 10.0, 1.0
    kbar = np.sqrt(ky ** 2 * (1 + cot ** 2) / (1 + 1j * eta))
    ref = modified_wavenumber(kbar, ky * cot)
    assert ky * (1 - 0.5j * eta * (1 + cot ** 2)) == pytest.approx(ref, rel=1e-5)


def test_eq41_coincidence():
    # k = kx: ky_hat = k (1 - i) sqrt(eta / (2 (1 + eta^2))) to O(eta) relative (Eq. 41).
    eta, k = 0.01, 20.0
    ref = modified_wavenumber(k / np.sqrt(1 + 1j * eta), k)
    assert k * (1 - 1j) * np.sqrt(eta / (2 * (1 + eta ** 2))) == pytest.approx(ref, rel=eta)


def test_eq42_far_above_coincidence_corrected():
    # kx >> k: -i kx + (eta + i) k^2 / (2 kx (1 + eta^2)); error O((k/kx)^4) kx = 1e-8 kx at kx = 100 k.
    eta, k, kx = 0.1, 1.0, 100.0
    ref = modified_wavenumber(k / np.sqrt(1 + 1j * eta), kx)
    approx = -1j * kx + (eta + 1j) * k ** 2 / (2 * kx * (1 + eta ** 2))
    assert abs(approx - ref) < 1e-7 * kx
    printed = -1j * kx + eta * (k / kx) ** 2 * kx / (1 + eta ** 2)
    assert abs(printed.real - ref.real) > 0.4 * abs(ref.real)    # the printed real part is twice too big


# ---------------------------------------------------------------------------
# Eq. (48)
# ---------------------------------------------------------------------------

def test_strip_stiffness_closed_forms():
    # Eq. (48a,b) = S ky cot(ky l), S ky / sin(ky l) (rod fixed at the far end), and the static S/l.
    s, ln = 2.1e4 * (1 + 0.15j), 0.1
    ky = np.array([0.0, 1e-6, 3.0 - 0.2j, 40.0 - 5j, -200j])
    k0, kt = strip_shear_stiffness(ky, s, ln)
    x = ky[2:] * ln
    np.testing.assert_allclose(k0[2:], s * ky[2:] / np.tan(x), rtol=1e-12)
    np.testing.assert_allclose(kt[2:], s * ky[2:] / np.sin(x), rtol=1e-12)
    np.testing.assert_allclose(k0[:2], s / ln, rtol=1e-12)
    np.testing.assert_allclose(kt[:2], s / ln, rtol=1e-12)
    assert np.all(np.isfinite(strip_shear_stiffness(np.array([-1e5j]), s, ln)))    # no overflow


def test_strip_stiffness_solves_the_strip_bvp():
    # Independent: u'' + ky^2 u = 0, u(0) = 1, u(l) = 0 by finite differences (2nd order, N = 4000:
    # error ~ (ky h)^2 / 12 ~ 2e-8 relative, bound 1e-6); F0 = -S u'(0), FT = -S u'(l).
    s, ln, ky = 2.1e4, 0.1, 25.0 - 1.5j
    n = 4000
    h = ln / n
    bands = np.zeros((3, n - 1), dtype=complex)
    bands[0, 1:] = 1.0
    bands[1] = -2.0 + (ky * h) ** 2
    bands[2, :-1] = 1.0
    rhs = np.zeros(n - 1, dtype=complex)
    rhs[0] = -1.0
    u = np.concatenate([[1.0], solve_banded((1, 1), bands, rhs), [0.0]])
    # second-order one-sided derivatives with the ODE: u'(0) = (u1 - u0)/h - h/2 u''(0), u'' = -ky^2 u
    du0 = (u[1] - u[0]) / h + h / 2 * ky ** 2 * u[0]
    dul = (u[-1] - u[-2]) / h - h / 2 * ky ** 2 * u[-1]
    k0, kt = strip_shear_stiffness(ky, s, ln)
    assert -s * du0 == pytest.approx(k0, rel=1e-6)
    assert -s * dul == pytest.approx(kt, rel=1e-6)


# ---------------------------------------------------------------------------
# Figs. 10-11 claims
# ---------------------------------------------------------------------------

def _strip(table1, ratio):
    ks = free_shear_wavenumber(table1.sidewall, F)
    return sidewall_circumferential_stiffness(table1.sidewall, F, ratio * ks.real)


def test_fig10_11_simple_stiffness_at_low_frequency(table1):
    # "For frequencies less than 100 Hz [...] a simple stiffness irrespective of the excitation
    # wavenumber": S_s (1 + i eta)/l_s within 1e-3 at 1 Hz for every k_x/k_s, within 10 % below 30 Hz.
    # (At 100 Hz itself the k_x = 0 input stiffness is already 50 % down: the quarter-wave zero of
    # K_0 is at c_s/(4 l_s) = 131 Hz, so the paper's "100 Hz" is generous.)
    s0 = table1.sidewall.shear_stiffness_n_per_m * (1 + 1j * table1.sidewall.loss_factor_shear) / 0.1
    for r in (0.5, 0.7, 1.0, 1.4):
        k0, kt = _strip(table1, r)
        assert k0[0] == pytest.approx(s0, rel=1e-3) and kt[0] == pytest.approx(s0, rel=1e-3)
        low = F < 30
        assert np.all(np.abs(np.abs(k0[low]) / abs(s0) - 1) < 0.1)


def test_fig10_11_resonances_only_below_coincidence(table1):
    # "no resonant behaviour [...] at k_x/k_s = 1 [...] Similar behaviour when k_x/k_s > 1", resonant for
    # 0.5 and 0.7 with "natural frequencies raised" for 0.7 (model first peaks 304 and 367 Hz).
    first = {}
    for r in (0.5, 0.7, 1.0, 1.4):
        k0, kt = _strip(table1, r)
        peaks0, peakst = argrelmax(np.abs(k0))[0], argrelmax(np.abs(kt))[0]
        if r < 1:
            assert peaks0.size >= 3 and peakst.size >= 3
            first[r] = F[peakst[0]]
        else:
            assert peaks0.size == 0 and peakst.size == 0
    assert first[0.7] > first[0.5]
    # the peaks follow sin(Re ky l) = 0 with ky = ks sqrt(1 - r^2): f_1 = c_s / (2 l sqrt(1 - r^2)), 5 %
    cs = np.sqrt(table1.sidewall.shear_stiffness_n_per_m / table1.sidewall.mass_per_area_kg_per_m2)
    for r, f1 in first.items():
        assert f1 == pytest.approx(cs / (2 * 0.1 * np.sqrt(1 - r ** 2)), rel=0.05)


def test_fig11_almost_no_force_transferred_above_coincidence(table1):
    # "almost no force is transferred above the low-frequency stiffness region", "more attenuation"
    # for larger ratios. Model, max over 1-10 kHz / static: 0.33 (1.0), 2e-4 (1.4), vs 7.9 (0.5).
    hi = F > 1000
    ratio = {r: np.abs(_strip(table1, r)[1][hi]).max() / abs(_strip(table1, r)[1][0]) for r in (0.5, 1.0, 1.4)}
    assert ratio[0.5] > 1 > 0.5 > ratio[1.0] > 100 * ratio[1.4]


# ---------------------------------------------------------------------------
# Section 3.3: belt wavenumber and width average
# ---------------------------------------------------------------------------

def test_zero_belt_wavenumber_is_the_plain_model(table1):
    f = np.array([0.0, 50.0, 700.0])
    a = belt_wavenumber_modified_stiffness(table1.sidewall, f, 0.0)
    b = sidewall_stiffness_matrices(table1.sidewall, f)
    np.testing.assert_array_equal(a.input_n_per_m2, b.input_n_per_m2)


def test_small_belt_wavenumber_leaves_static_stiffness(table1):
    # The paper: "below 200 Hz there is no change, as the static stiffness does not involve travelling
    # waves". True when k_x << |k_2| (here k_x = 1 % of |k_2|: change O(1e-4), bound 1e-3). It is NOT
    # true for a k_x comparable to k_2, which is itself ~ omega at low frequency (docs/sidewall.md).
    f = np.geomspace(1, 100, 20)
    kx = 0.01 * np.abs(sidewall_wavenumbers(table1.sidewall, f)[:, 1])
    a = belt_wavenumber_modified_stiffness(table1.sidewall, f, kx).vertical_input
    b = sidewall_stiffness_matrices(table1.sidewall, f).vertical_input
    assert np.max(np.abs(a / b - 1)) < 1e-3


def test_fig12_belt_wavenumber_reduces_transmitted_force(table1):
    # "At higher frequencies there is a substantial reduction in stiffness and hence transmitted force".
    # With the provisional belt wavenumber the median |K_T| over 1-3 kHz drops to 0.75 of the plain value.
    f = F[(F >= 1000) & (F <= 3000)]
    kb = dominant_belt_wavenumber(table1.belt, table1.pressure_pa, f)
    mod = belt_wavenumber_modified_stiffness(table1.sidewall, f, kb).vertical_transfer
    plain = sidewall_stiffness_matrices(table1.sidewall, f).vertical_transfer
    assert np.median(np.abs(mod) / np.abs(plain)) < 0.85


def test_gauss_hermite_width_average():
    # Nodes/weights: weights sum to 1, mean l_s, variance (sigma l_s)^2 exactly (degree <= 2n - 1).
    ln, w = gauss_hermite_lengths(0.1, 0.003, 9)
    assert w.sum() == pytest.approx(1, abs=1e-15)
    assert np.dot(w, ln) == pytest.approx(0.1, rel=1e-14)
    assert np.dot(w, (ln - 0.1) ** 2) == pytest.approx((0.1 * 0.003) ** 2, rel=1e-12)
    assert gauss_hermite_lengths(0.1, 0.0, 9)[0].tolist() == [0.1]


def test_width_average_acts_like_damping(table1):
    # "the effect of the width fluctuation has a similar effect as an increase in damping": peaks of
    # |K| lower after averaging, more so for a larger spread; unchanged below the first resonance.
    f = np.geomspace(200, 5000, 1500)
    plain = np.abs(sidewall_stiffness_matrices(table1.sidewall, f).vertical_transfer)
    avg = {s: np.abs(width_averaged_stiffness(table1.sidewall, f, relative_std=s).vertical_transfer)
           for s in (0.003, 0.03)}
    assert avg[0.003].max() < plain.max() and avg[0.03].max() < avg[0.003].max()
    low = np.abs(width_averaged_stiffness(table1.sidewall, [1.0]).vertical_transfer[0])
    assert low == pytest.approx(abs(sidewall_stiffness_matrices(table1.sidewall, [1.0]).vertical_transfer[0]),
                                rel=1e-4)   # static: changes O(sigma^2) = 1e-5


def test_dispatcher(table1):
    f = np.array([10.0, 500.0])
    kb = dominant_belt_wavenumber(table1.belt, table1.pressure_pa, f)
    sw = table1.sidewall
    np.testing.assert_array_equal(sidewall_stiffness(sw, f).input_n_per_m2,
                                  sidewall_stiffness_matrices(sw, f).input_n_per_m2)
    np.testing.assert_array_equal(sidewall_stiffness(sw, f, 'belt_wavenumber', kb).input_n_per_m2,
                                  belt_wavenumber_modified_stiffness(sw, f, kb).input_n_per_m2)
    np.testing.assert_array_equal(sidewall_stiffness(sw, f, 'belt_wavenumber_averaged', kb).input_n_per_m2,
                                  width_averaged_stiffness(sw, f, kb).input_n_per_m2)
    with pytest.raises(ValueError, match='needs belt_wavenumber_per_m'):
        sidewall_stiffness(sw, f, 'belt_wavenumber')
    with pytest.raises(ValueError, match='not known'):
        sidewall_stiffness(sw, f, 'nope')


def test_circumferential_quantities_static(table1):
    values, unit = quantities.evaluate('sidewall_circumferential_input', table1, [0.0, 1.0])
    assert unit == 'N/m^2'
    s0 = table1.sidewall.shear_stiffness_n_per_m * (1 + 1j * table1.sidewall.loss_factor_shear) / 0.1
    assert values[0] == pytest.approx(s0, rel=1e-14)


@pytest.mark.parametrize(('config', 'max_ratio'), [(TABLE1_CONFIG, 0.9), (DEFAULT_CONFIG, 0.5)])
def test_fig12_with_the_tyre_belt_wavenumber(config, max_ratio):
    """Section 3.3 with the belt model's wavenumber: no change at low frequency, less force transmitted above 1 kHz.

    The belt ring on its side-wall foundation has no travelling wave below its cut-on (about 50 Hz),
    so k_x = 0 there and the static stiffness is exactly unchanged ("below 200 Hz there is no change"
    holds up to the cut-on). Above 1 kHz the median transfer stiffness falls (measured: 0.77x for
    Table 1, 0.15x for the measured tyre); the bounds only require a clear reduction.
    """
    from tyre_wave_ros.model.belt import belt_foundation

    tyre = load_tyre_yaml(config)
    f = np.geomspace(1.0, 3000.0, 400)
    kb = belt_foundation(tyre, f).belt_wavenumber_per_m
    mod = belt_wavenumber_modified_stiffness(tyre.sidewall, f, kb)
    base = sidewall_stiffness_matrices(tyre.sidewall, f)
    low = f < 40.0
    assert np.all(kb[low] == 0.0)
    np.testing.assert_allclose(mod.vertical_input[low], base.vertical_input[low], rtol=1e-12)
    high = f >= 1000.0
    ratio = np.median(np.abs(mod.vertical_transfer[high]) / np.abs(base.vertical_transfer[high]))
    assert ratio < max_ratio
