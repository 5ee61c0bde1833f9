"""Time samples in bags: DisplacementSamples streams in, HubForceSamples out, and their validation.

* :func:`read_displacement_samples` yields the checked chunks of a
  ``DisplacementSamples`` topic (:func:`~tyre_wave_ros.ros.sample_conversions.checked_samples`;
  a bad chunk is skipped and counted, or stops the run with ``strict``);
* :class:`StreamFilters` runs one :class:`~tyre_wave_ros.model.time_domain.HubForceFilter`
  state per stream (``header.frame_id``) with the node's rules: the state is
  kept from chunk to chunk, and a gap in the stamps (more than
  :data:`~tyre_wave_ros.ros.sample_conversions.GAP_TOLERANCE_SAMPLES` sample
  periods) or a change of rate starts it again from rest;
* :func:`write_force_samples_bag` writes the predictions as ``HubForceSamples``
  (the inputs' headers and record times) through the package's atomic writer;
* :func:`validate_samples_bag` (``tyre-wave validate`` of a DisplacementSamples
  topic with a measured HubForceSamples topic) pairs each prediction with the
  measured message of the same stamp and frame id and reports, per stream and
  overall: the rms error of the total (N, and relative to the measured rms),
  the magnitude-squared coherence (Welch) averaged over the third-octave bands
  20 Hz .. 3.15 kHz below 0.45 f_s, and the third-octave levels (dB re 1 N^2)
  of both and their difference.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import sys
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..core.outputs import WRITE_ERRORS, Staging, check_outputs, write_failed
from ..model.parameters import TyreParameters
from ..ros.sample_conversions import (
    GAP_TOLERANCE_SAMPLES,
    HUB_FORCE_SAMPLES_FIELDS,
    SampleError,
    checked_samples,
    hub_force_samples_from_msg,
    next_stamp_ns,
    stamp_mismatch_samples,
    stamp_ns,
)
from ..signal.bands import band_mean_square, third_octave_bands
from .errors import BagError
from .messages import header_message
from .outputs import INPUT_BAG, PREDICTIONS_BAG, recording
from .reader import Bag, bag_storage, topic_holds
from .typestore import DISPLACEMENT_SAMPLES, HUB_FORCE_SAMPLES, typestore
from .validate import skipper
from .writer import STORAGES, atomic_bag_writer

__all__ = ['SAMPLES_PREDICTED_TOPIC', 'VALIDATE_FILES', 'SampleChunk', 'SamplesValidation', 'StreamFilters',
           'force_samples_message',
           'is_samples_topic', 'measured_samples_topic', 'predict', 'read_displacement_samples',
           'validate_samples_bag', 'write_force_samples_bag']

#: Topic of the predicted ``HubForceSamples`` (the node's ``hub/force_samples``).
SAMPLES_PREDICTED_TOPIC = '/hub/force_samples'
#: What :func:`validate_samples_bag` writes into its folder besides the predictions bag.
VALIDATE_FILES = ('bands.csv', 'report.json', 'report.md')
#: Longest Welch segment of the validation, samples (at most the record's length; 1 s at 4096 Hz).
MAX_SEGMENT = 4096


@dataclass(frozen=True)
class SampleChunk:
    """One checked DisplacementSamples message: where it was, its header and its samples (m)."""

    index: int
    timestamp_ns: int
    stamp_ns: int
    frame_id: str
    sample_rate_hz: float
    displacement_m: np.ndarray


def is_samples_topic(bag_path: str | Path, topic: str) -> bool:
    """Whether ``topic`` of the bag holds DisplacementSamples (False if the bag or topic cannot be read)."""
    return topic_holds(bag_path, topic, DISPLACEMENT_SAMPLES)


def measured_samples_topic(bag_path: str | Path, measured_topic: str | None) -> str | None:
    """Return ``measured_topic``, or the bag's only HubForceSamples topic (None if none or several)."""
    if measured_topic:
        return measured_topic
    with Bag(bag_path) as bag:
        found = [name for name, kind in bag.topics.items() if kind == HUB_FORCE_SAMPLES]
    return found[0] if len(found) == 1 else None


def read_displacement_samples(bag: Bag, topic: str, skip: Callable[[str, str, str], None]) -> Iterator[SampleChunk]:
    """Yield the checked chunks of ``topic`` in record order; a bad one goes to ``skip(kind, where, reason)``."""
    t = bag.topic(topic, (DISPLACEMENT_SAMPLES,))
    for _, index, timestamp, raw in bag.messages([t]):
        try:
            msg = bag.deserialize(raw, t.msgtype)
            rate, x = checked_samples(msg)
        except (SampleError, ValueError) as exc:
            skip('message', f'topic {t.name} message {index}', str(exc))
            continue
        yield SampleChunk(index, timestamp, stamp_ns(msg.header.stamp), str(msg.header.frame_id), rate, x)


@dataclass
class _State:
    filter: Any
    rate_hz: float
    next_stamp_ns: int


@dataclass
class StreamFilters:
    """One filter state per stream with the node's continuity rules; the filter of a rate is built once.

    ``filter_class(tyre, sample_rate_hz)`` builds the filter (default the library's
    :class:`~tyre_wave_ros.model.time_domain.HubForceFilter`).
    """

    tyre: TyreParameters
    filter_class: Callable[..., Any] | None = None
    restarts_gap: int = 0
    restarts_rate_change: int = 0
    _built: dict[float, Any] = field(default_factory=dict)
    _streams: dict[str, _State] = field(default_factory=dict)

    def prototype(self, sample_rate_hz: float) -> Any:
        """Return the built filter for ``sample_rate_hz`` (built now the first time)."""
        if sample_rate_hz not in self._built:
            make = self.filter_class
            if make is None:
                from ..model.time_domain import HubForceFilter as make
            self._built[sample_rate_hz] = make(self.tyre, sample_rate_hz)
        return self._built[sample_rate_hz]

    def process(self, chunk: SampleChunk) -> tuple[Any, str]:
        """Return the hub-force samples of ``chunk`` and why its stream restarted ('' if it did not)."""
        state = self._streams.get(chunk.frame_id)
        restart = ''
        if state is not None and state.rate_hz != chunk.sample_rate_hz:
            restart = f'sample_rate_hz changed from {state.rate_hz:g} to {chunk.sample_rate_hz:g} Hz'
            self.restarts_rate_change += 1
            state = None
        elif state is not None:
            off = stamp_mismatch_samples(state.next_stamp_ns, chunk.stamp_ns, chunk.sample_rate_hz)
            if abs(off) > GAP_TOLERANCE_SAMPLES:
                restart = f'a gap of {off:+.6g} sample periods'
                self.restarts_gap += 1
                state.filter.reset()
        if state is None:
            flt = self.prototype(chunk.sample_rate_hz).fresh()
            flt.reset()
            state = self._streams[chunk.frame_id] = _State(flt, chunk.sample_rate_hz, 0)
        out = state.filter.process(chunk.displacement_m)
        state.next_stamp_ns = next_stamp_ns(chunk.stamp_ns, chunk.displacement_m.size, chunk.sample_rate_hz)
        return out, restart


def predict(chunks: Iterable[SampleChunk], filters: StreamFilters,
            warn: Callable[[str], None] | None = None) -> Iterator[tuple[SampleChunk, Any]]:
    """Yield ``(chunk, hub-force samples)``; a restart of a stream is passed to ``warn``."""
    for chunk in chunks:
        out, restart = filters.process(chunk)
        if restart and warn is not None:
            warn(f'frame {chunk.frame_id!r} message {chunk.index}: {restart}: the filter starts again from rest')
        yield chunk, out


def force_samples_message(store: Any, chunk: SampleChunk, samples: Any) -> Any:
    """Return a rosbags ``HubForceSamples`` of ``store`` for ``chunk``'s header and the filter's ``samples``."""
    outputs = samples.as_dict()
    return store.types[HUB_FORCE_SAMPLES](
        header=header_message(store, chunk.stamp_ns, chunk.frame_id), sample_rate_hz=float(chunk.sample_rate_hz),
        **{name: np.ascontiguousarray(outputs[output], dtype=float) for name, output in HUB_FORCE_SAMPLES_FIELDS})


def write_force_samples_bag(path: str | Path, items: Iterable[tuple[SampleChunk, Any]], *, storage: str = 'sqlite3',
                            overwrite: bool = False, topic: str = SAMPLES_PREDICTED_TOPIC,
                            source: str = '') -> int:
    """Write ``(chunk, samples)`` as HubForceSamples on ``topic`` into a new bag (atomic); return the count.

    Raises
    ------
    BagError
        ``path`` exists (and not ``overwrite``) or the storage is unknown.
    tyre_wave_ros.core.outputs.OutputWriteError
        A write failed; nothing is left at ``path``.
    """
    store = typestore()
    count = 0
    with atomic_bag_writer(path, storage, overwrite) as writer:
        if source:
            writer.set_custom_data('tyre_wave_ros.source_bag', source)
        conn = writer.add_connection(topic, HUB_FORCE_SAMPLES, typestore=store)
        for chunk, samples in items:
            msg = force_samples_message(store, chunk, samples)
            writer.write(conn, chunk.timestamp_ns, store.serialize_cdr(msg, HUB_FORCE_SAMPLES))
            count += 1
    return count


@dataclass
class SamplesValidation:
    """What :func:`validate_samples_bag` found: per-stream rows, band levels, counts."""

    bag: str
    topic: str
    measured_topic: str
    tyre: str
    inputs: int = 0
    compared: int = 0
    predicted_only: int = 0
    skipped: int = 0
    streams: dict[str, dict[str, Any]] = field(default_factory=dict)
    bands: list[dict[str, Any]] = field(default_factory=list)
    overall: dict[str, Any] = field(default_factory=dict)
    predictions_bag: str = ''

    def summary(self) -> dict[str, Any]:
        """Return everything as JSON-ready values."""
        return {'bag': self.bag, 'topic': self.topic, 'measured_topic': self.measured_topic, 'tyre': self.tyre,
                'predicted_topic': SAMPLES_PREDICTED_TOPIC, 'inputs': self.inputs, 'compared': self.compared,
                'predicted_only': self.predicted_only, 'skipped': self.skipped, 'overall': self.overall,
                'streams': self.streams, 'bands': self.bands, 'predictions_bag': self.predictions_bag}


def _level_db(mean_square: np.ndarray) -> np.ndarray:
    with np.errstate(divide='ignore', invalid='ignore'):
        return 10.0 * np.log10(mean_square)


def _compare(predicted: np.ndarray, measured: np.ndarray, rate_hz: float) -> tuple[dict[str, Any], list[dict]]:
    """Return the stream's figures and its third-octave rows (predicted and measured total, N)."""
    import scipy.signal

    err = predicted - measured
    rms_meas = float(np.sqrt(np.mean(measured ** 2)))
    row: dict[str, Any] = {'samples': int(measured.size), 'sample_rate_hz': rate_hz,
                           'rms_error_n': float(np.sqrt(np.mean(err ** 2))), 'measured_rms_n': rms_meas,
                           'relative_rms_error': float(np.sqrt(np.mean(err ** 2))) / rms_meas if rms_meas else None}
    bands = third_octave_bands()
    inside = bands.upper_hz <= 0.45 * rate_hz
    n = min(MAX_SEGMENT, 1 << int(math.log2(measured.size))) if measured.size >= 8 else 0
    if not n or not inside.any():
        row['coherence_mean'] = None
        return row, []
    f, coh = scipy.signal.coherence(predicted, measured, rate_hz, window='hann', nperseg=n)
    in_band = (f >= bands.lower_hz[inside][0]) & (f < bands.upper_hz[inside][-1])
    row['coherence_mean'] = float(np.mean(coh[in_band])) if in_band.any() else None
    row['coherence_min'] = float(np.min(coh[in_band])) if in_band.any() else None
    fp, pp = scipy.signal.welch(predicted, rate_hz, window='hann', nperseg=n)
    _, pm = scipy.signal.welch(measured, rate_hz, window='hann', nperseg=n)
    lp, lm = _level_db(band_mean_square(fp, pp, bands)), _level_db(band_mean_square(fp, pm, bands))
    rows = [{'band_hz': bands.nominal[i], 'centre_hz': float(bands.centre_hz[i]), 'predicted_db': float(lp[i]),
             'measured_db': float(lm[i]), 'difference_db': float(lp[i] - lm[i])}
            for i in np.flatnonzero(inside) if np.isfinite(lp[i]) and np.isfinite(lm[i])]
    return row, rows


def validate_samples_bag(bag_path: str | Path, tyre: TyreParameters, out_dir: str | Path, *, topic: str,
                         measured_topic: str | None = None, storage: str | None = None, strict: bool = False,
                         overwrite: bool = False, warn: Callable[[str], None] | None = None,
                         filter_class: Callable[..., Any] | None = None) -> SamplesValidation:
    """Predict HubForceSamples for the DisplacementSamples of ``topic``; compare with ``measured_topic``.

    Writes ``out_dir/predictions`` (HubForceSamples on :data:`SAMPLES_PREDICTED_TOPIC`) and
    :data:`VALIDATE_FILES`, all renamed into place together once complete.

    Raises
    ------
    BagError
        A topic is missing or of another type, no measured HubForceSamples topic is named or unique, nothing
        could be compared, a malformed message with ``strict``, or a write failed.
    """
    warn = warn or (lambda text: print(text, file=sys.stderr))
    bag_path, out_dir = Path(bag_path), Path(out_dir)
    check_outputs(out_dir, [(INPUT_BAG, recording(bag_path))], names=(PREDICTIONS_BAG, *VALIDATE_FILES))
    measured_topic = measured_samples_topic(bag_path, measured_topic)
    if measured_topic is None:
        raise BagError(f'bag {bag_path}: validate of DisplacementSamples needs a measured HubForceSamples topic; '
                       'name it with --measured-topic')
    skip_one = skipper(bag_path, strict, warn)

    def skip(kind: str, where: str, reason: str) -> None:
        skip_one(kind, where, reason)
        result.skipped += 1

    storage = storage or bag_storage(bag_path)
    if storage not in STORAGES:
        raise BagError(f'bag {out_dir / PREDICTIONS_BAG}: unknown storage {storage!r}; expected one of '
                       f'{", ".join(STORAGES)}')
    if (out_dir / PREDICTIONS_BAG).exists() and not overwrite:
        raise BagError(f'bag {out_dir / PREDICTIONS_BAG}: exists already; use --overwrite or another --out folder')
    measured: dict[tuple[int, str], np.ndarray] = {}
    result = SamplesValidation(str(bag_path), topic, measured_topic, tyre.name)
    with Bag(bag_path) as bag:
        meas = bag.topic(measured_topic, (HUB_FORCE_SAMPLES,))
        result.measured_topic = meas.name
        for _, index, _, raw in bag.messages([meas]):
            try:
                msg = bag.deserialize(raw, meas.msgtype)
                measured[(stamp_ns(msg.header.stamp), str(msg.header.frame_id))] = \
                    hub_force_samples_from_msg(msg)[1]['total']
            except (SampleError, ValueError) as exc:
                skip('measured message', f'topic {meas.name} message {index}', str(exc))
        chunks = list(read_displacement_samples(bag, topic, skip))
    result.inputs = len(chunks)
    filters = StreamFilters(tyre, filter_class)
    predictions = list(predict(chunks, filters, warn))
    pairs: dict[str, tuple[list[np.ndarray], list[np.ndarray], float]] = {}
    for chunk, samples in predictions:
        m = measured.get((chunk.stamp_ns, chunk.frame_id))
        if m is None or m.size != samples.total.size:
            result.predicted_only += 1
            continue
        result.compared += 1
        p_list, m_list, _ = pairs.setdefault(chunk.frame_id, ([], [], chunk.sample_rate_hz))
        p_list.append(samples.total)
        m_list.append(m)
    if not result.compared:
        raise BagError(f'bag {bag_path}: no prediction of {topic} has a measured message on {meas.name} with the '
                       'same stamp, frame id and length; nothing to compare')
    err2 = meas2 = 0.0
    for frame, (p_list, m_list, rate) in sorted(pairs.items()):
        p, m = np.concatenate(p_list), np.concatenate(m_list)
        row, rows = _compare(p, m, rate)
        result.streams[frame] = row
        result.bands += [{'frame_id': frame, **r} for r in rows]
        err2 += float(np.sum((p - m) ** 2))
        meas2 += float(np.sum(m ** 2))
    samples_n = sum(r['samples'] for r in result.streams.values())
    coherence = [r['coherence_mean'] for r in result.streams.values() if r.get('coherence_mean') is not None]
    result.overall = {'rms_error_n': math.sqrt(err2 / samples_n), 'measured_rms_n': math.sqrt(meas2 / samples_n),
                      'relative_rms_error': math.sqrt(err2 / meas2) if meas2 else None,
                      'coherence_mean': min(coherence) if coherence else None,
                      'restarts_gap': filters.restarts_gap, 'restarts_rate_change': filters.restarts_rate_change}
    _write_outputs(result, predictions, out_dir, storage, bag_path)
    return result


def _write_outputs(result: SamplesValidation, predictions: list[tuple[SampleChunk, Any]], out_dir: Path,
                   storage: str, bag_path: Path) -> None:
    staging = Staging(out_dir, 'validate')
    try:
        try:
            staging.create()
        except OSError as exc:
            raise BagError(f'folder {out_dir}: cannot create it ({exc.strerror or exc})') from None
        write_force_samples_bag(staging.path / PREDICTIONS_BAG, predictions, storage=storage, source=str(bag_path))
        result.predictions_bag = str(out_dir / PREDICTIONS_BAG)
        with (staging.path / 'bands.csv').open('w', newline='', encoding='utf-8') as fh:
            w = csv.writer(fh)
            w.writerow(['frame_id', 'band_hz', 'centre_hz', 'predicted_db', 'measured_db', 'difference_db'])
            for r in result.bands:
                w.writerow([r['frame_id'], r['band_hz'], f'{r["centre_hz"]:.6g}', f'{r["predicted_db"]:.6f}',
                            f'{r["measured_db"]:.6f}', f'{r["difference_db"]:.6f}'])
        (staging.path / 'report.json').write_text(json.dumps(result.summary(), indent=2) + '\n', encoding='utf-8')
        (staging.path / 'report.md').write_text(_markdown(result), encoding='utf-8')
        staging.commit([PREDICTIONS_BAG, *VALIDATE_FILES])
    except WRITE_ERRORS as exc:
        raise BagError(f'bag {bag_path}: {write_failed(exc, out_dir)}') from None
    finally:
        with contextlib.suppress(Exception):
            staging.cleanup()


def _figure(value: Any, spec: str) -> str:
    return 'n/a' if value is None else format(value, spec)


def _markdown(result: SamplesValidation) -> str:
    o = result.overall
    lines = [f'# Hub-force samples: {result.topic} predicted against {result.measured_topic}', '',
             f'Bag `{result.bag}`, tyre {result.tyre}; predictions on `{SAMPLES_PREDICTED_TOPIC}` (HubForceSamples, '
             'the inputs\' stamps). Compared quantity: the total hub force, N, sample by sample, of each prediction '
             'paired with the measured message of the same stamp and frame id; coherence: magnitude-squared '
             '(Welch, Hann) averaged over the third-octave bands 20 Hz .. 3.15 kHz below 0.45 f_s (overall: the '
             'lowest stream); levels in dB re 1 N^2.', '',
             f'{result.inputs} input chunks: {result.compared} compared, {result.predicted_only} predicted only.', '',
             f'Overall: rms error {_figure(o["rms_error_n"], ".6g")} N, relative to the measured rms '
             f'{_figure(o["relative_rms_error"], ".3g")}, coherence {_figure(o["coherence_mean"], ".6f")}; '
             f'restarts: {o["restarts_gap"]} by a gap, {o["restarts_rate_change"]} by a rate change.', '',
             '| stream | samples | rms error (N) | relative rms error | coherence |', '|---|---|---|---|---|']
    for frame, r in result.streams.items():
        lines.append(f'| {frame or "(no frame id)"} | {r["samples"]} | {r["rms_error_n"]:.6g} | '
                     f'{_figure(r["relative_rms_error"], ".3g")} | {_figure(r.get("coherence_mean"), ".6f")} |')
    lines.append('')
    lines.append('Third-octave levels per stream: `bands.csv`.')
    return '\n'.join(lines) + '\n'
