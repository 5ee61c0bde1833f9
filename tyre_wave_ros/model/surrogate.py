"""Certified piecewise-Chebyshev surrogates of the model quantities.

A surrogate replaces the exact model on ``0 <= f <= surrogate.max_frequency_hz``
by Chebyshev panels: on each panel ``[a, b]`` every quantity of a *family* (the
quantities one exact evaluation yields together, e.g. the six hub-force
components) is the degree-``n`` interpolant in the ``n + 1`` Chebyshev-Lobatto
points ``f_j = (a + b)/2 + (b - a)/2 cos(pi j / n)``.  The panels are chosen
adaptively (bisection) until each is **certified**:

* the coefficient tail, ``SAFETY * (|c_(n-1)| + |c_n|)``, estimates the
  interpolation error on the panel (for an analytic function the coefficients
  fall geometrically and the error is of the size of the last ones);
* the exact model is evaluated at ``CHECK_POINTS`` points of the panel that are
  *not* interpolation nodes (the midpoints, in the angle ``theta`` of
  ``x = cos(theta)``, between nodes at both ends and in the middle of the panel),
  and the interpolant is compared with it there;
* the panel's bound for a quantity is ``max(tail, largest check error)``
  divided by the smallest modulus of that quantity on the panel: of its samples
  (nodes and check points) and of the interpolant at 129 points across the
  panel.  It is a bound on the *relative* error ``|s - e| / |e|``; where a
  quantity dips deep (an anti-resonance) the small modulus makes the bound
  larger, so such panels are split further.  A panel is accepted when the bound of every quantity of the family
  is ``<= surrogate.tolerance``.  A panel narrower than ``MIN_PANEL_WIDTH_HZ``
  that still fails is kept *uncertified*: frequencies in it (as above the band)
  use the exact model.

Zeros: the line mobilities are ``i omega`` times a compliance that is finite
at 0 Hz, so the compliance ``Y / (i 2 pi f)`` is interpolated (at
``f < STATIC_FREQUENCY_HZ`` the model freezes the structure there, and so does
the surrogate) and the relative error of the mobility is that of the
compliance.  The side-wall root 2 is ``~ omega`` at 0 Hz: ``k_2 / f`` is
interpolated likewise.  Any other quantity that passes through zero inside the
band gets an uncertified panel there and is served exactly.

Evaluation: Clenshaw's recurrence per frequency (coefficients gathered per frequency).  A long
sorted grid (a service request) is cut into rows of :data:`ROW_FREQUENCIES` consecutive
frequencies instead, each row on one panel, and the panel's polynomial in the monomial basis of
``x`` is summed by Horner's rule on all rows at once (no per-frequency gather, one buffer, real
and imaginary parts as two real planes); the few rows across a panel edge go through Clenshaw.
The monomial form is used on a panel only where its rounding (a bound from the monomial
coefficients, relative to the panel's smallest modulus) is below :data:`HORNER_ROUNDING_SHARE` of
the panel's certified bound for every quantity asked for, so the certificate stands as built; the
rows of other panels go through Clenshaw too.

This module knows nothing of threads: :func:`build_surrogate` is a plain,
deterministic function of the tyre (the node decides when and where to run
it, with one BLAS thread: :func:`single_blas_thread`).

One concept in one module: the families, their certified panels, their
evaluation and the store of built surrogates that method ``auto`` looks up.
"""

from __future__ import annotations

import contextlib
import time
import warnings
from collections import OrderedDict
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..core.errors import TyreWaveError
from . import belt as beltmod
from . import hubforce
from .array_types import BoolArray, ComplexArray, FloatArray, IntArray
from .parameters import TyreParameters
from .sidewall import sidewall_stiffness_matrices, sidewall_wavenumbers
from .strip import sidewall_circumferential_stiffness

__all__ = [
    'BuildCancelled',
    'DEGREE',
    'FAMILIES',
    'Family',
    'FamilySurrogate',
    'SurrogateError',
    'TyreSurrogate',
    'auto_build',
    'blas_controller',
    'build_surrogate',
    'family_of',
    'lookup',
    'single_blas_thread',
    'store',
]

#: Polynomial degree on each panel (n + 1 = 17 interpolation nodes).
DEGREE = 16
#: Safety factor on the coefficient tail (the tail is an estimate of the error, within a small factor).
SAFETY = 8.0
#: Indices j of the check points ``theta = pi (j + 1/2) / n`` (between nodes j and j + 1).
CHECK_POINTS = (0, DEGREE // 4, DEGREE // 2, DEGREE - 1)
#: Initial uniform panels over the band.
INITIAL_PANELS = 128
#: Smallest bound stated: the exact model is itself smooth only to about 1e-12-1e-10 relative (rounding
#: in its root polishing and guarded solves, worst where a transfer is small by cancellation: third
#: differences on 1e-3 Hz grids, test_belt_continuity.py), so no bound below 1e-10 is claimed.
ROUNDING_FLOOR = 1.0e-10
#: Narrowest panel that is split further, Hz.
MIN_PANEL_WIDTH_HZ = 1.0e-3


class SurrogateError(TyreWaveError, ValueError):
    """The surrogate cannot answer (frequency outside the certified band, unknown quantity)."""


class BuildCancelled(TyreWaveError):
    """A build was stopped by its ``cancelled`` callback (a newer tyre, or shutdown)."""


@dataclass(frozen=True)
class Family:
    """Quantities that one exact evaluation gives together.

    ``exact(tyre, f)`` returns a ``(n, len(quantities))`` complex array of the
    quantities as registered.  ``zeros[i] = (p, frozen)`` says how quantity i
    vanishes at 0 Hz: it is interpolated as ``value / (2 pi phi)**p`` with
    ``phi = max(f, STATIC_FREQUENCY_HZ)`` if ``frozen`` (the model freezes the
    quantity's frequency there) and ``phi = f`` otherwise (then the value at
    ``f < STATIC_FREQUENCY_HZ`` is taken from the static frequency, a relative
    change of order ``(1e-3 Hz / f_resonance)**2``); ``(0, False)``: as it is.
    """

    name: str
    quantities: tuple[str, ...]
    exact: Callable[[TyreParameters, FloatArray], ComplexArray]
    zeros: tuple[tuple[int, bool], ...]


_HUB_FIELDS = ('total', 'contact_patch', 'free_belt', 'free_acoustic', 'forced_acoustic', 'circumferential')


def _tyre(tyre: TyreParameters, f: FloatArray) -> ComplexArray:
    """Hub force and line mobilities from one side-wall foundation (the bulk of the work)."""
    found = beltmod.belt_foundation(tyre, f)             # the ring at max(f, STATIC_FREQUENCY_HZ), as before
    h = hubforce.hub_force_transfer(tyre, f, foundation=found)
    m = beltmod.belt_line_mobilities(tyre, f, foundation=found)
    return np.stack([getattr(h, name) for name in _HUB_FIELDS]
                    + [m.radial_input, m.radial_transfer_180deg, m.tangential_input], axis=-1)


def _sidewall(tyre: TyreParameters, f: FloatArray) -> ComplexArray:
    s = sidewall_stiffness_matrices(tyre.sidewall, f)
    k0, kt = sidewall_circumferential_stiffness(tyre.sidewall, f)
    return np.stack([s.vertical_input, s.vertical_transfer, s.horizontal_input, s.horizontal_transfer, k0, kt],
                    axis=-1)


def _roots(tyre: TyreParameters, f: FloatArray) -> ComplexArray:
    return np.asarray(sidewall_wavenumbers(tyre.sidewall, f), dtype=complex)


#: The families, keyed by name; every registered quantity not named here is always evaluated exactly.
FAMILIES: dict[str, Family] = {fam.name: fam for fam in (
    Family('tyre', ('hub_force_per_displacement', 'hub_force_contact_patch', 'hub_force_free_belt',
                    'hub_force_free_acoustic', 'hub_force_forced_acoustic', 'hub_force_circumferential',
                    'belt_radial_line_input_mobility', 'belt_radial_line_transfer_mobility_180deg',
                    'belt_tangential_line_input_mobility'),
           _tyre, ((0, False), (0, False), (0, False), (2, False), (2, True), (0, False)) + ((1, False),) * 3),
    Family('sidewall', ('sidewall_vertical_input', 'sidewall_vertical_transfer', 'sidewall_horizontal_input',
                        'sidewall_horizontal_transfer', 'sidewall_circumferential_input',
                        'sidewall_circumferential_transfer'), _sidewall, ((0, False),) * 6),
    Family('sidewall_wavenumber', ('sidewall_wavenumber_root1', 'sidewall_wavenumber_root2',
                                   'sidewall_wavenumber_root3'), _roots, ((0, False), (1, False), (0, False))),
)}

_QUANTITY_FAMILY = {q: (fam.name, i) for fam in FAMILIES.values() for i, q in enumerate(fam.quantities)}


def family_of(quantity: str) -> tuple[str, int] | None:
    """Return ``(family name, column)`` of a quantity, or None if it has no surrogate."""
    return _QUANTITY_FAMILY.get(quantity)


def _scale(family: Family, f: ArrayLike) -> FloatArray:
    """``(2 pi phi)**p`` of every column, shape ``(n, q)`` (see :class:`Family`)."""
    fa = np.asarray(f, dtype=float)
    floor = np.maximum(fa, beltmod.STATIC_FREQUENCY_HZ)
    cols = [(2.0 * np.pi * (floor if frozen else fa)) ** p for p, frozen in family.zeros]
    return np.stack(cols, axis=-1)


def _from_smooth(zeros: tuple[tuple[int, bool], ...], f: FloatArray, values: ComplexArray,
                 column: int) -> ComplexArray:
    p, frozen = zeros[column]
    if p == 0:
        return values
    phi = np.maximum(f, beltmod.STATIC_FREQUENCY_HZ) if frozen else f
    out: ComplexArray = values * (2.0 * np.pi * phi) ** p
    return out


def _exact_smooth(family: Family, tyre: TyreParameters, f: FloatArray) -> ComplexArray:
    """Return the family's exact values divided by their zero factors (:class:`Family`), shape ``(n, q)``."""
    values = np.array(family.exact(tyre, f), dtype=complex)
    if not any(p for p, _ in family.zeros):
        return values
    g = np.empty_like(values)
    low = f < beltmod.STATIC_FREQUENCY_HZ
    high = ~low
    g[high] = values[high] / _scale(family, f[high])
    if np.any(low):
        fs = np.array([beltmod.STATIC_FREQUENCY_HZ])
        at_static = np.array(family.exact(tyre, fs), dtype=complex) / _scale(family, fs)
        for i, (p, frozen) in enumerate(family.zeros):
            g[low, i] = values[low, i] / _scale(family, f[low])[:, i] if (p == 0 or frozen) else at_static[0, i]
    return g


def _lobatto(n: int) -> FloatArray:
    return np.cos(np.pi * np.arange(n + 1) / n)


def _coefficient_matrix(n: int) -> FloatArray:
    """``c = M @ v``: Chebyshev coefficients of the interpolant of the values v at the Lobatto points."""
    j = np.arange(n + 1)
    m = np.cos(np.pi * np.outer(j, j) / n) * (2.0 / n)
    m[:, 0] *= 0.5
    m[:, n] *= 0.5
    m[0, :] *= 0.5
    m[n, :] *= 0.5
    return m


def _chebyshev_rows(x: FloatArray, n: int) -> FloatArray:
    """``T_k(x)`` for k = 0..n of a 1-D ``x``, shape ``(n + 1, x.size)`` (rows: contiguous writes)."""
    t = np.empty((n + 1, x.size))
    t[0] = 1.0
    if n:
        t[1] = x
    for k in range(2, n + 1):
        np.multiply(2.0 * x, t[k - 1], out=t[k])
        t[k] -= t[k - 2]
    return t


def _clenshaw(c: ComplexArray, x: FloatArray) -> ComplexArray:
    """``sum_k c[k] T_k(x)`` of complex ``c`` ``(n + 1, m)`` at real ``x`` ``(m,)``: Clenshaw's recurrence.

    In place on contiguous rows: for one quantity faster than Chebyshev rows and a batched product
    (the values agree to rounding, test_surrogate.py).
    """
    two_x = (2.0 * x).astype(complex)             # complex once, not cast again in every step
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


#: Frequencies from which :meth:`FamilySurrogate.panels` checks whether a grid is sorted (then looks the
#: panel edges up in the grid instead of each frequency in the edges).
_SORTED_LOOKUP_MIN = 64

_NODES = _lobatto(DEGREE)
_COEF = _coefficient_matrix(DEGREE)
_CHECK_X = np.cos(np.pi * (np.asarray(CHECK_POINTS) + 0.5) / DEGREE)
_CHECK_T = _chebyshev_rows(_CHECK_X, DEGREE).T
#: A dense set of points per panel where the interpolant's smallest modulus is looked for (anti-resonances).
_DENSE_T = _chebyshev_rows(np.cos(np.linspace(0.0, np.pi, 8 * DEGREE + 1)), DEGREE).T

#: Sorted grids of at least this many frequencies are evaluated in panel rows by Horner's rule (module text).
ROWS_MIN_FREQUENCIES = 2048
#: Consecutive frequencies per row of that layout: enough that the rows are few, few enough that rows
#: across a panel edge (served by Clenshaw) are rare.
ROW_FREQUENCIES = 16
#: Largest share of a panel's certified bound that the rounding of the monomial form may take (module text).
HORNER_ROUNDING_SHARE = 1e-2
_EPS = float(np.finfo(float).eps)


def _monomial_matrix(n: int) -> FloatArray:
    """Return ``M`` with ``a = M @ c`` the monomial coefficients (powers of x) of a Chebyshev series c (exact)."""
    m = np.zeros((n + 1, n + 1))
    m[0, 0] = 1.0
    if n:
        m[1, 1] = 1.0
    for k in range(2, n + 1):                      # T_k = 2 x T_(k-1) - T_(k-2)
        m[1:, k] = 2.0 * m[:-1, k - 1]
        m[:, k] -= m[:, k - 2]
    return m


_MONO = _monomial_matrix(DEGREE)


@dataclass(frozen=True)
class FamilySurrogate:
    """The panels of one family.

    Attributes
    ----------
    family : str
    edges_hz : ndarray (p + 1,)
        Panel edges, increasing, from 0 to the band limit.
    coefficients : ndarray (p, n + 1, q), complex
        Chebyshev coefficients of each quantity (smooth form) on each panel.
    bound : ndarray (p, q)
        Certified relative error bound of each quantity on each panel.
    certified : ndarray (p,), bool
        False where a panel of the minimum width still failed (served exactly).
    samples : int
        Exact evaluations spent on the build (nodes and checks, all attempts).
    build_time_s : float
    zeros : tuple
        The family's zero factors (:class:`Family`).
    """

    family: str
    edges_hz: FloatArray
    coefficients: ComplexArray
    bound: FloatArray
    certified: BoolArray
    samples: int
    build_time_s: float
    zeros: tuple[tuple[int, bool], ...] = ()
    #: Per column tuple asked for (filled on first use): the coefficients, contiguous, as ``(K, p)`` for one
    #: column (gathered along the panels) or ``(p, K, q)`` for several, and the bounds as ``(p, q)``.
    _layouts: dict[tuple[int, ...], tuple[ComplexArray, FloatArray]] = field(
        default_factory=dict, init=False, repr=False, compare=False)
    #: Per column tuple: the monomial coefficients as real planes ``(K, 2 q, p)`` and the panels ``(p,)``
    #: where their rounding is small enough (:data:`HORNER_ROUNDING_SHARE`) (filled on first use).
    _monomials: dict[tuple[int, ...], tuple[FloatArray, BoolArray]] = field(
        default_factory=dict, init=False, repr=False, compare=False)
    #: Panel centres, inverse half-widths (set from ``edges_hz``) and whether every panel is certified.
    _centres_hz: FloatArray = field(init=False, repr=False, compare=False)
    _inverse_half_widths_per_hz: FloatArray = field(init=False, repr=False, compare=False)
    _all_certified: bool = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        edges = np.asarray(self.edges_hz, dtype=float)
        # Panel centres and inverse half-widths, and whether every panel is certified (the common case,
        # which spares panels() its per-frequency mask).
        object.__setattr__(self, '_centres_hz', 0.5 * (edges[1:] + edges[:-1]))
        object.__setattr__(self, '_inverse_half_widths_per_hz', 2.0 / (edges[1:] - edges[:-1]))
        object.__setattr__(self, '_all_certified', bool(np.all(self.certified)))

    @property
    def max_frequency_hz(self) -> float:
        """Upper end of the band, Hz."""
        return float(self.edges_hz[-1])

    def panels(self, frequency_hz: ArrayLike) -> IntArray:
        """Panel index of each frequency; -1 outside the band or in an uncertified panel."""
        f = np.asarray(frequency_hz, dtype=float)
        last = self.certified.size - 1
        if f.ndim == 1 and f.size >= _SORTED_LOOKUP_MIN and bool(np.all(f[1:] >= f[:-1])):
            # A sorted grid (NaN fails the test): the edges are looked up in f, and each run of
            # frequencies between two edges gets its panel at once; the same indices as below.
            starts = np.searchsorted(f, self.edges_hz, side='left')
            idx = np.repeat(np.arange(-1, self.edges_hz.size), np.diff(starts, prepend=0, append=f.size))
        else:
            idx = np.searchsorted(self.edges_hz, f, side='right') - 1
        np.minimum(idx, last, out=idx)                 # the band's upper edge belongs to the last panel
        if self._all_certified and f.size and f.min() >= 0.0 and f.max() <= self.edges_hz[-1]:
            return idx                                 # (a NaN fails both comparisons: the general path)
        np.maximum(idx, 0, out=idx)
        ok = (f >= 0) & (f <= self.edges_hz[-1]) & self.certified[idx]
        return np.where(ok, idx, -1)

    def evaluate(self, column: int, frequency_hz: ArrayLike) -> tuple[ComplexArray, float]:
        """Values of quantity ``column`` and the largest bound of the panels used.

        Raises
        ------
        SurrogateError
            A frequency is outside ``[0, max_frequency_hz]`` or in an uncertified panel.
        """
        values, bounds = self.evaluate_columns(frequency_hz, (column,))
        return values[:, 0], float(bounds[0])

    def evaluate_columns(self, frequency_hz: ArrayLike, columns: Iterable[int],
                         panels: IntArray | None = None) -> tuple[ComplexArray, FloatArray]:
        """Values ``(m, len(columns))`` of several quantities at once and the largest bound of each.

        ``panels`` may pass ``self.panels(frequency_hz)`` when the caller has it already.
        """
        f = np.asarray(frequency_hz, dtype=float)
        cols = tuple(int(c) for c in columns)
        if panels is None and self.covers_sorted(f):
            values, bounds = self._evaluate_rows(f, cols)
            return self._with_zeros(f, cols, values), bounds
        idx = self.panels(f) if panels is None else panels
        if np.any(idx < 0):
            i = int(np.argmax(idx < 0))
            raise SurrogateError(f'frequency {float(f[i]):g} Hz is not covered by the certified surrogate '
                                 f'(band 0-{self.max_frequency_hz:g} Hz, surrogate.max_frequency_hz)')
        values, bounds = self._evaluate_clenshaw(f, idx, cols)
        return self._with_zeros(f, cols, values), bounds

    def covers_sorted(self, frequency_hz: FloatArray) -> bool:
        """Whether ``frequency_hz`` is a sorted 1-D grid of at least :data:`ROWS_MIN_FREQUENCIES` on certified panels.

        Such a grid is evaluated in rows (module text) without a per-frequency panel lookup.
        """
        f = frequency_hz
        return bool(f.ndim == 1 and f.size >= ROWS_MIN_FREQUENCIES and self._all_certified and f[0] >= 0.0
                    and f[-1] <= self.edges_hz[-1] and np.all(f[1:] >= f[:-1]))

    def _with_zeros(self, f: FloatArray, cols: tuple[int, ...], values: ComplexArray) -> ComplexArray:
        """Apply the zero factors (:class:`Family`) of ``cols`` to smooth values ``(m, q)``, in place."""
        for j, column in enumerate(cols):
            if self.zeros[column][0]:
                values[:, j] = _from_smooth(self.zeros, f, values[:, j], column)
        return values

    def _evaluate_clenshaw(self, f: FloatArray, idx: IntArray,
                           cols: tuple[int, ...]) -> tuple[ComplexArray, FloatArray]:
        """Smooth values ``(m, q)`` (zero factors not applied) by Clenshaw per frequency, and the largest bounds."""
        x = f - self._centres_hz[idx]
        x *= self._inverse_half_widths_per_hz[idx]
        np.minimum(x, 1.0, out=x)
        np.maximum(x, -1.0, out=x)
        layout = self._layouts.get(cols)
        if layout is None:
            chosen = self.coefficients[:, :, list(cols)]
            # One column: (K, p), gathered along the panels; several: (p, K, q), gathered per panel.
            coef = np.ascontiguousarray(chosen[:, :, 0].T if len(cols) == 1 else chosen)
            layout = self._layouts.setdefault(cols, (coef, np.ascontiguousarray(self.bound[:, list(cols)])))
        coef, bound = layout
        if len(cols) == 1:
            smooth = _clenshaw(np.take(coef, idx, axis=1), x)[:, None]                 # (m, 1)
        else:
            # A gather of (K, q) complex per frequency, then one real batched product (m, 1, K) @ (m, K, 2q),
            # the complex values as float pairs: faster for several columns than einsum('km,mkq->mq') and
            # than Clenshaw on (q, m) rows.
            t = _chebyshev_rows(x, DEGREE).T                                         # (m, K)
            smooth = np.matmul(t[:, None, :], np.take(coef, idx, axis=0).view(float))[:, 0, :].view(complex)
        return smooth, np.max(bound[idx], axis=0)

    def _monomial(self, cols: tuple[int, ...]) -> tuple[FloatArray, BoolArray]:
        """Return the monomial planes ``(K, 2 q, p)`` of ``cols`` and the panels where their rounding is small."""
        if cols in self._monomials:
            return self._monomials[cols]
        c = self.coefficients[:, :, list(cols)]                                     # (p, K, q)
        a = np.einsum('jk,pkq->pjq', _MONO, c)
        # Rounding of the conversion (K-term sums) and of Horner's rule (2 n operations per plane), |x| <= 1,
        # per real plane, times 2 for the complex modulus; compared relative to the smallest modulus of the
        # interpolant on the panel (the scale of its bound).
        rounding = 2.0 * _EPS * ((DEGREE + 1) * np.einsum('jk,pkq->pq', np.abs(_MONO), np.abs(c))
                                 + 2 * DEGREE * np.sum(np.abs(a), axis=1))
        smallest = np.min(np.abs(np.einsum('dk,pkq->pdq', _DENSE_T, c)), axis=1)
        with np.errstate(invalid='ignore'):
            ok = np.all(rounding <= HORNER_ROUNDING_SHARE * self.bound[:, list(cols)] * smallest, axis=1)
        planes = np.ascontiguousarray(np.stack([a.real, a.imag], axis=-1).reshape(a.shape[:2] + (-1,))
                                      .transpose(1, 2, 0))
        return self._monomials.setdefault(cols, (planes, ok))

    def _evaluate_rows(self, f: FloatArray, cols: tuple[int, ...]) -> tuple[ComplexArray, FloatArray]:
        """Smooth values ``(m, q)`` at ``f`` (:meth:`covers_sorted`) by Horner's rule on rows, and the largest bounds.

        Consecutive frequencies fill rows of ``L =`` :data:`ROW_FREQUENCIES`, laid out ``(L, R)`` so
        that every step of Horner's rule is one product and one sum over whole planes ``(2 q, L, R)``
        with each row's coefficients broadcast along L.  A row whose frequencies are not all on one
        panel (at most one per panel edge), a row on a panel where the monomial form's rounding is not
        small enough (:meth:`_monomial`) and the last ``m mod L`` frequencies go through Clenshaw.
        """
        mono, panel_ok = self._monomial(cols)
        n_row = ROW_FREQUENCIES
        n = f.size // n_row
        full = n * n_row
        last = self.certified.size - 1
        ends = np.searchsorted(self.edges_hz, np.stack([f[:full:n_row], f[n_row - 1:full:n_row]]), side='right') - 1
        np.minimum(ends, last, out=ends)                # the band's upper edge belongs to the last panel
        first = ends[0]                                                               # (R,) panel of each row
        whole = (first == ends[1]) & panel_ok[first]
        x = np.ascontiguousarray(f[:full].reshape(n, n_row).T)                        # (L, R)
        x -= self._centres_hz[first]
        x *= self._inverse_half_widths_per_hz[first]
        np.minimum(x, 1.0, out=x)
        np.maximum(x, -1.0, out=x)
        a = np.take(mono, first, axis=2)                                              # (K, 2 q, R)
        b = np.empty((a.shape[1],) + x.shape)                                         # (2 q, L, R)
        b[...] = a[-1][:, None, :]
        for k in range(a.shape[0] - 2, -1, -1):
            b *= x
            b += a[k][:, None, :]
        values = np.empty((f.size, len(cols)), dtype=complex)
        for j in range(len(cols)):                       # back to the order of f, plane by plane
            column = values[:full, j]
            column.real.reshape(n, n_row)[...] = b[2 * j].T
            column.imag.reshape(n, n_row)[...] = b[2 * j + 1].T
        bound = self.bound[:, list(cols)]
        bounds = np.max(bound[first], axis=0)
        rest = np.concatenate([(np.flatnonzero(~whole)[:, None] * n_row + np.arange(n_row)).reshape(-1),
                               np.arange(full, f.size)])
        if rest.size:
            f_rest = f[rest]
            idx = np.minimum(np.searchsorted(self.edges_hz, f_rest, side='right') - 1, last)
            values[rest], rest_bounds = self._evaluate_clenshaw(f_rest, idx, cols)
            np.maximum(bounds, rest_bounds, out=bounds)
        return values, bounds


#: Exact samples evaluated at once during a build; between two chunks the build may be cancelled or paused
#: (the node pauses it while it computes an exact answer: both compete for the GIL on one process).
SAMPLE_CHUNK = 1024


def _fit_panels(family: Family, tyre: TyreParameters, a: FloatArray, b: FloatArray,
                cancelled: Callable[[], bool] | None = None) -> tuple[ComplexArray, FloatArray, int]:
    """Sample, fit and certify the panels ``[a_i, b_i]``; returns (coefficients, bounds, samples)."""
    mid, half = 0.5 * (a + b), 0.5 * (b - a)
    f_nodes = mid[:, None] + half[:, None] * _NODES[None, :]
    f_check = mid[:, None] + half[:, None] * _CHECK_X[None, :]
    f_all = np.concatenate([f_nodes, f_check], axis=1).reshape(-1)
    f_all = np.clip(f_all, 0.0, None)
    chunks = []
    for i in range(0, f_all.size, SAMPLE_CHUNK):     # pointwise in frequency: chunking changes no value
        if i and cancelled is not None and cancelled():
            raise BuildCancelled(family.name)
        chunks.append(_exact_smooth(family, tyre, f_all[i:i + SAMPLE_CHUNK]))
    values = np.concatenate(chunks).reshape(a.size, DEGREE + 1 + len(CHECK_POINTS), -1)
    v_nodes, v_check = values[:, :DEGREE + 1], values[:, DEGREE + 1:]
    coef = np.einsum('kj,pjq->pkq', _COEF, v_nodes)
    tail = SAFETY * (np.abs(coef[:, -1]) + np.abs(coef[:, -2]))
    check_err = np.max(np.abs(np.einsum('ck,pkq->pcq', _CHECK_T, coef) - v_check), axis=1)
    # Relative to the smallest modulus on the panel: of the samples, and of the interpolant on a dense
    # set (a dip between the samples would otherwise make the pointwise relative error exceed the bound).
    scale = np.minimum(np.min(np.abs(values), axis=1),
                       np.min(np.abs(np.einsum('dk,pkq->pdq', _DENSE_T, coef)), axis=1))
    with np.errstate(divide='ignore', invalid='ignore'):
        bound = np.maximum(tail, check_err) / scale
    bound = np.where(np.isfinite(bound), np.maximum(bound, ROUNDING_FLOOR), np.inf)
    return coef, bound, f_all.size


def build_family(family: Family, tyre: TyreParameters, max_frequency_hz: float, tolerance: float,
                 cancelled: Callable[[], bool] | None = None) -> FamilySurrogate:
    """Build the certified panels of ``family`` for ``tyre`` on ``[0, max_frequency_hz]`` (see the module text).

    ``cancelled``, if given, is asked before each round and each chunk (:data:`SAMPLE_CHUNK`) of exact
    samples; when it returns True the build stops with :class:`BuildCancelled`. It may also block, to
    pause the build.
    """
    t0 = time.perf_counter()
    edges = np.linspace(0.0, max_frequency_hz, INITIAL_PANELS + 1)
    a, b = edges[:-1], edges[1:]
    done_a, done_b, done_c, done_bound, done_ok = [], [], [], [], []
    samples = 0
    while a.size:
        if cancelled is not None and cancelled():
            raise BuildCancelled(family.name)
        coef, bound, n = _fit_panels(family, tyre, a, b, cancelled)
        samples += n
        worst = np.max(bound, axis=1)
        ok = worst <= tolerance
        narrow = (b - a) <= 2.0 * MIN_PANEL_WIDTH_HZ
        keep = ok | narrow
        done_a.append(a[keep])
        done_b.append(b[keep])
        done_c.append(coef[keep])
        done_bound.append(bound[keep])
        done_ok.append(ok[keep])
        split_a, split_b = a[~keep], b[~keep]
        m = 0.5 * (split_a + split_b)
        a, b = np.concatenate([split_a, m]), np.concatenate([m, split_b])
    lo = np.concatenate(done_a)
    order = np.argsort(lo)
    edges = np.append(lo[order], np.concatenate(done_b)[order][-1])
    return FamilySurrogate(family.name, edges, np.concatenate(done_c)[order], np.concatenate(done_bound)[order],
                           np.concatenate(done_ok)[order], samples, time.perf_counter() - t0, family.zeros)


@dataclass(frozen=True)
class TyreSurrogate:
    """The surrogates of every family for one tyre.

    Attributes
    ----------
    tyre : TyreParameters
    families : dict
        Family name -> :class:`FamilySurrogate`.
    build_time_s : float
    """

    tyre: TyreParameters
    families: dict[str, FamilySurrogate]
    build_time_s: float

    @property
    def samples(self) -> int:
        """Exact evaluations spent on the build."""
        return sum(s.samples for s in self.families.values())

    @property
    def panels(self) -> int:
        """Number of panels over all families."""
        return sum(s.certified.size for s in self.families.values())

    @property
    def certified_bound(self) -> float:
        """The largest certified relative error bound of any quantity on any certified panel."""
        return max(float(np.max(np.where(s.certified[:, None], s.bound, 0.0))) for s in self.families.values())

    @property
    def uncertified_panels(self) -> int:
        """Panels served by the exact model (they failed at the minimum width)."""
        return sum(int(np.sum(~s.certified)) for s in self.families.values())

    def evaluate(self, quantity: str, frequency_hz: ArrayLike) -> tuple[ComplexArray, float]:
        """Values of ``quantity`` at ``frequency_hz`` and their error bound; :class:`SurrogateError` if not covered."""
        fam = family_of(quantity)
        if fam is None or fam[0] not in self.families:
            raise SurrogateError(f'quantity {quantity!r} has no surrogate; use the exact method')
        return self.families[fam[0]].evaluate(fam[1], frequency_hz)

    def try_evaluate(self, quantity: str, frequency_hz: ArrayLike) -> tuple[ComplexArray, float] | None:
        """Like :meth:`evaluate`, but None if a frequency is not on a certified panel (panels looked up once)."""
        fam = family_of(quantity)
        if fam is None or fam[0] not in self.families:
            return None
        surrogate = self.families[fam[0]]
        f = np.asarray(frequency_hz, dtype=float)
        idx = None if surrogate.covers_sorted(f) else surrogate.panels(f)
        if idx is not None and np.any(idx < 0):
            return None
        values, bounds = surrogate.evaluate_columns(f, (fam[1],), panels=idx)
        return values[:, 0], float(bounds[0])

    def hub_force_transfer(self, frequency_hz: ArrayLike) -> hubforce.HubForceTransfer | None:
        """Return the hub-force components from the surrogate, or None if a frequency is not covered."""
        f = np.atleast_1d(np.asarray(frequency_hz, dtype=float)).reshape(-1)
        fam = self.families.get('tyre')
        if fam is None:
            return None
        idx = None if fam.covers_sorted(f) else fam.panels(f)
        if idx is not None and np.any(idx < 0):
            return None
        values, _ = fam.evaluate_columns(f, range(len(_HUB_FIELDS)), panels=idx)
        parts = {name: values[:, i] for i, name in enumerate(_HUB_FIELDS)}
        return hubforce.HubForceTransfer(frequency_hz=f, **parts,
                                         includes_circumferential=bool(self.tyre.coupling.include_circumferential_term))


_CONTROLLER: list[Any] = []


def blas_controller() -> Any:
    """Return the process's threadpoolctl controller, scanning the loaded libraries once (None if missing).

    Call it from the main thread before any worker thread uses :func:`single_blas_thread`: the scan
    runs Python inside the dynamic loader's ``dl_iterate_phdr`` lock, and a scan on a worker thread
    deadlocks with a main thread that imports an extension module (``dlopen`` under the GIL), as
    when the node imports its message type support while the first build starts.
    """
    if not _CONTROLLER:
        try:
            from threadpoolctl import ThreadpoolController
        except ImportError:  # optional: rosdep has no key for it (package.xml)
            warnings.warn('threadpoolctl is not installed: surrogate builds and fits use the BLAS library\'s '
                          'own thread count (pip install threadpoolctl limits them to one)', RuntimeWarning,
                          stacklevel=2)
            _CONTROLLER.append(None)
        else:
            _CONTROLLER.append(ThreadpoolController())
    return _CONTROLLER[0]


@contextlib.contextmanager
def single_blas_thread() -> Iterator[None]:
    """Run the block with one BLAS/OpenMP thread (threadpoolctl); a no-op if threadpoolctl is missing.

    A multi-threaded OpenBLAS on a busy machine with few cores makes a fit many times slower, and the
    batched 3x3/6x6 solves of the model gain nothing from threads.
    The limit is process-wide while the block runs.  See :func:`blas_controller`.
    """
    controller = blas_controller()
    if controller is None:  # pragma: no cover
        yield
        return
    with controller.limit(limits=1):
        yield


def build_surrogate(tyre: TyreParameters, families: tuple[str, ...] | None = None,
                    max_frequency_hz: float | None = None, tolerance: float | None = None) -> TyreSurrogate:
    """Build the certified surrogate of ``tyre`` (all families unless ``families`` names some).

    ``max_frequency_hz`` and ``tolerance`` default to ``tyre.surrogate``.  Deterministic;
    call it inside :func:`single_blas_thread` when other work shares the machine.
    """
    t0 = time.perf_counter()
    f_max = tyre.surrogate.max_frequency_hz if max_frequency_hz is None else float(max_frequency_hz)
    tol = tyre.surrogate.tolerance if tolerance is None else float(tolerance)
    names = tuple(FAMILIES) if families is None else tuple(families)
    unknown = [n for n in names if n not in FAMILIES]
    if unknown:
        raise SurrogateError(f'unknown surrogate family {unknown[0]!r}; known: {", ".join(FAMILIES)}')
    built = {name: build_family(FAMILIES[name], tyre, f_max, tol) for name in names}
    return TyreSurrogate(tyre, built, time.perf_counter() - t0)


#: A one-shot front end (the CLI) builds a surrogate for ``auto`` only for at least this many
#: frequencies: about the number whose exact hub force costs as much as a build.
AUTO_BUILD_MIN_FREQUENCIES = 20000


def auto_build(tyre: TyreParameters, quantity: str, frequency_hz: ArrayLike | None = None,
               force: bool = False) -> TyreSurrogate | None:
    """Build and store the surrogate of ``quantity``'s family if a request this large pays for it (or ``force``).

    Returns the stored surrogate (new or already there), or None (no family, too few frequencies).
    """
    fam = family_of(quantity)
    have = lookup(tyre)
    if fam is None or not tyre.surrogate.enabled:
        return None
    if have is not None and fam[0] in have.families:
        return have
    if not force and (0 if frequency_hz is None else np.size(frequency_hz)) < AUTO_BUILD_MIN_FREQUENCIES:
        return None
    with single_blas_thread():
        built = build_surrogate(tyre, families=(fam[0],))
    if have is not None:
        built = TyreSurrogate(tyre, have.families | built.families, have.build_time_s + built.build_time_s)
    store(built)
    return built


#: Surrogates that method ``auto`` may use, keyed by tyre (the most recent STORE_SIZE).
STORE_SIZE = 4
_STORE: OrderedDict[TyreParameters, TyreSurrogate] = OrderedDict()


def store(surrogate: TyreSurrogate) -> None:
    """Make ``surrogate`` the one :func:`lookup` returns for its tyre (used by method ``auto``)."""
    _STORE[surrogate.tyre] = surrogate
    _STORE.move_to_end(surrogate.tyre)
    while len(_STORE) > STORE_SIZE:
        _STORE.popitem(last=False)


def lookup(tyre: TyreParameters) -> TyreSurrogate | None:
    """Return the stored surrogate of ``tyre``, or None."""
    return _STORE.get(tyre)


def clear_store() -> None:
    """Forget every stored surrogate (method ``auto`` is then exact until :func:`store` is called again)."""
    _STORE.clear()
