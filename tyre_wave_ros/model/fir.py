"""Certified FIR models of the hub-force transfers for one sample rate (no fitting of poles).

For a sample rate ``f_s`` and a certified band ``0..f_b`` (``f_b <= time_domain.max_frequency_hz``)
the taps ``g_j[n]``, ``0 <= n < N``, of each hub-force component ``j`` (contact patch, free belt,
free and forced acoustic, and the circumferential term where the total includes it) are built from
the exact transfer ``H_j`` in three steps (docs/time_domain.md):

1. **Frequency sampling with a roll-off**: ``H_j`` on the DFT grid ``f_k = k f_s / L`` (``L = 2N``),
   times a raised-cosine roll-off ``W`` that is 1 up to ``f_t = f_b + TAPER_START (f_s/2 - f_b)`` and
   falls to 0 at the Nyquist frequency (a real filter is real there, the tyre is not);
   ``g~_j = irfft(H_j W, L)``.
2. **Causal cut**: ``g_j = g~_j[0:N]``.  The rest, ``g~_j[N:L]``, holds the negative times (the
   precursor that the zero-phase roll-off spreads over a few samples before ``t = 0``) and the tail of
   the impulse response beyond ``N`` samples; ``N`` is doubled until the tail is negligible.
3. **Head correction**: dropping the precursor changes the response in band by a smooth function;
   ``CORRECTION_TAPS`` causal taps ``c_j[0:K]`` cancel it on ``0..f_t`` by weighted least squares
   (weights ``1/|H_total|``, a few Lawson re-weightings towards the minimax error, and a small
   penalty on the response above ``f_t``); ``g_j[0:K] += c_j``.

The **certificate** is the largest ``|D_j - H_j| / |H_total|`` (components relative to the total, the
total to itself) over the band, on every grid frequency of the band and on the midpoints between
them (frequencies not used by the design), times :data:`CERTIFICATE_MARGIN`; ``D_j`` is the DTFT of
the taps.  The band is the largest of :data:`BAND_FRACTIONS` of ``f_s/2`` (at most
``time_domain.max_frequency_hz``) whose certificate is at most ``time_domain.tolerance``.

A non-causal transfer (the paper's constant loss factor, or the belt-wavenumber side-wall coupling)
cannot be certified: its impulse response answers before its cause, and no causal taps reach it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.fft as sfft

from ..core.errors import TyreWaveError
from .array_types import ComplexArray, FloatArray
from .hubforce import hub_force_transfer
from .parameters import TyreParameters
from .surrogate import single_blas_thread

__all__ = [
    'BAND_FRACTIONS',
    'COMPONENTS',
    'FirDesign',
    'FirDesignError',
    'design_fir',
    'fir_components',
]

#: The hub-force components, in the order of the exact sum of the total (``HubForceSpectrum``).
COMPONENTS = ('contact_patch', 'free_belt', 'free_acoustic', 'forced_acoustic', 'circumferential')
#: Fractions of the Nyquist frequency tried for the certified band, largest first.
BAND_FRACTIONS = (0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2)
#: Where the roll-off starts, as a fraction of the way from the band's top to the Nyquist frequency.
TAPER_START = 0.1
#: Causal taps of the head correction.
CORRECTION_TAPS = 128
#: Penalty on the correction's response above the roll-off start (relative to the band's smallest |H_total|).
OUT_OF_BAND_PENALTY = 3.0e-7
#: Lawson re-weightings of the head correction.
LAWSON_ITERATIONS = 4
#: Fit frequencies of the head correction (a subset of the band's grid).
FIT_POINTS = 3000
#: Midpoints of the grid checked (independent frequencies; every grid frequency of the band is checked too).
MID_POINTS = 4000
#: The stated bound is the largest error found times this margin.
CERTIFICATE_MARGIN = 1.25
#: Shortest impulse response, s (the causal law relaxes over seconds), and the longest, taps.
MIN_DURATION_S = 3.0
MAX_TAPS = 1 << 18
#: Spacing of the exact transfer above the highest roll-off start (interpolated between), Hz.
COARSE_STEP_HZ = 2.0
#: Frequencies per evaluation of the exact transfer (bounds the working memory).
CHUNK = 8192


class FirDesignError(TyreWaveError, ValueError):
    """No certified FIR model exists for this tyre and sample rate (the message says why)."""


@dataclass(frozen=True)
class FirDesign:
    """Certified FIR taps of the hub-force components for one sample rate.

    Attributes
    ----------
    sample_rate_hz : float
        Sample rate, Hz.
    components : tuple of str
        The components of :attr:`taps`' rows (:data:`COMPONENTS`; the circumferential term only where
        the total includes it).
    taps : FloatArray
        ``(m, N)`` taps, N/m per sample: ``F_j[n] = sum_k taps[j, k] x[n - k]``.
    band_hz : tuple of float
        The certified band ``(0, f_b)``, Hz.
    max_relative_error : float
        The certificate: the bound on ``|D - H| / |H_total|`` in band, every component and the total.
    measured_error : dict
        Largest error found in band per component and ``'total'`` (before the margin).
    worst_frequency_hz : float
        Where the largest error occurs, Hz.
    precursor : float
        Mass of the cut negative-time part relative to the taps' total mass (the roll-off's spread).
    tolerance : float
        ``time_domain.tolerance``.
    """

    sample_rate_hz: float
    components: tuple[str, ...]
    taps: FloatArray
    band_hz: tuple[float, float]
    max_relative_error: float
    measured_error: dict[str, float]
    worst_frequency_hz: float
    precursor: float
    tolerance: float

    @property
    def certified(self) -> bool:
        """True if the certificate is within the tolerance."""
        return self.max_relative_error <= self.tolerance

    def transfer(self, frequency_hz: FloatArray) -> ComplexArray:
        """Return the DTFT of the taps at ``frequency_hz`` (Hz), ``(n, m)``, N/m: exact at any frequency.

        The sum over the taps is split as ``k = R q + r``: ``sum_q e^{-i w R q} sum_r e^{-i w r} g[R q + r]``,
        one matrix product per block of frequencies.
        """
        f = np.atleast_1d(np.asarray(frequency_hz, dtype=float)).reshape(-1)
        m, n = self.taps.shape
        r = 1 << max(0, (n.bit_length() - 1) // 2)
        q = -(-n // r)
        g = np.zeros((m, q * r))
        g[:, :n] = self.taps
        blocks = g.reshape(m * q, r)                                   # row j q + i: taps j, R i .. R i + R - 1
        out = np.empty((f.size, m), dtype=complex)
        for i in range(0, f.size, 512):
            w = 2 * np.pi * f[i:i + 512] / self.sample_rate_hz
            inner = np.exp(-1j * np.outer(w, np.arange(r))) @ blocks.T   # (F, m q)
            outer = np.exp(-1j * np.outer(w, r * np.arange(q)))          # (F, q)
            out[i:i + 512] = np.einsum('fjq,fq->fj', inner.reshape(-1, m, q), outer)
        return out


def fir_components(tyre: TyreParameters) -> tuple[str, ...]:
    """Return the components of a filter of ``tyre`` (the circumferential term only where the total has it)."""
    return tuple(name for name in COMPONENTS
                 if name != 'circumferential' or tyre.coupling.include_circumferential_term)


def _exact(tyre: TyreParameters, f: FloatArray, components: tuple[str, ...]) -> tuple[ComplexArray, ComplexArray]:
    """``(m, n)`` component transfers and ``(n,)`` total of ``tyre`` at ``f``, N/m."""
    h = hub_force_transfer(tyre, f, chunk_size=CHUNK)
    return np.stack([getattr(h, name) for name in components]), h.total


class _Grid:
    """The transfer on the DFT grid of ``L = 2N`` points: exact up to ``exact_hz``, interpolated above it.

    Above the highest roll-off start the transfer only shapes the roll-off (the certificate compares the
    taps' response with the exact transfer in band), so it is evaluated every :data:`COARSE_STEP_HZ` and
    interpolated (cubic, real and imaginary parts): the grid's spacing resolves the impulse response's
    seconds of relaxation, far finer than the resonances there need.
    """

    def __init__(self, tyre: TyreParameters, fs: float, n_taps: int, components: tuple[str, ...],
                 exact_hz: float) -> None:
        from scipy.interpolate import CubicSpline

        self.tyre, self.fs, self.components, self.n_taps = tyre, fs, components, n_taps
        f = self.frequency_hz
        exact = f <= exact_hz
        h, total = _exact(tyre, f[exact], components)
        if exact.all():
            self.h, self.total = h, total
            return
        top = float(f[exact][-1])
        coarse = np.unique(np.concatenate([f[exact][-4:], np.arange(top, fs / 2, COARSE_STEP_HZ), [fs / 2]]))
        hc, tc = _exact(tyre, coarse, components)
        rest = f[~exact]
        self.h = np.concatenate([h, CubicSpline(coarse, hc.T)(rest).T], axis=1)
        self.total = np.concatenate([total, CubicSpline(coarse, tc)(rest)])

    @property
    def frequency_hz(self) -> FloatArray:
        return np.asarray(sfft.rfftfreq(2 * self.n_taps, 1.0 / self.fs))


def _roll_off(f: FloatArray, start_hz: float, nyquist_hz: float) -> FloatArray:
    """1 up to ``start_hz``, a raised cosine to 0 at ``nyquist_hz``."""
    x = np.clip((f - start_hz) / max(nyquist_hz - start_hz, 1e-300), 0.0, 1.0)
    out: FloatArray = 0.5 * (1.0 + np.cos(np.pi * x))
    return out


def _taps(grid: _Grid, band_hz: float) -> tuple[FloatArray, float]:
    """Return the taps of steps 1-3 (module docstring) for the band ``0..band_hz`` and the precursor's relative mass."""
    fs, n = grid.fs, grid.n_taps
    nyq = fs / 2
    f = grid.frequency_hz
    start = band_hz + TAPER_START * (nyq - band_hz)
    target = grid.h * _roll_off(f, start, nyq)
    target[:, -1] = target[:, -1].real                                 # the Nyquist bin of a real filter
    full = sfft.irfft(target, 2 * n, axis=1)
    taps = full[:, :n].copy()
    precursor = float(np.abs(full[:, n:]).sum() / max(np.abs(full).sum(), 1e-300))
    # head correction on 0..start: least squares for the response lost with the cut part
    fit = np.flatnonzero(f <= start)
    fit = fit[np.unique(np.linspace(0, fit.size - 1, min(FIT_POINTS, fit.size)).astype(int))]
    response = sfft.rfft(taps, 2 * n, axis=1)[:, fit]
    k = min(CORRECTION_TAPS, n)
    omega = 2 * np.pi * f[fit] / fs
    basis = np.exp(-1j * np.outer(omega, np.arange(k)))
    scale = np.abs(grid.total[fit])
    out_f = np.linspace(start, nyq, 400)
    out_basis = np.exp(-1j * np.outer(2 * np.pi * out_f / fs, np.arange(k)))
    penalty = OUT_OF_BAND_PENALTY / max(float(scale.min()), 1e-300)
    residual = (grid.h[:, fit] - response).T                           # (p, m)
    weight = 1.0 / np.maximum(scale, 1e-300)
    lawson = np.ones(fit.size)
    corr = np.zeros((k, taps.shape[0]))
    for _ in range(LAWSON_ITERATIONS):
        w = weight * np.sqrt(lawson)
        a = np.concatenate([(basis * w[:, None]).real, (basis * w[:, None]).imag,
                            penalty * out_basis.real, penalty * out_basis.imag])
        b = np.concatenate([(residual * w[:, None]).real, (residual * w[:, None]).imag,
                            np.zeros((2 * out_f.size, taps.shape[0]))])
        corr = np.linalg.lstsq(a, b, rcond=None)[0]
        err = np.abs((basis @ corr - residual).sum(axis=1)) * weight   # the total's relative error
        lawson = lawson * np.maximum(err, 1e-30)
        lawson = lawson / lawson.mean()
    taps[:, :k] += corr.T
    return taps, precursor


def _errors(taps: FloatArray, grid: _Grid, band_hz: float,
            mid: tuple[FloatArray, ComplexArray, ComplexArray]) -> tuple[dict[str, float], float]:
    """Largest relative errors in band on the grid and on the midpoints, per component and total, and where."""
    n = grid.n_taps
    f = grid.frequency_hz
    keep = f <= band_hz
    d = sfft.rfft(taps, 2 * n, axis=1)[:, keep]
    h, total = grid.h[:, keep], grid.total[keep]
    f_mid, h_mid, t_mid = mid
    if f_mid.size:
        # the DTFT half a bin up: rfft of the taps modulated by exp(-i pi n / L)
        shifted = sfft.fft(taps * np.exp(-1j * np.pi * np.arange(n) / (2 * n)), 2 * n, axis=1)
        idx = np.rint(f_mid * 2 * n / grid.fs - 0.5).astype(int)
        d = np.concatenate([d, shifted[:, idx]], axis=1)
        h = np.concatenate([h, h_mid], axis=1)
        total = np.concatenate([total, t_mid])
        f = np.concatenate([f[keep], f_mid])
    else:
        f = f[keep]
    scale = np.maximum(np.abs(total), 1e-300)
    out = {}
    worst, where = -1.0, 0.0
    for j, name in enumerate(grid.components):
        out[name] = float(np.max(np.abs(d[j] - h[j]) / scale))
    e = np.abs(d.sum(axis=0) - total) / scale
    out['total'] = float(e.max())
    for j in range(len(grid.components) + 1):
        ej = e if j == len(grid.components) else np.abs(d[j] - h[j]) / scale
        if float(ej.max()) > worst:
            worst, where = float(ej.max()), float(f[int(np.argmax(ej))])
    return out, where


def design_fir(tyre: TyreParameters, sample_rate_hz: float, max_frequency_hz: float | None = None,
               tolerance: float | None = None) -> FirDesign:
    """Design the certified FIR taps of ``tyre``'s hub force at ``sample_rate_hz`` (module docstring).

    ``tyre`` is used as given (no causal twin: :func:`.time_domain.causal_twin` makes one).  The band is
    the largest certified one of :data:`BAND_FRACTIONS`; if none is, the best design (smallest error on the
    smallest band tried) is returned with ``certified`` False: the caller decides.

    Raises
    ------
    FirDesignError
        A sample rate or maximum frequency that is not a finite value > 0.
    """
    fs = float(sample_rate_hz)
    if not (math.isfinite(fs) and fs > 0):
        raise FirDesignError(f'sample rate {sample_rate_hz!r} is not allowed; expected a finite rate > 0 Hz')
    f_max = float(tyre.time_domain.max_frequency_hz if max_frequency_hz is None else max_frequency_hz)
    if not (math.isfinite(f_max) and f_max > 0):
        raise FirDesignError(f'max_frequency_hz {f_max!r} is not allowed; expected a finite frequency > 0 Hz')
    tol = float(tyre.time_domain.tolerance if tolerance is None else tolerance)
    with single_blas_thread():     # a multi-threaded BLAS on a busy machine makes the small solves many times slower
        return _design(tyre, fs, f_max, tol)


def _design(tyre: TyreParameters, fs: float, f_max: float, tol: float) -> FirDesign:
    components = fir_components(tyre)
    bands = sorted({min(f_max, frac * fs / 2) for frac in BAND_FRACTIONS}, reverse=True)
    n_taps = min(1 << max(8, math.ceil(math.log2(MIN_DURATION_S * fs))), MAX_TAPS)
    exact_hz = bands[0] + TAPER_START * (fs / 2 - bands[0])
    best: FirDesign | None = None
    while True:
        grid = _Grid(tyre, fs, n_taps, components, exact_hz)
        f = grid.frequency_hz
        f_mid_all = f[f < bands[0]] + 0.5 * f[1]
        f_mid_all = f_mid_all[::max(1, f_mid_all.size // MID_POINTS)]
        h_mid_all, t_mid_all = _exact(tyre, f_mid_all, components)
        grow = False
        for band in bands:
            taps, precursor = _taps(grid, band)
            sel = f_mid_all <= band
            errors, where = _errors(taps, grid, band, (f_mid_all[sel], h_mid_all[:, sel], t_mid_all[sel]))
            bound = CERTIFICATE_MARGIN * max(errors.values())
            design = FirDesign(fs, components, taps, (0.0, band), bound, errors, where, precursor, tol)
            if design.certified:
                return _frozen(design)
            if best is None or band < best.band_hz[1] or bound < best.max_relative_error:
                best = design
            if band == bands[0]:
                # the tail: the response's mass in the last eighth of the taps against the tolerance
                tail = np.abs(taps[:, -n_taps // 8:]).sum()
                floor = float(np.abs(grid.total[f <= band]).min())
                grow = bool(tail > tol * floor) and 2 * n_taps <= MAX_TAPS
                if grow:
                    break
        if not grow:
            assert best is not None
            return _frozen(best)
        n_taps *= 2


def _frozen(design: FirDesign) -> FirDesign:
    design.taps.setflags(write=False)
    return design
