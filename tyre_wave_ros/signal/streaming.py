"""A streaming Welch estimator: chunks of samples in, an estimate every ``hop`` samples out.

Used alike by ``spectrum_estimator_node`` and ``tyre-wave estimate``, so that
a bag processed offline gives what the node publishes.

* The last ``buffer_length = N + (averages - 1) * step`` samples are kept in a
  ring buffer (stored twice, so the newest ``buffer_length`` samples are
  always one contiguous slice: no copy per estimate).
* The first estimate comes when the buffer is full (``averages`` whole
  segments); then one every ``hop`` samples.  Every estimate averages exactly
  ``averages`` segments.
* The Welch average is kept incrementally: each segment is transformed once,
  when it is complete, and its power spectrum stays in a ring of the last
  ``averages`` (:class:`SegmentSpectra`); an estimate transforms only the
  segments that are new since the previous one (``hop / step`` of them when
  ``hop`` is a multiple of the step; all of them otherwise, since the segments
  then start elsewhere).  The newest segment's transform also gives the
  amplitude spectrum: it is the same segment, detrended and windowed alike.
  The estimates are those of :func:`~tyre_wave_ros.signal.spectral.welch_psd`
  over the buffer and :func:`~tyre_wave_ros.signal.spectral.amplitude_spectrum`
  of its newest segment, to rounding.
* A chunk's stamp is the time of its first sample.  A chunk whose stamp is
  off the expected one (previous stamp + previous length / f_s) by more than
  ``gap_tolerance_samples`` sample periods (a gap, an overlap or a jump back),
  or whose ``sample_rate_hz`` differs from the run's, starts a new run: the
  buffer is emptied, and no estimate ever mixes two runs or two rates.
* A bad chunk (empty, non-finite or absurd samples, bad rate, too long) is
  refused with :class:`ChunkError` and leaves the buffer as it was; the
  next good chunk then shows a gap and restarts the run (the refused samples
  are missing from the record).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import SignalError
from .spectral import MAX_BUFFER_SAMPLES, WelchSettings, detrend, window_values

__all__ = ['MAX_ABS_DISPLACEMENT_M', 'MAX_RING_BYTES', 'MAX_SAMPLE_RATE_HZ', 'ChunkError', 'Estimate', 'PushResult',
           'SegmentSpectra', 'StreamingEstimator']

#: Samples beyond +-1 km are refused as absurd (a sensor fault, not a displacement).
MAX_ABS_DISPLACEMENT_M = 1e3
#: Sample rates above 10 MHz are refused.
MAX_SAMPLE_RATE_HZ = 1e7
#: Largest ring of segment power spectra (with its partial sums) kept per stream, bytes: as much as the largest
#: sample buffer, stored twice.  Beyond it (very many averages at a high overlap) each estimate transforms all its
#: segments afresh, as a block at a time, keeping nothing between estimates.
MAX_RING_BYTES = 2 * MAX_BUFFER_SAMPLES * 8
#: Segments transformed together when nothing is kept between estimates (bounds the temporary arrays).
FRESH_BLOCK_SEGMENTS = 256


class ChunkError(SignalError):
    """A chunk of samples is refused; the message names the field and the allowed range."""


@dataclass(frozen=True)
class Estimate:
    """One estimate of the newest ``buffer_length`` samples of a run.

    ``stamp_ns`` is the time of the first sample of the newest segment (the
    phase reference of ``amplitude_m``); ``frequency_hz`` are the bins
    ``k f_s / N``, ``k = 0 .. N // 2``; ``psd_m2_per_hz`` the one-sided Welch
    PSD; ``amplitude_m`` the complex amplitude spectrum of the newest segment
    (:func:`~tyre_wave_ros.signal.spectral.amplitude_spectrum`).
    """

    stamp_ns: int
    sample_rate_hz: float
    frequency_hz: NDArray[np.float64]
    psd_m2_per_hz: NDArray[np.float64]
    averages: int
    amplitude_m: NDArray[np.complex128]


@dataclass(frozen=True)
class PushResult:
    """What one chunk gave: the estimates (oldest first) and, if the chunk started a new run, why."""

    estimates: list[Estimate]
    restart: str | None = None
    restart_kind: str | None = None     # 'gap' or 'rate'


class SegmentSpectra:
    """The power spectra ``|X_k|^2`` of the last ``averages`` segments of a run, transformed once each.

    ``X_k`` is the transform of a segment detrended and windowed as
    :func:`scipy.signal.welch` does it (``docs/signal.md``).  The spectra sit
    in a ring, the segment starting at run sample ``r`` in slot
    ``(r // step) % averages``, so that the ``averages`` segments of one
    estimate fill every slot once.  When the segments of an estimate start a
    whole number ``k`` of steps after those of the previous one, only its
    newest ``k`` segments are new and transformed; otherwise (a hop that is
    not a multiple of the step, or the first estimate of a run) all are.

    Their sum is the root of a binary tree of partial sums over the slots: a
    new segment re-adds only the ``log2(averages)`` nodes above its slot, and
    the sum is always a fresh pairwise sum of the non-negative spectra in the
    ring, with no running subtraction that could drift or cancel (a loud
    segment leaving the ring leaves nothing of itself in the sum).

    Parameters
    ----------
    settings
        Segment length, step, averages, window and detrending.
    max_ring_bytes
        Largest ring kept (tree included); above it nothing is kept and every
        call transforms all the segments, :data:`FRESH_BLOCK_SEGMENTS` at a time.
    """

    def __init__(self, settings: WelchSettings, max_ring_bytes: int = MAX_RING_BYTES) -> None:
        self.settings = settings
        self.segment_length = settings.segment_length
        self.step = settings.step
        self.averages = int(settings.averages)
        self.bins = self.segment_length // 2 + 1
        self._leaves = 1 << (self.averages - 1).bit_length()       # slots rounded up to a power of 2
        self.kept = 2 * self._leaves * self.bins * 8 <= max_ring_bytes
        # tree[1] is the sum, node i holds tree[2 i] + tree[2 i + 1], slot j is leaf tree[leaves + j];
        # the padding leaves stay 0.  Zero pages cost no memory until written.
        self._tree = np.zeros((2 * self._leaves if self.kept else 0, self.bins))
        self._first_start = -1            # run sample of the oldest segment in the ring; -1: the ring is empty
        self._newest = np.zeros(self.bins, dtype=complex)            # X_k of the newest segment in the ring
        self._window: NDArray[np.float64] | None = None
        self.transformed = 0                                         # segments transformed since construction

    @property
    def window(self) -> NDArray[np.float64]:
        """The periodic window of one segment (computed on first use)."""
        if self._window is None:
            self._window = window_values(self.settings.window, self.segment_length)
        return self._window

    def reset(self) -> None:
        """Forget every segment (a new run starts)."""
        self._first_start = -1

    def transform(self, segments_m: NDArray[np.float64]) -> NDArray[np.complex128]:
        """Return ``X_k`` of ``segments_m`` (one segment, or one per row): detrended, windowed, ``rfft``."""
        kind = self.settings.detrend
        if kind == 'constant':
            detrended = segments_m - segments_m.mean(axis=-1, keepdims=True)    # as scipy.signal.detrend
        elif kind == 'linear' and segments_m.ndim == 2:
            # one least-squares fit per segment: a fit of several columns at once differs in the last bits
            detrended = np.array([detrend(row, kind) for row in segments_m])
        elif kind == 'linear':
            detrended = detrend(segments_m, kind)
        else:
            detrended = segments_m
        self.transformed += 1 if segments_m.ndim == 1 else segments_m.shape[0]
        window = self.window if self._window is None else self._window
        spectra: NDArray[np.complex128] = np.fft.rfft(window * detrended, axis=-1)
        return spectra

    @staticmethod
    def _power(spectra: NDArray[np.complex128], out: NDArray[np.float64]) -> None:
        np.multiply(spectra.real, spectra.real, out=out)
        out += spectra.imag * spectra.imag

    def update(self, record_m: NDArray[np.float64],
               first_start: int) -> tuple[NDArray[np.float64], NDArray[np.complex128]]:
        """Return ``(sum of |X_k|^2 over the record's segments, X_k of its newest segment)``.

        Both are views of the ring, valid until the next call.

        Parameters
        ----------
        record_m
            The newest ``buffer_length`` samples of the run, oldest first.
        first_start
            Run sample index of ``record_m[0]`` (>= 0): it says which of the
            record's segments the ring holds already.
        """
        m, step, n = self.averages, self.step, self.segment_length
        if not self.kept:
            return self._fresh(record_m)
        shift, phase = divmod(first_start - self._first_start, step)
        new = m if self._first_start < 0 or phase or not 0 <= shift < m else shift
        if new == 0:                                                 # the same record again
            return self._tree[1], self._newest
        leaves, base = self._leaves, first_start // step
        if new == 1:                                                 # the usual case: hop = step
            self._newest = self.transform(record_m[(m - 1) * step:(m - 1) * step + n])
            slot = (base + m - 1) % m
            self._power(self._newest, self._tree[leaves + slot])
            self._add_up([slot])
        else:
            oldest_new = m - new
            stride = record_m.strides[0]
            segments = np.lib.stride_tricks.as_strided(record_m[oldest_new * step:], shape=(new, n),
                                                       strides=(step * stride, stride), writeable=False)
            spectra = self.transform(segments)
            slots = (base + np.arange(oldest_new, m)) % m
            power = np.empty((new, self.bins))
            self._power(spectra, power)
            self._tree[leaves + slots] = power
            self._add_up(slots.tolist())
            self._newest = spectra[-1]
        self._first_start = first_start
        return self._tree[1], self._newest

    def _add_up(self, changed_slots: list[int]) -> None:
        """Re-add the partial sums above ``changed_slots`` (every level at once when most of them changed)."""
        tree, leaves = self._tree, self._leaves
        if len(changed_slots) * (leaves.bit_length() - 1) >= leaves:
            lo = leaves >> 1
            while lo >= 1:
                np.add(tree[2 * lo:4 * lo:2], tree[2 * lo + 1:4 * lo:2], out=tree[lo:2 * lo])
                lo >>= 1
            return
        if len(changed_slots) == 1:
            i = (leaves + changed_slots[0]) >> 1
            while i >= 1:
                np.add(tree[2 * i], tree[2 * i + 1], out=tree[i])
                i >>= 1
            return
        nodes = {(leaves + j) >> 1 for j in changed_slots}
        while nodes:
            for i in sorted(nodes):
                np.add(tree[2 * i], tree[2 * i + 1], out=tree[i])
            nodes = {i >> 1 for i in nodes if i > 1}

    def _fresh(self, record_m: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.complex128]]:
        """Transform every segment of the record, a block at a time, keeping nothing."""
        m, step, n = self.averages, self.step, self.segment_length
        stride = record_m.strides[0]
        total = np.zeros(self.bins)
        for first in range(0, m, FRESH_BLOCK_SEGMENTS):
            count = min(FRESH_BLOCK_SEGMENTS, m - first)
            segments = np.lib.stride_tricks.as_strided(record_m[first * step:], shape=(count, n),
                                                       strides=(step * stride, stride), writeable=False)
            spectra = self.transform(segments)
            power = np.empty((count, self.bins))
            self._power(spectra, power)
            total += power.sum(axis=0)
        self._newest = spectra[-1].copy()                            # not a view keeping the last block alive
        return total, self._newest


class StreamingEstimator:
    """Ring buffer + Welch, fed chunk by chunk (not thread-safe; one stream per instance).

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
        self._spectra = SegmentSpectra(settings)
        # per sample rate: the bin frequencies and the factor c_k / (f_s sum w^2 averages) of the PSD
        self._scaled_rate_hz: float | None = None
        self._frequency_hz = np.zeros(0)
        self._psd_factor = np.zeros(0)
        self._window_sum = 1.0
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
        self._spectra.reset()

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

    @property
    def segments_transformed(self) -> int:
        """Segments transformed since construction (each once: the Welch average and the amplitude share them)."""
        return self._spectra.transformed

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
        if not np.abs(x).max() <= MAX_ABS_DISPLACEMENT_M:    # also NaN (a NaN maximum compares False)
            i = int(np.argmax(~(np.abs(x) <= MAX_ABS_DISPLACEMENT_M)))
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

    def _scale(self, rate_hz: float) -> None:
        """Set the bin frequencies and the PSD factor for ``rate_hz`` (once per rate)."""
        if rate_hz == self._scaled_rate_hz:
            return
        n = self.settings.segment_length
        window = self._spectra.window
        weight = np.full(n // 2 + 1, 2.0)                  # c_k: a real signal's power at +-f_k on one side
        weight[0] = 1.0
        if n % 2 == 0:
            weight[-1] = 1.0                              # the unpaired Nyquist bin
        self._psd_factor = weight * (1.0 / (rate_hz * float((window * window).sum()))) / self._spectra.averages
        self._frequency_hz = np.asarray(np.fft.rfftfreq(n, 1.0 / rate_hz), dtype=np.float64)
        self._window_sum = float(window.sum())
        self._scaled_rate_hz = rate_hz

    def _estimate(self) -> Estimate:
        rate_hz = self._rate
        assert rate_hz is not None, 'an estimate needs a run'   # push sets the rate before writing a sample
        n = self.settings.segment_length
        power_sum, newest = self._spectra.update(self.latest(), self._filled - self.capacity)
        self._scale(rate_hz)
        psd = power_sum * self._psd_factor
        amplitude: NDArray[np.complex128] = newest / self._window_sum    # as amplitude_spectrum scales it
        amplitude[1:(n + 1) // 2] *= 2.0
        newest_start = self._filled - n
        stamp = self._run_start_ns + int(round(newest_start * 1e9 / rate_hz))
        return Estimate(stamp, rate_hz, self._frequency_hz.copy(), psd, self._spectra.averages, amplitude)
