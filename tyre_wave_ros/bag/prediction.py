"""Prediction and error measures of ``tyre-wave validate``: the :class:`Validator` and its frequency grids.

:class:`Validator` predicts the hub force of one displacement spectrum at a
time (the model's transfer function cached per frequency grid, a
:class:`Grid`) and computes the error measures of :mod:`.validate` in
vectorised batches of :data:`BATCH` messages, filling the rows of
:mod:`.results` and the energy sums of the bands and grids.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..model.evaluation import HubForceCache
from ..model.hubforce import hub_force_spectrum
from ..model.parameters import TyreParameters
from ..ros.conversions import HUB_FORCE_FIELDS, SpectrumError
from ..signal.bands import third_octave_bands
from .grid import Grid
from .messages import Spectrum
from .results import MessageRow, ValidationResult

__all__ = ['BATCH', 'Validator']

#: Messages whose error measures are computed together (vectorised).
BATCH = 256


def _energy(values: np.ndarray) -> np.ndarray:
    """Return ``|values|**2`` per bin."""
    return values.real ** 2 + values.imag ** 2


class Validator:
    """Predict one message at a time, compare in vectorised batches (the part ``bench/bench_validate.py`` measures)."""

    def __init__(self, tyre: TyreParameters, cache: HubForceCache | None = None) -> None:
        self.tyre = tyre
        # an empty cache is falsy (len 0); auto: the certified surrogate once new grids pay for it
        self.cache = cache if cache is not None else HubForceCache(method='auto')
        self.bands = third_octave_bands()
        self._grids: dict[bytes, Grid] = {}
        self.band_pred = np.zeros(self.bands.centre_hz.size)
        self.band_meas = np.zeros(self.bands.centre_hz.size)
        self._queue: list[tuple[MessageRow, Grid, np.ndarray, np.ndarray | None]] = []   # energies |F|^2
        self._last_key: bytes | None = None
        self._last_grid: Grid | None = None

    @property
    def grids(self) -> dict[bytes, Grid]:
        """The grids met so far, by the bytes of their frequencies (float64): the dict itself, not a copy."""
        return self._grids

    @property
    def last_grid(self) -> Grid | None:
        """The grid :meth:`grid` returned last (None before the first): the bag's usual grid."""
        return self._last_grid

    def grid(self, frequency_hz: np.ndarray) -> Grid:
        """Return the bookkeeping of a frequency grid, with its transfer function (computed once per grid)."""
        key = np.ascontiguousarray(frequency_hz, dtype=float).tobytes()
        if key == self._last_key:                  # the usual case: one grid for the whole bag
            return self._last_grid
        g = self._grids.get(key)
        if g is None:
            f = np.array(frequency_hz, dtype=float)
            g = self._grids[key] = Grid(f, self.bands, self.cache.get(self.tyre, f))
        self._last_key, self._last_grid = key, g
        return g

    def predict(self, spectrum: Spectrum, grid: Grid | None = None) -> Any:
        """Return the model's HubForceSpectrum for one displacement spectrum.

        Raises
        ------
        SpectrumError
            The displacement is so large that the force or its square would
            not be finite (|F| >= 1e150 N).
        """
        grid = grid or self.grid(spectrum.frequency_hz)
        x = spectrum.values
        # sum |x|^2 < (1e150 N / max|T|)^2 bounds every |F| = |T x| below 1e150 N; NaN fails the test too.
        if not np.vdot(x, x).real < grid.max_energy_m2:
            raise SpectrumError('the predicted hub force is not finite (displacement values out of range)')
        return hub_force_spectrum(grid.transfer, x)

    def predict_components(self, spectrum: Spectrum, grid: Grid) -> tuple[np.ndarray, ...]:
        """Return the predicted force (N) of each HubForceSpectrum field, in ``HUB_FORCE_FIELDS`` order.

        The library's :func:`~tyre_wave_ros.model.hubforce.hub_force_spectrum`
        (so ``total_n`` is whatever the library defines), as a tuple of
        complex arrays; the first is ``total_n``.

        Raises
        ------
        SpectrumError
            As :meth:`predict`.
        """
        spectrum_n = self.predict(spectrum, grid)
        return tuple(getattr(spectrum_n, attr) for _, attr in HUB_FORCE_FIELDS)

    def compare(self, row: MessageRow, grid: Grid, pred_total: np.ndarray, meas_total: np.ndarray | None, *,
                pred_energy: np.ndarray | None = None, meas_energy: np.ndarray | None = None) -> None:
        """Queue one prediction (with its measurement, or None) for the error measures and the overall sums.

        The work is done in batches of :data:`BATCH` by :meth:`flush`, which
        fills ``row``; call :meth:`flush` before reading the rows or the sums.
        ``pred_energy`` and ``meas_energy``, if given, are ``|pred_total|**2``
        and ``|meas_total|**2`` per bin, computed as :func:`_energy` does (the
        batch path computes them for a whole batch).
        """
        # |F|^2 now, while the arrays are in the CPU caches; the rest is vectorised in flush().
        if pred_energy is None:
            pred_energy = _energy(pred_total)
        if meas_energy is None and meas_total is not None:
            meas_energy = _energy(meas_total)
        self._queue.append((row, grid, pred_energy, meas_energy))
        if len(self._queue) >= BATCH:
            self.flush()

    def predicted_level(self, row: MessageRow, grid: Grid, pred_total: np.ndarray, accumulate: bool, *,
                        pred_energy: np.ndarray | None = None) -> None:
        """Queue a prediction without measurement; ``accumulate`` adds it to the sums (a bag without measurements)."""
        row.accumulate = accumulate
        self.compare(row, grid, pred_total, None, pred_energy=pred_energy)

    def flush(self) -> None:
        """Compute the queued error measures, grouped by grid, vectorised over messages."""
        queue, self._queue = self._queue, []
        groups: dict[int, list] = {}
        for item in queue:
            groups.setdefault(id(item[1]), []).append(item)
        for items in groups.values():
            grid = items[0][1]
            paired = [it for it in items if it[3] is not None]
            alone = [it for it in items if it[3] is None]
            if paired:
                self._flush_pairs(grid, paired)
            if alone:
                p2 = np.array([it[2] for it in alone])
                bp = grid.band_energy(p2)
                with np.errstate(divide='ignore'):
                    level = 10.0 * np.log10(bp.sum(axis=1))
                add = np.array([it[0].accumulate for it in alone])
                for (row, *_), value in zip(alone, level.tolist(), strict=True):
                    row.level_pred_db = value
                if add.any():
                    self.band_pred += bp[add].sum(axis=0)
                    grid.sum_pred += p2[add].sum(axis=0)
                    grid.count += int(add.sum())

    def fill_result(self, result: ValidationResult) -> None:
        """Compute what is queued (:meth:`flush`), then give ``result`` the band sums and the grids."""
        self.flush()
        result.band_pred = self.band_pred
        result.band_meas = self.band_meas
        result.grids = self.grids

    def _flush_pairs(self, grid: Grid, items: list) -> None:
        p2 = np.array([it[2] for it in items])
        m2 = np.array([it[3] for it in items])
        bp = grid.band_energy(p2)
        bm = grid.band_energy(m2)
        ok = (bp > 0) & (bm > 0)
        with np.errstate(divide='ignore', invalid='ignore'):
            lp = 10.0 * np.log10(bp.sum(axis=1))
            lm = 10.0 * np.log10(bm.sum(axis=1))
            d = np.where(ok, 10.0 * np.log10(np.where(ok, bp, 1.0) / np.where(ok, bm, 1.0)), 0.0)
            n = ok.sum(axis=1)
            mean = d.sum(axis=1) / n
            rms = np.sqrt((d * d).sum(axis=1) / n)
            diff = np.where(np.isfinite(lp) & np.isfinite(lm), lp - lm, math.nan).tolist()
        worst = np.abs(d).max(axis=1)
        columns = zip(items, lp.tolist(), lm.tolist(), diff, n.tolist(), mean.tolist(), rms.tolist(),
                      worst.tolist(), strict=True)
        for (row, *_), pred_db, meas_db, diff_db, bands, mean_db, rms_db, worst_db in columns:
            row.level_pred_db = pred_db
            row.level_meas_db = meas_db
            row.level_diff_db = diff_db
            if bands:
                row.band_mean_diff_db = mean_db
                row.band_rms_diff_db = rms_db
                row.band_max_abs_diff_db = worst_db
        self.band_pred += bp.sum(axis=0)
        self.band_meas += bm.sum(axis=0)
        grid.sum_pred += p2.sum(axis=0)
        grid.sum_meas += m2.sum(axis=0)
        grid.count += len(items)
