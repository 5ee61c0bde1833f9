"""Test signals for the spectral estimation tests: a sine plus white noise, and its chunked stream."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

#: The PSD check's signal: sampled at 4096 Hz; f0 on bin 256 of a 4096-sample segment (1 Hz bins).
SAMPLE_RATE_HZ = 4096.0
AMPLITUDE_M = 1e-3
F0_HZ = 256.0
PHASE_RAD = 0.7
NOISE_RMS_M = 5e-5
OFFSET_M = 2e-4          # a static deflection; detrend 'constant' removes it
START_NS = 1_767_225_600 * 1_000_000_000


def sine_plus_noise(samples: int, seed: int = 12, amplitude_m: float = AMPLITUDE_M,
                    noise_rms_m: float = NOISE_RMS_M, f0_hz: float = F0_HZ) -> np.ndarray:
    """Return ``a cos(2 pi f0 t + phi) + offset + sigma n(t)``, ``t = i / 4096 Hz``, in m."""
    t = np.arange(samples) / SAMPLE_RATE_HZ
    rng = np.random.default_rng(seed)
    return (amplitude_m * np.cos(2 * np.pi * f0_hz * t + PHASE_RAD) + OFFSET_M
            + noise_rms_m * rng.standard_normal(samples))


def chunks(x: np.ndarray, sizes: tuple[int, ...] = (100, 357, 1000, 1),
           start_ns: int = START_NS) -> Iterator[tuple[int, np.ndarray]]:
    """Yield ``(stamp of the first sample, chunk)`` with chunk sizes cycling through ``sizes``."""
    i = k = 0
    while i < x.size:
        n = sizes[k % len(sizes)]
        yield start_ns + int(round(i * 1e9 / SAMPLE_RATE_HZ)), x[i:i + n]
        i += n
        k += 1


def expected_variance(amplitude_m: float = AMPLITUDE_M, noise_rms_m: float = NOISE_RMS_M) -> float:
    """Return the variance of :func:`sine_plus_noise` in m^2: ``a^2 / 2 + sigma^2``."""
    return amplitude_m ** 2 / 2 + noise_rms_m ** 2


def check_estimate(frequency_hz: np.ndarray, psd: np.ndarray, record_variance: float) -> None:
    """Assert the PSD checks: peak at f0 +-1 bin, Parseval within 2 % of the record's variance."""
    df = frequency_hz[1] - frequency_hz[0]
    peak = frequency_hz[int(np.argmax(psd))]
    assert abs(peak - F0_HZ) <= df, f'PSD peak at {peak} Hz, expected {F0_HZ} +- {df} Hz'
    total = float(np.sum(psd) * df)
    assert abs(total / record_variance - 1) < 0.02, f'sum PSD df = {total}, variance {record_variance}'


def check_amplitude(frequency_hz: np.ndarray, amplitude_m: np.ndarray, stamp_ns: int) -> None:
    """Assert the amplitude spectrum reads A at f0 within 1 %, and the phase at the segment's first sample."""
    k = int(np.argmin(np.abs(frequency_hz - F0_HZ)))
    assert frequency_hz[k] == F0_HZ
    value = complex(amplitude_m[k])
    assert abs(abs(value) / AMPLITUDE_M - 1) < 0.01, abs(value)
    t0 = (stamp_ns - START_NS) * 1e-9
    expected_phase = 2 * np.pi * F0_HZ * t0 + PHASE_RAD
    assert abs(np.angle(value * np.exp(-1j * expected_phase))) < 0.02
