"""``tyre-wave validate`` for PSDs: predict a HubForcePsd for every DisplacementPsd, compare with measured PSDs.

The PSD counterpart of :mod:`.validate`, reusing its machinery (the
:class:`~.prediction.Validator` with its cached transfer per grid, band
bookkeeping, :class:`~.pairing.Pairing` by stamp and frame id, and the report
writer :func:`~.report.write_report`): the
energy of bin ``k`` is ``S_FF,k df_k`` (N^2) instead of ``|F_k|^2``, with
``df_k`` half the distance to each neighbour
(:func:`~tyre_wave_ros.signal.bands.bin_widths_hz`), so the level of a
message is ``10 log10(sum S_FF df / 1 N^2)`` over the bins inside the
third-octave bands 20 Hz .. 3.15 kHz, and the errors in dB (prediction minus
measurement, of the total) are defined exactly as for spectra.

Input topic: ``DisplacementPsd``.  Measured topic (optional): ``HubForcePsd``
(its ``total_n2_per_hz``).  The predictions are written as ``HubForcePsd``
on ``/hub/force_psd`` into ``DIR/predictions``, with the inputs' stamps and
without a per-message uncertainty band (its fields empty; ``--uncertainty``
bands are in the report).  A measured topic recorded before ``HubForcePsd``
had its band fields is read as well (only ``total_n2_per_hz`` is used).
"""

from __future__ import annotations

import contextlib
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..core.outputs import WRITE_ERRORS, write_failed
from ..model.parameters import TyreParameters
from ..ros.conversions import SpectrumError
from ..ros.psd_conversions import (
    HUB_FORCE_PSD_FIELDS,
    displacement_psd_from_msg,
    hub_force_psd_from_msg,
    no_band_fields,
)
from ..signal.bands import bin_widths_hz
from ..signal.errors import SignalError
from ..signal.force_psd import hub_force_psd, level_db_re_1
from .errors import BagError
from .messages import Spectrum, header_message, stamp_ns
from .outputs import PREDICTIONS_BAG, Staging, check_outputs
from .pairing import Pairing
from .prediction import Validator
from .progress import Progress
from .reader import Bag, bag_storage, topic_holds
from .report import write_report
from .results import MessageRow, ValidationResult
from .typestore import DISPLACEMENT_PSD, HUB_FORCE_PSD, typestore
from .validate import skipper
from .writer import BAG_VERSION, STORAGES, BagWriter

__all__ = ['PSD_PREDICTED_TOPIC', 'is_psd_topic', 'validate_psd_bag']

PSD_PREDICTED_TOPIC = '/hub/force_psd'


def is_psd_topic(bag_path: str | Path, topic: str) -> bool:
    """Whether ``topic`` of the bag holds DisplacementPsd (False if the bag or topic cannot be read)."""
    return topic_holds(bag_path, topic, DISPLACEMENT_PSD)


def _amplitude(frequency_hz: np.ndarray, psd: np.ndarray) -> np.ndarray:
    """Return ``sqrt(psd * df)``: a real "spectrum" whose ``|.|^2`` is the bin energy the Validator sums."""
    order = np.argsort(frequency_hz, kind='stable')
    widths = np.empty(frequency_hz.size)
    widths[order] = bin_widths_hz(frequency_hz[order])
    return np.sqrt(psd * widths)


def validate_psd_bag(bag_path: str | Path, tyre: TyreParameters, out_dir: str | Path, *, topic: str,
                     measured_topic: str | None = None, storage: str | None = None, strict: bool = False,
                     overwrite: bool = False, progress: bool = False, warn: Callable[[str], None] | None = None,
                     plots: bool = True,
                     prediction_bands: Callable[[ValidationResult], Any] | None = None) -> ValidationResult:
    """Validate the DisplacementPsd of ``topic`` against ``measured_topic`` (HubForcePsd); write the report.

    ``prediction_bands`` as for :func:`.validate.validate_bag`.

    As :func:`.validate.validate_bag`, everything is written into a hidden
    folder ``out_dir/.validate.partial-*`` and renamed into place together
    once complete: a failed write or SIGTERM leaves nothing new.

    Raises
    ------
    BagError
        As :func:`.validate.validate_bag`.
    """
    warn = warn or (lambda text: print(text, file=sys.stderr))
    out_dir = Path(out_dir)
    bag_path = Path(bag_path)
    check_outputs(bag_path, out_dir, plots)
    validator = Validator(tyre)
    store = typestore()
    skip = skipper(bag_path, strict, warn)

    with Bag(bag_path) as bag:
        psd_topic = bag.topic(topic, (DISPLACEMENT_PSD,))
        meas_topic = bag.topic(measured_topic, (HUB_FORCE_PSD,)) if measured_topic else None
        result = ValidationResult(str(bag_path), psd_topic.name, meas_topic.name if meas_topic else None,
                                  tyre.name, validator.bands)
        storage = storage or bag_storage(bag_path)
        if storage not in STORAGES:
            raise BagError(f'bag {out_dir / PREDICTIONS_BAG}: unknown storage {storage!r}; expected one of '
                           f'{", ".join(STORAGES)}')
        predictions = out_dir / PREDICTIONS_BAG
        if predictions.exists() and not overwrite:
            raise BagError(f'bag {predictions}: exists already; use --overwrite or another --out folder')
        bar = Progress('validate', psd_topic.count, progress)
        pairing = Pairing(validator, result, skip, 'PSD')
        done = 0
        # Everything goes into a hidden folder first, renamed into place once complete (as validate_bag).
        staging = Staging(out_dir)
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
                                   f'hub-force PSD predictions of "tyre-wave validate" for {psd_topic.name}')
            conn = writer.add_connection(PSD_PREDICTED_TOPIC, HUB_FORCE_PSD, typestore=store)
            topics = [psd_topic] + ([meas_topic] if meas_topic else [])
            for t, index, timestamp, raw in bag.messages(topics):
                where = f'topic {t.name} message {index}'
                if t is psd_topic:
                    done += 1
                    bar.update(done)
                    try:
                        msg = bag.deserialize(raw, t.msgtype)
                        f, s = displacement_psd_from_msg(msg)
                        grid = validator.grid(f)
                        forces = hub_force_psd(grid.transfer, s)
                    except (SpectrumError, SignalError, ValueError) as exc:
                        skip('message', where, str(exc))
                        result.rows.append(MessageRow(index, timestamp, 0, '', 'skipped', str(exc)))
                        continue
                    stamp, frame = stamp_ns(msg.header.stamp), str(msg.header.frame_id)
                    out = store.types[HUB_FORCE_PSD](
                        header=header_message(store, stamp, frame), frequencies_hz=np.ascontiguousarray(f),
                        total_level_db=np.ascontiguousarray(level_db_re_1(forces['total'])), **no_band_fields(),
                        **{field: np.ascontiguousarray(forces[c]) for field, c in HUB_FORCE_PSD_FIELDS})
                    writer.write(conn, timestamp, store.serialize_cdr(out, HUB_FORCE_PSD))
                    row = MessageRow(index, timestamp, stamp, frame, 'predicted_only')
                    result.rows.append(row)
                    total = _amplitude(f, forces['total'])
                    if meas_topic is None:
                        validator.predicted_level(row, grid, total, True)
                        continue
                    pairing.prediction(timestamp, (stamp, frame), row, grid, total)
                else:
                    try:
                        msg = bag.deserialize(raw, t.msgtype)
                        f, fields = hub_force_psd_from_msg(msg)
                        meas = fields['total_n2_per_hz']
                        if f.size == 0 or not (np.isfinite(meas).all() and (meas >= 0).all()):
                            raise SpectrumError('total_n2_per_hz must be non-empty, finite and >= 0')
                    except (SpectrumError, ValueError) as exc:
                        skip('measured message', where, str(exc))
                        result.skipped_measured += 1
                        continue
                    m = Spectrum(index, timestamp, stamp_ns(msg.header.stamp), str(msg.header.frame_id), f,
                                 _amplitude(f, meas))
                    pairing.measurement(timestamp, m)
            pairing.finish()
            result.require_usable()
            writer.close()
            bar.close(done)
            validator.fill_result(result)
            result.predictions_bag = str(predictions)
            written = write_report(result, staging.path, plots=plots,
                                   limits=prediction_bands(result) if prediction_bands else None)
            _relabel_report(staging.path)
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


def _relabel_report(out_dir: Path) -> None:
    """Say in the report that it compares PSDs (the shared writer speaks of spectra)."""
    note = ('Compared quantity: hub-force PSDs (HubForcePsd total_n2_per_hz); the energy of a bin is S_FF df (N^2), '
            'so levels are 10 log10(sum S_FF df / 1 N^2) over the bins inside the third-octave bands; '
            f'predictions on `{PSD_PREDICTED_TOPIC}` (HubForcePsd).')
    md = out_dir / 'report.md'
    text = md.read_text(encoding='utf-8').replace('(topic `/hub/force_spectrum`,', f'(topic `{PSD_PREDICTED_TOPIC}`,')
    head, _, rest = text.partition('\n\n')
    md.write_text(f'{head}\n\n{note}\n\n{rest}', encoding='utf-8')
    js = out_dir / 'report.json'
    summary = json.loads(js.read_text(encoding='utf-8'))
    summary['definitions'] = note
    summary['predicted_topic'] = PSD_PREDICTED_TOPIC
    js.write_text(json.dumps(summary, indent=2) + '\n', encoding='utf-8')
