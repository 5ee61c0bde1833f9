"""The surrogate's evaluation as landed before the real-plane Clenshaw: the reference of an A/B test and a bench.

Kept in behaviour: the panel of each frequency by ``searchsorted`` in the edges; for one column
complex Clenshaw on the coefficients gathered per frequency; for several columns Chebyshev rows
and one batched real product per frequency.  :func:`evaluate_columns_reference` takes a
:class:`tyre_wave_ros.model.surrogate.FamilySurrogate` and must give the same values as its
:meth:`~tyre_wave_ros.model.surrogate.FamilySurrogate.evaluate_columns` to rounding
(``test/model/test_surrogate_evaluation.py``); ``bench/bench_surrogate.py`` times both in one
process.  Not used by the model itself.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike

from tyre_wave_ros.model import belt
from tyre_wave_ros.model.array_types import ComplexArray, FloatArray, IntArray
from tyre_wave_ros.model.surrogate import DEGREE, FamilySurrogate

__all__ = ['clenshaw_reference', 'evaluate_columns_reference', 'panels_reference']


def panels_reference(fam: FamilySurrogate, frequency_hz: ArrayLike) -> IntArray:
    """Panel index of each frequency; -1 outside the band or in an uncertified panel (as landed)."""
    f = np.asarray(frequency_hz, dtype=float)
    last = fam.certified.size - 1
    idx = np.searchsorted(fam.edges_hz, f, side='right') - 1
    np.minimum(idx, last, out=idx)
    if bool(np.all(fam.certified)) and f.size and f.min() >= 0.0 and f.max() <= fam.edges_hz[-1]:
        return idx
    np.maximum(idx, 0, out=idx)
    ok = (f >= 0) & (f <= fam.edges_hz[-1]) & fam.certified[idx]
    return np.where(ok, idx, -1)


def _chebyshev_rows(x: FloatArray, n: int) -> FloatArray:
    t = np.empty((n + 1, x.size))
    t[0] = 1.0
    if n:
        t[1] = x
    for k in range(2, n + 1):
        np.multiply(2.0 * x, t[k - 1], out=t[k])
        t[k] -= t[k - 2]
    return t


def clenshaw_reference(c: ComplexArray, x: FloatArray) -> ComplexArray:
    """``sum_k c[k] T_k(x)`` of complex ``c`` ``(n + 1, m)`` at real ``x`` ``(m,)`` (complex Clenshaw, as landed)."""
    two_x = (2.0 * x).astype(complex)
    b1 = c[-1].copy()
    b2 = np.zeros_like(b1)
    b = np.empty_like(b1)
    for k in range(c.shape[0] - 2, 0, -1):
        np.multiply(two_x, b1, out=b)
        b -= b2
        b += c[k]
        b2, b1, b = b1, b, b2
    out: ComplexArray = b1 * x
    out -= b2
    out += c[0]
    return out


def _from_smooth(zeros: tuple[tuple[int, bool], ...], f: FloatArray, values: ComplexArray,
                 column: int) -> ComplexArray:
    p, frozen = zeros[column]
    if p == 0:
        return values
    phi = np.maximum(f, belt.STATIC_FREQUENCY_HZ) if frozen else f
    out: ComplexArray = values * (2.0 * np.pi * phi) ** p
    return out


def evaluate_columns_reference(fam: FamilySurrogate, frequency_hz: ArrayLike,
                               columns: Iterable[int]) -> tuple[ComplexArray, FloatArray]:
    """Values ``(m, len(columns))`` and the largest bound of each column, as landed (every frequency covered)."""
    f = np.asarray(frequency_hz, dtype=float)
    idx = panels_reference(fam, f)
    if np.any(idx < 0):
        raise ValueError('a frequency is not covered by the certified surrogate')
    cols = tuple(int(c) for c in columns)
    edges = np.asarray(fam.edges_hz, dtype=float)
    x = f - 0.5 * (edges[1:] + edges[:-1])[idx]
    x *= (2.0 / (edges[1:] - edges[:-1]))[idx]
    np.minimum(x, 1.0, out=x)
    np.maximum(x, -1.0, out=x)
    chosen = fam.coefficients[:, :, list(cols)]
    bound = np.ascontiguousarray(fam.bound[:, list(cols)])
    if len(cols) == 1:
        coef = np.ascontiguousarray(chosen[:, :, 0].T)
        smooth = clenshaw_reference(np.take(coef, idx, axis=1), x)[None, :]
    else:
        coef = np.ascontiguousarray(chosen)
        t = _chebyshev_rows(x, DEGREE).T
        values = np.matmul(t[:, None, :], np.take(coef, idx, axis=0).view(float))[:, 0, :].view(complex)
        smooth = values.T
    for j, column in enumerate(cols):
        smooth[j] = _from_smooth(fam.zeros, f, smooth[j], column)
    return smooth.T, np.max(bound[idx], axis=0)
