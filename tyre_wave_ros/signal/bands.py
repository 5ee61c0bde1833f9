"""Third-octave bands (IEC 61260-1, base 10) and band levels of a PSD.

Band ``k`` has the exact mid-band frequency ``f_c = 1000 * 10**(k/10)`` Hz and
the edges ``f_c * 10**(-1/20)`` and ``f_c * 10**(+1/20)`` (IEC 61260-1:2014,
Eqs. 1-3 with G = 10 and b = 3); each is labelled with its nominal frequency
(Annex E: 20, 25, 31.5, ... Hz).  The default set, nominal 20 Hz to
3.15 kHz (17.8 Hz to 3.55 kHz), covers the model's range; the band that
holds 3 kHz is the last.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import SignalError

__all__ = ['NOMINAL_THIRD_OCTAVES', 'ThirdOctaveBands', 'band_mean_square', 'bin_widths_hz', 'third_octave_bands']

#: IEC 61260-1 nominal mid-band frequencies (Hz) of the base-10 bands k = -20 (10 Hz) .. 13 (20 kHz).
NOMINAL_THIRD_OCTAVES = ('10', '12.5', '16', '20', '25', '31.5', '40', '50', '63', '80', '100', '125', '160', '200',
                         '250', '315', '400', '500', '630', '800', '1000', '1250', '1600', '2000', '2500', '3150',
                         '4000', '5000', '6300', '8000', '10000', '12500', '16000', '20000')
_K_FIRST = -20


@dataclass(frozen=True)
class ThirdOctaveBands:
    """Base-10 third-octave bands: exact centre, lower and upper edges (Hz), and the nominal label."""

    centre_hz: NDArray[np.float64]
    lower_hz: NDArray[np.float64]
    upper_hz: NDArray[np.float64]
    nominal: tuple[str, ...]


def third_octave_bands(lowest: str = '20', highest: str = '3150') -> ThirdOctaveBands:
    """Return the bands of nominal centre ``lowest`` to ``highest`` Hz (default 20 Hz to 3.15 kHz, 23 bands).

    Raises
    ------
    SignalError
        ``lowest`` or ``highest`` is not a nominal frequency of
        :data:`NOMINAL_THIRD_OCTAVES`, or ``highest`` is below ``lowest``.
    """
    try:
        i, j = NOMINAL_THIRD_OCTAVES.index(str(lowest)), NOMINAL_THIRD_OCTAVES.index(str(highest))
    except ValueError:
        raise SignalError(f'third-octave bands {lowest!r} .. {highest!r}: both must be nominal frequencies, one of '
                          + ', '.join(NOMINAL_THIRD_OCTAVES)) from None
    if j < i:
        raise SignalError(f'third-octave bands: highest {highest} Hz is below lowest {lowest} Hz')
    k = np.arange(_K_FIRST + i, _K_FIRST + j + 1)
    centre = 1000.0 * 10.0 ** (k / 10.0)
    return ThirdOctaveBands(centre, centre * 10 ** (-1 / 20), centre * 10 ** (1 / 20), NOMINAL_THIRD_OCTAVES[i:j + 1])


def bin_widths_hz(frequency_hz: ArrayLike) -> NDArray[np.float64]:
    """Return the width (Hz) each frequency stands for: half the distance to each neighbour (midpoint rule).

    On a uniform grid of spacing ``df`` (a Welch estimate) that is ``df``,
    except ``df / 2`` at the two ends; so ``sum(psd * bin_widths_hz(f))`` is
    the trapezoidal integral of the PSD.  ``frequency_hz`` must be sorted
    ascending; a single frequency gets width 0.
    """
    f = np.asarray(frequency_hz, dtype=float)
    if f.size < 2:
        return np.zeros(f.size)
    if np.any(np.diff(f) < 0):
        raise SignalError('frequency_hz must be sorted ascending to integrate a PSD')
    edges = np.concatenate(([f[0]], (f[1:] + f[:-1]) / 2.0, [f[-1]]))
    return np.diff(edges)


def band_mean_square(frequency_hz: ArrayLike, psd: ArrayLike,
                     bands: ThirdOctaveBands | None = None) -> NDArray[np.float64]:
    """Return the mean square in each band, ``sum psd_k df_k`` over the bins with ``lower <= f_k < upper``.

    Parameters
    ----------
    frequency_hz
        Ascending frequencies, Hz, shape ``(n,)``.
    psd
        One-sided PSD in unit^2/Hz, shape ``(..., n)``.
    bands
        Default :func:`third_octave_bands`.

    Returns
    -------
    numpy.ndarray
        unit^2, shape ``(..., bands)``; NaN for a band that the grid does not
        cover from edge to edge (a partial sum would read low).  The rms in a
        band is the square root.  ``df_k`` are :func:`bin_widths_hz`.
    """
    bands = bands or third_octave_bands()
    f = np.asarray(frequency_hz, dtype=float)
    p = np.asarray(psd, dtype=float)
    energy = p * bin_widths_hz(f)
    lo = np.searchsorted(f, bands.lower_hz, side='left')
    hi = np.searchsorted(f, bands.upper_hz, side='left')
    cumulative = np.concatenate((np.zeros(p.shape[:-1] + (1,)), np.cumsum(energy, axis=-1)), axis=-1)
    out = cumulative[..., hi] - cumulative[..., lo]
    covered = (hi > lo) & (f.size > 1) & (f[0] <= bands.lower_hz) & (f[-1] >= bands.upper_hz) if f.size else hi > lo
    return np.where(covered, out, np.nan)
