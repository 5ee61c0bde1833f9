"""The ROS-free signal package: roads, bands, Welch and amplitude scalings, streaming, hub-force PSDs.

ISO 8608 roads, third-octave bands, the streaming estimator (gaps, rate
changes, bad chunks) and hub-force PSDs.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.integrate

from helpers.signal import (
    AMPLITUDE_M,
    F0_HZ,
    NOISE_RMS_M,
    SAMPLE_RATE_HZ,
    START_NS,
    check_amplitude,
    check_estimate,
    chunks,
    sine_plus_noise,
)
from tyre_wave_ros.signal import (
    ChunkError,
    SignalError,
    StreamingEstimator,
    WelchSettings,
    amplitude_spectrum,
    band_mean_square,
    hub_force_psd,
    road_psd_spatial,
    road_psd_temporal,
    third_octave_bands,
    welch_psd,
    window_values,
)
from tyre_wave_ros.signal.spectral import WINDOWS, detrend

# ISO 8608:2016 Table 1, geometric mean G_d(n0) at n0 = 0.1 cycles/m, in 1e-6 m^3 (typed from the standard).
ISO8608_TABLE = {'A': 16, 'B': 64, 'C': 256, 'D': 1024, 'E': 4096, 'F': 16384, 'G': 65536, 'H': 262144}


# -- ISO 8608 --
@pytest.mark.parametrize('road_class', sorted(ISO8608_TABLE))
def test_every_class_at_n0_is_the_table_value(road_class):
    assert road_psd_spatial(np.array([0.1]), road_class)[0] == pytest.approx(ISO8608_TABLE[road_class] * 1e-6,
                                                                             rel=1e-15)
    # at speed v the temporal PSD at f = n0 v is G_d(n0) / v
    assert road_psd_temporal(np.array([2.5]), 25.0, road_class.lower())[0] == pytest.approx(
        ISO8608_TABLE[road_class] * 1e-6 / 25.0, rel=1e-14)


def test_class_b_at_36_kmh_and_1_hz_is_6_4e_6():
    assert road_psd_temporal([1.0], 36 / 3.6, 'B')[0] == pytest.approx(6.4e-6, rel=1e-14)


def test_road_psd_slope_and_power_equivalence_in_space_and_time():
    v = 20.0
    # waviness 2: doubling the frequency quarters the PSD; w = 3 divides it by 8
    assert road_psd_temporal([20.0], v, 'C')[0] / road_psd_temporal([10.0], v, 'C')[0] == pytest.approx(0.25)
    assert (road_psd_temporal([20.0], v, 'C', waviness=3)[0] / road_psd_temporal([10.0], v, 'C', waviness=3)[0]
            == pytest.approx(0.125))
    # the power in a band is the same in both descriptions: int G(f) df = int G_d(n) dn over n = f / v
    f1, f2 = 5.0, 50.0
    temporal = scipy.integrate.quad(lambda f: road_psd_temporal([f], v, 'D')[0], f1, f2)[0]
    spatial = scipy.integrate.quad(lambda n: road_psd_spatial([n], 'D')[0], f1 / v, f2 / v)[0]
    assert temporal == pytest.approx(spatial, rel=1e-9)


@pytest.mark.parametrize(('kwargs', 'text'), [
    ({'road_class': 'I'}, "road class 'I'"),
    ({'road_class': 'B', 'speed': 0.0}, 'speed_m_per_s = 0.0'),
    ({'road_class': 'B', 'speed': float('nan')}, 'speed_m_per_s = nan'),
    ({'road_class': 'B', 'f': [1.0, 0.0]}, 'frequency_hz[1] = 0.0'),
    ({'road_class': 'B', 'f': []}, 'frequency_hz is empty'),
    ({'road_class': 'B', 'waviness': -1.0}, 'waviness = -1.0'),
])
def test_road_psd_bad_input_names_the_argument(kwargs, text):
    with pytest.raises(SignalError, match=text.replace('[', r'\[').replace(']', r'\]')):
        road_psd_temporal(kwargs.get('f', [1.0]), kwargs.get('speed', 10.0), kwargs['road_class'],
                          waviness=kwargs.get('waviness', 2.0))


def test_road_psd_takes_exactly_one_of_a_class_and_gd_n0():
    np.testing.assert_array_equal(road_psd_spatial([0.2], gd_n0_m3=64e-6), road_psd_spatial([0.2], 'B'))
    for kwargs in ({}, {'road_class': 'B', 'gd_n0_m3': 64e-6}):
        with pytest.raises(SignalError, match='give exactly one of road_class and gd_n0_m3'):
            road_psd_spatial([0.2], **kwargs)
    with pytest.raises(SignalError, match='gd_n0_m3 = 0.0 is not allowed'):
        road_psd_spatial([0.2], gd_n0_m3=0.0)


# -- bands --
def test_default_bands_are_the_23_of_20_hz_to_3150_hz_iec_61260_base_10():
    b = third_octave_bands()
    assert b.nominal[0] == '20' and b.nominal[-1] == '3150' and len(b.nominal) == 23
    i = b.nominal.index('1000')
    assert b.centre_hz[i] == 1000.0
    np.testing.assert_allclose(b.upper_hz[:-1], b.lower_hz[1:], rtol=1e-12)        # contiguous
    np.testing.assert_allclose(b.upper_hz / b.lower_hz, 10 ** 0.1, rtol=1e-12)      # a tenth of a decade
    # the nominal labels round the exact centres (IEC 61260-1 Annex E: within about 1.3 %)
    np.testing.assert_allclose([float(n) for n in b.nominal], b.centre_hz, rtol=0.013)
    assert b.lower_hz[0] == pytest.approx(17.78, abs=0.01) and b.upper_hz[-1] == pytest.approx(3548, abs=1)
    full = third_octave_bands('10', '20000')
    assert len(full.nominal) == 34 and full.centre_hz[0] == pytest.approx(10.0)
    with pytest.raises(SignalError, match='nominal frequencies'):
        third_octave_bands('21', '3150')


def test_band_mean_square_of_a_white_psd_is_psd_times_bandwidth():
    f = np.arange(0, 4001, 0.25)
    b = third_octave_bands()
    ms = band_mean_square(f, np.full(f.size, 3.0), b)
    np.testing.assert_allclose(ms, 3.0 * (b.upper_hz - b.lower_hz), rtol=0.03)   # bins 0.25 Hz, 20 Hz band 4.6 Hz
    coarse = band_mean_square(np.array([100.0, 1000.0]), np.array([1.0, 1.0]), b)
    assert np.isnan(coarse[0])                           # a band without bins is NaN, not 0
    partial = band_mean_square(np.arange(0.0, 2048.5, 1.0), np.ones(2049), b)
    assert np.isfinite(partial[b.nominal.index('1600')]) and np.isnan(partial[b.nominal.index('2000')])


# -- windows and detrending: numpy here, scipy.signal as the independent reference --
@pytest.mark.parametrize('name', WINDOWS)
def test_every_window_is_scipys_periodic_window(name):
    """window_values is computed without scipy.signal; it equals get_window(name, N, fftbins=True) exactly."""
    import scipy.signal

    for n in (1, 2, 3, 8, 9, 63, 64, 100, 1000, 4096, 4097, 1 << 16):
        np.testing.assert_array_equal(window_values(name, n), scipy.signal.get_window(name, n, fftbins=True),
                                      err_msg=f'{name} of {n} samples')


@pytest.mark.parametrize('kind', ['constant', 'linear'])
def test_detrend_removes_what_scipy_removes(kind):
    """Mean or least-squares line per row, as scipy.signal.detrend; to rounding (1e-14 of the record's scale)."""
    import scipy.signal

    rng = np.random.default_rng(3)
    for shape in [(8,), (1000,), (5, 64), (3, 4097)]:
        n = shape[-1]
        x = 1e-3 * rng.standard_normal(shape) + 5e-3 * np.arange(n) / n + 2e-3
        np.testing.assert_allclose(detrend(x, kind), scipy.signal.detrend(x, type=kind, axis=-1), rtol=0,
                                   atol=1e-14 * float(np.max(np.abs(x))), err_msg=str(shape))
    line = 4e-3 * np.arange(50) / 50 - 1e-3                     # a line leaves nothing; a constant leaves a line
    assert np.max(np.abs(detrend(line, 'linear'))) < 1e-17
    assert np.max(np.abs(detrend(line, 'constant'))) == pytest.approx(2e-3, rel=0.05)


# -- scalings --
def test_amplitude_spectrum_reads_a_and_phase_of_a_pure_sine_with_the_coherent_gain_accounted_for():
    n = 4096
    t = np.arange(n) / SAMPLE_RATE_HZ
    x = AMPLITUDE_M * np.cos(2 * np.pi * F0_HZ * t + 0.7)
    for window in ('hann', 'blackman', 'boxcar', 'flattop'):
        f, a = amplitude_spectrum(x, SAMPLE_RATE_HZ, window, 'none')
        k = int(F0_HZ * n / SAMPLE_RATE_HZ)
        assert f[k] == F0_HZ
        assert a[k] == pytest.approx(AMPLITUDE_M * np.exp(0.7j), rel=1e-9), window
    w = window_values('hann', n)
    assert w.mean() == pytest.approx(0.5)               # Hann's coherent gain: dividing by N would read A / 2
    assert 2 * abs(np.fft.rfft(w * x)[k]) / n == pytest.approx(AMPLITUDE_M / 2, rel=1e-9)


def test_welch_psd_parseval_and_peak_for_sine_plus_noise():
    x = sine_plus_noise(20 * 4096)
    f, p, averages = welch_psd(x, SAMPLE_RATE_HZ, WelchSettings(averages=1))
    assert averages == 39                                # every whole segment: 1 + (n - N) / step
    check_estimate(f, p, float(np.var(x)))
    # white noise alone: a flat PSD of sigma^2 / (f_s / 2) on average
    noise = np.random.default_rng(3).standard_normal(64 * 4096) * NOISE_RMS_M
    f, p, _ = welch_psd(noise, SAMPLE_RATE_HZ)
    assert np.mean(p[1:-1]) == pytest.approx(NOISE_RMS_M ** 2 / (SAMPLE_RATE_HZ / 2), rel=0.01)


# -- streaming --
def _stream(x, sizes=(100, 357, 1000, 1), **kwargs):
    est = StreamingEstimator(WelchSettings(**kwargs), hop=2048)
    out = []
    for stamp, chunk in chunks(x, sizes):
        result = est.push(stamp, SAMPLE_RATE_HZ, chunk)
        assert result.restart is None
        out += result.estimates
    return est, out


def test_streamed_sine_plus_noise_meets_the_psd_checks_and_equals_the_offline_welch():
    x = sine_plus_noise(12 * 4096)
    est, estimates = _stream(x)
    s = est.settings
    assert s.buffer_length == 4096 + 7 * 2048
    assert len(estimates) == 1 + (x.size - s.buffer_length) // 2048
    for i, e in enumerate(estimates):
        end = s.buffer_length + i * 2048
        record = x[end - s.buffer_length:end]
        assert e.averages == 8
        assert e.stamp_ns == START_NS + round((end - 4096) * 1e9 / SAMPLE_RATE_HZ)
        f, p, _ = welch_psd(record, SAMPLE_RATE_HZ, s)
        np.testing.assert_allclose(e.psd_m2_per_hz, p, rtol=1e-12, atol=0)
        check_estimate(e.frequency_hz, e.psd_m2_per_hz, float(np.var(record)))
        check_amplitude(e.frequency_hz, e.amplitude_m, e.stamp_ns)


def test_chunk_sizes_do_not_change_the_estimates():
    x = sine_plus_noise(7 * 4096)
    _, a = _stream(x, (1,))
    _, b = _stream(x, (4096 * 7,))
    _, c = _stream(x, (333, 2048))
    assert len(a) == len(b) == len(c) > 0
    for ea, eb, ec in zip(a, b, c, strict=True):
        assert ea.stamp_ns == eb.stamp_ns == ec.stamp_ns
        np.testing.assert_allclose(eb.psd_m2_per_hz, ea.psd_m2_per_hz, rtol=1e-12)
        np.testing.assert_allclose(ec.amplitude_m, ea.amplitude_m, rtol=1e-12, atol=1e-20)


def test_a_gap_or_a_rate_change_restarts_the_buffer_and_no_estimate_mixes_runs():
    settings = WelchSettings(segment_length=256, averages=2)          # buffer 384 samples
    est = StreamingEstimator(settings, hop=64)
    period = 1e9 / SAMPLE_RATE_HZ
    x = np.ones(400)
    assert len(est.push(0, SAMPLE_RATE_HZ, x).estimates) == 1           # full at 384: one estimate
    # a gap of 10 samples
    r = est.push(int(410 * period), SAMPLE_RATE_HZ, x[:383])
    assert r.restart_kind == 'gap' and 'gap' in r.restart and not r.estimates
    assert est.filled == 383
    r = est.push(int(round((410 + 383) * period)), SAMPLE_RATE_HZ, x[:1])
    assert r.restart is None and len(r.estimates) == 1                   # 384 samples of the new run
    # jitter below half a sample is continuous; a jump back is an overlap
    r = est.push(int(round((410 + 384) * period + 0.3 * period)), SAMPLE_RATE_HZ, x[:1])
    assert r.restart is None
    r = est.push(int(round((410 + 385) * period - 5 * period)), SAMPLE_RATE_HZ, x[:1])
    assert r.restart_kind == 'gap' and 'overlap' in r.restart
    # a new rate
    r = est.push(0, 2 * SAMPLE_RATE_HZ, x)
    assert r.restart_kind == 'rate' and '4096 to 8192 Hz' in r.restart
    assert est.sample_rate_hz == 2 * SAMPLE_RATE_HZ and len(r.estimates) == 1
    assert r.estimates[0].sample_rate_hz == 2 * SAMPLE_RATE_HZ
    assert r.estimates[0].frequency_hz[1] == pytest.approx(2 * SAMPLE_RATE_HZ / 256)


@pytest.mark.parametrize(('rate', 'samples', 'text'), [
    (SAMPLE_RATE_HZ, [0.0, float('nan'), 0.0], r'displacement_m\[1\] = nan'),
    (SAMPLE_RATE_HZ, [0.0, float('inf')], r'displacement_m\[1\] = inf'),
    (SAMPLE_RATE_HZ, [1e9], r'within \+-1000 m'),
    (SAMPLE_RATE_HZ, [], 'displacement_m is empty'),
    (0.0, [1.0], 'sample_rate_hz = 0.0'),
    (-4096.0, [1.0], 'sample_rate_hz = -4096.0'),
    (float('nan'), [1.0], 'sample_rate_hz = nan'),
    (SAMPLE_RATE_HZ, np.zeros(20_000), 'at most max_chunk_samples = 10000'),
])
def test_a_bad_chunk_is_refused_and_leaves_the_buffer_unchanged(rate, samples, text):
    est = StreamingEstimator(WelchSettings(segment_length=64, averages=1), hop=16, max_chunk_samples=10_000)
    est.push(0, SAMPLE_RATE_HZ, np.ones(50))
    before = est.latest().copy()
    with pytest.raises(ChunkError, match=text):
        est.push(int(round(50e9 / SAMPLE_RATE_HZ)), rate, np.asarray(samples, dtype=float))
    assert est.filled == 50 and est.sample_rate_hz == SAMPLE_RATE_HZ
    np.testing.assert_array_equal(est.latest(), before)
    # the refused samples are missing: a later chunk shows the gap (unless the refused one was empty)
    r = est.push(int(round((50 + len(samples)) * 1e9 / SAMPLE_RATE_HZ)), SAMPLE_RATE_HZ, np.ones(20))
    assert (r.restart_kind == 'gap') == (len(samples) > 0)


@pytest.mark.parametrize(('kwargs', 'text'), [
    ({'segment_length': 0}, 'segment_length = 0'),
    ({'segment_length': 1 << 30}, 'segment_length = 1073741824'),
    ({'segment_length': 4096.5}, 'segment_length = 4096.5'),
    ({'overlap': 1.0}, 'overlap = 1.0'),
    ({'overlap': -0.1}, 'overlap = -0.1'),
    ({'averages': 0}, 'averages = 0'),
    ({'window': 'kaiser'}, "window = 'kaiser'"),
    ({'detrend': 'quadratic'}, "detrend = 'quadratic'"),
    ({'segment_length': 1 << 20, 'averages': 64}, 'needs a buffer of'),
])
def test_absurd_settings_are_refused_with_the_field_and_range(kwargs, text):
    with pytest.raises(SignalError, match=text):
        WelchSettings(**kwargs)


def test_gap_detection_is_exact_at_epoch_stamps_and_high_rates():
    # 10 MHz at an epoch stamp: a float of the stamp is good to 256 ns, the tolerance is 50 ns
    est = StreamingEstimator(WelchSettings(segment_length=64, averages=1), hop=64)
    rate = 1e7
    for k in range(200):
        r = est.push(START_NS + k * 1_000, rate, np.ones(10))                   # 10 samples = 1 us per chunk
        assert r.restart is None, (k, r.restart)
    r = est.push(START_NS + 200 * 1_000 + 100, rate, np.ones(10))               # 100 ns = 1 sample late
    assert r.restart_kind == 'gap'


def test_hop_and_tolerance_are_checked():
    with pytest.raises(SignalError, match='hop = 0'):
        StreamingEstimator(WelchSettings(), hop=0)
    with pytest.raises(SignalError, match='gap_tolerance_samples = 0'):
        StreamingEstimator(WelchSettings(), gap_tolerance_samples=0.0)


# -- hub-force PSD --
def test_hub_force_psd_is_transfer_modulus_squared_times_psd_and_components_do_not_add_up():
    from tyre_wave_ros.model import default_tyre
    from tyre_wave_ros.model.hubforce import hub_force_transfer

    f = np.array([10.0, 80.0, 228.0, 400.0, 1000.0])
    s = np.array([1e-6, 2e-7, 3e-8, 1e-9, 0.0])
    h = hub_force_transfer(default_tyre(), f)
    out = hub_force_psd(h, s)
    np.testing.assert_allclose(out['total'], np.abs(h.total) ** 2 * s, rtol=1e-14)
    parts = sum(out[c] for c in ('contact_patch', 'free_belt', 'free_acoustic', 'forced_acoustic',
                                 'circumferential'))
    assert not np.allclose(parts[:4], out['total'][:4], rtol=0.01)          # the cross terms are missing
    with pytest.raises(SignalError, match='not finite'):
        hub_force_psd(h, np.full(5, 1e300))
