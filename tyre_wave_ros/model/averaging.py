"""Width-fluctuation average and the side-wall stiffness dispatcher (paper Section 3.3).

The paper averages nine transfer functions with a 0.3 % standard deviation
of the side-wall width ``l_s`` without naming the quadrature.  Here the
length is a normal random variable ``l = l_s (1 + sigma X)``, ``X ~ N(0, 1)``,
and the expectation of the complex stiffness is taken with probabilists'
Gauss-Hermite quadrature of ``n`` nodes (exact for polynomials in ``X`` up to
degree ``2n - 1``).  Only the length in the boundary problem varies (the
phases ``exp(-i k_p l)`` of Eq. 4); radius, angles and wavenumbers are those
of the mean side-wall, as for the paper's plate strip.
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import ArrayLike

from .array_types import ComplexArray, FloatArray
from .parameters import SIDEWALL_STIFFNESS_MODELS, SidewallParameters
from .sidewall import SidewallStiffness, sidewall_stiffness_lengths, sidewall_stiffness_matrices
from .strip import belt_wavenumber_modified_stiffness, belt_wavenumber_modified_stiffness_lengths

__all__ = ['gauss_hermite_lengths', 'sidewall_stiffness', 'vertical_sidewall_stiffness',
           'width_averaged_stiffness']


def gauss_hermite_lengths(length_m: float, relative_std: float, samples: int) -> tuple[FloatArray, FloatArray]:
    """Return the lengths (m) and weights (sum 1) of the Gauss-Hermite width average.

    ``samples`` nodes of ``N(length_m, (relative_std length_m)^2)``; one node or
    ``relative_std = 0`` gives the mean length with weight 1.
    """
    if samples < 1:
        raise ValueError(f'samples must be >= 1, got {samples}')
    if relative_std == 0 or samples == 1:
        return np.array([float(length_m)]), np.array([1.0])
    x, w = _hermegauss(int(samples))
    return length_m * (1.0 + relative_std * x), w / w.sum()


@functools.lru_cache(maxsize=16)
def _hermegauss(samples: int) -> tuple[FloatArray, FloatArray]:
    """Gauss-Hermite (probabilists') nodes and weights, computed once per ``samples`` (read-only)."""
    x, w = np.polynomial.hermite_e.hermegauss(samples)
    x.setflags(write=False)
    w.setflags(write=False)
    return x, w


def width_averaged_stiffness(sw: SidewallParameters, frequency_hz: ArrayLike,
                             belt_wavenumber_per_m: ArrayLike | None = None, samples: int | None = None,
                             relative_std: float | None = None,
                             free_wavenumbers: ArrayLike | None = None) -> SidewallStiffness:
    """Return the side-wall stiffness averaged over the width fluctuation (Section 3.3, Fig. 12).

    Parameters
    ----------
    belt_wavenumber_per_m:
        ``None`` averages the plain Section 2 stiffness; otherwise the
        belt-wavenumber modified stiffness (1/m, scalar or ``(n_freq,)``) is averaged.
    samples, relative_std:
        Override ``sw.width_fluctuation_samples`` and ``sw.width_fluctuation_relative_std``.
    free_wavenumbers:
        Optional roots of Eq. (2), ``(n_freq, 3)``, 1/m (:func:`.sidewall.sidewall_wavenumbers`).

    Notes
    -----
    Only the boundary problem's length varies between the nodes, so the roots (and their
    belt-wavenumber modification) are computed once and all nodes are solved in one pass
    (:func:`.sidewall.sidewall_stiffness_lengths`).
    """
    n = sw.width_fluctuation_samples if samples is None else int(samples)
    sigma = sw.width_fluctuation_relative_std if relative_std is None else float(relative_std)
    lengths, weights = gauss_hermite_lengths(sw.length_m, sigma, n)
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    if belt_wavenumber_per_m is None:
        k_in, k_tr = sidewall_stiffness_lengths(sw, f, lengths, free_wavenumbers=free_wavenumbers)
    else:
        k_in, k_tr = belt_wavenumber_modified_stiffness_lengths(sw, f, belt_wavenumber_per_m, lengths,
                                                                free_wavenumbers)
    w = weights[:, None, None, None]
    return SidewallStiffness(f, np.sum(w * k_in, axis=0), np.sum(w * k_tr, axis=0))


def sidewall_stiffness(sw: SidewallParameters, frequency_hz: ArrayLike, model: str = 'plain',
                       belt_wavenumber_per_m: ArrayLike | None = None,
                       free_wavenumbers: ArrayLike | None = None) -> SidewallStiffness:
    """Return the side-wall stiffness of the chosen coupling model (schema ``coupling.*``).

    Parameters
    ----------
    model:
        ``'plain'`` (Section 2), ``'belt_wavenumber'`` (Section 3.3, Eq. 38a on all
        three roots) or ``'belt_wavenumber_averaged'`` (also width-averaged).
    belt_wavenumber_per_m:
        Real belt wavenumber ``k_x``, 1/m (scalar or ``(n_freq,)``); required by the
        belt-wavenumber models, e.g. from :func:`.strip.dominant_belt_wavenumber`.
    free_wavenumbers:
        Optional roots of Eq. (2) of ``sw`` at ``frequency_hz``, ``(n_freq, 3)``, 1/m
        (:func:`.sidewall.sidewall_wavenumbers`), if the caller has them: they are not recomputed.

    Raises
    ------
    ValueError
        Unknown model, or a belt-wavenumber model without ``belt_wavenumber_per_m``.
    """
    _check_model(model, belt_wavenumber_per_m)
    if model == 'plain':
        return sidewall_stiffness_matrices(sw, frequency_hz, free_wavenumbers=free_wavenumbers)
    assert belt_wavenumber_per_m is not None                                # _check_model: not plain
    if model == 'belt_wavenumber':
        return belt_wavenumber_modified_stiffness(sw, frequency_hz, belt_wavenumber_per_m,
                                                  free_wavenumbers=free_wavenumbers)
    return width_averaged_stiffness(sw, frequency_hz, belt_wavenumber_per_m, free_wavenumbers=free_wavenumbers)


def vertical_sidewall_stiffness(sw: SidewallParameters, frequency_hz: ArrayLike, model: str = 'plain',
                                belt_wavenumber_per_m: ArrayLike | None = None,
                                free_wavenumbers: ArrayLike | None = None) -> tuple[ComplexArray, ComplexArray]:
    """Return the vertical input and transfer stiffness ``[:, 0, 0]`` of :func:`sidewall_stiffness`, N/m^2.

    The same numbers (same operations on the vertical column), without computing the horizontal
    column and rows: what the belt foundation (:func:`.belt.belt_foundation`) needs.  Arguments and
    errors as for :func:`sidewall_stiffness`.

    Returns
    -------
    (input_n_per_m2, transfer_n_per_m2):
        Complex, shape ``(n_freq,)``; the transfer with the sign of Eq. (15).
    """
    _check_model(model, belt_wavenumber_per_m)
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    if model == 'belt_wavenumber_averaged':
        lengths, weights = gauss_hermite_lengths(sw.length_m, sw.width_fluctuation_relative_std,
                                                 sw.width_fluctuation_samples)
    else:
        lengths, weights = np.array([sw.length_m]), None
    if model == 'plain':
        k_in, k_tr = sidewall_stiffness_lengths(sw, f, lengths, free_wavenumbers=free_wavenumbers, vertical_only=True)
    else:
        assert belt_wavenumber_per_m is not None                            # _check_model: not plain
        k_in, k_tr = belt_wavenumber_modified_stiffness_lengths(sw, f, belt_wavenumber_per_m, lengths,
                                                                free_wavenumbers, vertical_only=True)
    k_in, k_tr = k_in[:, :, 0, 0], k_tr[:, :, 0, 0]
    if weights is None:
        return k_in[0], k_tr[0]
    w = weights[:, None]
    return np.sum(w * k_in, axis=0), np.sum(w * k_tr, axis=0)


def _check_model(model: str, belt_wavenumber_per_m: ArrayLike | None) -> None:
    if model not in SIDEWALL_STIFFNESS_MODELS:
        raise ValueError(f'side-wall stiffness model {model!r} is not known; use one of '
                         + ', '.join(repr(m) for m in SIDEWALL_STIFFNESS_MODELS))
    if model != 'plain' and belt_wavenumber_per_m is None:
        raise ValueError(f'side-wall stiffness model {model!r} needs belt_wavenumber_per_m (1/m), e.g. '
                         'tyre_wave_ros.model.strip.dominant_belt_wavenumber(tyre.belt, tyre.pressure_pa, f)')
