"""The streaming estimator before the incremental Welch: the reference of an A/B test and of a benchmark.

A copy of :class:`tyre_wave_ros.signal.streaming.StreamingEstimator` as it was
when every estimate recomputed all segment transforms of the Welch average
(:func:`~tyre_wave_ros.signal.spectral.welch_psd` over the whole buffer) and a
separate transform of the newest segment for the amplitude spectrum
(:func:`~tyre_wave_ros.signal.spectral.amplitude_spectrum`).  The incremental
estimator must give the same estimates to rounding
(``test/signal/test_streaming_incremental.py``).  Not used by the library.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tyre_wave_ros.signal.errors import SignalError
from tyre_wave_ros.signal.spectral import WelchSettings, amplitude_spectrum, welch_psd
from tyre_wave_ros.signal.streaming import MAX_ABS_DISPLACEMENT_M, MAX_SAMPLE_RATE_HZ, ChunkError, Estimate, PushResult

__all__ = ['StreamingEstimatorReference']


class StreamingEstimatorReference:
    """The landed estimator: ring buffer + a fresh Welch and amplitude spectrum per estimate.

    Parameters
    ----------
    settings
        The Welch settings (segment length, overlap, averages, window, detrend).
    hop
        Samples between two estimates, >= 1.
    gap_tolerance_samples
        Largest stamp mismatch, in sample periods, still taken as continuous (> 0).
    max_chunk_samples
        Longest chunk accepted (>= 1).
    """

    def __init__(self, settings: WelchSettings, hop: int = 2048, gap_tolerance_samples: float = 0.5,
                 max_chunk_samples: int = 1 << 20) -> None:
        if isinstance(hop, bool) or not isinstance(hop, (int, np.integer)) or not 1 <= hop <= 1 << 24:
            raise SignalError(f'hop = {hop!r} is not allowed; it must be a whole number from 1 to {1 << 24} samples')
        if not (math.isfinite(gap_tolerance_samples) and 0 < gap_tolerance_samples <= 1e6):
            raise SignalError(f'gap_tolerance_samples = {gap_tolerance_samples!r} is not allowed; it must be in '
                              '(0, 1e6] sample periods')
        if not 1 <= max_chunk_samples <= 1 << 26:
            raise SignalError(f'max_chunk_samples = {max_chunk_samples!r} is not allowed; 1 .. {1 << 26}')
        self.settings = settings
        self.hop = int(hop)
        self.gap_tolerance_samples = float(gap_tolerance_samples)
        self.max_chunk_samples = int(max_chunk_samples)
        self.capacity = settings.buffer_length
        self._buffer = np.zeros(2 * self.capacity)
        self._reset()

    # -- state --
    def _reset(self) -> None:
        self._pos = 0                     # next write index in [0, capacity)
        self._filled = 0                  # samples of the current run so far
        self._next_at = self.capacity     # run sample count at which the next estimate is due
        self._rate: float | None = None
        self._run_start_ns = 0
        self._prev_stamp_ns = 0           # stamp and length of the last chunk accepted
        self._prev_samples = 0

    @property
    def sample_rate_hz(self) -> float | None:
        """Rate of the current run (None before the first chunk)."""
        return self._rate

    @property
    def filled(self) -> int:
        """Samples in the current run so far."""
        return self._filled

    def reset(self) -> None:
        """Forget the current run."""
        self._reset()

    # -- input --
    def check_chunk(self, sample_rate_hz: float, samples_m: ArrayLike) -> tuple[float, NDArray[np.float64]]:
        """Return ``(rate, samples)`` validated; raise :class:`ChunkError` naming the field otherwise."""
        fs = float(sample_rate_hz)
        if not (math.isfinite(fs) and 0 < fs <= MAX_SAMPLE_RATE_HZ):
            raise ChunkError(f'sample_rate_hz = {sample_rate_hz!r} is not allowed; it must be finite, > 0 and '
                             f'<= {MAX_SAMPLE_RATE_HZ:g} Hz')
        x = np.asarray(samples_m, dtype=float).reshape(-1)
        if x.size == 0:
            raise ChunkError('displacement_m is empty; a chunk needs at least one sample')
        if x.size > self.max_chunk_samples:
            raise ChunkError(f'displacement_m has {x.size} samples; at most max_chunk_samples = '
                             f'{self.max_chunk_samples} are accepted per chunk')
        bad = ~(np.abs(x) <= MAX_ABS_DISPLACEMENT_M)         # also NaN
        if bad.any():
            i = int(np.argmax(bad))
            raise ChunkError(f'displacement_m[{i}] = {float(x[i])!r} is not allowed; samples must be finite and '
                             f'within +-{MAX_ABS_DISPLACEMENT_M:g} m')
        return fs, x

    def push(self, stamp_ns: int, sample_rate_hz: float, samples_m: ArrayLike) -> PushResult:
        """Add one chunk (``stamp_ns``: time of its first sample); return the estimates it completes.

        Raises
        ------
        ChunkError
            The chunk is refused (the buffer is unchanged).
        """
        fs, x = self.check_chunk(sample_rate_hz, samples_m)
        restart: str | None = None
        kind: str | None = None
        if self._rate is not None:
            if fs != self._rate:
                restart, kind = (f'sample_rate_hz changed from {self._rate:g} to {fs:g} Hz; buffer restarted',
                                 'rate')
            else:
                # exact integer nanoseconds first: a float of an epoch stamp (1.7e18 ns) is only good to 256 ns
                mismatch = (int(stamp_ns) - self._prev_stamp_ns) * fs * 1e-9 - self._prev_samples   # periods
                if abs(mismatch) > self.gap_tolerance_samples:
                    what = 'a gap' if mismatch > 0 else 'an overlap (stamp earlier than expected)'
                    restart, kind = (f'{what} of {abs(mismatch) / fs:.6g} s ({mismatch:+.4g} samples) in the '
                                     'stream; buffer restarted', 'gap')
            if restart:
                self._reset()
        if self._rate is None:
            self._rate = fs
            self._run_start_ns = int(stamp_ns)
            self._filled = 0
        self._prev_stamp_ns, self._prev_samples = int(stamp_ns), x.size
        estimates: list[Estimate] = []
        i = 0
        while i < x.size:
            take = min(x.size - i, self._next_at - self._filled)
            self._write(x[i:i + take])
            i += take
            self._filled += take
            if self._filled == self._next_at:
                estimates.append(self._estimate())
                self._next_at += self.hop
        return PushResult(estimates, restart, kind)

    def _write(self, values: NDArray[np.float64]) -> None:
        c = self.capacity
        if values.size >= c:
            values = values[-c:]
            self._buffer[:c] = values
            self._buffer[c:] = values
            self._pos = 0
            return
        p, m = self._pos, values.size
        first = min(m, c - p)
        self._buffer[p:p + first] = values[:first]
        self._buffer[p + c:p + c + first] = values[:first]
        rest = m - first
        if rest:
            self._buffer[:rest] = values[first:]
            self._buffer[c:c + rest] = values[first:]
        self._pos = (p + m) % c

    def latest(self) -> NDArray[np.float64]:
        """Return the newest ``capacity`` samples, oldest first (a view; valid once the buffer is full)."""
        return self._buffer[self._pos:self._pos + self.capacity]

    def _estimate(self) -> Estimate:
        rate_hz = self._rate
        assert rate_hz is not None, 'an estimate needs a run'   # push sets the rate before writing a sample
        s = self.settings
        record = self.latest()
        f, psd, averages = welch_psd(record, rate_hz, s)
        _, amplitude = amplitude_spectrum(record[-s.segment_length:], rate_hz, s.window, s.detrend)
        newest_start = self._filled - s.segment_length
        stamp = self._run_start_ns + int(round(newest_start * 1e9 / rate_hz))
        return Estimate(stamp, rate_hz, f, psd, averages, amplitude)
