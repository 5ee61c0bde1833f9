"""The paper's Section 5.2 claims on the belt line mobilities (Figs. 15-17), default tyre.

Each tolerance is stated beside its assertion; the numbers the model gives are
listed in docs/reconstruction_choices.md ("Claims").
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import find_peaks, peak_prominences

from helpers.paths import DEFAULT_CONFIG
from tyre_wave_ros.model import belt as bm
from tyre_wave_ros.model import load_tyre_yaml

TYRE = load_tyre_yaml(DEFAULT_CONFIG)
F = np.arange(1.0, 1201.0, 1.0)


@pytest.fixture(scope='module')
def model():
    found = bm.belt_foundation(TYRE, F)
    return found, bm.belt_line_mobilities(TYRE, F, found)


def _peaks(y):
    idx, _ = find_peaks(np.abs(y))
    return F[idx]


def test_rigid_body_rotation_near_50hz(model):
    # Fig. 17: 'At 50 Hz the belt rigid body rotation mode occurs'; first tangential peak within 10 %.
    _, m = model
    assert _peaks(m.tangential_input)[0] == pytest.approx(50.0, rel=0.10)


def test_n1_translation_near_80hz(model):
    # Figs. 15, 17: 'At 80 Hz the belt rigid body translation mode, n = 1'; within 10 % in both mobilities.
    _, m = model
    assert _peaks(m.radial_input)[0] == pytest.approx(80.0, rel=0.10)
    assert _peaks(m.tangential_input)[1] == pytest.approx(80.0, rel=0.10)


def test_ring_frequency_dip_180_to_200hz(model):
    # Fig. 17: 'the general trend then falls off to a dip at 180 Hz associated with the belt ring frequency';
    # the deepest tangential minimum between 120 and 300 Hz lies in 170-200 Hz.
    _, m = model
    band = (F >= 120) & (F <= 300)
    f_dip = F[band][np.argmin(np.abs(m.tangential_input[band]))]
    assert 170.0 <= f_dip <= 200.0


def test_stiffness_like_below_n1(model):
    # Fig. 15: 'Below this frequency the tyre resists the line force as a stiffness element':
    # Y = i omega / K: phase within 10 deg of +90 deg below 40 Hz (measured 85.8-86.3 deg, the loss
    # angle), and |K| = |i omega / Y| constant within 5 % below 20 Hz (measured 2.9 %; towards the
    # n = 1 resonance at 76 Hz the mass term lowers |K|, by 12 % at 40 Hz, as it must).
    _, m = model
    low = F <= 40
    phase = np.angle(m.radial_input[low], deg=True)
    assert np.all(np.abs(phase - 90.0) < 10.0)
    lower = F <= 20
    stiffness = np.abs(1j * 2 * np.pi * F[lower] / m.radial_input[lower])
    assert np.ptp(stiffness) / stiffness.mean() < 0.05


def test_infinite_belt_like_above_300hz(model):
    # Section 5.2/6: above 300 Hz 'the side-wall and infinite belt behaviour were the main influences';
    # the closed-ring input mobility stays within 20 % of the infinite belt's on the same foundation
    # (measured 0.87-1.12) while below 300 Hz the standing waves depart by more (0.69-1.60).
    found, m = model
    k_r, k_c = found.per_area(TYRE.belt.width_m)
    ring = bm.ring_properties(TYRE.belt, TYRE.sidewall)
    inf = 2j * np.pi * F * bm.ring_forced_response(ring, F, np.array([0.0]), k_r, k_c, infinite=True).w_m[:, 0]
    ratio = np.abs(m.radial_input / inf)
    high, mid = F >= 300, (F >= 100) & (F < 300)
    assert np.all((ratio[high] > 0.8) & (ratio[high] < 1.25))
    assert ratio[mid].max() > 1.25 or ratio[mid].min() < 0.8


def test_transfer_troughs_at_sidewall_stiffness_peaks(model):
    # Fig. 16: the major troughs of the 180 deg transfer above 300 Hz 'are the peaks in side-wall dynamic
    # stiffness'.  Deep troughs (prominence > 1 in ln|Y|, i.e. a factor e) lie within 5 % of a peak of
    # the side-wall radial stiffness on the belt, and every such stiffness peak below 1.2 kHz has one.
    found, m = model
    y = np.abs(m.radial_transfer_180deg)
    idx, _ = find_peaks(-np.log(y))
    prom = peak_prominences(-np.log(y), idx)[0]
    troughs = F[idx[(prom > 1.0) & (F[idx] > 300)]]
    k_peaks = _peaks(found.radial_input)
    k_peaks = k_peaks[k_peaks > 300]
    assert len(troughs) >= 2
    for ft in troughs:
        assert np.min(np.abs(k_peaks - ft)) / ft < 0.05
    for fk in k_peaks:
        assert np.min(np.abs(troughs - fk)) / fk < 0.05


# --- point mobilities (Section 5.3, Figs. 18-19): approximate cross-belt model, docs/belt.md ---

def test_point_mobility_m0_is_line_mobility_over_width(model):
    # With only m = 0 the point mobility is the line mobility divided by the width (exact identity).
    found, m = model
    p0 = bm.belt_point_mobilities(TYRE, F, m_max=0, foundation=found)
    np.testing.assert_allclose(p0.input, m.radial_input / TYRE.belt.width_m, rtol=1e-12)
    np.testing.assert_allclose(p0.transfer_180deg, m.radial_transfer_180deg / TYRE.belt.width_m, rtol=1e-12)


def test_point_mobility_passive_and_symmetric(model):
    found, _ = model
    p = bm.belt_point_mobilities(TYRE, F, foundation=found)
    assert np.all(p.input.real > 0)
    mirrored = bm.belt_point_mobilities(TYRE, F, offset_fraction=-0.1, foundation=found)
    np.testing.assert_allclose(mirrored.input, p.input, rtol=1e-12)      # mirror about the centre line


def test_point_mobility_m0_dominates_below_300hz(model):
    # Fig. 18: 'Below 300 Hz the response is dominated by the m = 0 waves'; above, the cross-belt modes.
    # The model: |Y_point| / |Y_line / b| has median 1.30 below 300 Hz (the m >= 1 modes add their
    # static compliance) and 4.7 above 500 Hz; asserted < 1.5 and > 3.
    found, m = model
    p = bm.belt_point_mobilities(TYRE, F, foundation=found)
    ratio = np.abs(p.input) / (np.abs(m.radial_input) / TYRE.belt.width_m)
    assert np.median(ratio[(F >= 10) & (F < 300)]) < 1.5
    assert np.median(ratio[F >= 500]) > 3.0
