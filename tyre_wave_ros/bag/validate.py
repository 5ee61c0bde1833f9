"""``tyre-wave validate``: predict the hub force of every displacement spectrum in a bag, compare with measurements.

No ROS graph: rosbags reads and writes the bags, the model library predicts
(:class:`~tyre_wave_ros.model.hubforce.HubForceCache`, so the transfer
function is computed once per frequency grid).  This module never imports
rclpy.

Error measures, all in dB, prediction minus measurement (positive: the model
predicts more force than measured), on ``total_n``:

* level of a message: ``10 log10(sum |F|**2 / 1 N**2)`` over the bins inside
  the third-octave bands below;
* third-octave bands: base-10 bands of nominal centre 20 Hz to 3.15 kHz
  (IEC 61260-1, edges ``f_c 10**(+-1/20)``, so 17.8 Hz to 3.55 kHz: the band
  that holds 3 kHz is the last), band level as above over the bins in the band;
  a band without bins is left out;
* per message: level difference, mean and rms of the band level differences;
* overall: the difference of the energy-averaged levels over all paired
  messages (``10 log10(sum_m E_pred / sum_m E_meas)``), likewise per band, and
  the mean, standard deviation and rms of the per-message level differences.

A prediction is paired with the measured spectrum of the same header stamp and
frame id, recorded less than 60 s (:data:`PAIR_WINDOW_NS`) before or after it,
which bounds the memory held for either waiting on the other.  A malformed
message (inconsistent lengths, non-finite values, undecodable) is skipped and
counted, with a warning naming the bag, topic and message index;
``strict=True`` makes it an error instead.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import secrets
import shutil
import sqlite3
import sys
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from ..core.errors import short_reason
from ..model.hubforce import HubForceCache, hub_force_spectrum
from ..model.parameters import TyreParameters
from ..ros.conversions import HUB_FORCE_FIELDS, SpectrumError
from ..signal.bands import ThirdOctaveBands, third_octave_bands
from .batch import BATCH_MESSAGES, BatchPredictor
from .cdr import SpectrumLayout
from .errors import BagError
from .io import (
    BAG_VERSION,
    DISPLACEMENT_TYPES,
    STORAGES,
    Bag,
    BagWriter,
    Spectrum,
    bag_storage,
    decode_displacement,
    decode_measured_total,
    hub_force_message,
)
from .progress import Progress
from .typestore import HUB_FORCE_SPECTRUM, typestore

__all__ = [
    'DEFAULT_MEASURED_TOPIC',
    'PREDICTED_TOPIC',
    'PredictionEncoder',
    'ThirdOctaveBands',
    'ValidationResult',
    'Validator',
    'check_outputs',
    'level_db',
    'third_octave_bands',
    'validate_bag',
]

DEFAULT_INPUT_TOPIC = '/contact_patch/displacement_spectrum'
DEFAULT_MEASURED_TOPIC = '/hub/force_spectrum_measured_synthetic'
PREDICTED_TOPIC = '/hub/force_spectrum'
PREDICTIONS_BAG = 'predictions'
MAX_WARNINGS = 10
#: Messages whose error measures are computed together (vectorised).
BATCH = 256
#: A prediction and a measurement pair only if recorded less than this apart (bounds the memory held).
PAIR_WINDOW_NS = 60_000_000_000
#: Report files ``validate`` writes (besides the predictions bag); the figures only with plots.
REPORT_FILES = ('messages.csv', 'bands.csv', 'report.json', 'report.md')
FIGURES = ('spectrum.png', 'third_octave.png', 'level_difference.png')


def level_db(energy_n2: np.ndarray | float) -> np.ndarray:
    """Return ``10 log10(energy / 1 N**2)``; zero energy gives -inf."""
    with np.errstate(divide='ignore'):
        return 10.0 * np.log10(np.asarray(energy_n2, dtype=float))


def level_diff_db(energy_a: np.ndarray, energy_b: np.ndarray) -> np.ndarray:
    """Return ``10 log10(a / b)``, NaN where either energy is zero (a band without bins)."""
    a, b = np.broadcast_arrays(np.asarray(energy_a, dtype=float), np.asarray(energy_b, dtype=float))
    ok = (a > 0) & (b > 0)
    out = np.full(a.shape, np.nan)
    out[ok] = 10.0 * np.log10(a[ok] / b[ok])
    return out


class _Grid:
    """One frequency grid: its cached transfer function and its band membership (bins sorted once)."""

    def __init__(self, frequency_hz: np.ndarray, bands: ThirdOctaveBands, transfer: Any) -> None:
        self.frequency_hz = frequency_hz
        self.transfer = transfer
        t_max = max(float(np.max(np.abs(getattr(transfer, name)), initial=0.0))
                    for name in ('total', 'contact_patch', 'free_belt', 'free_acoustic', 'forced_acoustic',
                                 'circumferential'))
        self.max_energy_m2 = (1e150 / t_max) ** 2 if t_max > 0 else math.inf
        self.order = None if np.all(np.diff(frequency_hz) >= 0) else np.argsort(frequency_hz, kind='stable')
        f = frequency_hz if self.order is None else frequency_hz[self.order]
        lo = np.searchsorted(f, bands.lower_hz, side='left')
        hi = np.searchsorted(f, bands.upper_hz, side='left')
        self.has_bins = hi > lo
        # Bands are contiguous, so the starts of the non-empty ones partition [first start, last end).
        self._starts = lo[self.has_bins]
        self._span = (int(self._starts[0]), int(hi[self.has_bins][-1])) if self.has_bins.any() else (0, 0)
        self._all_bands = bool(self.has_bins.all())
        self.sum_pred = np.zeros(frequency_hz.size)
        self.sum_meas = np.zeros(frequency_hz.size)
        self.count = 0

    def band_energy(self, energy: np.ndarray) -> np.ndarray:
        """Return the energy (N^2) per band from per-bin energies ``energy`` (..., n); 0 for a band without bins."""
        if self._span[1] == self._span[0]:
            return np.zeros(energy.shape[:-1] + (self.has_bins.size,))
        e = energy if self.order is None else energy[..., self.order]
        a, b = self._span
        sums = np.add.reduceat(e[..., a:b], self._starts - a, axis=-1)
        if self._all_bands:
            return sums
        out = np.zeros(energy.shape[:-1] + (self.has_bins.size,))
        out[..., self.has_bins] = sums
        return out


def _energy(values: np.ndarray) -> np.ndarray:
    """Return ``|values|**2`` per bin."""
    return values.real ** 2 + values.imag ** 2


@dataclass(slots=True)
class MessageRow:
    """The per-message line of the report."""

    index: int
    timestamp_ns: int
    stamp_ns: int
    frame_id: str
    status: str
    reason: str = ''
    level_pred_db: float = math.nan
    level_meas_db: float = math.nan
    level_diff_db: float = math.nan
    band_mean_diff_db: float = math.nan
    band_rms_diff_db: float = math.nan
    band_max_abs_diff_db: float = math.nan
    accumulate: bool = False


@dataclass
class ValidationResult:
    """Everything the report is made of."""

    bag: str
    topic: str
    measured_topic: str | None
    tyre: str
    bands: ThirdOctaveBands
    rows: list[MessageRow] = field(default_factory=list)
    band_pred: np.ndarray | None = None
    band_meas: np.ndarray | None = None
    skipped_measured: int = 0
    unpaired_measured: int = 0
    grids: dict[bytes, _Grid] = field(default_factory=dict)
    predictions_bag: str | None = None

    def counts(self) -> dict[str, int]:
        """Messages by status, plus the measured ones skipped or unpaired."""
        out = {'inputs': len(self.rows), 'compared': 0, 'predicted_only': 0, 'skipped': 0}
        for row in self.rows:
            out[row.status] = out.get(row.status, 0) + 1
        out['skipped_measured'] = self.skipped_measured
        out['unpaired_measured'] = self.unpaired_measured
        return out

    def overall(self) -> dict[str, Any]:
        """Return the overall error measures (see the module docstring) as JSON-able values (None for NaN)."""
        diffs = np.array([r.level_diff_db for r in self.rows if r.status == 'compared'])
        out: dict[str, Any] = {'compared_messages': int(diffs.size)}
        if not diffs.size:
            return out
        e_pred = sum(10 ** (r.level_pred_db / 10) for r in self.rows if r.status == 'compared')
        e_meas = sum(10 ** (r.level_meas_db / 10) for r in self.rows if r.status == 'compared')
        band_diff = level_diff_db(self.band_pred, self.band_meas)
        valid = np.isfinite(band_diff)
        out.update({
            'level_diff_db': float(level_db(e_pred) - level_db(e_meas)),
            'message_level_diff_mean_db': float(diffs.mean()),
            'message_level_diff_std_db': float(diffs.std()),
            'message_level_diff_rms_db': float(np.sqrt(np.mean(diffs ** 2))),
            'message_level_diff_max_abs_db': float(np.max(np.abs(diffs))),
            'band_diff_mean_db': float(band_diff[valid].mean()) if valid.any() else None,
            'band_diff_rms_db': float(np.sqrt(np.mean(band_diff[valid] ** 2))) if valid.any() else None,
            'band_diff_db': {self.bands.nominal[i]: (float(band_diff[i]) if valid[i] else None)
                             for i in range(band_diff.size)},
        })
        return out


class Validator:
    """Predict one message at a time, compare in vectorised batches (the part ``bench/bench_validate.py`` measures)."""

    def __init__(self, tyre: TyreParameters, cache: HubForceCache | None = None) -> None:
        self.tyre = tyre
        # an empty cache is falsy (len 0); auto: the certified surrogate once new grids pay for it
        self.cache = cache if cache is not None else HubForceCache(method='auto')
        self.bands = third_octave_bands()
        self._grids: dict[bytes, _Grid] = {}
        self.band_pred = np.zeros(self.bands.centre_hz.size)
        self.band_meas = np.zeros(self.bands.centre_hz.size)
        self._queue: list[tuple[MessageRow, _Grid, np.ndarray, np.ndarray | None]] = []   # energies |F|^2
        self._last_key: bytes | None = None
        self._last_grid: _Grid | None = None

    @property
    def last_grid(self) -> _Grid | None:
        """The grid :meth:`grid` returned last (None before the first): the bag's usual grid."""
        return self._last_grid

    def grid(self, frequency_hz: np.ndarray) -> _Grid:
        """Return the bookkeeping of a frequency grid, with its transfer function (computed once per grid)."""
        key = np.ascontiguousarray(frequency_hz, dtype=float).tobytes()
        if key == self._last_key:                  # the usual case: one grid for the whole bag
            return self._last_grid
        g = self._grids.get(key)
        if g is None:
            f = np.array(frequency_hz, dtype=float)
            g = self._grids[key] = _Grid(f, self.bands, self.cache.get(self.tyre, f))
        self._last_key, self._last_grid = key, g
        return g

    def predict(self, spectrum: Spectrum, grid: _Grid | None = None) -> Any:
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

    def predict_components(self, spectrum: Spectrum, grid: _Grid) -> tuple[np.ndarray, ...]:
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

    def compare(self, row: MessageRow, grid: _Grid, pred_total: np.ndarray, meas_total: np.ndarray | None, *,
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

    def predicted_level(self, row: MessageRow, grid: _Grid, pred_total: np.ndarray, accumulate: bool, *,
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

    def _flush_pairs(self, grid: _Grid, items: list) -> None:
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


class _Pairing:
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

    def _unpaired_prediction(self, item: tuple[int, MessageRow, _Grid, np.ndarray, np.ndarray | None]) -> None:
        _, row, grid, total, energy = item
        self.validator.predicted_level(row, grid, total, False, pred_energy=energy)
        row.reason = f'no measured {self.what} with this stamp and frame id'

    def _unpaired_measurement(self, item: tuple[int, Spectrum, np.ndarray | None]) -> None:
        self.result.unpaired_measured += 1

    def prediction(self, timestamp: int, key: tuple[int, str], row: MessageRow, grid: _Grid,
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


def _same_grid(a: np.ndarray, b: np.ndarray) -> bool:
    return a is b or a.shape == b.shape and (np.array_equal(a, b) or bool(np.allclose(a, b, rtol=1e-9, atol=1e-9)))


def _within(inner: Path, outer: Path) -> bool:
    return inner == outer or outer in inner.parents


def skipper(bag_path: str | Path, strict: bool, warn: Callable[[str], None]) -> Callable[[str, str, str], None]:
    """Return ``skip(kind, where, reason)``: raise with ``strict``, else warn (the first MAX_WARNINGS) and go on."""
    warnings = 0

    def skip(kind: str, where: str, reason: str) -> None:
        nonlocal warnings
        text = f'bag {bag_path}: {where}: {reason}'
        if strict:
            raise BagError(text)
        warnings += 1
        if warnings <= MAX_WARNINGS:
            warn(f'warning: {text}; {kind} skipped')
        elif warnings == MAX_WARNINGS + 1:
            warn('warning: further skipped messages are only counted (see the report)')
    return skip


def check_outputs(bag_path: str | Path, out_dir: str | Path, plots: bool = True) -> None:
    """Refuse an output that would destroy or be written into the input bag (symlinks resolved).

    The outputs are ``out_dir`` (which must not be the input bag nor lie
    inside it), and the predictions bag and report files in it (none of which
    may be, contain, or lie inside the input bag).  ``--overwrite`` does not
    lift this.

    Raises
    ------
    BagError
        Naming the output and the input.
    """
    bag = Path(bag_path).resolve()
    out = Path(out_dir).resolve()
    if _within(out, bag):
        raise BagError(f'bag {bag_path}: --out {out_dir} is {"the input bag" if out == bag else "inside the input bag"}'
                       '; choose an --out folder outside it')
    names = (PREDICTIONS_BAG,) + REPORT_FILES + (FIGURES if plots else ())
    for name in names:
        target = (out / name).resolve()
        if _within(target, bag) or _within(bag, target):
            what = 'is' if target == bag else ('contains' if _within(bag, target) else 'lies inside')
            raise BagError(f'bag {bag_path}: the output {Path(out_dir) / name} {what} the input bag; '
                           'choose another --out folder (--overwrite would destroy the recording)')


class _Staging:
    """A hidden folder in ``out_dir`` where everything is written before it is renamed into place together.

    The name is chosen before the folder is made, so that an exception at any
    point (SIGTERM turned into one arrives between any two bytecodes) leaves
    :meth:`cleanup` knowing what to delete.
    """

    def __init__(self, out_dir: Path) -> None:
        self.out_dir = out_dir
        self.created: list[Path] = []
        self.path = out_dir / f'.validate.partial-{secrets.token_hex(6)}'
        self.made = False

    def create(self) -> None:
        """Create ``out_dir`` (and missing parents) and the hidden folder."""
        p = self.out_dir
        missing = []
        while not p.exists() and p.parent != p:
            missing.append(p)
            p = p.parent
        for folder in reversed(missing):
            self.created.insert(0, folder)
            folder.mkdir(exist_ok=True)
        self.made = True
        self.path.mkdir()

    def commit(self, names: list[str]) -> None:
        """Rename the predictions bag and ``names`` into ``out_dir`` (renames need no space: all or nothing)."""
        old = self.path / '.old'
        target = self.out_dir / PREDICTIONS_BAG
        if target.exists() or target.is_symlink():
            target.rename(old)
        (self.path / PREDICTIONS_BAG).rename(target)
        for name in names:
            os.replace(self.path / name, self.out_dir / name)
        for name in FIGURES:                     # figures of an earlier run with plots are no longer current
            if name not in names:
                with contextlib.suppress(FileNotFoundError):
                    (self.out_dir / name).unlink()
        self.created = []

    def cleanup(self) -> None:
        """Delete the hidden folder, and the folders created for ``out_dir`` if the run did not commit."""
        if self.made:
            shutil.rmtree(self.path, ignore_errors=True)
        for p in self.created:
            with contextlib.suppress(OSError):
                p.rmdir()


class PredictionEncoder:
    """Serializes predicted HubForceSpectrum messages with a precomputed CDR layout (:mod:`.cdr`).

    Each message is a copy of a template of the right size with the header
    and the arrays written in place (the frequencies, then the real and
    imaginary parts of the six components).  A
    HubForceSpectrum definition that is not a header plus ``float64[]``
    sequences falls back to rosbags' serializer.
    """

    def __init__(self, store: Any) -> None:
        self.store = store
        self.layout = SpectrumLayout(store, HUB_FORCE_SPECTRUM)
        at = self.layout.position if self.layout.supported else {}
        self.rows = (at.get('frequencies_hz'), [at.get(f'{f}.real') for f, _ in HUB_FORCE_FIELDS],
                     [at.get(f'{f}.imag') for f, _ in HUB_FORCE_FIELDS])
        self.fast = self.layout.supported and len(at) == 1 + 2 * len(HUB_FORCE_FIELDS)

    def serialize(self, spectrum: Spectrum, frequency_hz: np.ndarray,
                  forces: Sequence[np.ndarray]) -> bytes | bytearray:
        """Return the CDR of the prediction ``forces`` (N, one complex array per field, ``HUB_FORCE_FIELDS`` order)."""
        if self.fast:
            sec, nanosec = divmod(spectrum.stamp_ns, 1_000_000_000)
            out, view = self.layout.allocate(sec, nanosec, spectrum.frame_id, frequency_hz.size)
            f_row, re_rows, im_rows = self.rows
            view[f_row] = frequency_hz
            for values, re_row, im_row in zip(forces, re_rows, im_rows, strict=True):
                view[re_row] = values.real
                view[im_row] = values.imag
            return out
        model = SimpleNamespace(frequency_hz=frequency_hz,
                                **{attr: forces[i] for i, (_, attr) in enumerate(HUB_FORCE_FIELDS)})
        return self.store.serialize_cdr(hub_force_message(spectrum.stamp_ns, spectrum.frame_id, model, self.store),
                                        HUB_FORCE_SPECTRUM)


class _Predictions:
    """Writes the predictions bag: messages from :class:`PredictionEncoder` or :class:`.batch.BatchPredictor`.

    The messages are held and stored together by :meth:`flush` (one
    ``executemany`` for sqlite3, a ``writev`` per MCAP chunk).  A writer
    thread, to write one batch while the next is computed, was measured three
    times on this 2-core machine and dropped: 3000 spectra (MCAP, ``/dev/shm``)
    took 0.81-1.2 s against 0.78 s without it when the thread wrote the
    records, 0.67-0.80 s against 0.64-0.69 s when it only ran the ``writev``
    calls; the main thread never waited for it, yet ran slower beside it (both
    move memory, see docs/bags.md).  On ext4 (``/tmp``, one ``writev`` a batch
    in the thread, two arenas in turn) it was 10-20 % faster with each output
    deleted at once but erratic with the outputs kept: medians 4 822-8 795
    against 7 174-7 768 spectra/s (2000 spectra, 15 December): some of its
    ``writev`` calls then took 30-48 ms, preempted on their core by the
    kernel's write-back or waiting for the inode's block-allocation lock.
    """

    def __init__(self, writer: BagWriter, store: Any) -> None:
        self.writer = writer
        self.encoder = PredictionEncoder(store)
        self.conn = writer.add_connection(PREDICTED_TOPIC, HUB_FORCE_SPECTRUM, typestore=store)
        self.times: list[int] = []
        self.data: list[bytes | bytearray | memoryview] = []

    def add(self, timestamp: int, spectrum: Spectrum, grid: _Grid, forces: Sequence[np.ndarray]) -> None:
        """Serialize and queue the prediction ``forces`` of ``spectrum`` recorded at ``timestamp`` (ns)."""
        self.times.append(timestamp)
        self.data.append(self.encoder.serialize(spectrum, grid.frequency_hz, forces))
        if len(self.times) >= BATCH:
            self.flush()

    def add_serialized(self, timestamp: int, data: bytes | bytearray | memoryview) -> None:
        """Queue a prediction serialized already (by :class:`.batch.BatchPredictor`); :meth:`flush` stores it."""
        self.times.append(timestamp)
        self.data.append(data)

    def flush(self) -> None:
        """Store the messages held."""
        self.writer.write_many(self.conn, self.times, self.data)
        self.times, self.data = [], []


def validate_bag(bag_path: str | Path, tyre: TyreParameters, out_dir: str | Path, *,
                 topic: str = DEFAULT_INPUT_TOPIC, measured_topic: str | None = None,
                 storage: str | None = None, strict: bool = False, overwrite: bool = False,
                 progress: bool = False, warn: Callable[[str], None] | None = None,
                 plots: bool = True, cache: HubForceCache | None = None) -> ValidationResult:
    """Validate one bag; write the predictions bag and the report into ``out_dir``; return the result.

    ``measured_topic=None`` uses :data:`DEFAULT_MEASURED_TOPIC` if the bag has
    it; a topic named explicitly must exist.  ``cache`` (default: a new one)
    lets several bags share transfer functions, as a campaign worker does.
    ``storage=None`` writes the predictions in the storage of the input (its
    ``storage_identifier``).

    Everything is written into a hidden folder ``out_dir/.validate.partial-*``
    first and renamed into place together once complete; on any error (a full
    disk, Ctrl-C, SIGTERM turned into an exception by the CLI) nothing new is
    left, and an older report and predictions bag stay as they were.

    Raises
    ------
    BagError
        Unreadable bag, absent or mistyped topic, no usable message, an
        output that is or lies inside the input, an existing output (without
        ``overwrite``), a storage error while writing (e.g. a full disk), or
        with ``strict`` the first malformed message.
    OSError
        The report cannot be written (the CLI names the folder).
    """
    warn = warn or (lambda text: print(text, file=sys.stderr))
    out_dir = Path(out_dir)
    bag_path = Path(bag_path)
    check_outputs(bag_path, out_dir, plots)
    validator = Validator(tyre, cache)
    store = typestore()
    skip = skipper(bag_path, strict, warn)

    with Bag(bag_path) as bag:
        disp_topic = bag.topic(topic, DISPLACEMENT_TYPES)
        meas_topic = None
        if measured_topic is not None:
            meas_topic = bag.topic(measured_topic, (HUB_FORCE_SPECTRUM,))
        elif DEFAULT_MEASURED_TOPIC in bag.topics:
            meas_topic = bag.topic(DEFAULT_MEASURED_TOPIC, (HUB_FORCE_SPECTRUM,))
        result = ValidationResult(str(bag_path), disp_topic.name, meas_topic.name if meas_topic else None,
                                  tyre.name, validator.bands)
        if storage is None:
            storage = bag.storage_identifier
        if storage not in STORAGES:
            raise BagError(f'bag {out_dir / PREDICTIONS_BAG}: unknown storage {storage!r}; expected one of '
                           f'{", ".join(STORAGES)}')
        predictions = out_dir / PREDICTIONS_BAG
        if predictions.exists() and not overwrite:
            raise BagError(f'bag {predictions}: exists already; use --overwrite or another --out folder')
        topics = [disp_topic] + ([meas_topic] if meas_topic else [])
        bar = Progress('validate', disp_topic.count, progress)
        pairing = _Pairing(validator, result, skip, 'spectrum')
        done = 0
        staging = _Staging(out_dir)
        committed = False
        writer = BagWriter(staging.path / PREDICTIONS_BAG, version=BAG_VERSION, storage_plugin=STORAGES[storage])
        try:
            try:
                staging.create()
            except OSError as exc:
                raise BagError(f'bag {predictions}: cannot create it ({exc.strerror or exc})') from None
            writer.open()
            writer.set_custom_data('tyre_wave_ros.source_bag', str(bag_path))
            writer.set_custom_data('tyre_wave_ros.tyre', tyre.name)
            writer.set_custom_data('tyre_wave_ros.description',
                                   f'hub-force predictions of "tyre-wave validate" for {disp_topic.name}')
            out = _Predictions(writer, store)
            batcher = BatchPredictor(validator, out.encoder, bag.layout(disp_topic.msgtype))
            meas_layout = bag.layout(meas_topic.msgtype) if meas_topic else None
            for batch in _batches(bag.message_lists(topics), disp_topic):
                fast = batcher.predict([(p, index, timestamp, raw)
                                        for p, (t, index, timestamp, raw) in enumerate(batch) if t is disp_topic])
                measured = batcher.measured([(p, index, timestamp, raw)
                                             for p, (t, index, timestamp, raw) in enumerate(batch)
                                             if t is meas_topic], meas_layout) if meas_topic else {}
                for p, (t, index, timestamp, raw) in enumerate(batch):
                    if t is disp_topic:
                        done += 1
                        bar.update(done)
                        hit = fast.get(p)
                        if hit is not None:
                            s, grid, total, energy, data = hit
                            out.add_serialized(timestamp, data)
                        else:
                            try:
                                s = decode_displacement(bag, t.msgtype, raw, timestamp, index)
                                grid = validator.grid(s.frequency_hz)
                                forces = validator.predict_components(s, grid)
                            except (SpectrumError, ValueError) as exc:
                                skip('message', f'topic {t.name} message {index}', str(exc))
                                result.rows.append(MessageRow(index, timestamp, 0, '', 'skipped', str(exc)))
                                continue
                            out.add(timestamp, s, grid, forces)
                            total, energy = forces[0], None
                        row = MessageRow(index, timestamp, s.stamp_ns, s.frame_id, 'predicted_only')
                        result.rows.append(row)
                        if meas_topic is None:
                            validator.predicted_level(row, grid, total, True, pred_energy=energy)
                            continue
                        pairing.prediction(timestamp, s.key, row, grid, total, energy)
                    else:
                        hit = measured.get(p)
                        if hit is not None:
                            m, energy = hit
                        else:
                            energy = None
                            try:
                                m = decode_measured_total(bag, t.msgtype, raw, timestamp, index)
                            except SpectrumError as exc:
                                skip('measured message', f'topic {t.name} message {index}', str(exc))
                                result.skipped_measured += 1
                                continue
                        pairing.measurement(timestamp, m, energy)
                out.flush()          # the batch's predictions are views of the batcher's buffers: store them now
            pairing.finish()
            if not any(r.status != 'skipped' for r in result.rows):
                raise BagError(f'bag {bag_path}: topic {disp_topic.name}: no usable message '
                               f'({len(result.rows)} read, all skipped)')
            out.flush()
            writer.close()
            bar.close(done)
            validator.flush()
            result.predictions_bag = str(predictions)
            result.band_pred = validator.band_pred
            result.band_meas = validator.band_meas
            result.grids = validator._grids
            written = write_report(result, staging.path, plots=plots)
            staging.commit([p.name for p in written])
            committed = True
        except (OSError, sqlite3.Error) as exc:
            reason = getattr(exc, 'strerror', None) or short_reason(exc, 200)
            raise BagError(f'bag {bag_path}: cannot write the results into {out_dir} ({reason}); '
                           'nothing was changed there') from None
        finally:
            if not committed:
                with contextlib.suppress(Exception):
                    writer.abort()
            staging.cleanup()
    return result


def _batches(lists: Any, disp_topic: Any) -> Any:
    """Yield lists of the items of ``lists`` (lists of messages) with :data:`.batch.BATCH_MESSAGES` of ``disp_topic``.

    At most four times as many items in all; fewer at the end.
    """
    batch: list = []
    count = 0
    for items in lists:
        for item in items:
            batch.append(item)
            if item[0] is disp_topic:
                count += 1
            if count >= BATCH_MESSAGES or len(batch) >= 4 * BATCH_MESSAGES:
                yield batch
                batch, count = [], 0
    if batch:
        yield batch


def _pair(validator: Validator, row: MessageRow, grid: _Grid, pred_total: np.ndarray, measured: Spectrum,
          skip: Callable[[str, str, str], None], pred_energy: np.ndarray | None = None,
          meas_energy: np.ndarray | None = None) -> None:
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


def _bag_storage(path: Path) -> str:
    """Return the storage of the bag at ``path`` (see :func:`.io.bag_storage`)."""
    return bag_storage(path)


def _fmt(value: float | None) -> str:
    """``value`` with 4 decimals; '' for None, NaN and infinities."""
    return f'{value:.4f}' if value is not None and -math.inf < value < math.inf else ''


_SIX = ','.join(['%.4f'] * 6)


def _cells(r: MessageRow) -> list[str]:
    """Return the six level cells of ``r`` in messages.csv as :func:`_fmt` writes them (one format call if finite)."""
    return _cells_text(r).split(',')


def _cells_text(r: MessageRow) -> str:
    """Return the six level cells of ``r``, comma-separated (:func:`_cells` joined)."""
    v = (r.level_pred_db, r.level_meas_db, r.level_diff_db, r.band_mean_diff_db, r.band_rms_diff_db,
         r.band_max_abs_diff_db)
    if None not in v and -math.inf < v[0] + v[1] + v[2] + v[3] + v[4] + v[5] < math.inf:  # NaN or inf: not
        return _SIX % v
    return ','.join([_fmt(x) for x in v])


MESSAGES_CSV_HEADER = ('index', 'record_time_ns', 'stamp_ns', 'frame_id', 'status', 'level_pred_db', 'level_meas_db',
                       'level_diff_db', 'band_mean_diff_db', 'band_rms_diff_db', 'band_max_abs_diff_db', 'reason')
_LINE = '%s,%s,%s,%s,%s,%s,%s\r\n'


def _plain(text: str) -> bool:
    """Return True if ``csv.writer`` writes ``text`` unquoted (no comma, double quote, CR or LF)."""
    return not (',' in text or '"' in text or '\r' in text or '\n' in text)


def messages_csv(rows: Sequence[MessageRow]) -> str:
    """Return the text of messages.csv, exactly as ``csv.writer`` writes it (header, one line a row, CRLF).

    One format operation a row; a row whose frame id or reason ``csv`` would quote goes through ``csv``.
    """
    out = io.StringIO(newline='')
    writer = csv.writer(out)
    writer.writerow(MESSAGES_CSV_HEADER)
    parts = [out.getvalue()]
    for r in rows:
        if _plain(r.frame_id) and _plain(r.reason):
            parts.append(_LINE % (r.index, r.timestamp_ns, r.stamp_ns, r.frame_id, r.status, _cells_text(r),
                                  r.reason))
        else:
            out.seek(0)
            out.truncate()
            writer.writerow([r.index, r.timestamp_ns, r.stamp_ns, r.frame_id, r.status, *_cells(r), r.reason])
            parts.append(out.getvalue())
    return ''.join(parts)


def write_report(result: ValidationResult, out_dir: Path, plots: bool = True) -> list[Path]:
    """Write ``report.md``, ``report.json``, ``messages.csv``, ``bands.csv`` and the PNG plots; return the paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    rows = result.rows
    path = out_dir / 'messages.csv'
    with path.open('w', newline='', encoding='utf-8') as fh:
        fh.write(messages_csv(rows))
    written.append(path)
    bands = result.bands
    band_pred_db = level_db(result.band_pred) if result.band_pred is not None else np.full(bands.centre_hz.size, np.nan)
    band_meas_db = level_db(result.band_meas) if result.band_meas is not None else np.full(bands.centre_hz.size, np.nan)
    path = out_dir / 'bands.csv'
    with path.open('w', newline='', encoding='utf-8') as fh:
        w = csv.writer(fh)
        w.writerow(['nominal_centre_hz', 'centre_hz', 'lower_hz', 'upper_hz', 'level_pred_db', 'level_meas_db',
                    'level_diff_db'])
        for i, name in enumerate(bands.nominal):
            d = float(level_diff_db(result.band_pred[i], result.band_meas[i])) if result.band_meas is not None \
                else math.nan
            w.writerow([name, f'{bands.centre_hz[i]:.4f}', f'{bands.lower_hz[i]:.4f}', f'{bands.upper_hz[i]:.4f}',
                        _fmt(band_pred_db[i]), _fmt(band_meas_db[i]), _fmt(d)])
    written.append(path)
    overall = result.overall()
    counts = result.counts()
    figures: list[str] = []
    if plots:
        from .plots import plot_validation

        figures = [p.name for p in plot_validation(result, out_dir)]
    summary = {
        'bag': result.bag, 'topic': result.topic, 'measured_topic': result.measured_topic, 'tyre': result.tyre,
        'predictions_bag': result.predictions_bag, 'counts': counts, 'overall': overall,
        'definitions': 'dB, prediction minus measurement, of total_n; levels 10 log10(sum |F|^2 / 1 N^2) over the '
                       'bins inside the third-octave bands 20 Hz .. 3.15 kHz (IEC 61260-1 base 10)',
        'files': ['report.md', 'report.json', 'messages.csv', 'bands.csv'] + figures,
    }
    path = out_dir / 'report.json'
    path.write_text(json.dumps(summary, indent=2) + '\n', encoding='utf-8')
    written.append(path)
    path = out_dir / 'report.md'
    path.write_text(_markdown(result, overall, counts, figures), encoding='utf-8')
    written.append(path)
    return written + [out_dir / f for f in figures]


def _markdown(result: ValidationResult, overall: dict[str, Any], counts: dict[str, int], figures: list[str]) -> str:
    lines = [
        '# Hub-force validation report', '',
        f'- bag: `{result.bag}`, displacement topic `{result.topic}`',
        f'- measured topic: `{result.measured_topic}`' if result.measured_topic else
        '- measured topic: none (predictions only)',
        f'- tyre: {result.tyre}',
        f'- predictions bag: `{result.predictions_bag}` (topic `{PREDICTED_TOPIC}`, header stamps of the inputs)',
        f'- messages: {counts["inputs"]} read, {counts["compared"]} compared with a measurement, '
        f'{counts["predicted_only"]} predicted without one, {counts["skipped"]} skipped (malformed); '
        f'measured: {counts["skipped_measured"]} skipped, {counts["unpaired_measured"]} without an input', '',
        'Errors in dB, prediction minus measurement, of `total_n`; level = 10 log10(sum |F|^2 / 1 N^2) over the '
        'bins inside the third-octave bands of nominal centre 20 Hz to 3.15 kHz.', '',
    ]
    if overall.get('compared_messages'):
        lines += [
            '## Overall', '',
            f'- level difference (energy average over messages): {overall["level_diff_db"]:+.3f} dB',
            f'- per message: mean {overall["message_level_diff_mean_db"]:+.3f} dB, std '
            f'{overall["message_level_diff_std_db"]:.3f} dB, rms {overall["message_level_diff_rms_db"]:.3f} dB, '
            f'max |.| {overall["message_level_diff_max_abs_db"]:.3f} dB',
        ]
        if overall.get('band_diff_rms_db') is not None:
            lines.append(f'- third-octave bands: mean {overall["band_diff_mean_db"]:+.3f} dB, rms '
                         f'{overall["band_diff_rms_db"]:.3f} dB')
        lines += ['', '| band (Hz) | difference (dB) |', '|---:|---:|']
        for name, value in overall['band_diff_db'].items():
            lines.append(f'| {name} | {"" if value is None else f"{value:+.3f}"} |')
        lines.append('')
    else:
        lines += ['No message could be compared with a measurement.', '']
    skipped = [r for r in result.rows if r.status == 'skipped']
    if skipped:
        lines += ['## Skipped messages', '']
        lines += [f'- message {r.index}: {r.reason}' for r in skipped[:50]]
        if len(skipped) > 50:
            lines.append(f'- ... {len(skipped) - 50} more in messages.csv')
        lines.append('')
    lines += ['## Files', '', '- `messages.csv`: per-message levels and errors',
              '- `bands.csv`: third-octave band levels and differences (energy average)']
    lines += [f'- `{name}`' for name in figures]
    lines.append('')
    return '\n'.join(lines)


#: Storage names accepted by ``--storage``.
STORAGE_CHOICES = tuple(STORAGES)
