"""The batched hot path of ``validate`` (bag/batch.py) against the per-message path, and the MCAP writer's writev.

The batch path must give the same bytes and the same report as the
per-message path, and leave every message it is not sure of to that path:
the bag below mixes ordinary messages with every kind the batch hands over
(another grid, a 0 Hz bin, another frame-id length, non-finite or
inconsistent values, a displacement beyond the force bound; measured spectra
non-finite, inconsistent or on another grid), over more than one batch.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from tyre_wave_ros.bag import batch as batch_module
from tyre_wave_ros.bag.messages import displacement_message, hub_force_message
from tyre_wave_ros.bag.typestore import DISPLACEMENT_SPECTRUM, HUB_FORCE_SPECTRUM, typestore
from tyre_wave_ros.bag.validate import validate_bag
from tyre_wave_ros.bag.writer import write_all as _write_all
from tyre_wave_ros.model.parameters import default_tyre

INPUT = '/contact_patch/displacement_spectrum'
MEASURED = '/hub/force_spectrum_measured_synthetic'
COUNT = 150                       # more than two batches of BATCH_MESSAGES
GRID = np.linspace(20.0, 2500.0, 200)
#: Input index -> how the message differs from an ordinary one (left to the per-message path, but for another
#: grid: the batch groups up to four grids).
ODD_INPUTS = {64: 'other grid', 65: '0 Hz bin', 66: 'longer frame id', 67: 'NaN', 68: 'lengths differ',
              69: 'beyond the force bound', 130: 'other grid'}
#: Measured index -> how it differs.
ODD_MEASURED = {10: 'NaN', 11: 'lengths differ', 12: 'other grid', 100: 'NaN'}


def _measured(stamp_ns: int, frame: str, f: np.ndarray, total: np.ndarray, store, lengths_differ: bool = False):
    parts = {attr: (total if attr == 'total' else np.zeros_like(total))
             for attr in ('total', 'contact_patch', 'free_belt', 'free_acoustic', 'forced_acoustic',
                          'circumferential')}
    msg = hub_force_message(stamp_ns, frame, SimpleNamespace(frequency_hz=f, **parts), store)
    if lengths_differ:
        msg.free_belt_n.real = msg.free_belt_n.real[:-1]
    return msg


def _write(path: Path, storage: str) -> Path:
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = typestore()
    rng = np.random.default_rng(7)
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        d_conn = writer.add_connection(INPUT, DISPLACEMENT_SPECTRUM, typestore=store)
        m_conn = writer.add_connection(MEASURED, HUB_FORCE_SPECTRUM, typestore=store)
        for i in range(COUNT):
            odd = ODD_INPUTS.get(i, '')
            f = GRID.copy()
            if odd == 'other grid':
                f = np.linspace(30.0, 2000.0, 200)
            if odd == '0 Hz bin':
                f[0] = 0.0
            x = (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)) * 1e-5
            if odd == 'NaN':
                x[17] = np.nan
            if odd == 'beyond the force bound':
                x *= 1e150
            frame = 'front_left_rig' if odd == 'longer frame id' else 'rig'
            stamp = 1_700_000_000_000_000_000 + i * 10_000_000
            msg = displacement_message(stamp, frame, f, x, store)
            if odd == 'lengths differ':
                msg.displacement_m.imag = msg.displacement_m.imag[:-1]
            t = 5_000_000_000 + i * 10_000_000
            writer.write(d_conn, t, store.serialize_cdr(msg, DISPLACEMENT_SPECTRUM))
            odd_m = ODD_MEASURED.get(i, '')
            total = (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)) * 10.0
            if odd_m == 'NaN':
                total[3] = np.nan
            f_m = np.linspace(25.0, 2500.0, 200) if odd_m == 'other grid' else f
            m = _measured(stamp, frame, f_m, total, store, lengths_differ=odd_m == 'lengths differ')
            writer.write(m_conn, t + 1_000_000, store.serialize_cdr(m, HUB_FORCE_SPECTRUM))
    return path


def _predictions(bag: Path) -> list[tuple[int, bytes]]:
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        return [(t, bytes(raw)) for _, t, raw in reader.messages()]


@pytest.mark.parametrize(('storage', 'circumferential'), [('mcap', False), ('sqlite3', False), ('mcap', True)])
def test_batched_path_equals_the_per_message_path(tmp_path, monkeypatch, storage, circumferential):
    """Byte for byte and report for report; also with the circumferential term in the total (non-zero rows)."""
    bag = _write(tmp_path / 'bag', storage)
    tyre = default_tyre().replace(coupling__include_circumferential_term=circumferential)
    fast: list[int] = []
    predict = batch_module.BatchPredictor.predict

    def counting(self, items):
        out = predict(self, items)
        fast.extend(out)
        return out

    monkeypatch.setattr(batch_module.BatchPredictor, 'predict', counting)
    warnings: list[str] = []
    validate_bag(bag, tyre, tmp_path / 'batched', plots=False, warn=warnings.append)
    # Everything but the odd inputs went through the batch path; they were left to the per-message one.
    per_message = [i for i, odd in ODD_INPUTS.items() if odd != 'other grid']
    assert len(fast) == COUNT - len(per_message)
    monkeypatch.setattr(batch_module.BatchPredictor, 'predict', lambda self, items: {})
    monkeypatch.setattr(batch_module.BatchPredictor, 'measured', lambda self, items, layout: {})
    validate_bag(bag, tyre, tmp_path / 'single', plots=False, warn=lambda text: None)

    a, b = tmp_path / 'batched', tmp_path / 'single'
    for name in ('messages.csv', 'bands.csv'):
        assert (a / name).read_text() == (b / name).read_text(), name
    report_a, report_b = (json.loads((d / 'report.json').read_text()) for d in (a, b))
    report_a.pop('predictions_bag'), report_b.pop('predictions_bag')
    assert report_a == report_b
    counts = report_a['counts']
    # NaN, lengths and the force bound are skipped; a 0 Hz bin, another grid or frame id are predicted.
    assert counts['skipped'] == 3 and counts['skipped_measured'] == 3
    # Compared: all but the 3 skipped inputs, the 3 skipped measured spectra and the measured one on another grid;
    # the measured spectra of the skipped inputs have no partner.
    assert counts['compared'] == COUNT - 3 - 3 - 1 and counts['unpaired_measured'] == 3
    assert sum('message 67' in w or 'message 68' in w or 'message 69' in w for w in warnings) == 3
    pa, pb = _predictions(a / 'predictions'), _predictions(b / 'predictions')
    assert len(pa) == COUNT - 3
    assert pa == pb                              # the same bytes, message by message


def test_predictions_equal_the_library_exactly(tmp_path):
    """The batch path's force is the library's hub_force_spectrum of the same transfer, bit for bit."""
    from tyre_wave_ros.bag.messages import decode_displacement
    from tyre_wave_ros.bag.outputs import PredictionEncoder
    from tyre_wave_ros.bag.prediction import Validator
    from tyre_wave_ros.bag.reader import Bag
    from tyre_wave_ros.model.hubforce import hub_force_spectrum

    bag = _write(tmp_path / 'bag', 'mcap')
    validator = Validator(default_tyre())
    store = typestore()
    encoder = PredictionEncoder(store)
    with Bag(bag) as b:
        topic = b.topic(INPUT, (DISPLACEMENT_SPECTRUM,))
        items = [(i, index, t, bytes(raw)) for i, (_, index, t, raw) in enumerate(b.messages([topic])) if i < 64]
        got = batch_module.BatchPredictor(validator, encoder, b.layout(topic.msgtype)).predict(items)
        assert len(got) == 64
        for position, index, t, raw in items:
            s = decode_displacement(b, topic.msgtype, raw, t, index)
            grid = validator.grid(s.frequency_hz)
            want = hub_force_spectrum(grid.transfer, s.values)
            hit = got[position]
            assert np.array_equal(hit.total, want.total)
            assert np.array_equal(hit.energy, want.total.real ** 2 + want.total.imag ** 2)   # what compare() squares
            msg = store.deserialize_cdr(bytes(hit.data), HUB_FORCE_SPECTRUM)
            for field, attr in (('total_n', 'total'), ('contact_patch_n', 'contact_patch'),
                                ('free_belt_n', 'free_belt'), ('free_acoustic_n', 'free_acoustic'),
                                ('forced_acoustic_n', 'forced_acoustic'), ('circumferential_n', 'circumferential')):
                part = getattr(msg, field)
                assert np.array_equal(part.real, getattr(want, attr).real), field
                assert np.array_equal(part.imag, getattr(want, attr).imag), field
            assert msg.header.frame_id == s.frame_id
            assert msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec == s.stamp_ns


def test_reused_buffer_forgets_the_circumferential_rows_of_another_tyre(tmp_path):
    """A predictor whose buffer held non-zero circumferential rows writes zeros there for a tyre without them."""
    from tyre_wave_ros.bag.outputs import PredictionEncoder
    from tyre_wave_ros.bag.prediction import Validator
    from tyre_wave_ros.bag.reader import Bag

    bag = _write(tmp_path / 'bag', 'mcap')
    encoder = PredictionEncoder(typestore())
    with_circ = Validator(default_tyre().replace(coupling__include_circumferential_term=True))
    without = Validator(default_tyre())
    with Bag(bag) as b:
        topic = b.topic(INPUT, (DISPLACEMENT_SPECTRUM,))
        items = [(i, index, t, bytes(raw)) for i, (_, index, t, raw) in enumerate(b.messages([topic])) if i < 20]
        reused = batch_module.BatchPredictor(with_circ, encoder, b.layout(topic.msgtype))
        first = {k: bytes(v.data) for k, v in reused.predict(items).items()}
        reused.validator = without
        got = {k: bytes(v.data) for k, v in reused.predict(items).items()}
        want = {k: bytes(v.data) for k, v in
                batch_module.BatchPredictor(without, encoder, b.layout(topic.msgtype)).predict(items).items()}
    assert len(want) == 20 and got == want and first != want


def test_writev_resumes_short_writes(tmp_path, monkeypatch):
    """A short ``writev`` (a signal, a nearly full disk) continues where it stopped, inside a piece or between."""
    pieces = [b'a' * 10, bytearray(b'b' * 3000), memoryview(b'c' * 5), b'', b'd' * 700]
    real = os.writev
    calls: list[int] = []

    def short(fd, buffers):
        data = b''.join(bytes(x) for x in buffers)[:1001]
        calls.append(len(buffers))
        return real(fd, [data])

    monkeypatch.setattr(os, 'writev', short)
    path = tmp_path / 'out.bin'
    with path.open('wb') as fh:
        _write_all(fh.fileno(), pieces)
    assert path.read_bytes() == b''.join(bytes(p) for p in pieces)
    assert len(calls) == 4


def test_an_mcap_file_truncated_while_read_is_an_error_not_a_crash(tmp_path):
    """The memory-mapped reader checks the file's size before each chunk (a shorter file would raise SIGBUS)."""
    from tyre_wave_ros.bag import BagError
    from tyre_wave_ros.bag.reader import Bag

    bag = _write(tmp_path / 'bag', 'mcap')
    mcap = next(bag.glob('*.mcap'))
    with Bag(bag) as b, pytest.raises(BagError, match='became shorter'):
        topic = b.topic(INPUT, (DISPLACEMENT_SPECTRUM,))
        for i, _ in enumerate(b.messages([topic])):
            if i == 3:
                os.truncate(mcap, mcap.stat().st_size // 2)
