"""Welch PSD and windowed amplitude spectra of displacement records (scipy.signal), with their scalings.

Conventions (derived in ``docs/signal.md``): a record ``x_n = x(n / f_s)`` in
metres, a segment of ``N`` samples, a window ``w_n`` (periodic, as
``scipy.signal.get_window(name, N)`` returns it), ``X_k = sum_n w_n x_n
exp(-2 pi i k n / N)`` (``numpy.fft.rfft``), bin spacing ``df = f_s / N``.

* **PSD** (one-sided, m^2/Hz, ``scipy.signal.welch(..., scaling='density')``):
  ``P_k = c_k |X_k|^2 / (f_s sum_n w_n^2)`` with ``c_k = 2`` except ``c = 1``
  at DC and at the Nyquist bin (even ``N``), averaged over the segments.  By
  Parseval, ``sum_k P_k df = sum_n w_n^2 x_n^2 / sum_n w_n^2``: the
  window-weighted mean square of the (detrended) record, which is its variance
  for a stationary record.
* **Amplitude spectrum** (complex, m): ``A_k = c_k X_k / sum_n w_n``.  A sine
  ``a cos(2 pi f_0 t + phi)`` with ``f_0`` on bin ``k_0`` gives
  ``X_k0 = a e^{i phi} sum_n w_n / 2``, so ``A_k0 = a e^{i phi}``: the complex
  amplitude of the time convention ``x(t) = Re{A e^{+i omega t}}``, ``t``
  counted from the first sample of the segment.  ``sum_n w_n / N`` is the
  window's coherent gain (0.5 for Hann); dividing by ``sum_n w_n`` instead of
  ``N`` is what accounts for it.  Off a bin centre the reading is low by the
  window's scalloping loss (Hann: up to 15 %, 1.42 dB; ``flattop``: < 0.1 %).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import SignalError

__all__ = [
    'DETRENDS',
    'MAX_BUFFER_SAMPLES',
    'WINDOWS',
    'WelchSettings',
    'amplitude_spectrum',
    'detrend',
    'window_values',
    'welch_psd',
]

#: Windows accepted by name (scipy.signal.get_window names without parameters).
WINDOWS = ('hann', 'hamming', 'blackman', 'blackmanharris', 'nuttall', 'flattop', 'boxcar', 'bartlett')
#: Detrending of each segment before the transform: remove the mean, a least-squares line, or nothing.
DETRENDS = ('constant', 'linear', 'none')
#: Largest ``segment_length + (averages - 1) * step`` accepted (samples; 32 MiB of float64 per buffer).
MAX_BUFFER_SAMPLES = 1 << 22
MIN_SEGMENT_LENGTH = 8


@dataclass(frozen=True)
class WelchSettings:
    """How a Welch estimate is made; validated at construction.

    Attributes
    ----------
    segment_length
        ``N``, samples per segment, 8 .. 2**22 (the bin spacing is ``f_s / N``).
    overlap
        Fraction of a segment shared with the next one, in [0, 0.95].
    averages
        Segments averaged per estimate, 1 .. 65536.
    window
        One of :data:`WINDOWS`.
    detrend
        One of :data:`DETRENDS`, applied to each segment.
    """

    segment_length: int = 4096
    overlap: float = 0.5
    averages: int = 8
    window: str = 'hann'
    detrend: str = 'constant'

    def __post_init__(self) -> None:
        """Check every field and that the buffer stays below :data:`MAX_BUFFER_SAMPLES`."""
        n = self.segment_length
        integer = isinstance(n, (int, np.integer)) and not isinstance(n, bool)
        if not integer or not MIN_SEGMENT_LENGTH <= n <= MAX_BUFFER_SAMPLES:
            raise SignalError(f'segment_length = {n!r} is not allowed; it must be a whole number from '
                              f'{MIN_SEGMENT_LENGTH} to {MAX_BUFFER_SAMPLES} samples')
        if not (isinstance(self.overlap, (int, float)) and math.isfinite(self.overlap) and 0 <= self.overlap <= 0.95):
            raise SignalError(f'overlap = {self.overlap!r} is not allowed; it must be a fraction in [0, 0.95]')
        a = self.averages
        if isinstance(a, bool) or not isinstance(a, (int, np.integer)) or not 1 <= a <= 65536:
            raise SignalError(f'averages = {a!r} is not allowed; it must be a whole number from 1 to 65536')
        if self.window not in WINDOWS:
            raise SignalError(f'window = {self.window!r} is not allowed; expected one of {", ".join(WINDOWS)}')
        if self.detrend not in DETRENDS:
            raise SignalError(f'detrend = {self.detrend!r} is not allowed; expected one of {", ".join(DETRENDS)}')
        if self.buffer_length > MAX_BUFFER_SAMPLES:
            raise SignalError(f'segment_length {n} with overlap {self.overlap:g} and {a} averages needs a buffer of '
                              f'{self.buffer_length} samples; at most {MAX_BUFFER_SAMPLES} are allowed '
                              '(fewer averages or a shorter segment)')

    @property
    def overlap_samples(self) -> int:
        """Samples shared by consecutive segments, ``round(overlap * N)`` (at most ``N - 1``)."""
        return min(int(round(self.overlap * self.segment_length)), self.segment_length - 1)

    @property
    def step(self) -> int:
        """Samples from one segment's start to the next, ``N - overlap_samples`` (>= 1)."""
        return self.segment_length - self.overlap_samples

    @property
    def buffer_length(self) -> int:
        """Samples one estimate uses: ``N + (averages - 1) * step``."""
        return self.segment_length + (int(self.averages) - 1) * self.step


#: Coefficients ``a_k`` of the cosine-sum windows, ``w_n = sum_k a_k cos(k x_n)``, ``x_n = -pi + 2 pi n / N``
#: (scipy.signal.windows' values).
_COSINE_SUMS = {
    'hann': (0.5, 0.5),
    'hamming': (0.54, 1.0 - 0.54),      # as scipy writes it: 0.45999999999999996
    'blackman': (0.42, 0.50, 0.08),
    'blackmanharris': (0.35875, 0.48829, 0.14128, 0.01168),
    'nuttall': (0.3635819, 0.4891775, 0.1365995, 0.0106411),
    'flattop': (0.21557895, 0.41663158, 0.277263158, 0.083578947, 0.006947368),
}


def window_values(name: str, length: int) -> NDArray[np.float64]:
    """Return the periodic window ``name`` of ``length`` samples: what ``scipy.signal.get_window`` returns.

    Computed here with numpy as scipy.signal.windows computes it (the symmetric window of ``length + 1``
    points without its last one), so that the estimator node need not import scipy.signal, which takes
    longer than the rest of its start-up together; ``test_signal.py`` compares every window with scipy's.
    """
    if name not in WINDOWS:
        raise SignalError(f'window = {name!r} is not allowed; expected one of {", ".join(WINDOWS)}')
    n = int(length)
    if n < 1:
        raise SignalError(f'a window needs at least 1 sample, got {length!r}')
    if name == 'boxcar' or n == 1:
        return np.ones(n)
    if name == 'bartlett':
        i = np.arange(n + 1)
        full = np.where(i <= n / 2.0, 2.0 * i / n, 2.0 - 2.0 * i / n)
        return np.asarray(full[:n], dtype=np.float64)
    x = np.linspace(-np.pi, np.pi, n + 1)
    full = np.zeros(n + 1)
    for k, a in enumerate(_COSINE_SUMS[name]):
        full += a * np.cos(k * x)
    return np.asarray(full[:n], dtype=np.float64)


def detrend(segment: ArrayLike, kind: str) -> NDArray[np.float64]:
    """Return ``segment`` (last axis) with its mean (``constant``) or least-squares line (``linear``) removed."""
    if kind == 'none':
        return np.asarray(segment, dtype=float)
    if kind not in DETRENDS:
        raise SignalError(f'detrend = {kind!r} is not allowed; expected one of {", ".join(DETRENDS)}')
    x = np.asarray(segment, dtype=float)
    if kind == 'constant':
        return np.asarray(x - x.mean(axis=-1, keepdims=True), dtype=np.float64)
    # The least-squares line a t + b over t = 1/n .. 1 (scipy.signal.detrend's basis), every row at once.
    n = x.shape[-1]
    basis = np.ones((n, 2))
    basis[:, 0] = np.arange(1, n + 1, dtype=float) / n
    rows = x.reshape(-1, n).T
    coefficients = np.linalg.lstsq(basis, rows, rcond=None)[0]
    return np.asarray((rows - basis @ coefficients).T.reshape(x.shape), dtype=np.float64)


def _check_rate(sample_rate_hz: float) -> float:
    fs = float(sample_rate_hz)
    if not (math.isfinite(fs) and fs > 0):
        raise SignalError(f'sample_rate_hz = {sample_rate_hz!r} is not allowed; it must be finite and > 0 Hz')
    return fs


def welch_psd(samples_m: ArrayLike, sample_rate_hz: float,
              settings: WelchSettings | None = None) -> tuple[NDArray[np.float64], NDArray[np.float64], int]:
    """Return ``(frequency_hz, psd_m2_per_hz, averages)``: the one-sided Welch PSD of a record.

    Parameters
    ----------
    samples_m
        The record, m, shape ``(n,)``, ``n >= segment_length``, finite.
    sample_rate_hz
        ``f_s``, Hz, > 0.
    settings
        Segment length, overlap, window, detrend; ``settings.averages`` is not
        a limit here: every whole segment of the record is used.

    Returns
    -------
    tuple
        Frequencies ``k f_s / N``, ``k = 0 .. N // 2`` (Hz); the PSD (m^2/Hz,
        see the module docstring); the number of segments averaged,
        ``1 + (n - N) // step``.
    """
    settings = settings or WelchSettings()
    fs = _check_rate(sample_rate_hz)
    x = np.asarray(samples_m, dtype=float).reshape(-1)
    n = settings.segment_length
    if x.size < n:
        raise SignalError(f'the record has {x.size} samples; a Welch estimate needs at least segment_length = {n}')
    if not np.isfinite(x).all():
        i = int(np.argmax(~np.isfinite(x)))
        raise SignalError(f'samples[{i}] = {float(x[i])!r}; samples must be finite')
    import scipy.signal

    averages = 1 + (x.size - n) // settings.step
    used = x[:n + (averages - 1) * settings.step]
    f: NDArray[np.float64]
    p: NDArray[np.float64]
    f, p = scipy.signal.welch(used, fs, window=window_values(settings.window, n), nperseg=n,
                              noverlap=settings.overlap_samples,
                              detrend=False if settings.detrend == 'none' else settings.detrend,
                              return_onesided=True, scaling='density', average='mean')
    return f, p, int(averages)


def amplitude_spectrum(segment_m: ArrayLike, sample_rate_hz: float, window: str = 'hann',
                       detrend_kind: str = 'constant') -> tuple[NDArray[np.float64], NDArray[np.complex128]]:
    """Return ``(frequency_hz, amplitude_m)``: the complex amplitude spectrum of one segment.

    ``amplitude_m[k] = c_k X_k / sum(w)`` (module docstring): a sine of
    amplitude ``a`` on bin ``k`` reads ``a`` there, phase referred to the
    segment's first sample, time convention ``exp(+i omega t)``.  Shapes
    ``(N // 2 + 1,)``.
    """
    fs = _check_rate(sample_rate_hz)
    x = detrend(np.asarray(segment_m, dtype=float).reshape(-1), detrend_kind)
    n = x.size
    if n < 2:
        raise SignalError(f'a segment needs at least 2 samples, got {n}')
    w = window_values(window, n)
    spectrum: NDArray[np.complex128] = np.fft.rfft(w * x) / w.sum()
    spectrum[1:(n + 1) // 2] *= 2.0            # every bin but DC and (for even n) Nyquist
    # rfftfreq of a float spacing is float64; numpy's stub says floating, and asarray (no copy) says float64.
    return np.asarray(np.fft.rfftfreq(n, 1.0 / fs), dtype=np.float64), spectrum
