"""Recordings as ROS 2 Jazzy writes them (issue 9 points 9-10): service-event topics, storage, distro, QoS.

The Jazzy-shaped MCAP files are written record by record (test/jazzy_mcap.py) with the schemas rosbag2's
``LocalMessageDefinitionSource`` produces: ``ros2msg`` with a ``SRV:`` block for service events, ``unknown``
for services with primitive fields only (rosbags 0.11 cannot open either by itself).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from helpers.bag import make_bag, one_line_error, run_cli, write_bag
from helpers.jazzy_mcap import Topic, msg_definition, service_event_definition, write_jazzy_bag
from tyre_wave_ros.bag import BagError
from tyre_wave_ros.bag.replay import load_replay_messages
from tyre_wave_ros.bag.typestore import DISPLACEMENT_SPECTRUM, HUB_FORCE_SPECTRUM, typestore

#: Over 10 s in all: make test leaves it to .ci/run (and make test-all).
pytestmark = pytest.mark.long

INPUT = '/contact_patch/displacement_spectrum'
MEASURED = '/hub/force_spectrum_measured_synthetic'

#: Service-event topics a ``ros2 bag record -a`` of the node holds, with introspection on: (topic, type, encoding).
SERVICE_EVENTS = [
    ('/get_dynamic_stiffness/_service_event', 'tyre_wave_interfaces/srv/GetDynamicStiffness_Event', 'ros2msg'),
    ('/tyre_wave_node/describe_parameters/_service_event', 'rcl_interfaces/srv/DescribeParameters_Event',
     'ros2msg'),
    ('/tyre_wave_node/get_parameter_types/_service_event', 'rcl_interfaces/srv/GetParameterTypes_Event',
     'unknown'),
]


def _raw(bag: Path) -> dict[str, list[tuple[int, bytes]]]:
    from rosbags.rosbag2 import Reader

    out: dict[str, list[tuple[int, bytes]]] = {}
    with Reader(bag) as reader:
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, bytes(raw)))
    return out


def _jazzy_bag(folder: Path, example: Path | None, ours: bool = True, **storage: object) -> Path:
    """Write a Jazzy-shaped MCAP recording: our topics (from ``example``), /rosout and service events."""
    store = typestore()
    topics = []
    if ours:
        raw = _raw(example)
        for name, msgtype in ((INPUT, DISPLACEMENT_SPECTRUM), (MEASURED, HUB_FORCE_SPECTRUM)):
            topics.append(Topic(name, msgtype, 'ros2msg', msg_definition(msgtype), store.hash_rihs01(msgtype),
                                raw[name]))
    t0 = 1_767_225_600_000_000_000
    topics.append(Topic('/rosout', 'rcl_interfaces/msg/Log', 'ros2msg', msg_definition('rcl_interfaces/msg/Log'),
                        'RIHS01_' + '0' * 64, [(t0 + 1, b'\x00\x01\x00\x00garbage')]))
    for name, msgtype, encoding in SERVICE_EVENTS:
        enc, text = service_event_definition(msgtype)
        assert enc == encoding          # what Jazzy's rosbag2 writes for these services
        topics.append(Topic(name, msgtype, enc, text, 'RIHS01_' + '1' * 64,
                            [(t0 + k, b'\x00\x01\x00\x00' + bytes(40)) for k in range(3)]))
    # A type whose definition rosbag2 could not find at all: encoding unknown, empty text.
    topics.append(Topic('/tyre_wave_node/get_type_description/_service_event',
                        'type_description_interfaces/srv/GetTypeDescription_Event', 'unknown', '', '',
                        [(t0 + 2, b'\x00\x01\x00\x00')]))
    return write_jazzy_bag(folder, topics, **storage)


@pytest.fixture(scope='module')
def example(tmp_path_factory):
    return make_bag(tmp_path_factory.mktemp('ex') / 'example', 'sqlite3', messages=12, bins=128)


@pytest.mark.long
def test_jazzy_mcap_with_service_events_validates_like_the_plain_bag(tmp_path, example):
    bag = _jazzy_bag(tmp_path / 'jazzy', example)
    result = run_cli('validate', str(bag), '--out', str(tmp_path / 'o'), '--no-plots')
    assert result.returncode == 0, result.stderr
    assert run_cli('validate', str(example), '--out', str(tmp_path / 'ref'), '--no-plots').returncode == 0
    got = json.loads((tmp_path / 'o' / 'report.json').read_text())
    ref = json.loads((tmp_path / 'ref' / 'report.json').read_text())
    assert got['counts'] == ref['counts'] and got['counts']['compared'] == 12
    assert got['overall'] == ref['overall']
    assert (tmp_path / 'o' / 'messages.csv').read_text() == (tmp_path / 'ref' / 'messages.csv').read_text()


def test_uncompressed_chunks_with_checksums_are_checked_and_read(tmp_path, example):
    """rosbag2's default: chunks stored uncompressed (read as views of a memory map) with libmcap's CRC-32."""
    bag = _jazzy_bag(tmp_path / 'jazzy', example, compression='', chunk_crc=True, chunk_size=64 * 1024)
    result = run_cli('validate', str(bag), '--out', str(tmp_path / 'o'), '--no-plots')
    assert result.returncode == 0, result.stderr
    assert run_cli('validate', str(example), '--out', str(tmp_path / 'ref'), '--no-plots').returncode == 0
    assert (tmp_path / 'o' / 'messages.csv').read_text() == (tmp_path / 'ref' / 'messages.csv').read_text()
    # One bit flipped inside a message's values: the records still parse, only the checksum sees it.
    mcap = next(bag.glob('*.mcap'))
    data = bytearray(mcap.read_bytes())
    at = data.index(_raw(example)[INPUT][5][1][-64:])
    data[at + 3] ^= 0x10
    mcap.write_bytes(bytes(data))
    result = run_cli('validate', str(bag), '--out', str(tmp_path / 'bad'), '--no-plots')
    assert result.returncode == 2
    assert 'Chunk checksum mismatch' in one_line_error(result.stderr)


def test_jazzy_mcap_with_service_events_loads_for_replay(tmp_path, example):
    bag = _jazzy_bag(tmp_path / 'jazzy', example)
    items, skipped, name = load_replay_messages(bag, INPUT)
    assert (len(items), skipped, name) == (12, 0, INPUT)
    assert [i.data for i in items] == [d for _, d in _raw(example)[INPUT]]


def test_bag_without_our_topics_lists_its_topics_in_one_short_line(tmp_path, example):
    bag = _jazzy_bag(tmp_path / 'jazzy', None, ours=False)
    result = run_cli('validate', str(bag), '--out', str(tmp_path / 'o'))
    assert result.returncode == 2
    line = one_line_error(result.stderr)
    assert f'topic {INPUT} not found; topics in the bag: /rosout (rcl_interfaces/msg/Log); and 4 service-event ' \
           'topics' in line
    assert 'MSG:' not in line and '===' not in line and len(line) < 300


def test_sqlite3_bag_without_our_topics_lists_its_topics(tmp_path):
    store = typestore()
    msg = store.types['std_msgs/msg/String'](data='hello')
    bag = write_bag(tmp_path / 'other', '/chatter', 'std_msgs/msg/String', [(1, msg)], storage='sqlite3')
    result = run_cli('replay', str(bag), '--wait', '0')
    assert result.returncode == 2
    line = one_line_error(result.stderr)
    assert line.endswith(f'topic {INPUT} not found; topics in the bag: /chatter (std_msgs/msg/String)')


def test_selected_topic_with_unparsable_definition_is_a_clean_error(tmp_path, example):
    bag = _jazzy_bag(tmp_path / 'jazzy', example)
    with pytest.raises(BagError, match='has type rcl_interfaces/srv/GetParameterTypes_Event; expected'):
        load_replay_messages(bag, '/tyre_wave_node/get_parameter_types/_service_event')


# ---- issue 9 point 10: storage of the input, ros_distro, offered_qos_profiles

def _metadata(bag: Path) -> dict:
    return yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']


#: offered_qos_profiles of the node's topics in the metadata.yaml format of Jazzy (version 9).
NODE_QOS = [{'history': 'keep_last', 'depth': 1000, 'reliability': 'reliable', 'durability': 'volatile',
             'deadline': {'sec': 9223372036, 'nsec': 854775807}, 'lifespan': {'sec': 9223372036, 'nsec': 854775807},
             'liveliness': 'automatic', 'liveliness_lease_duration': {'sec': 9223372036, 'nsec': 854775807},
             'avoid_ros_namespace_conventions': False}]


def test_predictions_bag_has_the_storage_of_a_file_compressed_mcap_input(tmp_path, example):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

    bag = tmp_path / 'compressed'
    raw = _raw(example)
    store = typestore()
    writer = Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.FILE, CompressionFormat.ZSTD)
    with writer:
        for name, msgtype in ((INPUT, DISPLACEMENT_SPECTRUM), (MEASURED, HUB_FORCE_SPECTRUM)):
            conn = writer.add_connection(name, msgtype, typestore=store)
            for t, data in raw[name]:
                writer.write(conn, t, data)
    assert [p.name for p in bag.iterdir() if p.suffix == '.zstd'] == ['compressed.mcap.zstd']
    assert run_cli('validate', str(bag), '--out', str(tmp_path / 'o'), '--no-plots').returncode == 0
    meta = _metadata(tmp_path / 'o' / 'predictions')
    assert meta['storage_identifier'] == 'mcap'
    assert [p.suffix for p in (tmp_path / 'o' / 'predictions').iterdir() if p.name != 'metadata.yaml'] == ['.mcap']


@pytest.mark.parametrize('storage', ['sqlite3', 'mcap'])
def test_bags_written_say_jazzy_and_record_the_nodes_qos(tmp_path, storage):
    bag = make_bag(tmp_path / 'ex', storage, messages=3, bins=32)
    assert run_cli('validate', str(bag), '--out', str(tmp_path / 'o'), '--no-plots').returncode == 0
    for written in (bag, tmp_path / 'o' / 'predictions'):
        meta = _metadata(written)
        assert meta['ros_distro'] == 'jazzy'
        assert meta['storage_identifier'] == storage
        for t in meta['topics_with_message_count']:
            assert t['topic_metadata']['offered_qos_profiles'] == NODE_QOS, t['topic_metadata']['name']
        storage_file = next(p for p in written.iterdir() if p.suffix in ('.db3', '.mcap'))
        if storage == 'sqlite3':
            import sqlite3

            with sqlite3.connect(storage_file) as db:
                assert db.execute('SELECT ros_distro FROM schema').fetchone() == ('jazzy',)
                stored = db.execute('SELECT metadata FROM metadata').fetchone()[0]
                qos = db.execute('SELECT offered_qos_profiles FROM topics').fetchall()
            assert all(yaml.safe_load(q) == NODE_QOS for (q,) in qos)
        else:
            stored = storage_file.read_bytes()
            stored = stored[stored.index(b'serialized_metadata'):].decode('utf-8', 'replace')
        assert 'ros_distro: jazzy' in stored and 'ros_distro: rosbags' not in stored


def test_sqlite3_bag_with_unknown_encoding_names_the_limit_and_the_way_out(tmp_path, example):
    """The rosbags 0.11 reader cannot open such a sqlite3 bag; the error says why and what records one that works."""
    import shutil
    import sqlite3

    bag = tmp_path / 'unknown'
    shutil.copytree(example, bag)
    with sqlite3.connect(next(bag.glob('*.db3'))) as db:
        db.execute("INSERT INTO message_definitions (topic_type, encoding, encoded_message_definition, "
                   "type_description_hash) VALUES ('rcl_interfaces/srv/GetParameterTypes_Event', 'unknown', '', '')")
        db.execute("INSERT INTO topics (name, type, serialization_format, offered_qos_profiles, "
                   "type_description_hash) VALUES ('/tyre_wave_node/get_parameter_types/_service_event', "
                   "'rcl_interfaces/srv/GetParameterTypes_Event', 'cdr', '', '')")
    with pytest.raises(BagError, match="encoding 'unknown', which rosbags 0.11 cannot read from sqlite3.*-s mcap"):
        load_replay_messages(bag, INPUT)
