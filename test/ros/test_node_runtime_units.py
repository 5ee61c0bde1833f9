"""ROS-free parts of the node's run-time behaviour: clipping, non-finite search, gap counting, chunked transfers."""

from __future__ import annotations

import numpy as np
import pytest

from tyre_wave_ros.model import default_tyre
from tyre_wave_ros.model import hubforce as hf
from tyre_wave_ros.ros.runtime import ECHO_LIMIT, SequenceGaps, clip, first_non_finite, quoted


def test_clip_keeps_short_text_and_cuts_long_text_saying_its_length():
    assert clip('front_left') == 'front_left'
    long = 'x' * 8_000_000
    assert clip(long) == 'x' * ECHO_LIMIT + '... (8000000 characters)'
    assert quoted('a' * 300) == repr('a' * ECHO_LIMIT) + '... (300 characters)'
    assert quoted('ab') == "'ab'"


def test_first_non_finite_is_the_smallest_bad_index_over_all_arrays():
    a = np.array([1.0, 2.0, np.inf, 4.0])
    b = np.array([1.0, np.nan, 3.0, 4.0]) + 0j
    assert first_non_finite([a, b]) == 1
    assert first_non_finite([a[:2]]) is None


@pytest.mark.parametrize(('numbers', 'lost'), [
    ([1, 2, 3, 4], 0),
    ([1, 2, 7, 8], 4),                                  # 3..6 dropped by an overflowing history
    ([5, 6, 9], 2),                                     # a late joiner starts anywhere; only later gaps count
    ([1, 2, 3, 1, 2, 3], 0),                            # a second publisher (or a restart) starts again at 1
    ([1, 1, 2, 2, 3, 5, 3, 4], 1),                      # two interleaved publishers, one loses 4
    ([None, 0, 3, None, 4], 0),                         # no numbers from the middleware: nothing counted
])
def test_sequence_gaps_count_missing_numbers_per_publisher(numbers, lost):
    gaps = SequenceGaps()
    for n in numbers:
        gaps.add(n)
    assert gaps.lost == lost


def test_sequence_gaps_track_a_bounded_number_of_streams():
    gaps = SequenceGaps(max_streams=4)
    for _ in range(100):
        gaps.add(1)                                     # a hundred one-shot publishers (send-spectrum runs)
    assert len(gaps._last) == 4 and gaps.lost == 0


def test_chunked_transfer_equals_one_pass():
    tyre = default_tyre().replace(coupling__include_circumferential_term=True)
    f = np.concatenate([[0.0], np.geomspace(1.0, 3000.0, 300)])
    whole = hf.hub_force_transfer(tyre, f)
    chunked = hf.hub_force_transfer(tyre, f, chunk_size=64)
    assert chunked.includes_circumferential
    for name in ('frequency_hz', 'contact_patch', 'free_belt', 'free_acoustic', 'forced_acoustic',
                 'circumferential', 'total'):
        np.testing.assert_allclose(getattr(chunked, name), getattr(whole, name), rtol=1e-12, atol=0, err_msg=name)


@pytest.mark.parametrize('include', [False, True])
def test_spectrum_total_is_the_exact_sum_and_circumferential_only_when_included(include):
    tyre = default_tyre().replace(coupling__include_circumferential_term=include)
    f = np.array([0.0, 40.0, 120.0, 700.0])
    transfer = hf.hub_force_transfer(tyre, f)
    assert np.all(np.abs(transfer.circumferential[1:]) > 0)   # the transfer always reports the term
    s = hf.hub_force_spectrum(transfer, 1e-3 * np.exp(1j * f / 100.0))
    np.testing.assert_array_equal(s.total, s.contact_patch + s.free_belt + s.free_acoustic + s.forced_acoustic
                                  + s.circumferential)
    if include:
        np.testing.assert_allclose(s.circumferential, transfer.circumferential * 1e-3 * np.exp(1j * f / 100.0))
    else:
        np.testing.assert_array_equal(s.circumferential, np.zeros(f.size))


def test_a_non_finite_model_value_is_a_refusal_naming_the_frequency(monkeypatch):
    pytest.importorskip('rclpy')
    from tyre_wave_ros.model import quantities
    from tyre_wave_ros.ros.evaluation import evaluate_checked
    from tyre_wave_ros.ros.runtime import Refused

    def evaluate(name, tyre, f, max_count=None):
        return np.where(f > 150.0, np.nan, 1.0) + 0j, 'N/m'

    monkeypatch.setattr(quantities, 'evaluate', evaluate)
    f = np.array([10.0, 100.0, 200.0])
    refused = evaluate_checked('any', default_tyre(), f)
    assert isinstance(refused, Refused) and 'frequencies_hz[2] = 200.0 Hz' in refused.reason
    values, unit = evaluate_checked('any', default_tyre(), f[:2])
    assert unit == 'N/m' and np.isfinite(values).all()
