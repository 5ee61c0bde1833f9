"""Prediction bands from the uncertainty of fitted parameters: the delta method and Monte Carlo samples.

A prediction is a complex response ``H(f; x)`` of the tyre (a quantity over
frequency, :class:`QuantityResponse`), ``x`` the fitted parameters on the
fit's scale with covariance ``Sigma`` (:class:`.uncertainty.ParameterUncertainty`).
The bands are of its level ``20 log10 |H|`` (dB re 1 unit) and its phase (rad):

* **Delta method** (:func:`delta_bands`): the Jacobian ``J`` of level and
  phase with respect to ``x`` by central differences (:func:`linearise`; steps
  of :data:`RELATIVE_STEP` of the parameter's scale, 1 on the log scale, its
  value or standard deviation on the linear one, and of half that: the finer is
  used, the change between them checked), the variance ``J Sigma J^T`` and bands
  ``+- c sqrt(J Sigma J^T)``, ``c``
  the two-sided normal quantile with absolute errors, else Student's t with the
  fit's degrees of freedom.  It assumes the response linear in ``x`` over the
  parameters' spread; that is probed along each principal direction of
  ``Sigma`` at ``+-2 sigma`` (:data:`NONLINEARITY_LIMIT`), with a warning where
  it is not.
* **Monte Carlo** (:func:`run_monte_carlo`, :func:`monte_carlo_bands`): ``N``
  parameter sets drawn from ``Sigma`` (:func:`draw_parameters`: normal with
  absolute errors, multivariate Student t otherwise, so that both methods agree
  where the model is linear), one tyre each, and the quantiles of the
  predictions.  The draws are made in one place from the seed and evaluated in
  fixed chunks (:class:`SampleTask`) by any ``map``-like callable, so the bands
  do not depend on where the chunks ran (Dask in
  :mod:`tyre_wave_ros.campaign.uncertainty`).

Band levels (third-octave energies ``sum_k E_k``, as ``force-psd`` and
``validate`` report) follow from the per-bin level changes:
:func:`band_jacobian` and :func:`band_levels_of_samples`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import quantities
from .array_types import ComplexArray, FloatArray, IntArray
from .parameters import ParameterError, TyreParameters
from .uncertainty import DB_PER_NEPER, ParameterUncertainty, UncertaintyError

__all__ = ['NONLINEARITY_LIMIT', 'RELATIVE_STEP', 'SAMPLES_PER_TASK', 'Linearisation', 'MonteCarloSamples',
           'PredictionBands', 'QuantityResponse', 'SampleOutcome', 'SampleTask', 'band_jacobian',
           'band_levels_of_samples', 'delta_bands', 'delta_disagreement', 'draw_parameters', 'energy_band_limits',
           'linear_limits',
           'linearise', 'monte_carlo_bands', 'parameter_warnings', 'perturbed_tyre', 'quantile_limits',
           'run_monte_carlo', 'run_sample_task', 'sample_tasks']

#: Central-difference step, as a fraction of each parameter's scale on the fit's scale.
RELATIVE_STEP = 1.0e-3
#: Largest relative change of a derivative between the step and half of it before a warning.
STEP_CHECK_TOLERANCE = 1.0e-2
#: Largest second-order change at +-2 sigma, as a fraction of the band's width, for "near-linear".
NONLINEARITY_LIMIT = 0.1
#: Tyres evaluated in one Monte Carlo task.
SAMPLES_PER_TASK = 16

Response = Callable[[TyreParameters], ComplexArray]


@dataclass(frozen=True)
class QuantityResponse:
    """A model quantity on a frequency grid, as a function of the tyre (picklable, for Dask workers)."""

    quantity: str
    frequency_hz: FloatArray
    method: str = 'exact'

    def __call__(self, tyre: TyreParameters) -> ComplexArray:
        """Return the quantity's complex values for ``tyre`` on the grid."""
        return quantities.evaluate(self.quantity, tyre, self.frequency_hz, method=self.method)[0]


def perturbed_tyre(tyre: TyreParameters, names: Sequence[str], log_scale: Sequence[bool],
                   x: FloatArray) -> TyreParameters:
    """Return ``tyre`` with the parameters ``names`` set from ``x`` on the fit's scale (``exp`` where logarithmic).

    Raises
    ------
    ParameterError
        A value outside its allowed range, or an inconsistent tyre.
    """
    values = np.where(np.array(log_scale, dtype=bool), np.exp(x), x)
    return tyre.replace(**{n.replace('.', '__'): float(v) for n, v in zip(names, values, strict=True)})


def _levels(values: ComplexArray, reference: ComplexArray) -> tuple[FloatArray, FloatArray]:
    """Return level (dB) and phase (rad) of ``values`` relative to ``reference``, element-wise."""
    with np.errstate(divide='ignore', invalid='ignore'):
        ratio = values / reference
        level: FloatArray = DB_PER_NEPER * np.log(np.abs(ratio))
        phase: FloatArray = np.angle(ratio)
    return level, phase


def _absolute_levels(values: ComplexArray) -> tuple[FloatArray, FloatArray]:
    with np.errstate(divide='ignore'):
        level: FloatArray = DB_PER_NEPER * np.log(np.abs(values))
    phase: FloatArray = np.angle(values)
    return level, phase


@dataclass(frozen=True)
class Linearisation:
    """The response at the fitted values and its derivatives with respect to the parameters (fit's scale)."""

    values: ComplexArray
    #: d level / d x_j, dB, shape ``(n_f, n_p)``.
    level_jacobian_db: FloatArray
    #: d phase / d x_j, rad, shape ``(n_f, n_p)``.
    phase_jacobian_rad: FloatArray
    #: The step of each parameter, on the fit's scale (the derivatives are those of half this step).
    steps: FloatArray
    #: Per parameter, the largest change of its derivative between the step and half of it, relative to it.
    step_change: FloatArray


def _steps(unc: ParameterUncertainty, relative_step: float) -> FloatArray:
    logs = np.array(unc.log_scale, dtype=bool)
    sd = np.where(np.isfinite(unc.fit_standard_deviations), unc.fit_standard_deviations, 0.0)
    span = np.array(unc.upper) - np.array(unc.lower)
    scale = np.where(logs, 1.0, np.maximum.reduce([np.abs(np.array(unc.values)), sd, 1e-6 * span]))
    out: FloatArray = relative_step * scale
    return out


def _evaluate(response: Response, tyre: TyreParameters, unc: ParameterUncertainty, x: FloatArray,
              what: str) -> ComplexArray:
    try:
        values = np.asarray(response(perturbed_tyre(tyre, unc.names, unc.log_scale, x)), dtype=complex)
    except (ParameterError, ValueError, ArithmeticError) as exc:
        raise UncertaintyError(f'{what}: the model has no answer there ({exc})') from None
    if not np.isfinite(values).all():
        raise UncertaintyError(f'{what}: the model gives non-finite values there')
    return values


def _derivative(response: Response, tyre: TyreParameters, unc: ParameterUncertainty, x0: FloatArray,
                j: int, h: float, nominal: ComplexArray) -> tuple[FloatArray, FloatArray]:
    """Return d level / d x_j and d phase / d x_j: central, or one-sided of second order at a bound."""
    lo = np.log(unc.lower[j]) if unc.log_scale[j] else unc.lower[j]
    hi = np.log(unc.upper[j]) if unc.log_scale[j] else unc.upper[j]

    def change(step: float) -> tuple[FloatArray, FloatArray]:
        x = x0.copy()
        x[j] += step
        return _levels(_evaluate(response, tyre, unc, x, f'derivative with respect to {unc.names[j]} '
                                 f'(step {step:+.3g} on its fit scale)'), nominal)

    if x0[j] - h >= lo and x0[j] + h <= hi:
        (lp, pp), (lm, pm) = change(h), change(-h)
        return (lp - lm) / (2 * h), (pp - pm) / (2 * h)
    sign = 1.0 if x0[j] + 2 * h <= hi else -1.0
    (l1, p1), (l2, p2) = change(sign * h), change(2 * sign * h)
    return (4 * l1 - l2) / (2 * sign * h), (4 * p1 - p2) / (2 * sign * h)


def linearise(response: Response, tyre: TyreParameters, unc: ParameterUncertainty, *,
              relative_step: float = RELATIVE_STEP) -> Linearisation:
    """Return the response of ``tyre`` and its level and phase derivatives with respect to ``unc``'s parameters.

    Central differences of step ``relative_step`` of each parameter's scale and of half that step;
    the finer is returned, the change between the two is ``step_change``.  The parameters of ``unc``
    are taken at its fitted values, every other one from ``tyre``.

    Raises
    ------
    UncertaintyError
        The model has no answer at a perturbed tyre (the parameter and the step are named).
    """
    x0 = np.array([math.log(v) if s else v for v, s in zip(unc.values, unc.log_scale, strict=True)], dtype=float)
    nominal = _evaluate(response, tyre, unc, x0, 'the fitted values')
    steps = _steps(unc, relative_step)
    n_f, n_p = nominal.size, len(unc.names)
    level_jac, phase_jac, change = np.zeros((n_f, n_p)), np.zeros((n_f, n_p)), np.zeros(n_p)
    for j in range(n_p):
        coarse_l, coarse_p = _derivative(response, tyre, unc, x0, j, steps[j], nominal)
        fine_l, fine_p = _derivative(response, tyre, unc, x0, j, 0.5 * steps[j], nominal)
        level_jac[:, j], phase_jac[:, j] = fine_l, fine_p
        size = max(float(np.max(np.abs(fine_l), initial=0.0)), DB_PER_NEPER * float(np.max(np.abs(fine_p),
                                                                                            initial=0.0)))
        diff = max(float(np.max(np.abs(fine_l - coarse_l), initial=0.0)),
                   DB_PER_NEPER * float(np.max(np.abs(fine_p - coarse_p), initial=0.0)))
        change[j] = diff / size if size > 0 else 0.0
    return Linearisation(nominal, level_jac, phase_jac, steps, change)


def linear_limits(jacobian: FloatArray, covariance: FloatArray, critical: float) -> FloatArray:
    """Return the half-widths ``critical * sqrt(diag(J Sigma J^T))`` of a linearised band, shape ``(m,)``."""
    variance = np.einsum('ij,jk,ik->i', jacobian, covariance, jacobian)
    out: FloatArray = critical * np.sqrt(np.clip(variance, 0.0, None))
    return out


@dataclass(frozen=True)
class PredictionBands:
    """Lower and upper bands of a response's level (dB re 1 unit) and phase (rad) at a confidence."""

    method: str
    confidence: float
    level_db: FloatArray
    level_lower_db: FloatArray
    level_upper_db: FloatArray
    phase_rad: FloatArray
    phase_lower_rad: FloatArray
    phase_upper_rad: FloatArray
    warnings: tuple[str, ...] = ()
    #: Monte Carlo: the draws whose tyre could be evaluated (the others were left out).
    samples_used: int = 0
    #: Delta method: the second-order change at +-2 sigma per frequency, as a fraction of the band width
    #: (near-linear below :data:`NONLINEARITY_LIMIT`; inf where the probe left the allowed ranges).
    nonlinearity: FloatArray | None = None

    def columns(self) -> dict[str, FloatArray]:
        """Return the bands by output column name (``level_db``, ``level_lower_db``, ..., ``phase_upper_rad``)."""
        return {'level_db': self.level_db, 'level_lower_db': self.level_lower_db,
                'level_upper_db': self.level_upper_db, 'phase_lower_rad': self.phase_lower_rad,
                'phase_upper_rad': self.phase_upper_rad}


def _where(frequency_hz: FloatArray | None, i: int) -> str:
    return f'{frequency_hz[i]:g} Hz' if frequency_hz is not None else f'point {i}'


def parameter_warnings(unc: ParameterUncertainty) -> list[str]:
    """Return the warnings about the parameters themselves: not determined by the data, or on a bound."""
    out = []
    if unc.not_determined:
        out.append(f'the data do not determine {", ".join(unc.not_determined)}: the bands hold the directions the '
                   'fit did not see at the fitted values and carry the rest of their spread, so they understate '
                   'what such a parameter can do to the prediction')
    at_bound = [n for n, b in zip(unc.names, unc.at_bound, strict=True) if b]
    if at_bound:
        out.append(f'{", ".join(at_bound)} sits on a bound of its allowed range: its distribution is one-sided, '
                   'which the Gaussian covariance does not describe')
    return out


def delta_bands(response: Response, tyre: TyreParameters, unc: ParameterUncertainty, confidence: float, *,
                frequency_hz: FloatArray | None = None, linearisation: Linearisation | None = None) -> PredictionBands:
    """Return delta-method bands of ``response`` (see the module docstring), with their warnings.

    ``frequency_hz`` (for the messages only) names where a warning applies.

    Raises
    ------
    UncertaintyError
        A bad confidence, or the model has no answer at a perturbed tyre.
    """
    c = unc.critical_value(confidence)
    lin = linearisation or linearise(response, tyre, unc)
    level, phase = _absolute_levels(lin.values)
    dl = linear_limits(lin.level_jacobian_db, unc.covariance, c)
    dp = linear_limits(lin.phase_jacobian_rad, unc.covariance, c)
    notes = parameter_warnings(unc)
    rough = [n for n, ch in zip(unc.names, lin.step_change, strict=True) if ch > STEP_CHECK_TOLERANCE]
    if rough:
        worst = float(np.max(lin.step_change))
        notes.append(f'the derivatives with respect to {", ".join(rough)} change by up to {100 * worst:.2g} % between '
                     'the step and half of it: the model is not smooth there, the bands are approximate')
    ratio = _nonlinearity(response, tyre, unc, lin, c, dl, dp)
    notes += _nonlinearity_warning(ratio, frequency_hz)
    return PredictionBands('delta', float(confidence), level, level - dl, level + dl, phase, phase - dp, phase + dp,
                           tuple(notes), nonlinearity=ratio)


def _nonlinearity(response: Response, tyre: TyreParameters, unc: ParameterUncertainty, lin: Linearisation,
                  critical: float, level_half: FloatArray, phase_half: FloatArray) -> FloatArray:
    """Probe the response at +-2 sigma along each principal direction of the covariance; return how much it bends.

    The second-order change there (the response minus its linear part, the mean of both signs), summed
    over the directions and scaled to the band's critical value (``(critical / 2)**2``, the change of a
    quadratic), is compared with the band's width ``2 * level_half`` (and likewise for the phase): it is
    about how far the limits of Monte Carlo bands would move.
    """
    eigenvalues, vectors = np.linalg.eigh(unc.covariance)
    x0 = unc.fit_values
    excess_l, excess_p = np.zeros(lin.values.size), np.zeros(lin.values.size)
    largest = float(np.max(eigenvalues, initial=0.0))
    for lam, v in zip(eigenvalues, vectors.T, strict=True):
        if not (lam > 1e-12 * largest and lam > 0):
            continue
        u = 2.0 * math.sqrt(lam) * v
        for sign in (1.0, -1.0):
            try:
                moved = _evaluate(response, tyre, unc, x0 + sign * u, 'the probe at 2 sigma')
            except UncertaintyError:
                return np.full(lin.values.size, np.inf)
            dl, dp = _levels(moved, lin.values)
            excess_l = excess_l + np.abs(dl - sign * lin.level_jacobian_db @ u) / 2
            excess_p = excess_p + np.abs(dp - sign * lin.phase_jacobian_rad @ u) / 2
    scale = (critical / 2.0) ** 2
    with np.errstate(divide='ignore', invalid='ignore'):
        ratio: FloatArray = np.maximum(np.where(level_half > 0, scale * excess_l / (2 * level_half), 0.0),
                                       np.where(phase_half > 0, scale * excess_p / (2 * phase_half), 0.0))
    return ratio


def _nonlinearity_warning(ratio: FloatArray, frequency_hz: FloatArray | None) -> list[str]:
    bad = ratio > NONLINEARITY_LIMIT
    if not bad.any():
        return []
    if np.isinf(ratio).all():
        return ['the tyre at 2 standard deviations from the fitted values along a principal direction is outside '
                'the allowed ranges or has no answer: the delta method cannot hold over the parameters\' spread; '
                'use Monte Carlo bands (which leave such tyres out) and treat both with care']
    i = int(np.argmax(ratio))
    return [f'delta method: the prediction is not near-linear in the parameters over +-2 sigma at {int(bad.sum())} '
            f'of {ratio.size} frequencies (worst at {_where(frequency_hz, i)}: the second-order change is '
            f'{100 * ratio[i]:.0f} % of the band width); the delta-method bands may be wrong there: compare with '
            'Monte Carlo bands']


def band_jacobian(level_jacobian_db: FloatArray, energy: FloatArray, members: Sequence[IntArray]) -> FloatArray:
    """Return the Jacobian of band levels ``10 log10(sum_k E_k)`` from the per-bin level Jacobian, ``(n_b, n_p)``.

    A band's level changes by the energy-weighted mean of its bins' level changes; ``members[b]`` are the
    bin indices of band ``b`` (an empty band gives a row of zeros).
    """
    out = np.zeros((len(members), level_jacobian_db.shape[1]))
    for b, idx in enumerate(members):
        e = energy[idx]
        total = float(e.sum())
        if idx.size and total > 0:
            out[b] = (e[:, None] * level_jacobian_db[idx]).sum(axis=0) / total
    return out


def band_levels_of_samples(level_change_db: FloatArray, energy: FloatArray, members: Sequence[IntArray]) -> FloatArray:
    """Return the band levels (dB re the energy's unit) of each sample, ``(N, n_b)``, from per-bin level changes.

    ``level_change_db`` ``(N, n_f)``: each sample's level minus the nominal one, per bin; a bin's energy
    scales with ``10**(change / 10)``.  NaN rows (samples left out) stay NaN.
    """
    scaled = energy[None, :] * 10.0 ** (level_change_db / 10.0)
    out = np.full((level_change_db.shape[0], len(members)), np.nan)
    with np.errstate(divide='ignore'):
        for b, idx in enumerate(members):
            if idx.size:
                out[:, b] = 10.0 * np.log10(scaled[:, idx].sum(axis=1))
    return out


# --- Monte Carlo --------------------------------------------------------------------------------------------------

def draw_parameters(unc: ParameterUncertainty, samples: int, seed: int) -> FloatArray:
    """Return ``samples`` parameter sets on the fit's scale, ``(samples, n)``, drawn from the covariance.

    Normal with absolute errors; multivariate Student t with the fit's degrees of freedom when the
    variance was estimated.  The same seed gives the same draws.

    Raises
    ------
    UncertaintyError
        ``samples < 2``.
    """
    if samples < 2:
        raise UncertaintyError(f'Monte Carlo needs at least 2 samples, got {samples}')
    rng = np.random.default_rng(seed)
    eigenvalues, vectors = np.linalg.eigh(unc.covariance)
    factor = vectors * np.sqrt(np.clip(eigenvalues, 0.0, None))
    z = rng.standard_normal((samples, len(unc.names)))
    if not unc.absolute_errors and unc.degrees_of_freedom >= 1:
        z = z / np.sqrt(rng.chisquare(unc.degrees_of_freedom, samples) / unc.degrees_of_freedom)[:, None]
    out: FloatArray = unc.fit_values[None, :] + z @ factor.T
    return out


@dataclass(frozen=True)
class SampleTask:
    """Tyres to evaluate in one task: the draws ``first .. first + len(draws)`` (plain, picklable values)."""

    first: int
    tyre: TyreParameters
    names: tuple[str, ...]
    log_scale: tuple[bool, ...]
    draws: FloatArray
    response: Any


@dataclass(frozen=True)
class SampleOutcome:
    """The responses of one task's tyres, ``(k, n_f)``; NaN rows for a draw whose tyre is invalid."""

    first: int
    values: ComplexArray
    invalid: tuple[str, ...] = ()


def run_sample_task(task: SampleTask) -> SampleOutcome:
    """Evaluate the response of each drawn tyre; an invalid tyre is a NaN row with its reason, never an exception."""
    rows, invalid = [], []
    for k, x in enumerate(task.draws):
        try:
            values = np.asarray(task.response(perturbed_tyre(task.tyre, task.names, task.log_scale, x)), dtype=complex)
            if not np.isfinite(values).all():
                raise ArithmeticError('non-finite model values')
        except (ParameterError, ValueError, ArithmeticError) as exc:
            invalid.append(f'draw {task.first + k}: {exc}')
            values = None
        rows.append(values)
    size = next((r.size for r in rows if r is not None), 0)
    out = np.full((len(rows), size), np.nan + 0j)
    for k, r in enumerate(rows):
        if r is not None:
            out[k] = r
    return SampleOutcome(task.first, out, tuple(invalid))


def sample_tasks(response: Response, tyre: TyreParameters, unc: ParameterUncertainty, draws: FloatArray,
                 per_task: int = SAMPLES_PER_TASK) -> list[SampleTask]:
    """Split ``draws`` into tasks of ``per_task`` tyres (the split does not depend on the workers)."""
    return [SampleTask(i, tyre, unc.names, unc.log_scale, draws[i:i + per_task], response)
            for i in range(0, draws.shape[0], per_task)]


@dataclass(frozen=True)
class MonteCarloSamples:
    """The draws, the responses of their tyres (NaN rows: left out) and why draws were left out."""

    draws: FloatArray
    values: ComplexArray
    invalid: tuple[str, ...]

    @property
    def valid(self) -> np.ndarray:
        """True for each draw whose tyre was evaluated."""
        return np.asarray(np.isfinite(self.values).all(axis=1))


def run_monte_carlo(response: Response, tyre: TyreParameters, unc: ParameterUncertainty, samples: int, seed: int,
                    *, mapper: Callable[[Callable[[SampleTask], SampleOutcome], list[SampleTask]],
                                        Iterable[SampleOutcome]] = map,
                    per_task: int = SAMPLES_PER_TASK, size: int | None = None) -> MonteCarloSamples:
    """Draw ``samples`` tyres (:func:`draw_parameters`), evaluate them with ``mapper``, return them in draw order.

    ``mapper(run_sample_task, tasks)`` may return the outcomes in any order.  ``size``: the length of
    the response (for the rare case that no draw can be evaluated).

    Raises
    ------
    UncertaintyError
        ``samples < 2``, or no drawn tyre could be evaluated.
    """
    draws = draw_parameters(unc, samples, seed)
    tasks = sample_tasks(response, tyre, unc, draws, per_task)
    outcomes = sorted(mapper(run_sample_task, tasks), key=lambda o: o.first)
    width = max((o.values.shape[1] for o in outcomes), default=size or 0)
    values = np.full((samples, width), np.nan + 0j)
    invalid: list[str] = []
    for o in outcomes:
        if o.values.shape[1] == width:
            values[o.first:o.first + o.values.shape[0]] = o.values
        invalid += o.invalid
    result = MonteCarloSamples(draws, values, tuple(invalid))
    if not result.valid.any():
        raise UncertaintyError(f'Monte Carlo: none of the {samples} drawn tyres could be evaluated '
                               f'({invalid[0] if invalid else "no result"})')
    return result


def quantile_limits(samples: FloatArray, confidence: float,
                    valid: np.ndarray | None = None) -> tuple[FloatArray, FloatArray]:
    """Return the ``(1 -+ confidence) / 2`` quantiles of ``samples`` ``(N, m)`` over the ``valid`` rows.

    ``valid`` defaults to the rows that are finite throughout; a column with NaN in a valid row gives NaN.
    """
    rows = samples[np.isfinite(samples).all(axis=1) if valid is None else valid]
    lower, upper = np.quantile(rows, [0.5 * (1 - confidence), 0.5 * (1 + confidence)], axis=0)
    return lower, upper


def energy_band_limits(linearisation: Linearisation, unc: ParameterUncertainty, confidence: float,
                       energy: FloatArray, members: Sequence[IntArray],
                       samples: MonteCarloSamples | None = None) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Return the nominal, lower and upper levels (dB re the energy's unit) of energy bands ``sum_k E_k``.

    Bin ``k`` of the response (``linearisation.values``) carries the energy ``energy[k]`` at the fitted
    values, scaling with ``|H_k|^2``; ``members[b]`` are the bins of band ``b`` (empty: NaN).  Without
    ``samples``, delta-method limits (:func:`band_jacobian`); with them, the quantiles of the samples'
    band levels (:func:`band_levels_of_samples`).
    """
    nominal = band_levels_of_samples(np.zeros((1, energy.size)), energy, members)[0]
    if samples is None:
        half = linear_limits(band_jacobian(linearisation.level_jacobian_db, energy, members), unc.covariance,
                             unc.critical_value(confidence))
        return nominal, nominal - half, nominal + half
    change, _ = _levels(samples.values, linearisation.values[None, :])
    lower, upper = quantile_limits(band_levels_of_samples(change, energy, members), confidence, samples.valid)
    return nominal, lower, upper


def monte_carlo_bands(mc: MonteCarloSamples, nominal: ComplexArray, confidence: float, *,
                      uncertainty: ParameterUncertainty | None = None, delta: PredictionBands | None = None,
                      frequency_hz: FloatArray | None = None) -> PredictionBands:
    """Return quantile bands of the samples' level and phase (the phase unwrapped about the nominal one).

    With ``uncertainty``, its :func:`parameter_warnings` come first; with ``delta`` (delta-method bands of
    the same response) a warning names where the two differ by more than :data:`NONLINEARITY_LIMIT` of the
    delta band's width.

    Raises
    ------
    UncertaintyError
        A confidence outside (0, 1).
    """
    if not 0.0 < confidence < 1.0:
        raise UncertaintyError(f'confidence must be a number between 0 and 1 (e.g. 0.95), got {confidence!r}')
    level, phase = _absolute_levels(nominal)
    dl, dp = _levels(mc.values, nominal[None, :])
    l_lo, l_hi = quantile_limits(level[None, :] + dl, confidence, mc.valid)
    p_lo, p_hi = quantile_limits(phase[None, :] + dp, confidence, mc.valid)
    used = int(mc.valid.sum())
    notes = parameter_warnings(uncertainty) if uncertainty is not None else []
    if used < mc.values.shape[0]:
        notes.append(f'Monte Carlo: {mc.values.shape[0] - used} of {mc.values.shape[0]} drawn tyres are outside the '
                     f'allowed ranges or have no answer and were left out ({mc.invalid[0]}); the bands are of the '
                     'rest, so they are narrower than the covariance says')
    if delta is not None:
        notes += delta_disagreement(delta, l_lo, l_hi, p_lo, p_hi, frequency_hz)
    return PredictionBands('montecarlo', float(confidence), level, l_lo, l_hi, phase, p_lo, p_hi, tuple(notes), used)


def delta_disagreement(delta: PredictionBands, level_lower: FloatArray, level_upper: FloatArray,
                       phase_lower: FloatArray, phase_upper: FloatArray,
                       frequency_hz: FloatArray | None = None) -> list[str]:
    """Return a warning where Monte Carlo limits differ from the delta method's by more than a tenth of its width."""
    def share(lo: FloatArray, hi: FloatArray, d_lo: FloatArray, d_hi: FloatArray) -> FloatArray:
        width = d_hi - d_lo
        off = np.maximum(np.abs(lo - d_lo), np.abs(hi - d_hi))
        with np.errstate(divide='ignore', invalid='ignore'):
            out: FloatArray = np.where(width > 0, off / width, np.where(off > 0, np.inf, 0.0))
        return out

    ratio = np.maximum(share(level_lower, level_upper, delta.level_lower_db, delta.level_upper_db),
                       share(phase_lower, phase_upper, delta.phase_lower_rad, delta.phase_upper_rad))
    bad = ratio > NONLINEARITY_LIMIT
    if not bad.any():
        return []
    i = int(np.argmax(np.where(np.isfinite(ratio), ratio, 1e300)))
    return [f'Monte Carlo and delta-method bands differ by more than {100 * NONLINEARITY_LIMIT:.0f} % of their width '
            f'at {int(bad.sum())} of {ratio.size} frequencies (worst at {_where(frequency_hz, i)}: '
            f'{100 * ratio[i]:.0f} %): the prediction is not linear over the parameters\' spread there; the Monte '
            'Carlo bands are the ones to use']
