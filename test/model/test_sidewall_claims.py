"""The paper's claims about Figs. 3-8 (Section 2.6) on the Table 1 side-wall.

Each test quotes the claim, states its tolerance and why; where the printed
equations cannot give the claim, the test asserts what they do give and the
reason is in docs/sidewall.md ("Discrepancies").
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import argrelmax, argrelmin

from helpers.paths import TABLE1_CONFIG
from tyre_wave_ros.model import load_tyre_yaml
from tyre_wave_ros.model.sidewall import sidewall_stiffness_matrices

F = np.geomspace(1.0, 1e4, 3000)
HIGH = (F >= 1000) & (F <= 3000)


@pytest.fixture(scope='module')
def table1():
    return load_tyre_yaml(TABLE1_CONFIG)


@pytest.fixture(scope='module')
def base(table1):
    return sidewall_stiffness_matrices(table1.sidewall, np.concatenate([[0.0], F]))


def _angle(tyre, phi_s):
    """Side-wall of the same length subtending 2 phi_s, symmetric (phi_1 = phi_2 = pi/2 - phi_s)."""
    return tyre.replace(sidewall__half_angle_rad=phi_s, sidewall__contact_angle_rad=np.pi / 2 - phi_s)


def _first_peak(values, above_hz):
    i = argrelmax(values)[0]
    i = i[F[i] > above_hz]
    return F[i[0]]


def test_fig3_static_vertical_stiffness(base):
    # "Below 220 Hz the side-wall behaves as a static stiffness of about 1.5e6 N/m^2". Model: 1.69e6.
    # "About": 15 %. Flat to 5 % up to 50 Hz (it then falls towards the dip).
    k0 = abs(base.vertical_input[0])
    assert k0 == pytest.approx(1.5e6, rel=0.15)
    low = F <= 50
    assert np.all(np.abs(np.abs(base.vertical_input[1:][low]) / k0 - 1) < 0.05)


def test_fig3_dip_near_220_hz(base):
    # "At 220 Hz a dip occurs". Model: minimum of |K_in| at 242 Hz; 15 % (one reading of a log axis).
    v = np.abs(base.vertical_input[1:])
    band = (F > 100) & (F < 350)
    f_dip = F[band][np.argmin(v[band])]
    assert f_dip == pytest.approx(220, rel=0.15)


def test_fig3_sharp_peaks_from_ring_frequency(base):
    # "a series of sharp peaks, the lowest near 400 Hz, the ring frequency". Model: first transfer
    # peak above 300 Hz at 436 Hz; 20 %.
    assert _first_peak(np.abs(base.vertical_transfer[1:]), 300) == pytest.approx(400, rel=0.2)
    peaks = argrelmax(np.abs(base.vertical_transfer[1:]))[0]
    assert np.sum((F[peaks] > 300) & (F[peaks] < 3000)) >= 3     # "a series"


def test_fig4_horizontal_static_much_lower(base):
    # "The static value [...] is about a twentieth of the vertical value". Model: 1/14.5 (input),
    # 1/8.2 (transfer). Asserted: "much lower", ratio > 10 for the input; the 20 is not reproduced
    # (docs/sidewall.md: it needs phi_1 closer to pi/2 or A_s larger, both contradicting Fig. 2/3).
    ratio = abs(base.vertical_input[0]) / abs(base.horizontal_input[0])
    assert 10 < ratio < 20


def test_fig4_vertical_over_horizontal_high_frequency(base):
    # "stiffer in the vertical direction than the horizontal direction by a factor between two and
    # three" (1-3 kHz). Model: median 2.33.
    r = np.median(np.abs(base.vertical_input[1:][HIGH]) / np.abs(base.horizontal_input[1:][HIGH]))
    assert 2.0 <= r <= 3.0


def test_fig4_paper_equations_are_not_reciprocal(base):
    # PHYSICS_NOTES: the printed formulation is not reciprocal and its horizontal static transfer and
    # input stiffness differ. Asserted so a future "fix" is noticed: K_yz != K_zy by > 50 %, and
    # |K_T,zz| / |K_in,zz| = 1.8 at 0 Hz (not 1).
    k = base.input_n_per_m2[0]
    assert abs(k[0, 1] - k[1, 0]) > 0.5 * max(abs(k[0, 1]), abs(k[1, 0]))
    assert abs(base.horizontal_transfer[0]) / abs(base.horizontal_input[0]) > 1.3


def test_fig5_pressure_raises_static_stiffness_less_than_proportionally(table1):
    # "If the pressure P is raised or lowered by a factor of two the [static] stiffness changes
    # accordingly [...] N_s is proportional to the pressure". Model: x1.62 (1->2 bar), x1.51 (2->4 bar):
    # monotonic but not proportional, because the side-wall stretches (A_s finite).
    k = [abs(sidewall_stiffness_matrices(table1.replace(pressure_pa=p).sidewall, [0.0]).vertical_transfer[0])
         for p in (1e5, 2e5, 4e5)]
    assert k[0] < k[1] < k[2]
    assert 1.3 < k[1] / k[0] < 2.0 and 1.3 < k[2] / k[1] < 2.0


def test_fig5_pressure_proportional_only_for_inextensible_membrane(table1):
    # Exact proportionality holds in the inextensible membrane limit (hand: K ~ N_s = P a_s there).
    # A = 1e11 N/m, S = 1e-4 N_s, R = 1e6: residual 1e-4 (same bound as the membrane test).
    thin = table1.replace(sidewall__axial_stiffness_n_per_m=1e11, sidewall__thickness_m=2 * 0.0955 / 1e3,
                          sidewall__shear_modulus_pa=1e-4 * 19099 / (2 * 0.0955 / 1e3))
    k = [abs(sidewall_stiffness_matrices(thin.replace(pressure_pa=p).sidewall, [0.0]).vertical_transfer[0])
         for p in (2e5, 4e5)]
    assert k[1] / k[0] == pytest.approx(2.0, rel=2e-3)   # S fixed while N doubles: O(S/N) = 1e-4 shift


def test_fig5_pressure_matters_little_above_ring_frequency(table1):
    # "Above the ring frequency at 400 Hz the pressure has little influence". Model: median |K_T| over
    # 1-3 kHz changes by 11 % (1 bar) and 8 % (4 bar) against 2 bar, for 4x in pressure; bound 15 %.
    med = [np.median(np.abs(sidewall_stiffness_matrices(table1.replace(pressure_pa=p).sidewall, F)
                            .vertical_transfer[HIGH])) for p in (1e5, 2e5, 4e5)]
    assert med[0] / med[1] == pytest.approx(1, abs=0.15) and med[2] / med[1] == pytest.approx(1, abs=0.15)


def test_fig6_horizontal_vs_angle(table1):
    # "The angle has little effect on the static transverse stiffness until it softens as the angle
    # approaches 0". Model: |K_T,zz(0)| = 2.1e5, 1.2e5, 7.2e4 for pi/6, pi/3, pi/2 (factor 2.9), and
    # at phi_s -> 0 it STIFFENS (1e8 at 1e-3 rad) because N_s = P a_s = P l_s / (2 phi_s) diverges:
    # a flat side-wall can carry pressure only with infinite tension. The softening is not reproduced.
    k = {p: abs(sidewall_stiffness_matrices(_angle(table1, p).sidewall, [0.0]).horizontal_transfer[0])
         for p in (1e-3, np.pi / 6, np.pi / 3, np.pi / 2)}
    mid = [k[np.pi / 6], k[np.pi / 3], k[np.pi / 2]]
    assert max(mid) / min(mid) < 3.5
    assert k[1e-3] > 100 * k[np.pi / 6]


def test_fig7_vertical_vs_angle(table1):
    # "The side-wall is stiffest when the subtended angle is 0, as it behaves as a plate driven
    # in-plane. The softest value occurs when the side-wall profile is semicircular."; the in-plane
    # stiffness "4.5e6 N/m^2, as seen in Fig. 7": A_s / l_s = 4.7e6 (model 4.72e6, 5 % of 4.5e6);
    # semicircle: "vertical stiffness only three times greater than the horizontal" (model 3.17, 15 %).
    angles = (1e-3, np.pi / 6, np.pi / 3, np.pi / 2)
    ks = [sidewall_stiffness_matrices(_angle(table1, p).sidewall, [0.0]) for p in angles]
    v = [abs(k.vertical_transfer[0]) for k in ks]
    assert all(a > b for a, b in zip(v, v[1:], strict=False))
    assert v[0] == pytest.approx(4.5e6, rel=0.06)
    assert v[-1] / abs(ks[-1].horizontal_transfer[0]) == pytest.approx(3.0, rel=0.15)


def test_fig8_thickness(table1):
    # "apart from a slight increase in static stiffness the main effect of increasing the thickness
    # is to lower the natural frequencies". Holds with the mass per area scaling with thickness
    # (mu_s = 7.7 kg/m^2 x t_s / 7 mm), as PHYSICS_NOTES says; Fig. 8 uses 2, 8, 16 mm.
    first, static = [], []
    for t_mm in (2, 8, 16):
        tt = table1.replace(sidewall__thickness_m=t_mm * 1e-3, sidewall__mass_per_area_kg_per_m2=7.7 * t_mm / 7)
        k = sidewall_stiffness_matrices(tt.sidewall, np.concatenate([[0.0], F]))
        static.append(abs(k.vertical_transfer[0]))
        first.append(_first_peak(np.abs(k.vertical_transfer[1:]), 100))
    assert first[0] > first[1] > first[2]                     # 811, 409, 302 Hz
    assert static[0] < static[1] < static[2] < 1.5 * static[0]   # "slight": +32 % from 2 to 16 mm


def test_fig3_dip_is_a_force_driven_resonance(base):
    # "At 220 Hz a dip occurs corresponding to a resonance of the side-wall if excited by a force":
    # a zero of the input stiffness is a pole of the receptance; Re K_in changes sign there.
    v = base.vertical_input[1:]
    band = (F > 150) & (F < 350)
    i = argrelmin(np.abs(v[band]))[0][0]
    re = v[band].real
    assert re[max(i - 15, 0)] > 0 > re[min(i + 15, re.size - 1)]
