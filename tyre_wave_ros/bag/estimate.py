"""``tyre-wave estimate``: the estimator node's streaming Welch, offline, over a bag or a CSV of time samples.

Input: the ``DisplacementSamples`` messages of a bag topic (one stream per
``header.frame_id``, in record order), or a CSV ``time_s,displacement_m``
(one stream; the rate is 1 / the median step; a step more than half a sample
period off it splits the record).  Each stream goes through
:class:`~tyre_wave_ros.signal.streaming.StreamingEstimator`, exactly as in
``spectrum_estimator_node``, and its estimates are written to a new bag
(``DIR/estimates``) on ``/contact_patch/displacement_psd`` (DisplacementPsd)
and ``/contact_patch/displacement_spectrum`` (DisplacementSpectrum), recorded
at their stamps.  The Welch PSD of the whole record (every segment of every
contiguous run at the stream's first rate, averaged with equal weight per
segment) goes to ``DIR/psd.csv`` (one stream; else ``psd_<frame>.csv``) and
``DIR/psd.json``.

A malformed message is skipped with a warning and counted; the missing samples
then restart the stream like a gap does, as in the node.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..core.outputs import WRITE_ERRORS, Staging, check_outputs, write_failed
from ..core.safe_files import InputFileError, open_input_file
from ..signal.errors import SignalError
from ..signal.spectral import WelchSettings, welch_psd
from ..signal.streaming import ChunkError, Estimate, StreamingEstimator
from .errors import BagError
from .messages import displacement_message, header_message, stamp_ns
from .outputs import INPUT_BAG, recording
from .reader import Bag
from .typestore import DISPLACEMENT_PSD, DISPLACEMENT_SAMPLES, DISPLACEMENT_SPECTRUM, typestore
from .writer import BAG_VERSION, STORAGES, BagWriter

__all__ = ['DEFAULT_SAMPLES_TOPIC', 'EstimateResult', 'estimate_file', 'read_samples_csv']

DEFAULT_SAMPLES_TOPIC = '/contact_patch/displacement_samples'
PSD_TOPIC = '/contact_patch/displacement_psd'
SPECTRUM_TOPIC = '/contact_patch/displacement_spectrum'
ESTIMATES_BAG = 'estimates'
MAX_WARNINGS = 10
CSV_CHUNK = 4096


@dataclass
class StreamResult:
    """One stream (frame id): counts, and the runs kept for the whole-record PSD."""

    frame_id: str
    sample_rate_hz: float | None = None
    chunks: int = 0
    chunks_rejected: int = 0
    samples: int = 0
    restarts_gap: int = 0
    restarts_rate_change: int = 0
    estimates: int = 0
    runs: list[list[np.ndarray]] = field(default_factory=list)
    run_rates: list[float] = field(default_factory=list)
    frequency_hz: np.ndarray | None = None
    psd_m2_per_hz: np.ndarray | None = None
    averages: int = 0


@dataclass
class EstimateResult:
    """What ``tyre-wave estimate`` did."""

    source: str
    settings: WelchSettings
    hop: int
    streams: dict[str, StreamResult] = field(default_factory=dict)
    files: list[str] = field(default_factory=list)

    def summary(self) -> str:
        """One line per stream."""
        lines = []
        for s in self.streams.values():
            whole = (f'whole-record PSD of {s.averages} segments' if s.psd_m2_per_hz is not None
                     else 'no whole-record PSD (no run as long as a segment)')
            lines.append(f'{s.frame_id or "(no frame id)"}: {s.samples} samples at {s.sample_rate_hz:g} Hz in '
                         f'{s.chunks} chunks ({s.chunks_rejected} refused, {s.restarts_gap} gaps, '
                         f'{s.restarts_rate_change} rate changes); {s.estimates} estimates; {whole}')
        return '\n'.join(lines)


def read_samples_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(time_s, displacement_m)`` of a CSV with those columns (header line required).

    Raises
    ------
    BagError
        Unreadable file, missing columns, a value that is not a number, fewer
        than two rows, or times not strictly increasing.
    """
    path = Path(path)
    try:
        with open_input_file(path, 'samples CSV') as raw, \
                io.TextIOWrapper(raw, encoding='utf-8', newline='') as stream:
            reader = csv.DictReader(stream)
            missing = {'time_s', 'displacement_m'} - set(reader.fieldnames or ())
            if missing:
                raise BagError(f'{path}: missing column(s) {", ".join(sorted(missing))}; expected a header line '
                               'with time_s,displacement_m')
            rows = [(float(r['time_s']), float(r['displacement_m'])) for r in reader]
    except InputFileError as exc:
        raise BagError(str(exc)) from None
    except OSError as exc:
        raise BagError(f'{path}: cannot read ({exc.strerror})') from None
    except UnicodeDecodeError:
        raise BagError(f'{path}: not a UTF-8 text file') from None
    except (TypeError, ValueError, csv.Error) as exc:
        raise BagError(f'{path}: not a number in the CSV ({" ".join(str(exc).split())[:200]})') from None
    if len(rows) < 2:
        raise BagError(f'{path}: {len(rows)} data row(s); at least 2 are needed')
    t, x = (np.array(c) for c in zip(*rows, strict=True))
    if not np.isfinite(t).all():
        raise BagError(f'{path}: time_s must be finite')
    dt = np.diff(t)
    if not (dt > 0).all():
        i = int(np.argmax(~(dt > 0)))
        raise BagError(f'{path}: time_s must increase strictly; row {i + 2} ({t[i + 1]!r} s) does not')
    return t, x


def _csv_chunks(t: np.ndarray, x: np.ndarray) -> Iterator[tuple[int, float, np.ndarray]]:
    """Yield ``(stamp_ns, rate, samples)``: runs of uniform steps, cut into chunks of :data:`CSV_CHUNK`."""
    step = float(np.median(np.diff(t)))
    rate = 1.0 / step
    breaks = np.flatnonzero(np.abs(np.diff(t) - step) > 0.5 * step) + 1
    for run_t, run_x in zip(np.split(t, breaks), np.split(x, breaks), strict=True):
        for i in range(0, run_x.size, CSV_CHUNK):
            # stamps from the run's first time and the nominal rate, so jitter below half a sample is no gap
            yield int(round((run_t[0] + i * step) * 1e9)), rate, run_x[i:i + CSV_CHUNK]


def estimate_file(source: str | Path, out_dir: str | Path, settings: WelchSettings, hop: int, *,
                  topic: str = DEFAULT_SAMPLES_TOPIC, frame_id: str = '', storage: str = 'sqlite3',
                  overwrite: bool = False, strict: bool = False,
                  warn: Callable[[str], None] | None = None) -> EstimateResult:
    """Estimate a bag (folder or .db3/.mcap) or a ``.csv`` of samples into ``out_dir``; return what was done.

    Everything is written into a hidden folder ``out_dir/.estimate.partial-*``
    and renamed into place together once complete.

    Raises
    ------
    BagError
        Unreadable input, absent or mistyped topic, no samples at all, an
        existing output (without ``overwrite``), or with ``strict`` the first
        malformed message.
    SignalError
        Bad settings (checked before anything is read).
    tyre_wave_ros.core.outputs.OutputError
        An output that is, contains or lies inside the input (``overwrite`` or not).
    tyre_wave_ros.core.outputs.OutputWriteError
        A write failed (full disk, file-size limit, I/O error); the outputs of an earlier run are unchanged.
    """
    warn = warn or (lambda text: print(text, file=sys.stderr))
    source = Path(source)
    out_dir = Path(out_dir)
    prototype = StreamingEstimator(settings, hop)
    result = EstimateResult(str(source), settings, hop)
    estimators: dict[str, StreamingEstimator] = {}
    warnings = 0
    store = typestore()

    def skip(text: str) -> None:
        nonlocal warnings
        if strict:
            raise BagError(text)
        warnings += 1
        if warnings <= MAX_WARNINGS:
            warn(f'warning: {text}; skipped')
        elif warnings == MAX_WARNINGS + 1:
            warn('warning: further skipped chunks are only counted')

    bag_out = out_dir / ESTIMATES_BAG
    inputs = [('the input CSV' if source.suffix.lower() == '.csv' else INPUT_BAG, recording(source))]
    check_outputs(out_dir, inputs, names=(ESTIMATES_BAG, 'psd.csv', 'psd.json'))
    if storage not in STORAGES:
        raise BagError(f'bag {bag_out}: unknown storage {storage!r}; expected one of {", ".join(STORAGES)}')
    if bag_out.exists() and not overwrite:
        raise BagError(f'bag {bag_out}: exists already; use --overwrite or another --out folder')
    # Everything goes into a hidden folder first and is renamed into place once complete: a failed write
    # (full disk, file-size limit) or SIGTERM leaves the outputs of an earlier run as they were.
    staging = Staging(out_dir, 'estimate')
    writer = BagWriter(staging.path / ESTIMATES_BAG, version=BAG_VERSION, storage_plugin=STORAGES[storage])
    committed = False
    try:
        try:
            staging.create()
        except OSError as exc:
            raise BagError(f'bag {bag_out}: cannot create it ({exc.strerror or exc})') from None
        writer.open()
        writer.set_custom_data('tyre_wave_ros.source', str(source))
        writer.set_custom_data('tyre_wave_ros.description', 'Welch estimates of "tyre-wave estimate" '
                               f'(segment {settings.segment_length}, overlap {settings.overlap:g}, '
                               f'{settings.averages} averages, {settings.window}, detrend {settings.detrend}, '
                               f'hop {hop})')
        psd_conn = writer.add_connection(PSD_TOPIC, DISPLACEMENT_PSD, typestore=store)
        spec_conn = writer.add_connection(SPECTRUM_TOPIC, DISPLACEMENT_SPECTRUM, typestore=store)

        def feed(frame: str, stamp: int, rate: float, samples: Any, where: str) -> None:
            stream = result.streams.setdefault(frame, StreamResult(frame))
            est = estimators.get(frame)
            if est is None:
                est = estimators[frame] = StreamingEstimator(settings, hop, prototype.gap_tolerance_samples,
                                                             prototype.max_chunk_samples)
            stream.chunks += 1
            try:
                pushed = est.push(stamp, rate, samples)
            except ChunkError as exc:
                stream.chunks_rejected += 1     # the next chunk shows the missing samples as a gap
                skip(f'{where}: {exc}')
                return
            x = np.asarray(samples, dtype=float)
            if pushed.restart_kind == 'gap':
                stream.restarts_gap += 1
            elif pushed.restart_kind == 'rate':
                stream.restarts_rate_change += 1
            if pushed.restart or not stream.runs:
                stream.runs.append([])
                stream.run_rates.append(est.sample_rate_hz)
            stream.runs[-1].append(x.copy())
            stream.samples += x.size
            if stream.sample_rate_hz is None:
                stream.sample_rate_hz = est.sample_rate_hz
            for e in pushed.estimates:
                _write_estimate(writer, store, psd_conn, spec_conn, frame, e, settings.window)
                stream.estimates += 1

        if source.suffix.lower() == '.csv':
            t, x = read_samples_csv(source)
            for k, (stamp, rate, chunk) in enumerate(_csv_chunks(t, x)):
                feed(frame_id, stamp, rate, chunk, f'{source}: chunk {k}')
        else:
            with Bag(source) as bag:
                samples_topic = bag.topic(topic, (DISPLACEMENT_SAMPLES,))
                for t_, index, _timestamp, raw in bag.messages([samples_topic]):
                    where = f'bag {source}: topic {t_.name} message {index}'
                    try:
                        msg = bag.deserialize(raw, t_.msgtype)
                    except ValueError as exc:
                        skip(f'{where}: {exc}')
                        continue
                    feed(str(msg.header.frame_id), stamp_ns(msg.header.stamp), float(msg.sample_rate_hz),
                         msg.displacement_m, where)
        if not any(s.samples for s in result.streams.values()):
            raise BagError(f'{source}: no usable samples (every chunk was refused or there were none)')
        writer.close()
        _whole_record(result)
        names = [ESTIMATES_BAG, *_write_psd_files(result, staging.path)]
        check_outputs(out_dir, inputs, names=names)      # the per-frame CSV names are known only now
        staging.commit(names)
        committed = True
    except WRITE_ERRORS as exc:
        raise write_failed(exc, out_dir) from None
    finally:
        if not committed:
            with contextlib.suppress(Exception):
                writer.abort()
        staging.cleanup()
    result.files = [str(out_dir / name) for name in names]
    return result


def _write_estimate(writer: Any, store: Any, psd_conn: Any, spec_conn: Any, frame: str, e: Estimate,
                    window: str) -> None:
    if not (np.isfinite(e.psd_m2_per_hz).all() and np.isfinite(e.amplitude_m.view(float)).all()):
        return  # never written, as the node never publishes it
    psd = store.types[DISPLACEMENT_PSD](header=header_message(store, e.stamp_ns, frame),
                                        frequencies_hz=np.ascontiguousarray(e.frequency_hz, dtype=float),
                                        psd_m2_per_hz=np.ascontiguousarray(e.psd_m2_per_hz, dtype=float),
                                        averages=int(e.averages), window=window)
    record_ns = max(int(e.stamp_ns), 0)
    writer.write(psd_conn, record_ns, store.serialize_cdr(psd, DISPLACEMENT_PSD))
    spec = displacement_message(e.stamp_ns, frame, e.frequency_hz, e.amplitude_m, store)
    writer.write(spec_conn, record_ns, store.serialize_cdr(spec, DISPLACEMENT_SPECTRUM))


def _whole_record(result: EstimateResult) -> None:
    """Average the Welch PSD of every run at the stream's first rate, weighted by its segments."""
    s = result.settings
    for stream in result.streams.values():
        total = None
        count = 0
        for run, rate in zip(stream.runs, stream.run_rates, strict=True):
            if rate != stream.sample_rate_hz or not run:
                continue
            x = np.concatenate(run)
            if x.size < s.segment_length:
                continue
            try:
                f, p, n = welch_psd(x, rate, s)
            except SignalError:
                continue
            total = p * n if total is None else total + p * n
            count += n
            stream.frequency_hz = f
        if total is not None:
            stream.psd_m2_per_hz = total / count
            stream.averages = count


def _write_psd_files(result: EstimateResult, out_dir: Path) -> list[str]:
    """Write the whole-record PSD CSV(s) and ``psd.json`` into ``out_dir``; return their names."""
    files = []
    done = [s for s in result.streams.values() if s.psd_m2_per_hz is not None]
    for stream in done:
        name = 'psd.csv' if len(result.streams) == 1 else f'psd_{stream.frame_id or "no_frame_id"}.csv'
        path = out_dir / name
        with path.open('w', newline='', encoding='utf-8') as fh:
            w = csv.writer(fh)
            w.writerow(['frequency_hz', 'psd_m2_per_hz'])
            for f, p in zip(stream.frequency_hz, stream.psd_m2_per_hz, strict=True):
                w.writerow([f'{f:.10g}', f'{p:.10g}'])
        files.append(path.name)
    path = out_dir / 'psd.json'
    s = result.settings
    path.write_text(json.dumps({
        'source': result.source, 'unit': 'm^2/Hz',
        'settings': {'segment_length': s.segment_length, 'overlap': s.overlap, 'averages': s.averages,
                     'window': s.window, 'detrend': s.detrend, 'hop': result.hop},
        'streams': {st.frame_id: {
            'sample_rate_hz': st.sample_rate_hz, 'samples': st.samples, 'chunks': st.chunks,
            'chunks_rejected': st.chunks_rejected, 'restarts_gap': st.restarts_gap,
            'restarts_rate_change': st.restarts_rate_change, 'estimates': st.estimates,
            'averages': st.averages,
            'frequencies_hz': None if st.frequency_hz is None else st.frequency_hz.tolist(),
            'psd_m2_per_hz': None if st.psd_m2_per_hz is None else st.psd_m2_per_hz.tolist(),
        } for st in result.streams.values()},
    }) + '\n', encoding='utf-8')
    files.append(path.name)
    return files
