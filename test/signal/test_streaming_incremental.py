"""The incremental streaming Welch: each segment transformed once, the same estimates as before, no drift.

The reference is the landed estimator (``helpers.streaming_reference``), which
recomputed every segment of the buffer and the amplitude transform for each
estimate, and ``scipy.signal.welch`` itself on each estimate's buffer.

Equality is to rounding: ``rtol = 1e-12``, and for bins at the rounding noise
of their spectrum (below ``1e-12`` of its largest bin: a DC bin the mean
removal has cancelled) ``1e-12`` of that largest bin, since a bin that is
nothing but rounding differs between any two orders of summation; the landed
estimator's own PSD and amplitude spectrum of one segment disagree there too.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.fft
import scipy.signal

from helpers.signal import START_NS, chunks, sine_plus_noise
from helpers.streaming_reference import StreamingEstimatorReference
from tyre_wave_ros.signal import StreamingEstimator, WelchSettings, window_values
from tyre_wave_ros.signal.streaming import SegmentSpectra

RATE_HZ = 4096.0
RTOL = 1e-12


def assert_same_spectrum(actual: np.ndarray, expected: np.ndarray, what: str) -> None:
    """Equal within RTOL, bins below RTOL of the largest compared at RTOL of the largest (module docstring)."""
    np.testing.assert_allclose(actual, expected, rtol=RTOL, atol=RTOL * float(np.max(np.abs(expected))),
                               err_msg=what)


def stream(estimator, x: np.ndarray, sizes: tuple[int, ...] = (100, 357, 1000, 1), start_ns: int = START_NS):
    out = []
    for stamp, chunk in chunks(x, sizes, start_ns):
        out += estimator.push(stamp, RATE_HZ, chunk).estimates
    return out


def assert_same_estimates(new: list, old: list) -> None:
    assert len(new) == len(old) > 0
    for i, (a, b) in enumerate(zip(new, old, strict=True)):
        assert (a.stamp_ns, a.sample_rate_hz, a.averages) == (b.stamp_ns, b.sample_rate_hz, b.averages), i
        np.testing.assert_array_equal(a.frequency_hz, b.frequency_hz)
        assert a.psd_m2_per_hz.dtype == np.float64 and a.amplitude_m.dtype == np.complex128
        assert_same_spectrum(a.psd_m2_per_hz, b.psd_m2_per_hz, f'PSD of estimate {i}')
        assert_same_spectrum(a.amplitude_m, b.amplitude_m, f'amplitude spectrum of estimate {i}')


# (segment_length, overlap, averages, hop, window, detrend): the node's defaults; hop a multiple of the step
# (2 new segments per estimate); hop not a multiple (every segment new each time); hop longer than the buffer;
# one average; an odd segment; linear and no detrending; flat-top and boxcar windows
SETTINGS = [
    (4096, 0.5, 8, 2048, 'hann', 'constant'),
    (256, 0.5, 8, 256, 'hann', 'constant'),
    (64, 0.25, 5, 16, 'flattop', 'none'),
    (128, 0.75, 9, 96, 'blackman', 'linear'),
    (64, 0.5, 4, 1000, 'hamming', 'linear'),
    (100, 0.0, 1, 100, 'boxcar', 'constant'),
    (63, 0.5, 3, 32, 'nuttall', 'constant'),
    (32, 0.9, 40, 3, 'bartlett', 'none'),
]


@pytest.mark.parametrize(('n', 'overlap', 'averages', 'hop', 'window', 'detrend'), SETTINGS)
def test_estimates_equal_the_landed_estimator(n, overlap, averages, hop, window, detrend):
    settings = WelchSettings(segment_length=n, overlap=overlap, averages=averages, window=window, detrend=detrend)
    x = sine_plus_noise(max(12 * settings.buffer_length, 8 * hop))
    new = stream(StreamingEstimator(settings, hop), x)
    old = stream(StreamingEstimatorReference(settings, hop), x)
    assert_same_estimates(new, old)


def test_a_restarted_run_forgets_the_segments_of_the_previous_one():
    settings = WelchSettings(segment_length=256, averages=4)          # step 128, buffer 640
    x = sine_plus_noise(6000)
    y = sine_plus_noise(6000, seed=99, amplitude_m=3e-3)
    new, old = StreamingEstimator(settings, 128), StreamingEstimatorReference(settings, 128)
    results = []
    for est in (new, old):
        out = stream(est, x)
        # a gap: the second record starts 10 s later; then a new rate
        out += stream(est, y, (500,), START_NS + 10**10 + int(x.size * 1e9 / RATE_HZ))
        out += est.push(0, 2 * RATE_HZ, x[:2000]).estimates
        results.append(out)
    assert_same_estimates(*results)
    assert results[0][-1].sample_rate_hz == 2 * RATE_HZ


def test_every_estimate_equals_scipy_welch_of_its_buffer_and_the_amplitude_of_its_newest_segment():
    settings = WelchSettings()
    n, capacity = settings.segment_length, settings.buffer_length
    x = sine_plus_noise(capacity + 20 * 2048)
    estimates = stream(StreamingEstimator(settings, 2048), x)
    w = window_values('hann', n)
    assert len(estimates) == 21
    for i, e in enumerate(estimates):
        record = x[i * 2048:i * 2048 + capacity]
        f, p = scipy.signal.welch(record, RATE_HZ, window=w, nperseg=n, noverlap=n // 2, detrend='constant')
        np.testing.assert_array_equal(e.frequency_hz, f)
        assert_same_spectrum(e.psd_m2_per_hz, p, f'PSD of estimate {i}')
        newest = record[-n:] - record[-n:].mean()
        amplitude = np.fft.rfft(w * newest) / w.sum()
        amplitude[1:n // 2] *= 2
        assert_same_spectrum(e.amplitude_m, amplitude, f'amplitude of estimate {i}')


def _count_transformed_rows(monkeypatch) -> list[int]:
    """Count the rows every real FFT of numpy and scipy.fft transforms (scipy.signal.welch calls scipy.fft)."""
    rows: list[int] = []
    for module in (np.fft, scipy.fft):
        original = module.rfft

        def counting(a, *args, _original=original, **kwargs):
            rows.append(int(np.prod(np.shape(a)[:-1], dtype=int)))
            return _original(a, *args, **kwargs)
        monkeypatch.setattr(module, 'rfft', counting)
    return rows


@pytest.mark.parametrize(('hop', 'new_per_estimate'), [(2048, 1), (4096, 2), (6144, 3)])
def test_each_segment_is_transformed_once_and_shared_with_the_amplitude_spectrum(monkeypatch, hop,
                                                                                 new_per_estimate):
    settings = WelchSettings()                                         # 8 segments of 4096, step 2048
    est = StreamingEstimator(settings, hop)
    x = sine_plus_noise(settings.buffer_length + 10 * hop)
    rows = _count_transformed_rows(monkeypatch)
    first = est.push(START_NS, RATE_HZ, x[:settings.buffer_length]).estimates
    assert len(first) == 1 and sum(rows) == 8                          # the first estimate: all 8 segments
    for k in range(10):
        rows.clear()
        start = settings.buffer_length + k * hop
        stamp = START_NS + round(start * 1e9 / RATE_HZ)
        assert len(est.push(stamp, RATE_HZ, x[start:start + hop]).estimates) == 1
        # only the segments completed since the previous estimate; the amplitude spectrum needs no transform
        assert sum(rows) == new_per_estimate, (k, rows)
    assert est.segments_transformed == 8 + 10 * new_per_estimate


@pytest.mark.long
def test_after_a_hundred_thousand_hops_the_sum_is_still_exact_even_after_a_loud_segment_left():
    """1e5 hops of a ring of 8 segments: the average equals a fresh Welch, also right after a loud burst.

    A running sum that adds the new segment and subtracts the oldest keeps the
    rounding of every burst it has seen: after a burst 1e8 times louder than
    the rest, the quiet estimates would be rounding noise of the burst.
    """
    settings = WelchSettings(segment_length=16, averages=8)            # step 8, buffer 72 samples
    hops = 100_000
    rng = np.random.default_rng(28)
    x = 1e-6 * rng.standard_normal(settings.buffer_length + hops * 8)
    for at in (1_000, 200_000, 799_000):                               # three loud bursts, the last near the end
        x[at:at + 40] += 1e2 * rng.uniform(-1.0, 1.0, 40)
    est = StreamingEstimator(settings, hop=8, max_chunk_samples=x.size)
    estimates = est.push(START_NS, RATE_HZ, x).estimates
    assert len(estimates) == hops + 1
    w = window_values('hann', 16)
    checked = sorted({*range(0, hops + 1, 997), *range(120, 140), *range(99_880, 99_900), hops})
    for i in checked:
        record = x[i * 8:i * 8 + settings.buffer_length]
        _, p = scipy.signal.welch(record, RATE_HZ, window=w, nperseg=16, noverlap=8, detrend='constant')
        assert_same_spectrum(estimates[i].psd_m2_per_hz, p, f'estimate {i} of {hops}')
    assert est.segments_transformed == 8 + hops


def test_nothing_is_kept_when_the_ring_would_outgrow_the_largest_buffer_and_the_sum_is_the_same():
    assert SegmentSpectra(WelchSettings()).kept
    # 4096-sample segments at 95 % overlap, 20 000 averages: over a gigabyte of spectra, so none is kept
    assert not SegmentSpectra(WelchSettings(segment_length=4096, overlap=0.95, averages=20_000)).kept
    settings = WelchSettings(segment_length=32, overlap=0.5, averages=600)
    kept, fresh = SegmentSpectra(settings), SegmentSpectra(settings, max_ring_bytes=0)
    assert kept.kept and not fresh.kept
    x = sine_plus_noise(settings.buffer_length + 5 * 16)
    for k in range(6):
        record = x[k * 16:k * 16 + settings.buffer_length]
        a_sum, a_newest = kept.update(record, k * 16)
        b_sum, b_newest = fresh.update(record, k * 16)
        assert_same_spectrum(a_sum, b_sum, f'sum {k}')
        np.testing.assert_array_equal(a_newest, b_newest)
    assert kept.transformed == 600 + 5 and fresh.transformed == 6 * 600
