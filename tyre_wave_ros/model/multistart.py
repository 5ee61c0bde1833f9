"""Multi-start least-squares fits: K seeded start points, one fit each, the best kept, the spread reported.

A single least-squares fit (:func:`~tyre_wave_ros.model.fitting.fit_tyre`) finds
the minimum nearest its start.  Here the first start is the given tyre (what a
single ``tyre-wave fit`` would do); the other ``count - 1`` are a Latin
hypercube (scipy.stats.qmc, seeded, so the same seed gives the same starts and
the same results) over the fitted parameters' bounds, on the fit's own scales:
logarithmic for parameters bounded away from zero, linear otherwise.

The starts whose RMS level error comes within ``tolerance`` of the best are
"at the best cost"; how far their fitted values spread is a first look at
identifiability: a parameter that the measurements pin down comes out the same
from every start, one that trades off against another (only their product
matters, say) spreads over its range at equal cost.

The fits are independent, so any ``map``-like callable can run them: the
built-in ``map`` here, a Dask cluster in :mod:`tyre_wave_ros.campaign.fits`.
This module imports no Dask.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.stats import qmc

from .fitting import FitError, FitResult, Measurement, fit_tyre, parameter_scales
from .parameters import ParameterError, TyreParameters
from .quantities import QuantityError

__all__ = ['FitTask', 'MultiStartResult', 'StartOutcome', 'run_fit_task', 'run_multistart', 'start_points',
           'summarise']

#: Starts within max(this, 1 % of the best) dB RMS of the best are "at the best cost".
DEFAULT_TOLERANCE_DB = 0.01


def start_points(tyre: TyreParameters, names: Sequence[str], count: int, seed: int,
                 bounds: Mapping[str, tuple[float, float]] | None = None) -> list[dict[str, float]]:
    """Return ``count`` start points ``{name: value}``: the tyre's own values, then a seeded Latin hypercube.

    Raises
    ------
    FitError
        ``count < 1``, an unknown or non-float parameter, or the tyre's value outside the bounds.
    """
    if count < 1:
        raise FitError(f'the number of starts must be >= 1, got {count}')
    try:
        log_scale, lo, hi, _ = parameter_scales(names, tyre, bounds)
    except ParameterError as exc:
        raise FitError(str(exc)) from None
    flat = tyre.to_flat()
    points = [{n: float(flat[n]) for n in names}]
    if count > 1:
        unit = qmc.LatinHypercube(d=len(names), rng=np.random.default_rng(seed)).random(count - 1)
        scaled = lo + unit * (hi - lo)
        values = np.where(log_scale, np.exp(scaled), scaled)
        values = np.clip(values, np.where(log_scale, np.exp(lo), lo), np.where(log_scale, np.exp(hi), hi))
        points += [{n: float(v) for n, v in zip(names, row, strict=True)} for row in values]
    return points


@dataclass(frozen=True)
class FitTask:
    """One start: everything a worker needs (plain, picklable values)."""

    index: int
    tyre: TyreParameters
    measurements: tuple[Measurement, ...]
    names: tuple[str, ...]
    start: dict[str, float]
    bounds: dict[str, tuple[float, float]] | None = None
    phase_weight: float = 0.0
    max_evaluations: int = 200


@dataclass(frozen=True)
class StartOutcome:
    """The result of one start (``result`` None and ``error`` set when the start could not be fitted)."""

    index: int
    start: dict[str, float]
    result: FitResult | None
    error: str = ''


def run_fit_task(task: FitTask) -> StartOutcome:
    """Fit from one start point; never raises for a start that makes an invalid tyre (it is an outcome)."""
    try:
        tyre = task.tyre.replace(**{n.replace('.', '__'): v for n, v in task.start.items()})
        result = fit_tyre(tyre, list(task.measurements), list(task.names), bounds=task.bounds,
                          phase_weight=task.phase_weight, max_evaluations=task.max_evaluations)
    except (FitError, ParameterError, QuantityError) as exc:
        return StartOutcome(task.index, task.start, None, str(exc))
    return StartOutcome(task.index, task.start, result)


@dataclass(frozen=True)
class MultiStartResult:
    """All starts, the best one, and the spread of the fitted values across the starts at the best cost."""

    outcomes: tuple[StartOutcome, ...]
    best: StartOutcome
    at_best: tuple[int, ...]
    tolerance_db: float
    spread: dict[str, dict[str, float]] = field(default_factory=dict)

    @property
    def result(self) -> FitResult:
        """The best fit."""
        assert self.best.result is not None
        return self.best.result


def summarise(outcomes: Iterable[StartOutcome], names: Sequence[str],
              tolerance_db: float = DEFAULT_TOLERANCE_DB) -> MultiStartResult:
    """Pick the best start (lowest RMS level error; the lowest index on a tie) and the spread at the best cost.

    ``spread[name]`` has ``best``, ``min``, ``max`` of the fitted value over the
    starts at the best cost, ``relative`` = ``(max - min) / |best|`` (inf if best is 0) and, beside
    them, ``standard_deviation``: the best fit's own delta-method standard deviation
    (:attr:`.fitting.FitResult.uncertainty`; inf where the data do not see the parameter, NaN without one).

    Raises
    ------
    FitError
        No start could be fitted.
    """
    outcomes = tuple(sorted(outcomes, key=lambda o: o.index))
    fitted = [(o, o.result) for o in outcomes if o.result is not None and np.isfinite(o.result.rms_level_error_db)]
    if not fitted:
        reasons = '; '.join(sorted({o.error for o in outcomes if o.error}))
        raise FitError(f'no start could be fitted ({reasons or "no finite result"})')
    best, best_result = min(fitted, key=lambda pair: (pair[1].rms_level_error_db, pair[0].index))
    best_rms = best_result.rms_level_error_db
    tol = max(tolerance_db, 0.01 * best_rms)
    at_best = tuple(o.index for o, result in fitted if result.rms_level_error_db <= best_rms + tol)
    spread: dict[str, dict[str, float]] = {}
    unc = best_result.uncertainty
    sd = dict(zip(unc.names, unc.standard_deviations.tolist(), strict=True)) if unc is not None else {}
    for name in names:
        values = np.array([result.fitted[name] for o, result in fitted if o.index in at_best])
        b = best_result.fitted[name]
        width = float(values.max() - values.min())
        spread[name] = {'best': b, 'min': float(values.min()), 'max': float(values.max()),
                        'relative': width / abs(b) if b else (0.0 if width == 0 else float('inf')),
                        'standard_deviation': float(sd.get(name, float('nan')))}
    return MultiStartResult(outcomes, best, at_best, tol, spread)


def run_multistart(tyre: TyreParameters, measurements: Sequence[Measurement], names: Sequence[str], *,
                   starts: int, seed: int = 0, bounds: Mapping[str, tuple[float, float]] | None = None,
                   phase_weight: float = 0.0, max_evaluations: int = 200,
                   tolerance_db: float = DEFAULT_TOLERANCE_DB,
                   mapper: Callable[[Callable[[FitTask], StartOutcome], list[FitTask]], Iterable[Any]] = map,
                   ) -> MultiStartResult:
    """Fit from ``starts`` start points (see :func:`start_points`) with ``mapper`` and summarise.

    ``mapper(run_fit_task, tasks)`` returns the outcomes in any order; the
    result does not depend on the order or on where the fits ran.
    """
    if not measurements:
        raise FitError('no measurements to fit')
    points = start_points(tyre, names, starts, seed, bounds)
    tasks = [FitTask(i, tyre, tuple(measurements), tuple(names), p, dict(bounds) if bounds else None,
                     phase_weight, max_evaluations) for i, p in enumerate(points)]
    return summarise(list(mapper(run_fit_task, tasks)), names, tolerance_db)
