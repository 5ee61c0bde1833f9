"""Pairing of predictions with measurements by ``(header stamp, frame id)``, for both validate commands.

:class:`Pairing` takes predictions and measurements in record order, either
first; each waits for its partner at most :data:`PAIR_WINDOW_NS` of record
time, which bounds the memory held.  A pair goes to
:meth:`.prediction.Validator.compare`; a prediction left alone gets its level
without a measurement, a measurement left alone is counted as unpaired.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable

import numpy as np

from .grid import Grid
from .messages import Spectrum
from .prediction import Validator
from .results import MessageRow, ValidationResult

__all__ = ['PAIR_WINDOW_NS', 'Pairing']

#: A prediction and a measurement pair only if recorded less than this apart (bounds the memory held).
PAIR_WINDOW_NS = 60_000_000_000


class _Pending:
    """Items waiting for their partner, by key ``(stamp, frame id)``, oldest first; each item starts with its time."""

    def __init__(self) -> None:
        self._items: OrderedDict[tuple[int, str], list[tuple]] = OrderedDict()

    def add(self, key: tuple[int, str], item: tuple) -> None:
        queue = self._items.get(key)
        if queue is None:
            self._items[key] = [item]          # nearly always one item a key: a list, not a deque
        else:
            queue.append(item)

    def pop(self, key: tuple[int, str]) -> tuple | None:
        queue = self._items.get(key)
        if not queue:
            return None
        item = queue.pop(0)
        if not queue:
            del self._items[key]
        return item

    def expire(self, before_ns: int | None, handle: Callable[[tuple], None]) -> None:
        """Hand every item recorded before ``before_ns`` (all with None) to ``handle`` and forget it."""
        while self._items:
            key, queue = next(iter(self._items.items()))
            if before_ns is not None and queue[0][0] >= before_ns:
                return
            for item in queue:
                handle(item)
            del self._items[key]


class Pairing:
    """Pairs each prediction with the measurement of its ``(stamp, frame id)`` (both validate commands).

    Either may come first; one waits for the other at most :data:`PAIR_WINDOW_NS` of record time, then a
    prediction gets its level alone (``row.reason`` says why) and a measurement counts as unpaired.
    ``what`` names the measured kind in that reason (``spectrum``, ``PSD``).
    """

    def __init__(self, validator: Validator, result: ValidationResult, skip: Callable[[str, str, str], None],
                 what: str) -> None:
        self.validator, self.result, self.skip, self.what = validator, result, skip, what
        self.predictions = _Pending()
        self.measurements = _Pending()

    def _unpaired_prediction(self, item: tuple[int, MessageRow, Grid, np.ndarray, np.ndarray | None]) -> None:
        _, row, grid, total, energy = item
        self.validator.predicted_level(row, grid, total, False, pred_energy=energy)
        row.reason = f'no measured {self.what} with this stamp and frame id'

    def _unpaired_measurement(self, item: tuple[int, Spectrum, np.ndarray | None]) -> None:
        self.result.unpaired_measured += 1

    def prediction(self, timestamp: int, key: tuple[int, str], row: MessageRow, grid: Grid,
                   total: np.ndarray, energy: np.ndarray | None = None) -> None:
        """Take a prediction recorded at ``timestamp`` (ns): compare it now, or keep it for its measurement.

        ``energy`` is ``|total|**2`` if already known (see :meth:`Validator.compare`).
        """
        match = self.measurements.pop(key)
        if match is not None:
            _pair(self.validator, row, grid, total, match[1], self.skip, energy, match[2])
        else:
            self.predictions.add(key, (timestamp, row, grid, total, energy))
        self.predictions.expire(timestamp - PAIR_WINDOW_NS, self._unpaired_prediction)
        self.measurements.expire(timestamp - PAIR_WINDOW_NS, self._unpaired_measurement)

    def measurement(self, timestamp: int, measured: Spectrum, energy: np.ndarray | None = None) -> None:
        """Take a measurement recorded at ``timestamp`` (ns): compare it now, or keep it for its prediction.

        ``energy`` is ``|measured.values|**2`` if already known (see :meth:`Validator.compare`).
        """
        match = self.predictions.pop(measured.key)
        if match is not None:
            _, row, grid, total, pred_energy = match
            _pair(self.validator, row, grid, total, measured, self.skip, pred_energy, energy)
        else:
            self.measurements.add(measured.key, (timestamp, measured, energy))

    def finish(self) -> None:
        """At the end of the bag: everything still waiting is unpaired."""
        self.predictions.expire(None, self._unpaired_prediction)
        self.measurements.expire(None, self._unpaired_measurement)


def _pair(validator: Validator, row: MessageRow, grid: Grid, pred_total: np.ndarray, measured: Spectrum,
          skip: Callable[[str, str, str], None], pred_energy: np.ndarray | None = None,
          meas_energy: np.ndarray | None = None) -> None:
    """Compare a prediction with its measurement, or, on another frequency grid, give it its level alone."""
    if not _same_grid(grid.frequency_hz, measured.frequency_hz):
        reason = (f'measured message {measured.index} has another frequency grid '
                  f'({measured.frequency_hz.size} bins against {grid.frequency_hz.size})')
        validator.predicted_level(row, grid, pred_total, False, pred_energy=pred_energy)
        row.reason = reason
        skip('pair', f'message {row.index}', reason)
        return
    if meas_energy is None and measured.values is None:    # the batch path's Measured always has its energy
        raise ValueError(f'measured message {measured.index}: neither values nor energy')
    row.status = 'compared'
    validator.compare(row, grid, pred_total, measured.values, pred_energy=pred_energy, meas_energy=meas_energy)


def _same_grid(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two frequency grids are the same (equal within 1e-9, relative and absolute)."""
    return a is b or a.shape == b.shape and (np.array_equal(a, b) or bool(np.allclose(a, b, rtol=1e-9, atol=1e-9)))
