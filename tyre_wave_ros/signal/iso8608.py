r"""ISO 8608 road profiles: the displacement PSD of a road class, in space and as seen at a speed.

ISO 8608:2016, Section 5 and Table 1 (Table 3 of the 1995 edition): the
vertical displacement PSD of a road profile against spatial frequency ``n``
(cycles/m) is fitted by

.. math:: G_d(n) = G_d(n_0) (n / n_0)^{-w},   n_0 = 0.1 \text{ cycles/m},

with waviness ``w = 2`` for the classification.  The classes A (very good) to
H (very poor) are given by ``G_d(n_0)``; their geometric mean values are
16e-6 m^3 (A) times 4 per class: 64e-6 (B), 256e-6 (C), 1024e-6 (D),
4096e-6 (E), 16384e-6 (F), 65536e-6 (G), 262144e-6 (H).  Each class spans a
factor 2 either side of its mean (A: up to 32e-6, B: 32e-6 to 128e-6, ...).

A vehicle at speed ``v`` (m/s) sees temporal frequency ``f = n v``.  The power
in a band is the same in both descriptions, ``G(f) df = G_d(n) dn`` with
``dn = df / v``, so

.. math:: G(f) = G_d(f / v) / v   \quad [\text{m}^2/\text{Hz}].

Example: class B at 36 km/h (10 m/s), f = 1 Hz: n = 0.1 cycles/m, so
``G = 64e-6 / 10 = 6.4e-6`` m^2/Hz.

The standard fits measured roads over ``0.011 <= n <= 2.83`` cycles/m; the
functions here evaluate the same power law at any ``n > 0`` (an
extrapolation outside that range, to be said where it is used).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import SignalError

__all__ = [
    'ISO8608_CLASS_BOUNDS_M3',
    'ISO8608_CLASS_GD_N0_M3',
    'ISO8608_N0_CYCLES_PER_M',
    'ISO8608_RANGE_CYCLES_PER_M',
    'ISO8608_WAVINESS',
    'road_class_gd_n0',
    'road_psd_spatial',
    'road_psd_temporal',
]

#: Reference spatial frequency ``n_0`` of ISO 8608, cycles/m.
ISO8608_N0_CYCLES_PER_M = 0.1
#: Waviness ``w`` of the classification (the exponent of ``n``).
ISO8608_WAVINESS = 2.0
#: Geometric mean ``G_d(n_0)`` of each class, m^3 (ISO 8608 Table 1): 16e-6 * 4**k for A (k = 0) .. H (k = 7).
ISO8608_CLASS_GD_N0_M3: dict[str, float] = {c: 16e-6 * 4.0 ** k for k, c in enumerate('ABCDEFGH')}
#: Lower and upper limit of ``G_d(n_0)`` of each class, m^3 (a factor 2 either side of the mean; A from 0).
ISO8608_CLASS_BOUNDS_M3: dict[str, tuple[float, float]] = {
    c: (0.0 if c == 'A' else g / 2.0, 2.0 * g) for c, g in ISO8608_CLASS_GD_N0_M3.items()}
#: Spatial frequencies over which ISO 8608 fits its spectra, cycles/m.
ISO8608_RANGE_CYCLES_PER_M = (0.011, 2.83)


def road_class_gd_n0(road_class: str) -> float:
    """Return the geometric mean ``G_d(n_0)`` (m^3) of an ISO 8608 class ``'A'`` .. ``'H'`` (any case).

    Raises
    ------
    SignalError
        ``road_class`` is not one of A .. H.
    """
    key = str(road_class).strip().upper()
    if key not in ISO8608_CLASS_GD_N0_M3:
        raise SignalError(f'road class {road_class!r} is not an ISO 8608 class; expected one of A, B, C, D, E, F, G, H')
    return ISO8608_CLASS_GD_N0_M3[key]


def _check_positive(name: str, value: float, maximum: float = math.inf) -> float:
    value = float(value)
    if not (math.isfinite(value) and 0.0 < value <= maximum):
        limit = '' if maximum == math.inf else f' and <= {maximum:g}'
        raise SignalError(f'{name} = {value!r} is not allowed; it must be finite, > 0{limit}')
    return value


def _check_frequencies(name: str, values: ArrayLike) -> NDArray[np.float64]:
    x = np.asarray(values, dtype=float).reshape(-1)
    if x.size == 0:
        raise SignalError(f'{name} is empty; give at least one frequency > 0')
    bad = ~np.isfinite(x) | (x <= 0)
    if bad.any():
        i = int(np.argmax(bad))
        raise SignalError(f'{name}[{i}] = {float(x[i])!r} is not allowed; a road PSD needs finite frequencies > 0 '
                          '(it diverges at 0)')
    return x


def road_psd_spatial(spatial_frequency_cycles_per_m: ArrayLike, road_class: str | None = None, *,
                     gd_n0_m3: float | None = None, waviness: float = ISO8608_WAVINESS) -> NDArray[np.float64]:
    """Return ISO 8608 ``G_d(n) = G_d(n_0) (n / n_0)**-w`` in m^3 (m^2 per cycle/m).

    Parameters
    ----------
    spatial_frequency_cycles_per_m
        ``n``, cycles/m, finite and > 0, any shape.
    road_class
        ``'A'`` .. ``'H'``: ``G_d(n_0)`` is the class's geometric mean.
    gd_n0_m3
        ``G_d(n_0)`` in m^3 instead of a class (exactly one of the two).
    waviness
        ``w`` (default 2, the classification's value), in (0, 10].
    """
    if road_class is not None and gd_n0_m3 is None:
        g0 = road_class_gd_n0(road_class)
    elif road_class is None and gd_n0_m3 is not None:
        g0 = _check_positive('gd_n0_m3', gd_n0_m3)
    else:
        raise SignalError('give exactly one of road_class and gd_n0_m3')
    w = _check_positive('waviness', waviness, 10.0)
    n = _check_frequencies('spatial_frequency_cycles_per_m', spatial_frequency_cycles_per_m)
    with np.errstate(over='ignore', under='ignore'):
        out: NDArray[np.float64] = g0 * (n / ISO8608_N0_CYCLES_PER_M) ** -w
    if not np.isfinite(out).all():
        i = int(np.argmax(~np.isfinite(out)))
        raise SignalError(f'the road PSD overflows at spatial frequency {float(n[i])!r} cycles/m (waviness {w:g}); '
                          'use frequencies nearer to the ISO 8608 range 0.011 .. 2.83 cycles/m')
    return out.reshape(np.shape(spatial_frequency_cycles_per_m))


def road_psd_temporal(frequency_hz: ArrayLike, speed_m_per_s: float, road_class: str | None = None, *,
                      gd_n0_m3: float | None = None, waviness: float = ISO8608_WAVINESS) -> NDArray[np.float64]:
    """Return the road displacement PSD at temporal frequency, ``G(f) = G_d(f / v) / v``, in m^2/Hz (one-sided).

    Parameters
    ----------
    frequency_hz
        ``f``, Hz, finite and > 0, any shape.
    speed_m_per_s
        ``v``, m/s, > 0.
    road_class, gd_n0_m3, waviness
        As :func:`road_psd_spatial`.
    """
    v = _check_positive('speed_m_per_s', speed_m_per_s)
    f = _check_frequencies('frequency_hz', frequency_hz)
    with np.errstate(under='ignore'):
        psd: NDArray[np.float64] = road_psd_spatial(f / v, road_class, gd_n0_m3=gd_n0_m3, waviness=waviness).reshape(
            np.shape(frequency_hz)) / v
    return psd
