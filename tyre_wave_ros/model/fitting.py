"""Fitting the model to measured transfer functions (the paper's Section 5).

Pinnington fitted one parameter set to all measured transfer functions at once
("the parameters of the model were varied until a reasonable fit was made to
the transfer functions with a single data set", Section 5).  This module does
that by least squares on the level difference in dB (and, optionally, the
phase difference) between the model and each measurement, over any named
quantity of :mod:`tyre_wave_ros.model.quantities` and any set of float
parameters of the schema.

Parameters that must be positive are fitted on a logarithmic scale (a factor
of two up or down weighs the same); the others (loss factors, which may be 0)
on a linear scale.  Bounds default to the schema's allowed ranges, so a fit
never leaves the region in which the tyre is valid; a combination that makes
the tyre inconsistent gets a large residual instead of an exception.

A measurement may carry the standard error of its level per frequency
(``std_db``, e.g. from its coherence, :func:`.uncertainty.coherence_std_db`):
each residual is then divided by it (the phase residual by its own error,
``std_db / DB_PER_NEPER`` rad), and the covariance of the fitted parameters
(:attr:`FitResult.uncertainty`, :mod:`.uncertainty`) is not rescaled by the
residual variance.  Either every measurement has one or none has.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import least_squares

from ..core.errors import TyreWaveError
from . import quantities
from .array_types import BoolArray, ComplexArray, FloatArray
from .parameters import ParameterError, TyreParameters, spec_by_name
from .uncertainty import DB_PER_NEPER, ParameterUncertainty, covariance_from_jacobian

__all__ = ['FitError', 'FitResult', 'Measurement', 'fit_tyre', 'level_error_db', 'parameter_scales', 'unit_bounds']

#: Residual given to every point when a trial tyre is invalid (dB).
_INVALID_RESIDUAL_DB = 1.0e3


class FitError(TyreWaveError, ValueError):
    """The fit cannot be set up: unknown quantity or parameter, bad measurement."""


@dataclass(frozen=True)
class Measurement:
    """One measured transfer function.

    Attributes
    ----------
    quantity:
        Name of the model quantity it measures (e.g. ``belt_radial_line_input_mobility``).
    frequency_hz:
        Frequencies, shape ``(n,)``, Hz.
    values:
        Measured complex values, shape ``(n,)``, in the quantity's unit.
    weight:
        Relative weight of this measurement in the fit.
    label:
        Name of this measurement in the results (e.g. its file; default: the quantity), so that several
        measurements of one quantity, from different runs, are told apart.
    std_db:
        Optional standard error of the measured level at each frequency, shape ``(n,)``, dB (> 0): the
        residuals are divided by it and the fit's covariance is absolute (see the module docstring).
    """

    quantity: str
    frequency_hz: FloatArray
    values: ComplexArray
    weight: float = 1.0
    label: str = ''
    std_db: FloatArray | None = None

    def __post_init__(self) -> None:
        """Check shapes and values."""
        f = np.asarray(self.frequency_hz, dtype=float).reshape(-1)
        v = np.asarray(self.values, dtype=complex).reshape(-1)
        if f.shape != v.shape or f.size == 0:
            raise FitError(f'measurement of {self.quantity!r}: {f.size} frequencies but {v.size} values')
        if not (np.isfinite(f).all() and np.isfinite(v).all() and (f >= 0).all()):
            raise FitError(f'measurement of {self.quantity!r}: frequencies and values must be finite, '
                           'frequencies >= 0')
        if (np.abs(v) == 0).any():
            raise FitError(f'measurement of {self.quantity!r}: a value is exactly 0, its level in dB is undefined')
        if not (np.isfinite(self.weight) and self.weight > 0):
            raise FitError(f'measurement of {self.quantity!r}: weight must be > 0, got {self.weight!r}')
        quantities.get(self.quantity)  # raises QuantityError naming the known ones
        object.__setattr__(self, 'frequency_hz', f)
        object.__setattr__(self, 'values', v)
        if self.std_db is not None:
            e = np.asarray(self.std_db, dtype=float).reshape(-1)
            if e.shape != f.shape:
                raise FitError(f'measurement of {self.quantity!r}: {f.size} frequencies but {e.size} standard errors')
            bad = ~(np.isfinite(e) & (e > 0))
            if bad.any():
                i = int(np.argmax(bad))
                raise FitError(f'measurement of {self.quantity!r}: std_db[{i}] = {float(e[i])!r} is not allowed; a '
                               'standard error must be a finite number of dB > 0')
            object.__setattr__(self, 'std_db', e)


@dataclass(frozen=True)
class FitResult:
    """Outcome of :func:`fit_tyre`."""

    tyre: TyreParameters
    fitted: dict[str, float]
    initial: dict[str, float]
    rms_level_error_db: float
    initial_rms_level_error_db: float
    evaluations: int
    success: bool
    message: str
    #: RMS level error (dB) of each measurement, by its label (``label`` or the quantity; repeats get ``#2``...).
    per_measurement_rms_db: dict[str, float] = field(default_factory=dict)
    #: Covariance of the fitted parameters at the optimum (delta method on the Jacobian, :mod:`.uncertainty`).
    uncertainty: ParameterUncertainty | None = None


def level_error_db(model: ArrayLike, measured: ArrayLike) -> FloatArray:
    """Return the level difference ``20 log10(|model| / |measured|)`` in dB, element-wise."""
    level: FloatArray = 20.0 * np.log10(np.abs(model) / np.abs(measured))
    return level


def unit_bounds(names: Sequence[str], bounds: Mapping[str, tuple[float, float]] | None) -> list[tuple[float, float]]:
    """Return each parameter's bounds in its unit: the schema's allowed range, narrowed by ``bounds``.

    Raises
    ------
    FitError
        A parameter that is not a float.
    ParameterError
        An unknown parameter name.
    """
    out = []
    for name in names:
        spec = spec_by_name(name)
        if spec.kind is not float:
            raise FitError(f'parameter {name!r} is not a float parameter; only float parameters can be fitted')
        b_lo, b_hi = (bounds or {}).get(name, (spec.minimum, spec.maximum))
        b_lo = spec.minimum if b_lo is None else max(b_lo, spec.minimum if spec.minimum is not None else b_lo)
        b_hi = spec.maximum if b_hi is None else min(b_hi, spec.maximum if spec.maximum is not None else b_hi)
        assert b_lo is not None and b_hi is not None                 # every float spec has both bounds
        out.append((float(b_lo), float(b_hi)))
    return out


def parameter_scales(names: Sequence[str], tyre: TyreParameters,
                     bounds: Mapping[str, tuple[float, float]] | None
                     ) -> tuple[BoolArray, FloatArray, FloatArray, FloatArray]:
    """Return the fit's scale and bounds of each parameter in ``names``, and the start point on that scale.

    A parameter whose lower bound is > 0 is fitted on a logarithmic scale, any other on a linear one.
    Bounds are the schema's allowed range, narrowed by ``bounds`` (``{name: (low, high)}``).

    Returns
    -------
    (log_scale, low, high, start):
        Arrays of ``len(names)``: True where logarithmic; the bounds and the tyre's own value, each on
        the parameter's scale (``log`` of the value where logarithmic).

    Raises
    ------
    FitError
        A parameter that is not a float, or the tyre's value outside the bounds.
    ParameterError
        An unknown parameter name.
    """
    flat = tyre.to_flat()
    log_scale, lo, hi, x0 = [], [], [], []
    for name, (b_lo, b_hi) in zip(names, unit_bounds(names, bounds), strict=True):
        value = float(flat[name])
        if not (b_lo <= value <= b_hi):
            raise FitError(f'parameter {name!r}: start value {value:g} lies outside the bounds [{b_lo:g}, {b_hi:g}]')
        use_log = b_lo > 0
        log_scale.append(use_log)
        if use_log:
            lo.append(np.log(b_lo))
            hi.append(np.log(b_hi))
            x0.append(np.log(value))
        else:
            lo.append(b_lo)
            hi.append(b_hi)
            x0.append(value)
    return np.array(log_scale), np.array(lo), np.array(hi), np.array(x0)


def fit_tyre(tyre: TyreParameters, measurements: Sequence[Measurement], parameter_names: Sequence[str], *,
             bounds: Mapping[str, tuple[float, float]] | None = None, phase_weight: float = 0.0,
             max_evaluations: int = 200, progress: Callable[[int, float], None] | None = None) -> FitResult:
    """Fit float parameters of ``tyre`` to measured transfer functions.

    Parameters
    ----------
    tyre:
        Start point; parameters not fitted keep its values.
    measurements:
        The measured transfer functions, fitted together.
    parameter_names:
        Flat parameter names to vary, e.g. ``['sidewall.shear_modulus_pa', 'belt.loss_factor_bending_shear']``.
    bounds:
        Optional ``{name: (low, high)}`` narrowing the schema's allowed range.
    phase_weight:
        dB of residual per radian of phase error (0: fit levels only, as one
        usually does with noisy phase).  With standard errors (``std_db``) any
        value > 0 weighs the phase by its own error instead.
    max_evaluations:
        Budget of model evaluations.
    progress:
        Called as ``progress(evaluations, rms_db)`` after each evaluation.

    Returns
    -------
    FitResult
        The fitted tyre, the fitted and initial values, the RMS level
        error in dB before and after, and the covariance of the fitted values.
    """
    if not measurements:
        raise FitError('no measurements to fit')
    if not parameter_names:
        raise FitError('no parameters to fit')
    if len(set(parameter_names)) != len(parameter_names):
        raise FitError(f'parameter names repeat: {list(parameter_names)}')
    try:
        log_scale, lo, hi, x0 = parameter_scales(parameter_names, tyre, bounds)
    except ParameterError as exc:
        raise FitError(str(exc)) from None
    with_errors = [m.std_db is not None for m in measurements]
    absolute = all(with_errors)
    if any(with_errors) and not absolute:
        missing = next(m.label or m.quantity for m in measurements if m.std_db is None)
        raise FitError(f'measurement {missing}: has no standard errors while others have; give every measurement '
                       'a std_db (or coherence) column, or none')
    weights = np.concatenate([np.sqrt(m.weight) / m.std_db if m.std_db is not None
                              else np.full(m.frequency_hz.size, np.sqrt(m.weight)) for m in measurements])
    # With absolute errors the phase residual is divided by its own error, std_db / DB_PER_NEPER rad.
    phase_factor = DB_PER_NEPER if absolute else phase_weight
    n_points = weights.size * (2 if phase_weight > 0 else 1)
    count = [0]

    def trial(x: FloatArray) -> TyreParameters:
        values = np.where(log_scale, np.exp(x), x)
        return tyre.replace(**{n.replace('.', '__'): float(v) for n, v in zip(parameter_names, values, strict=True)})

    def residuals(x: FloatArray) -> FloatArray:
        count[0] += 1
        try:
            t = trial(x)
            parts, phases = [], []
            for m in measurements:
                model = quantities.evaluate(m.quantity, t, m.frequency_hz)[0]
                parts.append(level_error_db(model, m.values))
                if phase_weight > 0:
                    phases.append(phase_factor * np.angle(model / m.values))
            r = np.concatenate(parts) * weights
            if phase_weight > 0:
                r = np.concatenate([r, np.concatenate(phases) * weights])
            if not np.isfinite(r).all():
                raise FloatingPointError('non-finite model values')
        except (ParameterError, FloatingPointError, np.linalg.LinAlgError, ValueError):
            r = np.full(n_points, _INVALID_RESIDUAL_DB)
        if progress is not None:
            progress(count[0], float(np.sqrt(np.mean(r ** 2))))
        residual: FloatArray = r
        return residual

    r0 = residuals(x0)
    solution = least_squares(residuals, x0, bounds=(lo, hi), x_scale='jac', max_nfev=max_evaluations,
                             diff_step=1e-4, method='trf')
    fitted_tyre = trial(solution.x)
    per = {}
    for m in measurements:
        err = level_error_db(quantities.evaluate(m.quantity, fitted_tyre, m.frequency_hz)[0], m.values)
        key = base = m.label or m.quantity
        number = 1
        while key in per:
            number += 1
            key = f'{base} #{number}'
        per[key] = float(np.sqrt(np.mean(err ** 2)))
    level_part = solution.fun[:weights.size] / weights
    initial = {n: float(tyre.to_flat()[n]) for n in parameter_names}
    fitted = {n: float(fitted_tyre.to_flat()[n]) for n in parameter_names}
    limits = np.array(unit_bounds(parameter_names, bounds))
    valid = not np.all(solution.fun == _INVALID_RESIDUAL_DB)       # an invalid tyre at the optimum: no covariance
    uncertainty = covariance_from_jacobian(
        solution.jac if valid else np.full(solution.jac.shape, np.nan), solution.fun, parameter_names, log_scale,
        [fitted[n] for n in parameter_names], limits[:, 0], limits[:, 1], absolute_errors=absolute)
    return FitResult(
        tyre=fitted_tyre, fitted=fitted, initial=initial,
        rms_level_error_db=float(np.sqrt(np.mean(level_part ** 2))),
        initial_rms_level_error_db=float(np.sqrt(np.mean((r0[:weights.size] / weights) ** 2))),
        evaluations=count[0], success=bool(solution.success), message=str(solution.message),
        per_measurement_rms_db=per, uncertainty=uncertainty)
