"""``tyre-wave validate``: predict the hub force of every displacement spectrum in a bag, compare with measurements.

No ROS graph: rosbags reads and writes the bags, the model library predicts
(:class:`~tyre_wave_ros.model.evaluation.HubForceCache`, so the transfer
function is computed once per frequency grid).  This module never imports
rclpy.  It is the orchestration: :func:`validate_bag` reads the bag
(:mod:`.reader`), predicts (:mod:`.batch` for whole batches, :mod:`.prediction`
one message at a time), pairs (:mod:`.pairing`), writes the predictions bag
(:mod:`.outputs`) and the report (:mod:`.report`) of the result
(:mod:`.results`).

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
frame id, recorded less than 60 s (:data:`.pairing.PAIR_WINDOW_NS`) before or after it,
which bounds the memory held for either waiting on the other.  A malformed
message (inconsistent lengths, non-finite values, undecodable) is skipped and
counted, with a warning naming the bag, topic and message index;
``strict=True`` makes it an error instead.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

from rosbags.typesys.store import Typestore

from ..core.outputs import WRITE_ERRORS, write_failed
from ..model.evaluation import HubForceCache
from ..model.parameters import TyreParameters
from ..ros.conversions import SpectrumError
from .batch import BATCH_MESSAGES, BatchPredictor
from .errors import BagError
from .grid import Grid
from .messages import DISPLACEMENT_TYPES, Spectrum, decode_displacement, decode_measured_total
from .outputs import PREDICTIONS_BAG, Predictions, Staging, check_outputs
from .pairing import Pairing
from .plot_worker import PlotWorker, worthwhile
from .plots import DRAWER
from .prediction import Validator
from .progress import Progress
from .reader import Bag, BagTopic
from .report import write_report
from .results import MessageRow, ValidationResult
from .typestore import HUB_FORCE_SPECTRUM, typestore
from .writer import BAG_VERSION, STORAGES, BagWriter

__all__ = ['DEFAULT_INPUT_TOPIC', 'DEFAULT_MEASURED_TOPIC', 'MAX_WARNINGS', 'skipper', 'validate_bag']

#: The displacement topic read unless told otherwise.
DEFAULT_INPUT_TOPIC = '/contact_patch/displacement_spectrum'
#: The measured topic compared with when the bag has it and no other is named.
DEFAULT_MEASURED_TOPIC = '/hub/force_spectrum_measured_synthetic'
#: Warnings given for skipped messages; the further ones are only counted.
MAX_WARNINGS = 10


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


def validate_bag(bag_path: str | Path, tyre: TyreParameters, out_dir: str | Path, *,
                 topic: str = DEFAULT_INPUT_TOPIC, measured_topic: str | None = None,
                 storage: str | None = None, strict: bool = False, overwrite: bool = False,
                 progress: bool = False, warn: Callable[[str], None] | None = None,
                 plots: bool = True, cache: HubForceCache | None = None,
                 prediction_bands: Callable[[ValidationResult], Any] | None = None,
                 plot_process: bool = True) -> ValidationResult:
    """Validate one bag; write the predictions bag and the report into ``out_dir``; return the result.

    ``measured_topic=None`` uses :data:`DEFAULT_MEASURED_TOPIC` if the bag has
    it; a topic named explicitly must exist.  ``cache`` (default: a new one)
    lets several bags share transfer functions, as a campaign worker does.
    ``prediction_bands(result)`` (``--uncertainty``) returns the report's
    bands (:func:`.report.validation_bands`), computed before anything is renamed into place.
    ``storage=None`` writes the predictions in the storage of the input (its
    ``storage_identifier``).  ``plot_process`` (with ``plots``): draw the
    plots in a child process started now, which imports matplotlib while this
    one reads the bag (:mod:`.plot_worker`); not started where matplotlib is
    imported already (a campaign worker), and drawn here if the child fails.

    Everything is written into a hidden folder ``out_dir/.validate.partial-*``
    first and renamed into place together once complete; on any error (a full
    disk, Ctrl-C, SIGTERM turned into an exception by the CLI) nothing new is
    left, and an older report and predictions bag stay as they were.

    Raises
    ------
    BagError
        Unreadable bag, absent or mistyped topic, no usable message, an
        existing output (without ``overwrite``), a storage error while
        writing (e.g. a full disk), or with ``strict`` the first malformed
        message.
    tyre_wave_ros.core.outputs.OutputError
        An output that is, contains or lies inside the input (:func:`.outputs.check_outputs`).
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

    with _plotting(plots and plot_process, warn), Bag(bag_path) as bag:
        disp_topic, meas_topic = _input_topics(bag, topic, measured_topic)
        result = ValidationResult(str(bag_path), disp_topic.name, meas_topic.name if meas_topic else None,
                                  tyre.name, validator.bands)
        storage = _predictions_storage(bag, storage, out_dir)
        predictions = out_dir / PREDICTIONS_BAG
        if predictions.exists() and not overwrite:
            raise BagError(f'bag {predictions}: exists already; use --overwrite or another --out folder')
        bar = Progress('validate', disp_topic.count, progress)
        pairing = Pairing(validator, result, skip, 'spectrum')
        staging = Staging(out_dir)
        committed = False
        writer = BagWriter(staging.path / PREDICTIONS_BAG, version=BAG_VERSION, storage_plugin=STORAGES[storage])
        try:
            out = _open_predictions(writer, store, staging, predictions, bag_path, tyre, disp_topic)
            done = _predict_and_pair(bag, disp_topic, meas_topic, validator, out, pairing, result, skip, bar)
            pairing.finish()
            result.require_usable()
            out.flush()
            writer.close()
            bar.close(done)
            validator.fill_result(result)
            result.predictions_bag = str(predictions)
            written = write_report(result, staging.path, plots=plots,
                                   limits=prediction_bands(result) if prediction_bands else None)
            staging.commit([p.name for p in written])
            committed = True
        except WRITE_ERRORS as exc:
            raise BagError(f'bag {bag_path}: {write_failed(exc, out_dir)}') from None
        finally:
            if not committed:
                with contextlib.suppress(Exception):
                    writer.abort()
            staging.cleanup()
    return result


@contextlib.contextmanager
def _plotting(child: bool, warn: Callable[[str], None]) -> Iterator[None]:
    """With ``child`` (and if it pays, :func:`.plot_worker.worthwhile`), draw the plots in a child process."""
    if not (child and worthwhile()):
        yield
        return
    worker = PlotWorker(warn)
    token = DRAWER.set(worker.draw)
    try:
        yield
    finally:
        DRAWER.reset(token)
        worker.close()


def _input_topics(bag: Bag, topic: str, measured_topic: str | None) -> tuple[BagTopic, BagTopic | None]:
    """Return the displacement topic and the measured one (named, else the default if the bag has it, else None)."""
    disp_topic = bag.topic(topic, DISPLACEMENT_TYPES)
    meas_topic = None
    if measured_topic is not None:
        meas_topic = bag.topic(measured_topic, (HUB_FORCE_SPECTRUM,))
    elif DEFAULT_MEASURED_TOPIC in bag.topics:
        meas_topic = bag.topic(DEFAULT_MEASURED_TOPIC, (HUB_FORCE_SPECTRUM,))
    return disp_topic, meas_topic


def _predictions_storage(bag: Bag, storage: str | None, out_dir: Path) -> str:
    """Return the storage of the predictions bag: ``storage``, or by default the input's; refuse an unknown one."""
    if storage is None:
        storage = bag.storage_identifier
    if storage not in STORAGES:
        raise BagError(f'bag {out_dir / PREDICTIONS_BAG}: unknown storage {storage!r}; expected one of '
                       f'{", ".join(STORAGES)}')
    return storage


def _open_predictions(writer: BagWriter, store: Typestore, staging: Staging, predictions: Path, bag_path: Path,
                      tyre: TyreParameters, disp_topic: BagTopic) -> Predictions:
    """Create the staging folder, open the predictions bag in it with its custom data, return its writer."""
    try:
        staging.create()
    except OSError as exc:
        raise BagError(f'bag {predictions}: cannot create it ({exc.strerror or exc})') from None
    writer.open()
    writer.set_custom_data('tyre_wave_ros.source_bag', str(bag_path))
    writer.set_custom_data('tyre_wave_ros.tyre', tyre.name)
    writer.set_custom_data('tyre_wave_ros.description',
                           f'hub-force predictions of "tyre-wave validate" for {disp_topic.name}')
    return Predictions(writer, store)


def _predict_and_pair(bag: Bag, disp_topic: BagTopic, meas_topic: BagTopic | None, validator: Validator,
                      out: Predictions, pairing: Pairing, result: ValidationResult,
                      skip: Callable[[str, str, str], None], bar: Progress) -> int:
    """Predict, store and pair every message of the bag, batch by batch; return the displacement messages read.

    The batch path: :class:`.batch.BatchPredictor` predicts and serializes the
    displacement messages of a batch it is sure of, and decodes the measured
    ones; every other message goes the per-message way
    (:func:`_predict_one`, :func:`_decode_measured`).  The rows are appended to
    ``result`` in record order either way.
    """
    batcher = BatchPredictor(validator, out.encoder, bag.layout(disp_topic.msgtype))
    meas_layout = bag.layout(meas_topic.msgtype) if meas_topic else None
    done = 0
    for batch in _batches(bag.message_lists([disp_topic] + ([meas_topic] if meas_topic else [])), disp_topic):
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
                    one = _predict_one(bag, validator, out, result, skip, t, index, timestamp, raw)
                    if one is None:
                        continue
                    s, grid, total = one
                    energy = None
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
                    m, energy = _decode_measured(bag, result, skip, t, index, timestamp, raw), None
                    if m is None:
                        continue
                pairing.measurement(timestamp, m, energy)
        out.flush()          # the batch's predictions are views of the batcher's buffers: store them now
    return done


def _predict_one(bag: Bag, validator: Validator, out: Predictions, result: ValidationResult,
                 skip: Callable[[str, str, str], None], t: BagTopic, index: int, timestamp: int,
                 raw: Any) -> tuple[Spectrum, Grid, Any] | None:
    """Decode, predict and store one displacement message the per-message way; None if it is skipped.

    Returns the spectrum, its grid and the predicted ``total_n`` (N); a
    malformed message is skipped (``skip``, see :func:`skipper`) with a row saying why.
    """
    try:
        s = decode_displacement(bag, t.msgtype, raw, timestamp, index)
        grid = validator.grid(s.frequency_hz)
        forces = validator.predict_components(s, grid)
    except (SpectrumError, ValueError) as exc:
        skip('message', f'topic {t.name} message {index}', str(exc))
        result.rows.append(MessageRow(index, timestamp, 0, '', 'skipped', str(exc)))
        return None
    out.add(timestamp, s, grid, forces)
    return s, grid, forces[0]


def _decode_measured(bag: Bag, result: ValidationResult, skip: Callable[[str, str, str], None], t: BagTopic,
                     index: int, timestamp: int, raw: Any) -> Spectrum | None:
    """Decode one measured message the per-message way (its ``total_n``); None if it is skipped (and counted)."""
    try:
        return decode_measured_total(bag, t.msgtype, raw, timestamp, index)
    except SpectrumError as exc:
        skip('measured message', f'topic {t.name} message {index}', str(exc))
        result.skipped_measured += 1
        return None


def _batches(lists: Iterable[list[Any]], disp_topic: BagTopic) -> Iterator[list[Any]]:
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
