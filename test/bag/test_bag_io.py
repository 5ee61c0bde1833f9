"""The bag tools' typestore and writer: definitions found robustly, hashes as rosidl's, no half-written bags."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from helpers.bag import read_topic, stamp
from tyre_wave_ros.bag import BagError
from tyre_wave_ros.bag.messages import displacement_message
from tyre_wave_ros.bag.reader import Bag
from tyre_wave_ros.bag.typestore import (
    DISPLACEMENT_SPECTRUM,
    HUB_FORCE_SPECTRUM,
    MESSAGE_FILES,
    find_msg_dir,
    msg_dir_candidates,
    typestore,
)
from tyre_wave_ros.bag.writer import atomic_bag_writer

CHECKOUT_MSG = Path(__file__).resolve().parents[2] / 'tyre_wave_interfaces' / 'msg'


def _share(prefix: Path) -> Path:
    d = prefix / 'share' / 'tyre_wave_interfaces' / 'msg'
    d.mkdir(parents=True)
    return d


def test_msg_search_order_installed_then_ament_then_checkout(tmp_path):
    prefix, ws1, ws2 = tmp_path / 'venv', tmp_path / 'ws1', tmp_path / 'ws2'
    candidates = msg_dir_candidates(str(prefix), f'{ws1}:{ws2}', CHECKOUT_MSG)
    assert candidates == [_share(prefix), _share(ws1), _share(ws2), CHECKOUT_MSG]
    # Nothing complete installed: the checkout is used.
    (candidates[0] / MESSAGE_FILES[0]).write_text('float64[] real\nfloat64[] imag\n')
    assert find_msg_dir(candidates) == CHECKOUT_MSG
    # A complete AMENT_PREFIX_PATH entry wins over the checkout, the first complete one over later ones.
    for d in candidates[1:3]:
        for name in MESSAGE_FILES:
            (d / name).write_text((CHECKOUT_MSG / name).read_text())
    assert find_msg_dir(candidates) == candidates[1]
    with pytest.raises(BagError, match='cannot find the tyre_wave_interfaces message definitions'):
        find_msg_dir(candidates[:1])


@pytest.mark.parametrize('name', [DISPLACEMENT_SPECTRUM, HUB_FORCE_SPECTRUM])
def test_type_hash_equals_rosidl(name):
    generated = Path(sys.prefix) / 'share' / 'tyre_wave_interfaces' / 'msg' / (name.rsplit('/', 1)[1] + '.json')
    if not generated.is_file():
        pytest.skip('tyre_wave_interfaces is not built into this interpreter')
    hashes = json.loads(generated.read_text())['type_hashes']
    rosidl = next(h['hash_string'] for h in hashes if h['type_name'] == name)
    assert typestore().hash_rihs01(name) == rosidl


def _write_some(writer, n):
    store = typestore()
    conn = writer.add_connection('/x', DISPLACEMENT_SPECTRUM, typestore=store)
    for i in range(n):
        msg = displacement_message(10 + i, 'f', np.array([1.0, 2.0]), np.array([1e-3, 2e-3j]), store)
        writer.write(conn, 10 + i, store.serialize_cdr(msg, DISPLACEMENT_SPECTRUM))


@pytest.mark.parametrize('storage', ['sqlite3', 'mcap'])
def test_atomic_writer_publishes_only_complete_bags(tmp_path, storage):
    target = tmp_path / 'out'
    with pytest.raises(RuntimeError), atomic_bag_writer(target, storage) as writer:
        _write_some(writer, 3)
        raise RuntimeError('interrupted half-way')
    assert list(tmp_path.iterdir()) == []          # neither the bag nor a partial one is left

    with atomic_bag_writer(target, storage) as writer:
        _write_some(writer, 3)
    assert sorted(p.name for p in tmp_path.iterdir()) == ['out']
    assert [stamp(m) for _, m in read_topic(target, '/x')] == [10, 11, 12]
    with pytest.raises(BagError, match='exists already'), atomic_bag_writer(target, storage):
        pass
    with pytest.raises(BagError, match="unknown storage 'foo'"), atomic_bag_writer(tmp_path / 'y', 'foo'):
        pass


def test_bag_without_stored_definitions_falls_back_to_the_project_typestore(tmp_path):
    """A bag whose connections carry no message definition (as older recorders write) is still read."""
    import sqlite3

    target = tmp_path / 'nodefs'
    with atomic_bag_writer(target, 'sqlite3') as writer:
        _write_some(writer, 2)
    db = sqlite3.connect(target / 'nodefs.db3')
    db.execute('DELETE FROM message_definitions')
    db.commit()
    db.close()
    with Bag(target) as bag:
        t = bag.topic('/x', (DISPLACEMENT_SPECTRUM,))
        msgs = [bag.deserialize(raw, t.msgtype) for _, _, _, raw in bag.messages([t])]
    assert [m.header.frame_id for m in msgs] == ['f', 'f']


def _two_topic_bag(path: Path, storage: str, times_ns: list[int]) -> Path:
    """Two topics, 4 kB messages, record times ``times_ns`` in write order (rosbags' MCAP chunks hold about 1 MB)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = typestore()
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    f = np.linspace(1.0, 2000.0, 250)
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        conns = [writer.add_connection(name, DISPLACEMENT_SPECTRUM, typestore=store) for name in ('/a', '/b')]
        for i, t in enumerate(times_ns):
            msg = displacement_message(t, 'f', f, np.full(f.size, 1e-3 * (i + 1)), store)
            writer.write(conns[i % 3 == 0], t, store.serialize_cdr(msg, DISPLACEMENT_SPECTRUM))
    return path


@pytest.mark.parametrize(('storage', 'order'), [('mcap', 'in order'), ('mcap', 'chunks overlap'),
                                                ('sqlite3', 'in order')])
def test_message_lists_are_messages_in_lists(tmp_path, monkeypatch, storage, order):
    """``Bag.message_lists`` gives what ``Bag.messages`` gives, in the same order; one list per chunk where it can.

    Where chunks overlap in record time (here written newest first after an older second half), the merge
    of ``messages`` is needed and the lists are its messages, 256 at a time.
    """
    from tyre_wave_ros.bag import reader as bag_io

    n = 1200                                                 # about 5 MB: several MCAP chunks
    times = [1_000 + 10 * i for i in range(n)]
    if order == 'chunks overlap':
        times = times[n // 2:][::-1] + times[:n // 2]        # record times not in write order
    bag = _two_topic_bag(tmp_path / 'bag', storage, times)
    fallbacks: list[int] = []
    lists = bag_io._lists

    def counting(items, size=bag_io.MESSAGE_LIST):
        fallbacks.append(1)
        return lists(items, size)

    monkeypatch.setattr(bag_io, '_lists', counting)
    with Bag(bag) as b:
        topics = [b.topic('/a', (DISPLACEMENT_SPECTRUM,)), b.topic('/b', (DISPLACEMENT_SPECTRUM,))]
        want = [(t.name, i, ts, bytes(raw)) for t, i, ts, raw in b.messages(topics)]
        fallbacks.clear()
        got_lists = list(b.message_lists(topics))
        got = [(t.name, i, ts, bytes(raw)) for items in got_lists for t, i, ts, raw in items]
        only_b = [(t.name, i, ts, bytes(raw)) for items in b.message_lists(topics[1:]) for t, i, ts, raw in items]
    assert len(want) == n and got == want
    assert only_b == [w for w in want if w[0] == '/b']
    assert [ts for _, _, ts, _ in want] == sorted(times)
    if storage == 'mcap' and order == 'in order':
        assert not fallbacks and len(got_lists) > 3              # one list per chunk
        assert len({len(x) for x in got_lists}) > 1 or len(got_lists[0]) != bag_io.MESSAGE_LIST
    else:
        assert fallbacks and all(len(x) == bag_io.MESSAGE_LIST for x in got_lists[:-1])
