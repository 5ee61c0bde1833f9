"""Stable, real, certified rational models of the hub-force transfers (vector fitting).

Each hub-force component of :func:`.hubforce.hub_force_transfer` (contact patch, free belt, free
and forced acoustic, and the circumferential term where the total includes it) is fitted by one
pole-residue model with poles common to all components, so that the model of the total is the
exact sum of the component models::

    R_j(x) = d_j + sum_k r_jk / (x - p_k)          (x = s = i omega, or x = z = exp(i omega / f_s))

* **Vector fitting** (Gustavsen and Semlyen 1999; relaxed, Gustavsen 2006; the fast QR form of
  Deschrijver et al. 2008): starting poles spread over the band (complex pairs at linearly
  spaced frequencies with 1 % damping, real poles log-spaced from 0.1 Hz for the relaxation
  of the causal law) are relocated to the zeros of a weighting function ``sigma``, whose
  residues come from one linear least-squares problem for all components together.
* **Real**: poles are real or in conjugate pairs, residues of real poles real and of a pair
  conjugate, constants real; the least-squares problems are posed for these real unknowns on
  ``omega >= 0`` (real and imaginary parts stacked), which is the symmetric fit on ``+-omega``.
  The impulse response is therefore real.
* **Stable**: after every relocation a pole in the right half-plane (``s``) or outside the unit
  circle (``z``) is reflected into the stable region; the final residues are a least-squares
  fit with the poles fixed.  Then the constants are adjusted (by less than the fit error) so
  that the static gain is exact: ``R(0) = H(0)`` (``z = 1`` for a discrete model).
* **Certified**: the largest relative error ``|R_j - H_j| / |H_total|`` (components relative to the
  total, the total to itself) on a dense check grid of the band, the midpoints of the fit grid,
  none of them a fit frequency.  The order is raised (:data:`ORDERS`, low to high) until every transfer
  is within ``time_domain.tolerance``; if none is, :class:`RationalFitError` says how far the
  best one is, unless the caller accepts the uncertified model.
* **Continuous only**: the streaming filter of :mod:`.time_domain` is an FIR model (:mod:`.fir`), which
  needs no fit; this model gives the poles, for ``tyre-wave modes``.

Fit grid: 0 Hz, GEOMETRIC_POINTS geometric points from 0.01 to 30 Hz (the relaxation of the causal law),
then LINEAR_STEP_HZ steps; check grid: the midpoints.

Weights: every sample by ``1 / |H_total|``, so that the error is relative to the total force.
The transfers of the paper's constant loss factor are not causal and cannot be fitted this
way (``damping.law: causal`` is needed, docs/damping.md); nor are those with the belt-wavenumber
side-wall coupling of Section 3.3 (``coupling.*_sidewall_stiffness`` ``belt_wavenumber*``), whose
dominant wavenumber is chosen frequency by frequency (docs/time_domain.md): the best stable
fit of the default tyre stays about 30 % off at every order.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..core.errors import TyreWaveError
from .array_types import ComplexArray, FloatArray
from .hubforce import hub_force_transfer
from .parameters import TyreParameters
from .surrogate import single_blas_thread
from .time_domain import causal_twin

__all__ = [
    'COMPONENTS',
    'ORDERS',
    'HubForceModel',
    'PoleResidueModel',
    'RationalFitError',
    'fit_hub_force_model',
    'fit_rational',
    'vector_fit',
]

#: The hub-force components, in the order of the exact sum of the total (``HubForceSpectrum``).
COMPONENTS = ('contact_patch', 'free_belt', 'free_acoustic', 'forced_acoustic', 'circumferential')
#: Model orders tried, poles counted with their conjugates, low to high until the model is certified.
ORDERS = (60, 100, 140, 180, 240)
#: Pole relocations of vector fitting per order.
ITERATIONS = 6
#: Real starting poles (relaxation of the causal law and overdamped parts): from this frequency, Hz.
LOWEST_REAL_POLE_HZ = 0.1
#: Slowest decay of any pole, Hz: ``Re s <= -2 pi MIN_DECAY_HZ``, a time constant of at most 1.6 s (the
#: slowest relaxation of the causal law, at 0.32 Hz, is 0.5 s).
MIN_DECAY_HZ = 0.1
#: Fit grid: geometric below this frequency (Hz) ...
GEOMETRIC_TO_HZ = 30.0
#: ... with this many points from 0.01 Hz (and 0 Hz itself), linear above it at this spacing (Hz).
GEOMETRIC_POINTS = 60
LINEAR_STEP_HZ = 3.0


class RationalFitError(TyreWaveError, ValueError):
    """A rational model meeting the tolerance could not be found (the message says how far the best one is)."""


# ---------------------------------------------------------------------------
# Pole-residue models
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class PoleResidueModel:
    """``R_j(x) = d_j + sum_k [r_jk / (x - p_k) (+ conj for a pair)]`` for ``m`` transfers with common poles.

    Attributes
    ----------
    domain : str
        ``'s'`` (continuous, ``x = i 2 pi f``, poles in rad/s) or ``'z'`` (discrete,
        ``x = exp(i 2 pi f / f_s)``).
    sample_rate_hz : float
        ``f_s`` of a discrete model, Hz (0 for a continuous one).
    poles : ndarray, shape (P,), complex
        One entry per real pole and one per conjugate pair (the member with ``Im p > 0``).
    residues : ndarray, shape (P, m), complex
        Residues at ``poles`` (real for a real pole; the pair's other member has the conjugate).
    constant : ndarray, shape (m,), float
        ``d_j``, in the unit of the transfer.
    """

    domain: str
    sample_rate_hz: float
    poles: ComplexArray
    residues: ComplexArray
    constant: FloatArray

    @property
    def order(self) -> int:
        """Number of poles, a pair counted twice."""
        return int(np.sum(np.where(self.poles.imag > 0, 2, 1)))

    def variable(self, frequency_hz: ArrayLike) -> ComplexArray:
        """``s = i 2 pi f`` or ``z = exp(i 2 pi f / f_s)`` at ``frequency_hz`` (Hz)."""
        f = np.asarray(frequency_hz, dtype=float)
        if self.domain == 's':
            x: ComplexArray = 2j * np.pi * f
        else:
            x = np.exp(2j * np.pi * f / self.sample_rate_hz)
        return x

    def evaluate(self, frequency_hz: ArrayLike) -> ComplexArray:
        """Return ``R_j`` at ``frequency_hz`` (Hz, shape ``(n,)``), shape ``(n, m)``."""
        x = np.atleast_1d(self.variable(frequency_hz))[:, None]
        pair = self.poles.imag > 0
        p = self.poles[None, :]
        terms = 1.0 / (x - p)
        out: ComplexArray = self.constant[None, :] + terms @ self.residues
        if pair.any():
            out = out + (1.0 / (x - p[:, pair].conj())) @ self.residues[pair].conj()
        return out

    def continuous_poles(self) -> ComplexArray:
        """Return the poles in rad/s (a discrete pole ``z`` maps to ``f_s ln z``)."""
        if self.domain == 's':
            return self.poles.copy()
        out: ComplexArray = self.sample_rate_hz * np.log(self.poles.astype(complex))
        return out


def _basis(x: ComplexArray, poles: ComplexArray) -> ComplexArray:
    """Real-coefficient basis of the poles at ``x`` (n,): one column per real pole, two per pair, shape (n, N)."""
    cols = []
    for p in poles:
        if p.imag == 0.0:
            cols.append(1.0 / (x - p.real))
        else:
            a, b = 1.0 / (x - p), 1.0 / (x - np.conj(p))
            cols.append(a + b)
            cols.append(1j * a - 1j * b)
    return np.stack(cols, axis=1)


def _reduce(poles: ComplexArray) -> ComplexArray:
    """Keep the real poles (made exactly real) and one member (``Im > 0``) of each conjugate pair."""
    real = np.abs(poles.imag) <= 1e-10 * np.abs(poles)
    out: ComplexArray = np.concatenate([poles[real].real + 0j, poles[~real & (poles.imag > 0)]]).astype(complex)
    return out[np.argsort(np.abs(out))]


def _state(poles: ComplexArray) -> tuple[FloatArray, FloatArray]:
    """Real ``(A, b)`` of the basis: the zeros of ``sigma = d + c^T (x - A)^-1 b`` are ``eig(A - b c^T / d)``."""
    n = int(np.sum(np.where(poles.imag > 0, 2, 1)))
    a = np.zeros((n, n))
    b = np.zeros(n)
    i = 0
    for p in poles:
        if p.imag == 0.0:
            a[i, i] = p.real
            b[i] = 1.0
            i += 1
        else:
            a[i:i + 2, i:i + 2] = [[p.real, p.imag], [-p.imag, p.real]]
            b[i] = 2.0
            i += 2
    return a, b


def _stabilise(poles: ComplexArray, domain: str, sample_rate_hz: float = 0.0) -> ComplexArray:
    """Reflect unstable poles into the stable region and hold every pole to the slowest decay :data:`MIN_DECAY_HZ`.

    ``s``: ``Re p > 0`` becomes ``-Re p``, then ``Re p <= -2 pi MIN_DECAY_HZ``; ``z``: ``|p| > 1`` becomes
    ``1 / conj(p)``, then ``|p| <= exp(-2 pi MIN_DECAY_HZ / f_s)``.
    """
    if domain == 's':
        out = np.where(poles.real > 0, -poles.conj(), poles)
        held: ComplexArray = np.minimum(out.real, -2 * np.pi * MIN_DECAY_HZ) + 1j * out.imag
        return held
    mag = np.abs(poles)
    out = np.where(mag > 1, poles / np.maximum(mag, 1e-300) ** 2, poles)
    limit = math.exp(-2 * np.pi * MIN_DECAY_HZ / sample_rate_hz)
    mag = np.abs(out)
    return np.where(mag > limit, out * (limit / np.maximum(mag, 1e-300)), out)


def vector_fit(x: ArrayLike, values: ArrayLike, weight: ArrayLike, poles: ArrayLike, domain: str,
               iterations: int = ITERATIONS, sample_rate_hz: float = 0.0) -> ComplexArray:
    """Relocate ``poles`` by relaxed vector fitting of ``values`` ``(n, m)`` at ``x`` ``(n,)`` (common poles).

    ``x`` is ``i omega`` (``domain 's'``) or ``exp(i omega T)`` (``'z'``), for ``omega >= 0`` only (the
    real formulation implies the conjugate half).  ``weight`` ``(n,)`` multiplies every equation.
    ``sample_rate_hz``: of a discrete model (``'z'``).  Returns the relocated, stable poles (reduced:
    real ones and one member of each pair).
    """
    xs = np.asarray(x, dtype=complex)
    h = np.asarray(values, dtype=complex)
    h = h.reshape(h.shape[0], -1)
    w = np.asarray(weight, dtype=float)[:, None]
    n, m = h.shape
    p = _reduce(np.asarray(poles, dtype=complex))
    for _ in range(iterations):
        phi = _basis(xs, p)
        k = phi.shape[1]
        a0 = np.concatenate([phi, np.ones((n, 1))], axis=1)                   # [basis, constant]
        blocks = []
        for j in range(m):
            row = np.concatenate([a0 * w, -(h[:, j:j + 1] * a0) * w], axis=1)
            real = np.concatenate([row.real, row.imag], axis=0)
            r = np.asarray(np.linalg.qr(real, mode='r'))
            blocks.append(r[k + 1:, k + 1:])                                   # the sigma unknowns only
        big = np.concatenate(blocks, axis=0)
        # relaxation: the real part of sigma sums to n over the samples (excludes the trivial solution)
        scale = np.linalg.norm(big) / n
        con = np.sum(a0.real, axis=0)
        big = np.concatenate([big, scale * con[None, :]], axis=0)
        rhs = np.zeros(big.shape[0])
        rhs[-1] = scale * n
        norms = np.linalg.norm(big, axis=0)
        norms[norms == 0] = 1.0
        sol = np.linalg.lstsq(big / norms, rhs, rcond=None)[0] / norms
        c, d = sol[:k], sol[k]
        if abs(d) < 1e-8:
            d = 1e-8 if d >= 0 else -1e-8
        a, b = _state(p)
        p = _reduce(_stabilise(np.linalg.eigvals(a - np.outer(b, c) / d).astype(complex), domain, sample_rate_hz))
    return p


def _residues(x: ComplexArray, values: ComplexArray, weight: FloatArray,
              poles: ComplexArray) -> tuple[ComplexArray, FloatArray]:
    """Least-squares residues ``(P, m)`` and constants ``(m,)`` of ``values`` with the poles fixed."""
    phi = _basis(x, poles)
    a0 = np.concatenate([phi, np.ones((x.size, 1))], axis=1) * weight[:, None]
    real = np.concatenate([a0.real, a0.imag], axis=0)
    norms = np.linalg.norm(real, axis=0)
    norms[norms == 0] = 1.0
    b = values * weight[:, None]
    sol = np.linalg.lstsq(real / norms, np.concatenate([b.real, b.imag], axis=0), rcond=None)[0] / norms[:, None]
    res = np.empty((poles.size, values.shape[1]), dtype=complex)
    i = 0
    for k, p in enumerate(poles):
        if p.imag == 0.0:
            res[k] = sol[i]
            i += 1
        else:                                   # c1 (a + b) + c2 (i a - i b): residue c1 + i c2 at p
            res[k] = sol[i] + 1j * sol[i + 1]
            i += 2
    return res, sol[-1].copy()


def _starting_poles(f_top_hz: float, order: int, domain: str, sample_rate_hz: float) -> ComplexArray:
    """Complex pairs linearly spaced up to ``f_top_hz`` (1 % damping) and real poles log-spaced from 0.1 Hz."""
    n_real = max(4, order // 10)
    n_pairs = max(1, (order - n_real) // 2)
    beta = 2 * np.pi * np.linspace(f_top_hz / n_pairs, f_top_hz, n_pairs)
    pairs = -0.01 * beta + 1j * beta
    real = -2 * np.pi * np.geomspace(LOWEST_REAL_POLE_HZ, 2 * f_top_hz, n_real) + 0j
    s = np.concatenate([pairs, real])
    if domain == 's':
        return s
    out: ComplexArray = np.exp(s / sample_rate_hz)
    return out


# ---------------------------------------------------------------------------
# Hub-force models
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class HubForceModel:
    """A certified (or, on request, uncertified) rational model of the hub-force transfers of a tyre.

    Attributes
    ----------
    tyre : TyreParameters
        The tyre fitted (the causal twin of the tyre asked for, :func:`causal_twin`).
    model : PoleResidueModel
        The component models (columns in the order of :attr:`components`), N/m.
    components : tuple of str
        The fitted components (:data:`COMPONENTS`; the circumferential term only where the total includes it).
    band_hz : tuple of float
        The certified band ``(0, f_max)``, Hz.
    max_relative_error : dict
        Largest ``|R - H| / |H_total|`` on the check grid, per component and for ``'total'``.
    worst_frequency_hz : dict
        Where it occurs, Hz.
    tolerance : float
        ``time_domain.tolerance`` of the tyre.
    """

    tyre: TyreParameters
    model: PoleResidueModel
    components: tuple[str, ...]
    band_hz: tuple[float, float]
    max_relative_error: dict[str, float]
    worst_frequency_hz: dict[str, float]
    tolerance: float

    @property
    def certified(self) -> bool:
        """True if every transfer is within the tolerance on the band."""
        return max(self.max_relative_error.values()) <= self.tolerance

    def transfer(self, frequency_hz: ArrayLike) -> dict[str, ComplexArray]:
        """Every component of :data:`COMPONENTS` (zeros where not fitted) and ``'total'``, N/m, each ``(n,)``."""
        values = self.model.evaluate(np.atleast_1d(np.asarray(frequency_hz, dtype=float)))
        out = {name: values[:, self.components.index(name)] if name in self.components
               else np.zeros(values.shape[0], dtype=complex) for name in COMPONENTS}
        total = out[COMPONENTS[0]].copy()
        for name in COMPONENTS[1:]:
            total = total + out[name]
        out['total'] = total
        return out

    def modes(self) -> tuple[FloatArray, FloatArray]:
        """Natural frequencies (Hz, ascending) and damping ratios of the model's pole pairs and real poles.

        A pair ``p`` gives ``f_n = |p| / (2 pi)`` and ``zeta = -Re p / |p|``; a real pole (a relaxation or
        an overdamped part) ``f_n = |p| / (2 pi)`` and ``zeta = 1``.
        """
        p = self.model.continuous_poles()
        fn = np.abs(p) / (2 * np.pi)
        zeta = np.where(self.model.poles.imag > 0, -p.real / np.maximum(np.abs(p), 1e-300), 1.0)
        order = np.argsort(fn)
        return fn[order], zeta[order]


def _grids(f_top_hz: float, band_max_hz: float) -> tuple[FloatArray, FloatArray]:
    """Return the fit grid on ``[0, f_top_hz]`` and the check grid (its midpoints) on ``[0, band_max_hz]``, Hz."""
    geo_top = min(GEOMETRIC_TO_HZ, f_top_hz)
    geo = np.geomspace(0.01, geo_top, GEOMETRIC_POINTS)
    n_lin = max(2, int(math.ceil((f_top_hz - geo_top) / LINEAR_STEP_HZ)) + 1)
    lin = np.linspace(geo_top, f_top_hz, n_lin)[1:] if f_top_hz > geo_top else np.zeros(0)
    fit = np.concatenate([[0.0], geo, lin])
    mid = np.sqrt(fit[1:-1] * fit[2:])                                   # geometric midpoints (> 0)
    mid = np.where(fit[2:] > geo_top, 0.5 * (fit[1:-1] + fit[2:]), mid)
    check = np.concatenate([[0.5 * fit[1]], mid])
    return fit, check[check <= band_max_hz]


def fit_hub_force_model(tyre: TyreParameters, max_frequency_hz: float | None = None,
                        tolerance: float | None = None, allow_uncertified: bool = False) -> HubForceModel:
    """Fit the continuous rational model of the hub force of the causal twin of ``tyre`` (module docstring).

    Parameters
    ----------
    tyre : TyreParameters
        The tyre; it is fitted as its causal twin (:func:`.time_domain.causal_twin`).
    max_frequency_hz, tolerance : float, optional
        Default ``time_domain.max_frequency_hz`` and ``time_domain.tolerance`` of the tyre.
    allow_uncertified : bool
        Return the best model found even if it misses the tolerance (``certified`` is then False).

    Models are cached by their arguments; their arrays are read-only.

    Raises
    ------
    RationalFitError
        No model meets the tolerance (and ``allow_uncertified`` is false); the message names the
        worst transfer, its error and frequency.
    """
    return fit_rational(causal_twin(tyre), max_frequency_hz, tolerance, allow_uncertified)


def fit_rational(tyre: TyreParameters, max_frequency_hz: float | None = None, tolerance: float | None = None,
                 allow_uncertified: bool = False) -> HubForceModel:
    """:func:`fit_hub_force_model` of ``tyre`` as given (no causal twin: for the non-causal finding)."""
    f_max = float(tyre.time_domain.max_frequency_hz if max_frequency_hz is None else max_frequency_hz)
    tol = float(tyre.time_domain.tolerance if tolerance is None else tolerance)
    if not (f_max > 0 and math.isfinite(f_max)):
        raise RationalFitError(f'max_frequency_hz must be a finite frequency > 0 Hz, got {f_max!r}')
    with single_blas_thread():
        best = _cached_fit(tyre, f_max, tol)
    if best.certified or allow_uncertified:
        return best
    name = max(best.max_relative_error, key=lambda k: best.max_relative_error[k])
    cause = ''
    if not tyre.damping.causal:
        cause = '; damping.law loss_factor is not causal (docs/damping.md)'
    elif 'belt_wavenumber' in (tyre.coupling.belt_sidewall_stiffness + tyre.coupling.hub_sidewall_stiffness):
        cause = ('; the belt-wavenumber side-wall coupling (coupling.belt_sidewall_stiffness, '
                 'coupling.hub_sidewall_stiffness) chooses its wavenumber frequency by frequency and is not '
                 'causal (docs/time_domain.md)')
    raise RationalFitError(
        f'hub force of {tyre.name!r}: the best stable rational model (order {best.model.order}) is '
        f'{best.max_relative_error[name]:.3g} off in {name} at {best.worst_frequency_hz[name]:.1f} Hz, more than '
        f'time_domain.tolerance = {tol:g} on 0-{best.band_hz[1]:g} Hz{cause}')


@functools.lru_cache(maxsize=8)
def _cached_fit(twin: TyreParameters, f_max: float, tol: float) -> HubForceModel:
    """Return the best continuous model (certified or not): orders low to high, the first certified one."""
    components = tuple(name for name in COMPONENTS
                       if name != 'circumferential' or twin.coupling.include_circumferential_term)
    fit_f, check_f = _grids(f_max, f_max)
    exact = hub_force_transfer(twin, np.concatenate([fit_f, check_f]))
    n_fit = fit_f.size
    h_all = np.stack([getattr(exact, name) for name in components], axis=1)
    h_fit, h_check = h_all[:n_fit], h_all[n_fit:]
    total_fit, total_check = exact.total[:n_fit], exact.total[n_fit:]
    weight = 1.0 / np.maximum(np.abs(total_fit), 1e-300)
    x = (2j * np.pi * fit_f).astype(complex)
    best: HubForceModel | None = None
    scale = np.maximum(np.abs(total_check), 1e-300)
    for order in ORDERS:
        model = _fit(x, h_fit, weight, _starting_poles(f_max, order, 's', 0.0), 's', 0.0, h_all[0].real)
        r = model.evaluate(check_f)
        errors, worst = {}, {}
        for j, name in enumerate(components):
            e = np.abs(r[:, j] - h_check[:, j]) / scale
            errors[name], worst[name] = float(e.max()), float(check_f[np.argmax(e)])
        e = np.abs(r.sum(axis=1) - total_check) / scale
        errors['total'], worst['total'] = float(e.max()), float(check_f[np.argmax(e)])
        candidate = HubForceModel(twin, model, components, (0.0, f_max), errors, worst, tol)
        if best is None or max(errors.values()) < max(best.max_relative_error.values()):
            best = candidate
        if candidate.certified:
            break
    assert best is not None
    for arr in (best.model.poles, best.model.residues, best.model.constant):
        arr.setflags(write=False)
    return best


def _fit(x: ComplexArray, h: ComplexArray, weight: FloatArray, start: ComplexArray, domain: str, fs: float,
         static: FloatArray) -> PoleResidueModel:
    """One vector fit from the poles ``start``, residues by least squares, the static gain made ``static`` exactly."""
    poles = vector_fit(x, h, weight, start, domain, ITERATIONS, fs)
    residues, constant = _residues(x, h, weight, poles)
    model = PoleResidueModel(domain, fs, poles, residues, constant)
    gain = model.evaluate(np.array([0.0]))[0]                       # R at s = 0 or z = 1: real
    return PoleResidueModel(domain, fs, poles, residues, constant + (static - gain.real))
