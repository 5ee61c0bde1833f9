"""Hub-force time histories from contact-patch displacement samples: a streaming filter per tyre and rate.

:class:`HubForceFilter` turns displacement samples (m, positive into the tyre) at a fixed sample rate
into hub-force samples (N, positive towards the hub) per component of Eq. (49), keeping its state from
one chunk to the next, so that a stream cut into chunks of any sizes gives the samples of one call with
the whole record (to rounding).  It runs the certified FIR taps of :func:`.fir.design_fir` for that
sample rate as a uniformly partitioned convolution (docs/time_domain.md):

* the **head** partition (taps ``0..B-1``) by a direct (FFT) convolution of each call's samples with
  the last ``B - 1`` inputs, so that every output is available with the input of the same call;
* the **tail** partitions (taps ``B..N-1``) in the frequency domain: each completed input block's
  spectrum (size ``2B``, overlap-save) enters a delay line, and the tail's contribution to the next
  block of outputs is one product summed over the partitions, all components at once.

The total is the sum of the components in the order of :data:`OUTPUTS`, exactly as in
``HubForceSpectrum``.  The filter runs the tyre's **causal twin** (:func:`causal_twin`): the paper's
constant loss factor and the belt-wavenumber side-wall coupling are not causal.
:func:`fft_hub_force` is the offline alternative for a whole record: the exact transfer times the
record's spectrum (zero-padded), for any tyre, causal or not.
"""

from __future__ import annotations

import copy
import functools
import math
from dataclasses import dataclass

import numpy as np
import scipy.fft as sfft
from numpy.typing import ArrayLike

from ..core.errors import TyreWaveError
from .array_types import ComplexArray, FloatArray
from .fir import COMPONENTS, FirDesign, FirDesignError, design_fir
from .hubforce import hub_force_transfer
from .parameters import TyreParameters

__all__ = [
    'BLOCK_SAMPLES',
    'OUTPUTS',
    'CertificationError',
    'HubForceFilter',
    'HubForceSamples',
    'TimeDomainError',
    'causal_twin',
    'fft_hub_force',
    'twin_difference',
]

#: The outputs: every component of Eq. (49) and the total, N.
OUTPUTS = (*COMPONENTS, 'total')
#: Samples per partition of the streaming convolution.
BLOCK_SAMPLES = 1024
#: Side-wall couplings whose wavenumber is chosen frequency by frequency (not causal).
NON_CAUSAL_COUPLINGS = ('belt_wavenumber', 'belt_wavenumber_averaged')
#: Frequencies of :func:`twin_difference`.
TWIN_POINTS = 3000


class TimeDomainError(TyreWaveError, ValueError):
    """Bad displacement samples or sample rate for the time-domain model."""


class CertificationError(TimeDomainError):
    """No certified time-domain model exists for this tyre and sample rate (the message says why)."""


@dataclass(frozen=True)
class HubForceSamples:
    """Hub-force samples, N, each an array of shape ``(n,)`` (the input's samples).

    ``total`` is exactly ``contact_patch + free_belt + free_acoustic + forced_acoustic + circumferential``
    summed in that order; ``circumferential`` is zeros unless the tyre's total includes it.
    """

    sample_rate_hz: float
    contact_patch: FloatArray
    free_belt: FloatArray
    free_acoustic: FloatArray
    forced_acoustic: FloatArray
    circumferential: FloatArray
    total: FloatArray

    def as_dict(self) -> dict[str, FloatArray]:
        """Return the outputs by name, in :data:`OUTPUTS` order."""
        return {name: getattr(self, name) for name in OUTPUTS}


def causal_twin(tyre: TyreParameters) -> TyreParameters:
    """Return the tyre the time domain runs: ``damping.law: causal`` and a causal side-wall coupling.

    A side-wall coupling of the belt-wavenumber kinds (:data:`NON_CAUSAL_COUPLINGS`) becomes ``plain``;
    the tyre itself is returned if it is causal already.
    """
    updates: dict[str, str] = {}
    if not tyre.damping.causal:
        updates['damping__law'] = 'causal'
    if tyre.coupling.belt_sidewall_stiffness in NON_CAUSAL_COUPLINGS:
        updates['coupling__belt_sidewall_stiffness'] = 'plain'
    if tyre.coupling.hub_sidewall_stiffness in NON_CAUSAL_COUPLINGS:
        updates['coupling__hub_sidewall_stiffness'] = 'plain'
    return tyre.replace(**updates) if updates else tyre


def twin_difference(tyre: TyreParameters, max_frequency_hz: float) -> tuple[float, float]:
    """Return the largest in-band difference of the total hub force between ``tyre`` and its causal twin.

    Returns ``(max |H_twin - H| / |H|, frequency_hz)`` over ``0..max_frequency_hz`` (:data:`TWIN_POINTS`
    frequencies); ``(0.0, 0.0)`` for a tyre that is its own twin.
    """
    f_max = float(max_frequency_hz)
    if not (math.isfinite(f_max) and f_max > 0):
        raise TimeDomainError(f'max_frequency_hz {max_frequency_hz!r} is not allowed; expected a finite '
                              'frequency > 0 Hz')
    twin = causal_twin(tyre)
    if twin is tyre:
        return 0.0, 0.0
    f = np.linspace(0.0, f_max, TWIN_POINTS)
    a = hub_force_transfer(tyre, f).total
    b = hub_force_transfer(twin, f).total
    e = np.abs(b - a) / np.maximum(np.abs(a), 1e-300)
    i = int(np.argmax(e))
    return float(e[i]), float(f[i])


def _checked_samples(displacement_m: ArrayLike) -> FloatArray:
    x = np.asarray(displacement_m, dtype=float)
    if x.ndim != 1:
        raise TimeDomainError(f'displacement samples must be a 1-D array, got shape {x.shape}')
    if not np.all(np.isfinite(x)):
        i = int(np.argmax(~np.isfinite(x)))
        raise TimeDomainError(f'displacement sample {i} is {float(x[i])!r}; every sample must be a finite number '
                              'of metres')
    return x


def _checked_rate(sample_rate_hz: float) -> float:
    try:
        fs = float(sample_rate_hz)
    except (TypeError, ValueError):
        fs = math.nan
    if not (math.isfinite(fs) and fs > 0):
        raise TimeDomainError(f'sample rate {sample_rate_hz!r} is not allowed; expected a finite rate > 0 Hz')
    return fs


def _samples(sample_rate_hz: float, components: tuple[str, ...], values: FloatArray) -> HubForceSamples:
    """``values`` ``(m, n)`` of ``components`` as :class:`HubForceSamples`, the total summed in order."""
    n = values.shape[1]
    parts = {name: (values[components.index(name)] if name in components else np.zeros(n)) for name in COMPONENTS}
    total = parts[COMPONENTS[0]].copy()
    for name in COMPONENTS[1:]:
        total = total + parts[name]                 # the documented order of the exact sum
    return HubForceSamples(sample_rate_hz=sample_rate_hz, total=total, **parts)


@functools.lru_cache(maxsize=8)
def _design(twin: TyreParameters, fs: float) -> FirDesign:
    return design_fir(twin, fs)


class _PartitionedConvolution:
    """Streaming ``y_j = sum_k taps[j, k] x[n - k]`` for every row ``j``: head by FFT per call, tail by blocks.

    Head (taps ``0..B-1``): the call's samples after the last ``B - 1`` inputs, one circular convolution of
    size ``2B`` (the valid outputs are untouched by the wrap).  Tail (partition ``p >= 1``, taps
    ``pB..pB+B-1``): overlap-save; the spectrum of each completed input block with the one before it enters
    a delay line (a ring stored twice, so that the newest ``P`` spectra are one contiguous window), and the
    tail's part of the next output block is one batched product over the partitions.
    """

    def __init__(self, taps: FloatArray, block: int) -> None:
        m, n = taps.shape
        self.block = b = block
        self.rows = m
        self.head = sfft.rfft(taps[:, :b], 2 * b, axis=1)                 # (m, b + 1)
        n_parts = max(0, math.ceil(n / b) - 1)
        tail = np.zeros((n_parts, m, b))
        flat = taps[:, b:]
        for p in range(n_parts):
            seg = flat[:, p * b:(p + 1) * b]
            tail[p, :, :seg.shape[1]] = seg
        # (b + 1, m, P): frequency first, so that the sum over partitions is a batched matrix product
        self.spectra = np.ascontiguousarray(sfft.rfft(tail, 2 * b, axis=2).transpose(2, 1, 0))
        self.parts = n_parts
        self.reset()

    def fresh(self) -> _PartitionedConvolution:
        """Return a convolution at rest sharing these taps' spectra (read only), with a state of its own."""
        other = copy.copy(self)
        other.reset()
        return other

    def reset(self) -> None:
        b = self.block
        self.recent = np.zeros(b - 1)                                       # the last b - 1 inputs
        self.current = np.zeros(b)                                          # the input block being filled
        self.previous = np.zeros(b)
        self.fill = 0
        self.delay = np.zeros((b + 1, 2 * self.parts), dtype=complex)       # the ring, twice
        self.newest = 0
        self.tail_out = np.zeros((self.rows, b))                            # the tail's part of this block

    def _head(self, x: FloatArray) -> FloatArray:
        b = self.block
        buf = np.concatenate([self.recent, x])                              # at most 2b - 1 samples
        y = sfft.irfft(sfft.rfft(buf, 2 * b)[None, :] * self.head, 2 * b, axis=1)
        out: FloatArray = y[:, b - 1:b - 1 + x.size]
        return out

    def _block_done(self) -> None:
        b = self.block
        if self.parts:
            spectrum = sfft.rfft(np.concatenate([self.previous, self.current]))
            r = self.newest = (self.newest - 1) % self.parts
            self.delay[:, r] = spectrum
            self.delay[:, r + self.parts] = spectrum
            window = self.delay[:, r:r + self.parts]                        # newest first: partition 1 first
            y = np.matmul(self.spectra, window[:, :, None])[:, :, 0]       # (b + 1, m)
            self.tail_out = sfft.irfft(y.T, 2 * b, axis=1)[:, b:]
        self.previous, self.current, self.fill = self.current, np.zeros(b), 0

    def process(self, x: FloatArray) -> FloatArray:
        out = np.empty((self.rows, x.size))
        b = self.block
        i = 0
        while i < x.size:
            k = min(b - self.fill, x.size - i)
            seg = x[i:i + k]
            out[:, i:i + k] = self._head(seg) + self.tail_out[:, self.fill:self.fill + k]
            if b > 1:
                self.recent = np.concatenate([self.recent, seg])[-(b - 1):]
            self.current[self.fill:self.fill + k] = seg
            self.fill += k
            i += k
            if self.fill == b:
                self._block_done()
        return out


class HubForceFilter:
    """A streaming filter from displacement samples to hub-force samples for one tyre and sample rate.

    Parameters
    ----------
    tyre : TyreParameters
        The tyre; the filter runs its causal twin (:func:`causal_twin`).
    sample_rate_hz : float
        Sample rate of the displacement samples, Hz.
    allow_uncertified : bool
        Run the best design even if it misses ``time_domain.tolerance`` (:attr:`certified` False).

    Designs are cached per twin and rate.  The design runs with one BLAS thread
    (:func:`.surrogate.single_blas_thread`): on a worker thread, call :func:`.surrogate.blas_controller`
    on the main thread first.

    Raises
    ------
    CertificationError
        No certified FIR model exists for this tyre and sample rate (see the message).
    TimeDomainError
        The sample rate is not a finite rate > 0 Hz.
    """

    def __init__(self, tyre: TyreParameters, sample_rate_hz: float, allow_uncertified: bool = False) -> None:
        fs = _checked_rate(sample_rate_hz)
        self.sample_rate_hz = fs
        self._tyre = causal_twin(tyre)
        try:
            self.design: FirDesign = _design(self._tyre, fs)
        except FirDesignError as exc:
            raise TimeDomainError(str(exc)) from None
        d = self.design
        if not d.certified and not allow_uncertified:
            raise CertificationError(
                f'hub force of {self._tyre.name!r} at {fs:g} Hz: the best FIR model is {d.max_relative_error:.3g} '
                f'off (at {d.worst_frequency_hz:.1f} Hz) on 0-{d.band_hz[1]:g} Hz, more than time_domain.tolerance '
                f'= {d.tolerance:g}; raise the sample rate or time_domain.tolerance')
        self._conv = _PartitionedConvolution(np.asarray(d.taps), min(BLOCK_SAMPLES, d.taps.shape[1]))

    @property
    def tyre(self) -> TyreParameters:
        """The tyre the filter runs (the causal twin of the one given)."""
        return self._tyre

    @property
    def certified(self) -> bool:
        """True if the filter's transfer is within the tolerance on :attr:`band_hz`."""
        return self.design.certified

    @property
    def band_hz(self) -> tuple[float, float]:
        """The band on which the filter's transfer is certified, Hz."""
        return self.design.band_hz

    @property
    def max_relative_error(self) -> float:
        """The certificate: bound on the relative error of every transfer on the band (relative to the total)."""
        return self.design.max_relative_error

    @property
    def taps(self) -> int:
        """Length of the impulse response, samples."""
        return int(self.design.taps.shape[1])

    def fresh(self) -> HubForceFilter:
        """Return a filter of the same design at rest, sharing the design's arrays (one per stream, cheap)."""
        other = copy.copy(self)
        other._conv = self._conv.fresh()
        return other

    def reset(self) -> None:
        """Forget the past input: the tyre at rest, every state 0 (as before the first sample)."""
        self._conv.reset()

    def process(self, displacement_m: ArrayLike) -> HubForceSamples:
        """Return the hub-force samples (N) of the next displacement samples (m, shape ``(n,)``); state kept.

        Raises
        ------
        TimeDomainError
            Not a 1-D array of finite numbers (the state is then unchanged).
        """
        x = _checked_samples(displacement_m)
        return _samples(self.sample_rate_hz, self.design.components, self._conv.process(x))

    def impulse_response(self, n_samples: int) -> HubForceSamples:
        """Return the response (N) to 1 m at sample 0 from rest, ``n_samples`` long; the state is unchanged."""
        n = int(n_samples)
        taps = np.asarray(self.design.taps)
        values = np.zeros((taps.shape[0], n))
        values[:, :min(n, taps.shape[1])] = taps[:, :n]
        return _samples(self.sample_rate_hz, self.design.components, values)

    def step_response(self, n_samples: int) -> HubForceSamples:
        """Return the response (N) to a unit displacement step (1 m from sample 0 on) from rest; state unchanged.

        It tends to the filter's static gain, the sum of the taps, within the certificate of ``H(0)`` (N/m).
        """
        n = int(n_samples)
        taps = np.asarray(self.design.taps)
        values = np.cumsum(taps, axis=1)[:, :n]
        if n > taps.shape[1]:
            values = np.concatenate([values, np.repeat(values[:, -1:], n - taps.shape[1], axis=1)], axis=1)
        return _samples(self.sample_rate_hz, self.design.components, values)

    def transfer(self, frequency_hz: ArrayLike) -> dict[str, ComplexArray]:
        """Return the filter's own transfers (N/m) at ``frequency_hz`` (Hz), by :data:`OUTPUTS`, each ``(n,)``."""
        f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
        values = self.design.transfer(f)
        comps = self.design.components
        out = {name: (values[:, comps.index(name)] if name in comps else np.zeros(f.size, dtype=complex))
               for name in COMPONENTS}
        total = out[COMPONENTS[0]].copy()
        for name in COMPONENTS[1:]:
            total = total + out[name]
        out['total'] = total
        return out


def fft_hub_force(tyre: TyreParameters, displacement_m: ArrayLike, sample_rate_hz: float,
                  pad_s: float = 10.0, causal: bool = True) -> HubForceSamples:
    """Offline hub-force samples of a whole record: the exact transfer times the record's spectrum.

    The record is zero-padded by ``pad_s`` seconds (the response to the record decays within them;
    the circular convolution then is the linear one) and transformed; each component is
    ``irfft(H_j(f_k) X_k)``, cut back to the record's length.  ``causal``: the causal twin of
    ``tyre`` (as the filter), else the tyre as given (a non-causal transfer then answers before its
    cause).  Any tyre, any sample rate; not a stream.

    Raises
    ------
    TimeDomainError
        Bad samples, sample rate or padding.
    """
    x = _checked_samples(displacement_m)
    fs = _checked_rate(sample_rate_hz)
    if not (math.isfinite(pad_s) and pad_s >= 0):
        raise TimeDomainError(f'padding {pad_s!r} s is not allowed; expected a finite time >= 0 s')
    run = causal_twin(tyre) if causal else tyre
    n = x.size + int(math.ceil(pad_s * fs))
    n += n % 2
    spectrum = sfft.rfft(x, n)
    f = sfft.rfftfreq(n, 1.0 / fs)
    h = hub_force_transfer(run, f, chunk_size=8192)
    comps = tuple(name for name in COMPONENTS if name != 'circumferential' or h.includes_circumferential)
    values = np.empty((len(comps), x.size))
    for j, name in enumerate(comps):
        hj = getattr(h, name).copy()
        hj[-1] = hj[-1].real                         # the Nyquist bin of a real signal is real
        values[j] = sfft.irfft(hj * spectrum, n)[:x.size]
    return _samples(fs, comps, values)
