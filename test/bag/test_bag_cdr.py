"""The fast CDR codec (bag/cdr.py) against rosbags' own (de)serializer, on random messages.

Random lengths (0, 1, odd, 1024), frame ids of every length 0..17 (so the first array starts at every
alignment) and non-ASCII frame ids; decoding must give exactly rosbags' values, encoding exactly rosbags'
bytes.  Anything the fast path does not handle (big-endian CDR, truncated or oversized buffers) goes to
the typestore, which validate then uses.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from helpers.bag import cli, make_bag, read_topic, write_bag
from tyre_wave_ros.bag.cdr import SpectrumLayout
from tyre_wave_ros.bag.messages import displacement_message, hub_force_message
from tyre_wave_ros.bag.typestore import DISPLACEMENT_SPECTRUM, HUB_FORCE_SPECTRUM, typestore
from tyre_wave_ros.ros.conversions import HUB_FORCE_FIELDS

FRAMES = ['x' * k for k in range(18)] + ['räder_vorn_links', '前左']


def _random(rng: np.random.Generator, n: int) -> np.ndarray:
    return rng.normal(size=n) * 10.0 ** rng.integers(-300, 300, n) + 1j * rng.normal(size=n)


def _messages(msgtype: str, rng: np.random.Generator):
    store = typestore()
    for frame in FRAMES:
        for n in (0, 1, 3, 1024):
            stamp = int(rng.integers(-2**31, 2**31)) * 1_000_000_000 + int(rng.integers(0, 10**9))
            f = rng.random(n) * 1e4
            if msgtype == DISPLACEMENT_SPECTRUM:
                yield displacement_message(stamp, frame, f, _random(rng, n), store)
            else:
                spectrum = type('S', (), {'frequency_hz': f, **{a: _random(rng, n) for _, a in HUB_FORCE_FIELDS}})
                yield hub_force_message(stamp, frame, spectrum, store)


def _leaves(msg, layout):
    out = []
    for path in layout.arrays:
        value = msg
        for part in path.split('.'):
            value = getattr(value, part)
        out.append(np.asarray(value))
    return out


@pytest.mark.parametrize('msgtype', [DISPLACEMENT_SPECTRUM, HUB_FORCE_SPECTRUM])
def test_fast_decoder_equals_rosbags_and_encoder_gives_its_bytes(msgtype):
    store = typestore()
    layout = SpectrumLayout(store, msgtype)
    assert layout.supported
    rng = np.random.default_rng(2026)
    count = 0
    for msg in _messages(msgtype, rng):
        raw = bytes(store.serialize_cdr(msg, msgtype))
        sec, nanosec, frame_id, arrays = layout.decode(raw)
        ref = store.deserialize_cdr(raw, msgtype)
        assert (sec, nanosec, frame_id) == (ref.header.stamp.sec, ref.header.stamp.nanosec, ref.header.frame_id)
        for got, want in zip(arrays, _leaves(ref, layout), strict=True):
            assert got.dtype == np.float64 and got.tobytes() == want.tobytes()      # bit for bit, NaN too
        assert bytes(layout.encode(sec, nanosec, frame_id, np.array(arrays))) == raw
        count += 1
    assert count == len(FRAMES) * 4


@pytest.mark.parametrize('cut', [1, 9, 100])
def test_fast_decoder_leaves_what_it_cannot_handle_to_the_typestore(cut):
    store = typestore()
    layout = SpectrumLayout(store, DISPLACEMENT_SPECTRUM)
    msg = displacement_message(5, 'wheel', np.arange(1.0, 9.0), np.ones(8) * 1j, store)
    raw = bytes(store.serialize_cdr(msg, DISPLACEMENT_SPECTRUM))
    big = bytes(store.serialize_cdr(msg, DISPLACEMENT_SPECTRUM, little_endian=False))
    assert layout.decode(big) is None                 # big-endian CDR: the typestore decodes it
    assert layout.decode(raw[:-cut]) is None          # truncated
    assert layout.decode(raw + bytes(4 + cut)) is None  # longer than rosbags accepts (3 bytes of padding)
    assert layout.decode(raw + bytes(3)) is not None


def test_big_endian_bag_validates_like_little_endian(tmp_path):
    """The typestore fallback gives the same report as the fast path."""
    bag = make_bag(tmp_path / 'le', 'sqlite3', messages=5, bins=64)
    store = typestore()
    from rosbags.rosbag2 import StoragePlugin, Writer

    big = tmp_path / 'be'
    with Writer(big, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conns = {}
        for topic in ('/contact_patch/displacement_spectrum', '/hub/force_spectrum_measured_synthetic'):
            for t, msg in read_topic(bag, topic):
                msgtype = DISPLACEMENT_SPECTRUM if 'displacement' in topic else HUB_FORCE_SPECTRUM
                if topic not in conns:
                    conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
                writer.write(conns[topic], t, store.serialize_cdr(msg, msgtype, little_endian=False))
    for b in (bag, big):
        assert cli('validate', b, '--out', tmp_path / f'o_{b.name}', '--no-plots') == 0
    reports = [json.loads((tmp_path / f'o_{b}' / 'report.json').read_text()) for b in ('le', 'be')]
    assert reports[0]['overall'] == reports[1]['overall'] and reports[0]['counts']['compared'] == 5
    got = read_topic(tmp_path / 'o_be' / 'predictions', '/hub/force_spectrum')
    want = read_topic(tmp_path / 'o_le' / 'predictions', '/hub/force_spectrum')
    for (_, a), (_, b) in zip(got, want, strict=True):
        assert np.asarray(a.free_belt_n.imag).tobytes() == np.asarray(b.free_belt_n.imag).tobytes()


def test_predictions_written_fast_are_rosbags_bytes(tmp_path):
    """Each predictions message is byte for byte what rosbags serializes for the library's prediction."""
    from tyre_wave_ros.model.hubforce import hub_force_spectrum, hub_force_transfer
    from tyre_wave_ros.model.parameters import default_tyre

    bag = make_bag(tmp_path / 'b', 'mcap', messages=4, bins=96)
    assert cli('validate', bag, '--out', tmp_path / 'o', '--no-plots') == 0
    from rosbags.rosbag2 import Reader

    store = typestore()
    inputs = read_topic(bag, '/contact_patch/displacement_spectrum')
    transfer = hub_force_transfer(default_tyre(), np.asarray(inputs[0][1].frequencies_hz))
    with Reader(tmp_path / 'o' / 'predictions') as reader:
        written = [(t, bytes(raw)) for _, t, raw in reader.messages()]
    assert [t for t, _ in written] == [t for t, _ in inputs]
    for (_, raw), (_, msg) in zip(written, inputs, strict=True):
        x = np.asarray(msg.displacement_m.real) + 1j * np.asarray(msg.displacement_m.imag)
        want = hub_force_message(int(msg.header.stamp.sec) * 10**9 + msg.header.stamp.nanosec, msg.header.frame_id,
                                 hub_force_spectrum(transfer, x), store)
        assert raw == bytes(store.serialize_cdr(want, HUB_FORCE_SPECTRUM))


def test_write_bag_helper_still_round_trips(tmp_path):
    """A bag written by plain rosbags with another frame id length decodes on the fast path to the same values."""
    store = typestore()
    msgs = [(k + 1, displacement_message(k, 'f' * k, np.arange(1.0, 5.0), np.full(4, 1e-3 + 1e-3j), store))
            for k in range(5)]
    bag = write_bag(tmp_path / 'w', '/contact_patch/displacement_spectrum', DISPLACEMENT_SPECTRUM, msgs)
    assert cli('validate', bag, '--out', tmp_path / 'o', '--no-plots') == 0
    got = read_topic(tmp_path / 'o' / 'predictions', '/hub/force_spectrum')
    assert [m.header.frame_id for _, m in got] == ['f' * k for k in range(5)]


@pytest.mark.parametrize('storage', ['sqlite3', 'mcap'])
def test_bags_of_this_package_take_the_fast_path(tmp_path, storage):
    from tyre_wave_ros.bag.reader import Bag

    bag = make_bag(tmp_path / 'b', storage, messages=2, bins=8)
    with Bag(bag) as b:
        b.topic('/contact_patch/displacement_spectrum', (DISPLACEMENT_SPECTRUM,))
        b.topic('/hub/force_spectrum_measured_synthetic', (HUB_FORCE_SPECTRUM,))
        assert b.layout(DISPLACEMENT_SPECTRUM) is not None and b.layout(HUB_FORCE_SPECTRUM) is not None


def test_fast_decoder_reads_unequal_lengths_one_by_one_like_rosbags():
    """A malformed message (arrays of different lengths) is decoded as rosbags does; validation then refuses it."""
    store = typestore()
    layout = SpectrumLayout(store, DISPLACEMENT_SPECTRUM)
    t = store.types
    for lengths in ((3, 2, 3), (4, 0, 4), (1, 1, 5), (2, 7, 0)):
        msg = t[DISPLACEMENT_SPECTRUM](
            header=t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](sec=1, nanosec=2), frame_id='abc'),
            frequencies_hz=np.arange(float(lengths[0])),
            displacement_m=t['tyre_wave_interfaces/msg/ComplexSpectrum'](real=np.ones(lengths[1]),
                                                                          imag=np.full(lengths[2], 2.0)))
        raw = bytes(store.serialize_cdr(msg, DISPLACEMENT_SPECTRUM))
        arrays = layout.decode(raw)[3]
        assert [a.size for a in arrays] == list(lengths)
        for got, want in zip(arrays, _leaves(store.deserialize_cdr(raw, DISPLACEMENT_SPECTRUM), layout), strict=True):
            assert got.tobytes() == want.tobytes()


def test_fast_path_keeps_the_librarys_frequency_rule(tmp_path):
    """0 Hz is allowed (the static limit), 1e7 Hz and 1e-9 Hz are not: the same rule as the node's."""
    from tyre_wave_ros.bag.messages import decode_displacement
    from tyre_wave_ros.bag.reader import Bag
    from tyre_wave_ros.ros.conversions import SpectrumError

    store = typestore()
    grids = {'zero': [0.0, 10.0, 20.0], 'high': [10.0, 1e7, 2e7], 'tiny': [1e-9, 10.0, 20.0], 'ok': [5.0, 10.0, 20.0]}
    msgs = [(k + 1, displacement_message(k, name, np.array(f), np.full(3, 1e-3 + 0j), store))
            for k, (name, f) in enumerate(grids.items())]
    bag = write_bag(tmp_path / 'f', '/contact_patch/displacement_spectrum', DISPLACEMENT_SPECTRUM, msgs)
    with Bag(bag) as b:
        t = b.topic('/contact_patch/displacement_spectrum', (DISPLACEMENT_SPECTRUM,))
        for _, index, ts, raw in b.messages([t]):
            name = list(grids)[index]
            if name in ('zero', 'ok'):
                assert decode_displacement(b, t.msgtype, raw, ts, index).frequency_hz.tolist() == grids[name]
            else:
                with pytest.raises(SpectrumError, match=r'frequencies_hz\[\d\] = .* Hz is not allowed'):
                    decode_displacement(b, t.msgtype, raw, ts, index)


def test_batched_mcap_writes_read_back_by_rosbags_own_reader(tmp_path):
    """write_many's chunks (about 1 MB, written straight into the file) mixed with single writes read back exactly."""
    from rosbags.rosbag2 import Reader, StoragePlugin

    from tyre_wave_ros.bag.writer import BagWriter

    store = typestore()
    rng = np.random.default_rng(0)
    writer = BagWriter(tmp_path / 'b', version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    a = writer.add_connection('/a', DISPLACEMENT_SPECTRUM, typestore=store)
    b = writer.add_connection('/b', HUB_FORCE_SPECTRUM, typestore=store)
    expect = [('/b', 5, b'first')]
    writer.write(b, 5, b'first')
    times = list(range(10, 100))
    data = [rng.bytes(int(rng.integers(1, 100_000))) for _ in times]
    writer.write_many(a, times, data)
    expect += [('/a', t, d) for t, d in zip(times, data, strict=True)]
    writer.write(b, 1000, b'late')
    writer.write_many(a, [2000, 2001], [b'x', b'y'])
    expect += [('/b', 1000, b'late'), ('/a', 2000, b'x'), ('/a', 2001, b'y')]
    writer.close()
    with Reader(tmp_path / 'b') as reader:
        assert [(c.topic, t, bytes(d)) for c, t, d in reader.messages()] == expect
        assert {c.topic: c.msgcount for c in reader.connections} == {'/a': 92, '/b': 2}


@pytest.mark.parametrize('msgtype', [DISPLACEMENT_SPECTRUM, HUB_FORCE_SPECTRUM])
def test_block_decoder_of_a_known_shape_equals_rosbags_and_checks_every_count(msgtype):
    """``decode_block`` remembers a message's shape (frame-id length, size) and reads the next ones in one step.

    Each message is decoded twice, so the second time takes the remembered shape: both must be rosbags'
    values; a count changed in a message of a known shape, or a frame id that is not UTF-8, gives None.
    """
    store = typestore()
    layout = SpectrumLayout(store, msgtype)
    rng = np.random.default_rng(15)
    checked = 0
    for msg in _messages(msgtype, rng):
        raw = bytes(store.serialize_cdr(msg, msgtype))
        ref = store.deserialize_cdr(raw, msgtype)
        want = _leaves(ref, layout)
        if want[0].size == 0:
            assert layout.decode_block(raw) is None               # a length 0: decode() reads it one by one
            continue
        for _ in range(2):
            sec, nanosec, name, frame_id, block = layout.decode_block(raw)
            assert (sec, nanosec, frame_id) == (ref.header.stamp.sec, ref.header.stamp.nanosec, ref.header.frame_id)
            assert name == frame_id.encode('utf-8')
            assert block.shape == (len(want), want[0].size)
            for got, w in zip(block, want, strict=True):
                assert got.tobytes() == w.tobytes()
        checked += 1
        n = want[0].size
        first = 16 + len(name) + 1
        first += -(first - 4) % 4                                 # the first count, 4-aligned from byte 4
        values = first + 4 + -first % 8                           # its values, 8-aligned from byte 4
        for j in range(len(want)):              # the count of array j changed: same size, same frame id
            at = first if j == 0 else values + 8 * n + (j - 1) * (8 * n + 8)
            assert int.from_bytes(raw[at:at + 4], 'little') == n
            bad = bytearray(raw)
            bad[at:at + 4] = (n + 1).to_bytes(4, 'little')
            assert layout.decode_block(bytes(bad)) is None, j
        if name:
            bad = bytearray(raw)
            bad[16] = 0xff                                        # not UTF-8
            assert layout.decode_block(bytes(bad)) is None
    assert checked == len(FRAMES) * 3
