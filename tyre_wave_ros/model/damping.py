"""Damping laws of the complex moduli: the paper's constant loss factor, or a causal relaxation law.

The paper writes every lossy modulus as ``X (1 + i eta)`` at every frequency
(``damping.law: loss_factor``).  That law is not causal: its imaginary part does
not vanish at 0 Hz and it has no Kramers-Kronig partner, so no real impulse
response has it.  ``damping.law: causal`` replaces each such modulus by a
generalized Maxwell (Prony) law, a departure from the paper (derivation in
``docs/damping.md``)::

    X(omega) = X_ref s (1 + sum_k g_k i omega tau_k / (1 + i omega tau_k)),   g_k >= 0

* relaxation frequencies ``f_k = 1 / (2 pi tau_k)`` log-spaced,
  ``damping.terms_per_decade`` per decade, from ``BAND_EXTENSION_DECADES``
  below ``damping.band_min_hz`` to as far above ``damping.band_max_hz``;
* weights ``g_k`` by non-negative least squares so that the loss factor
  ``Im X / Re X`` equals the paper's ``eta`` on collocation points of the band
  (the condition ``sum_k g_k (h_k - eta r_k) = eta`` is linear in ``g``, with
  ``h_k = omega tau_k / (1 + omega^2 tau_k^2)`` and ``r_k = omega^2 tau_k^2 / (1 + omega^2 tau_k^2)``;
  it is reweighted by ``1 / Re X`` a few times so that the error in ``eta`` itself is minimised);
* the scale ``s`` makes ``Re X(f_ref) = X_ref`` at ``damping.reference_frequency_hz``; for the
  tensions (``N_s = P a_s``, the belt's ``N_c`` and ``N_z``, pre-stresses in equilibrium with the
  pressure) at ``damping.tension_reference_frequency_hz``, 0 by default, so that their static
  value stays the equilibrium value.

Every term is a causal first-order relaxation (a pole at ``s = -1/tau_k``), so the law
is Kramers-Kronig consistent, passive (``Im X >= 0`` for ``omega > 0``, as ``g_k >= 0``)
and real at 0 Hz (``X(0) = X_ref s``, the relaxed modulus).  The loss factor is certified
on a check grid of the band: its largest relative error ``max |eta(f)/eta - 1|`` must be at
most ``damping.loss_factor_tolerance``, else the tyre is refused (:func:`certified_spectrum`).

This module imports no model module but the parameter schema, so that the parameter
dataclasses can certify a causal tyre when it is built.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from ..core.errors import TyreWaveError
from .array_types import ComplexArray, FloatArray
from .parameter_specs import DAMPING_LAWS

__all__ = [
    'BAND_EXTENSION_DECADES',
    'CHECK_POINTS',
    'DAMPING_LAWS',
    'DampingDesignError',
    'DampingLaw',
    'RelaxationSpectrum',
    'certified_spectrum',
    'damped_modulus',
    'damped_modulus_omega',
    'loss_factor_of',
    'relaxation_spectrum',
]

#: Relaxation frequencies reach this many decades beyond each end of the band, so that the
#: loss factor is flat up to the band edges.
BAND_EXTENSION_DECADES = 0.5
#: Collocation points of the weights per relaxation term.
COLLOCATION_POINTS_PER_TERM = 8
#: Reweighting passes of the non-negative least squares (error in eta, not in eta Re X).
REWEIGHTING_PASSES = 6
#: Log-spaced frequencies of the band on which the loss factor is certified.
CHECK_POINTS = 2001


class DampingDesignError(TyreWaveError, ValueError):
    """The causal law cannot meet its loss-factor tolerance with the parameters given."""


class DampingLaw(Protocol):
    """The damping parameters a law needs (``damping.*``, :class:`.parameters.DampingParameters`)."""

    @property
    def law(self) -> str:
        """``'loss_factor'`` or ``'causal'``."""

    @property
    def reference_frequency_hz(self) -> float:
        """Frequency at which the causal modulus's real part equals the paper's, Hz."""

    @property
    def tension_reference_frequency_hz(self) -> float:
        """The same for the tensions (pre-stresses in equilibrium with the pressure), Hz."""

    @property
    def band_min_hz(self) -> float:
        """Lower end of the band of the loss factor, Hz."""

    @property
    def band_max_hz(self) -> float:
        """Upper end of the band of the loss factor, Hz."""

    @property
    def terms_per_decade(self) -> int:
        """Relaxation terms per decade."""

    @property
    def loss_factor_tolerance(self) -> float:
        """Largest relative error of the loss factor over the band."""


@dataclass(frozen=True)
class RelaxationSpectrum:
    """A generalized Maxwell law ``X(omega) / X_ref = s (1 + sum_k g_k i omega tau_k / (1 + i omega tau_k))``.

    Attributes
    ----------
    loss_factor : float
        The paper's eta that the law follows over the band.
    relaxation_frequency_hz : ndarray, shape (K,)
        ``f_k = 1 / (2 pi tau_k)``, Hz (the poles of the law are at ``s = -2 pi f_k``).
    weights : ndarray, shape (K,)
        ``g_k >= 0``, relative to the relaxed (static) modulus.
    scale : float
        ``s = 1 / Re(1 + sum_k g_k i omega_ref tau_k / (1 + i omega_ref tau_k))``.
    band_hz : tuple of float
        The band ``(f_min, f_max)`` of the certificate, Hz.
    max_loss_factor_error : float
        ``max |eta(f) / eta - 1|`` on :data:`CHECK_POINTS` log-spaced frequencies of the band (0 if eta = 0).
    """

    loss_factor: float
    relaxation_frequency_hz: FloatArray
    weights: FloatArray
    scale: float
    band_hz: tuple[float, float]
    max_loss_factor_error: float

    def factor_omega(self, omega_rad_per_s: ArrayLike) -> ComplexArray:
        """Return ``X(omega) / X_ref`` at the angular frequencies ``omega`` (rad/s), complex, their shape."""
        w = np.asarray(omega_rad_per_s, dtype=float)
        if self.weights.size == 0:
            return np.full(w.shape, self.scale + 0j)
        x = 1j * w[..., None] / (2.0 * np.pi * self.relaxation_frequency_hz)       # i omega tau_k
        out: ComplexArray = self.scale * (1.0 + np.sum(self.weights * (x / (1.0 + x)), axis=-1))
        return out

    def factor(self, frequency_hz: ArrayLike) -> ComplexArray:
        """Return ``X(f) / X_ref`` at ``frequency_hz`` (Hz), complex, the shape of ``frequency_hz``."""
        return self.factor_omega(2.0 * np.pi * np.asarray(frequency_hz, dtype=float))

    @property
    def static_factor(self) -> float:
        """``X(0) / X_ref = s``: the relaxed modulus relative to the paper's."""
        return self.scale

    @property
    def high_frequency_factor(self) -> float:
        """``X(inf) / X_ref = s (1 + sum g_k)``: the unrelaxed modulus relative to the paper's."""
        return self.scale * (1.0 + float(np.sum(self.weights)))


def _key(loss_factor: float) -> float:
    """Return the loss factor rounded to 12 significant digits (the moduli give it back as ``Im X / Re X``)."""
    return float(f'{loss_factor:.12g}')


def relaxation_spectrum(loss_factor: float, band_min_hz: float, band_max_hz: float, terms_per_decade: int,
                        reference_frequency_hz: float) -> RelaxationSpectrum:
    """Return the generalized Maxwell law of loss factor ``loss_factor`` over the band (module docstring).

    Parameters
    ----------
    loss_factor : float
        The paper's eta, >= 0; 0 gives the constant real law (no terms).
    band_min_hz, band_max_hz : float
        The band over which the loss factor follows eta, Hz, ``0 < band_min_hz < band_max_hz``.
    terms_per_decade : int
        Relaxation terms per decade (>= 1).
    reference_frequency_hz : float
        ``Re X(f_ref) = X_ref`` here, Hz (>= 0; 0: the static value is the paper's).

    Results are cached (the design is a small non-negative least-squares problem).
    """
    return _spectrum(_key(float(loss_factor)), float(band_min_hz), float(band_max_hz), int(terms_per_decade),
                     float(reference_frequency_hz))


@functools.lru_cache(maxsize=256)
def _spectrum(eta: float, band_min_hz: float, band_max_hz: float, terms_per_decade: int,
              reference_frequency_hz: float) -> RelaxationSpectrum:
    if not (eta >= 0.0 and 0.0 < band_min_hz < band_max_hz and terms_per_decade >= 1
            and reference_frequency_hz >= 0.0):
        raise DampingDesignError(
            f'causal damping law: need loss factor >= 0, 0 < band_min_hz < band_max_hz, terms_per_decade >= 1 and '
            f'reference_frequency_hz >= 0 (got {eta!r}, {band_min_hz!r}, {band_max_hz!r}, {terms_per_decade!r}, '
            f'{reference_frequency_hz!r})')
    band = (band_min_hz, band_max_hz)
    empty = np.zeros(0)
    if eta == 0.0:
        return RelaxationSpectrum(0.0, empty, empty, 1.0, band, 0.0)
    from scipy.optimize import nnls  # here: scipy.optimize is slow to import and only the causal law needs it

    lo = math.log10(band_min_hz) - BAND_EXTENSION_DECADES
    hi = math.log10(band_max_hz) + BAND_EXTENSION_DECADES
    n_terms = int(math.ceil((hi - lo) * terms_per_decade)) + 1
    f_k = np.logspace(lo, hi, n_terms)
    f_c = np.geomspace(band_min_hz, band_max_hz, COLLOCATION_POINTS_PER_TERM * n_terms)
    x = f_c[:, None] / f_k[None, :]                                  # omega tau_k
    h = x / (1.0 + x * x)                                            # Im of i omega tau / (1 + i omega tau)
    r = x * x / (1.0 + x * x)                                        # Re of the same
    a = h / eta - r                                                  # sum g (h/eta - r) = 1  <=>  eta(f) = eta
    row_weight = np.ones(f_c.size)
    g = np.zeros(n_terms)
    for _ in range(REWEIGHTING_PASSES):
        try:
            g = np.asarray(nnls(a * row_weight[:, None], row_weight, maxiter=50 * n_terms)[0], dtype=float)
        except RuntimeError as exc:                                  # no convergence: no law, said in one line
            reason = ' '.join(str(exc).split())[:100]
            raise DampingDesignError(f'causal damping law for loss factor {eta:g}: the weights did not converge '
                                     f'({reason}); change the band or terms_per_decade') from None
        row_weight = 1.0 / (1.0 + r @ g)                             # residual / Re X = error in eta
    unscaled = RelaxationSpectrum(eta, f_k, g, 1.0, band, 0.0)
    scale = 1.0 / float(unscaled.factor(reference_frequency_hz).real)
    check = unscaled.factor(np.geomspace(band_min_hz, band_max_hz, CHECK_POINTS))
    error = float(np.max(np.abs(check.imag / check.real / eta - 1.0)))
    if not (math.isfinite(error) and math.isfinite(scale)):
        error = math.inf
    for arr in (f_k, g):
        arr.setflags(write=False)
    return RelaxationSpectrum(eta, f_k, g, scale, band, error)


def certified_spectrum(loss_factor: float, damping: DampingLaw, name: str = 'loss factor',
                       tension: bool = False) -> RelaxationSpectrum:
    """Return the causal law of ``loss_factor`` for ``damping``, or raise :class:`DampingDesignError`.

    ``tension``: referenced at ``damping.tension_reference_frequency_hz`` instead of
    ``damping.reference_frequency_hz``.  The error names the parameter (``name``), the loss factor,
    the error reached and what to change.
    """
    reference = damping.tension_reference_frequency_hz if tension else damping.reference_frequency_hz
    spec = relaxation_spectrum(loss_factor, damping.band_min_hz, damping.band_max_hz, damping.terms_per_decade,
                               reference)
    if spec.max_loss_factor_error > damping.loss_factor_tolerance:
        raise DampingDesignError(
            f'parameter {name} = {loss_factor:g} with damping.law causal: the relaxation law follows it over '
            f'{damping.band_min_hz:g}-{damping.band_max_hz:g} Hz only to {spec.max_loss_factor_error:.3g} relative, '
            f'more than damping.loss_factor_tolerance = {damping.loss_factor_tolerance:g}; raise '
            'damping.terms_per_decade, narrow the band or lower the loss factor')
    return spec


def loss_factor_of(paper_value: complex) -> float:
    """Return the loss factor ``Im X / Re X`` of a paper modulus ``X (1 + i eta)`` (0 if ``Re X = 0``)."""
    value = complex(paper_value)
    return 0.0 if value.real == 0.0 else value.imag / value.real


def damped_modulus_omega(paper_value: complex, omega_rad_per_s: ArrayLike, damping: DampingLaw | None,
                         tension: bool = False) -> complex | ComplexArray:
    """Return a modulus of the paper, ``X (1 + i eta)``, under the damping law, at ``omega`` (rad/s).

    ``loss_factor`` (or ``damping`` None): ``paper_value`` itself, unchanged, whatever ``omega``
    (the same object, so every number of the paper's law stays as it was).  ``causal``:
    ``Re(X) X(omega)/X_ref`` of the relaxation law of ``eta = Im X / Re X`` (:func:`certified_spectrum`),
    complex, the shape of ``omega``; real at ``omega = 0``.  ``tension``: the law of a tension
    (referenced at ``damping.tension_reference_frequency_hz``).
    """
    if damping is None or damping.law == 'loss_factor':
        return paper_value
    value = complex(paper_value)
    w = np.asarray(omega_rad_per_s, dtype=float)
    if value.real == 0.0 and value.imag == 0.0:
        return np.zeros(w.shape, dtype=complex)
    if not (value.real > 0.0 and value.imag >= 0.0):
        raise DampingDesignError(f'causal damping law: a modulus X (1 + i eta) needs X > 0 and eta >= 0, got {value!r}')
    spec = certified_spectrum(loss_factor_of(value), damping, tension=tension)
    out: ComplexArray = value.real * spec.factor_omega(w)
    return out


def damped_modulus(paper_value: complex, frequency_hz: ArrayLike, damping: DampingLaw | None,
                   tension: bool = False) -> complex | ComplexArray:
    """:func:`damped_modulus_omega` at frequencies in Hz."""
    if damping is None or damping.law == 'loss_factor':
        return paper_value
    return damped_modulus_omega(paper_value, 2.0 * np.pi * np.asarray(frequency_hz, dtype=float), damping, tension)
