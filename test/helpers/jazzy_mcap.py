"""Write rosbag2 MCAP bags in the shape ROS 2 Jazzy's ``ros2 bag record -a`` writes, record by record.

rosbags' writer cannot write every schema Jazzy writes (encoding ``unknown``), so this writes the MCAP
records directly (https://mcap.dev/spec), as rosbag2_storage_mcap does through the mcap C++ library:

* profile ``ros2``; one schema per message type, named as the type (``pkg/srv/Name_Event`` for service
  events), its encoding and text from rosbag2_cpp's ``LocalMessageDefinitionSource``:

  - a message: ``ros2msg``, its ``.msg`` text first, then every dependency (sorted, recursively) after a
    line of 80 ``=`` and ``MSG: pkg/Type`` (the name as written in the field, package added when
    missing);
  - a service event ``pkg/srv/Name_Event``: ``ros2msg`` with a ``SRV: pkg/srv/Name`` block (the
    ``.srv`` text) first, then its ``MSG:`` dependencies; a service with primitive fields only has no
    dependency, and Jazzy then writes encoding ``unknown`` (what the issue observed; the text is the
    ``SRV:`` block or, when the definition is not found at all, empty);

* channels with metadata ``offered_qos_profiles`` (the YAML text) and ``topic_type_hash``;
* zstd-compressed chunks with message indexes, a summary (schemas, channels, statistics, chunk indexes),
  summary offsets and the footer, and a ``rosbag2`` metadata record;
* a ``metadata.yaml`` of version 9 beside the file, ``ros_distro: jazzy``.

Only for tests; the definitions are read from the interface files installed in the venv.
"""

from __future__ import annotations

import re
import struct
import sys
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from backports import zstd

MAGIC = b'\x89MCAP0\r\n'
SEP = '=' * 80 + '\n'
PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32', 'uint32',
              'int64', 'uint64', 'string', 'wstring'}
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
SHARE = Path(sys.prefix) / 'share'
CHECKOUT = Path(__file__).resolve().parents[2] / 'tyre_wave_interfaces'

#: The node's QoS as ``ros2 bag record`` writes it into the channel metadata (rmw reports no history/depth).
QOS_YAML = ('- history: unknown\n  depth: 0\n  reliability: reliable\n  durability: volatile\n'
            '  deadline:\n    sec: 9223372036\n    nsec: 854775807\n'
            '  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: automatic\n'
            '  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n'
            '  avoid_ros_namespace_conventions: false')


def _interface_file(package: str, kind: str, name: str) -> str:
    for root in (SHARE / package, CHECKOUT if package == 'tyre_wave_interfaces' else None):
        if root is not None and (root / kind / name).is_file():
            return (root / kind / name).read_text()
    raise FileNotFoundError(f'{package}/{kind}/{name}')


def _dependencies(text: str, package: str) -> list[str]:
    deps = set()
    for match in _FIELD_TYPE.finditer(text):
        t = match.group(1)
        if t in PRIMITIVES or t == '---':
            continue
        deps.add(t if '/' in t else f'{package}/{t}')
    return sorted(deps)


def msg_definition(msgtype: str, seen: set[str] | None = None) -> str:
    """Return Jazzy's ``ros2msg`` text of ``pkg/msg/Name`` (or ``pkg/Name``)."""
    seen = set() if seen is None else seen
    package, name = msgtype.split('/')[0], msgtype.split('/')[-1]
    text = _interface_file(package, 'msg', f'{name}.msg')
    out = text
    for dep in _dependencies(text, package):
        if dep not in seen:
            seen.add(dep)
            out += '\n' + SEP + f'MSG: {dep}\n' + msg_definition(dep, seen)
    return out


def service_event_definition(event_type: str) -> tuple[str, str]:
    """Return ``(encoding, text)`` Jazzy stores for the service-event type ``pkg/srv/Name_Event``."""
    service = event_type.removesuffix('_Event')
    package, name = service.split('/')[0], service.split('/')[-1]
    text = _interface_file(package, 'srv', f'{name}.srv')
    seen = {service}
    out = SEP + f'SRV: {service}\n' + text
    deps = _dependencies(text, package)
    for dep in deps:
        if dep not in seen:
            seen.add(dep)
            out += '\n' + SEP + f'MSG: {dep}\n' + msg_definition(dep, seen)
    return ('ros2msg' if deps else 'unknown'), out


def _s(text: str) -> bytes:
    data = text.encode()
    return struct.pack('<I', len(data)) + data


def _map(items: dict) -> bytes:
    body = b''.join(_s(k) + _s(v) for k, v in items.items())
    return struct.pack('<I', len(body)) + body


def _record(op: int, body: bytes) -> bytes:
    return struct.pack('<BQ', op, len(body)) + body


@dataclass
class Topic:
    """A topic to write: name, type, schema (encoding and text), type hash and messages ``[(time ns, bytes)]``."""

    name: str
    msgtype: str
    encoding: str
    definition: str
    type_hash: str = ''
    messages: list[tuple[int, bytes]] = field(default_factory=list)
    qos: str = QOS_YAML


def write_jazzy_bag(folder: Path, topics: list[Topic], chunk_size: int = 768 * 1024, compression: str = 'zstd',
                    chunk_crc: bool = False) -> Path:
    """Write ``folder/<name>_0.mcap`` and ``folder/metadata.yaml`` as Jazzy's rosbag2 does; return ``folder``.

    ``compression``: ``'zstd'`` or ``''`` (rosbag2's default preset stores chunks uncompressed);
    ``chunk_crc``: store each chunk's CRC-32 of its uncompressed records (libmcap's default), else 0.
    """
    folder.mkdir(parents=True)
    path = folder / f'{folder.name}_0.mcap'
    out = bytearray(MAGIC)
    out += _record(0x01, _s('ros2') + _s('mcap libmcap v1.4.0'))
    schemas, channels = [], []
    schema_ids: dict[str, int] = {}
    for cid, t in enumerate(topics, start=1):
        if t.msgtype not in schema_ids:
            schema_ids[t.msgtype] = len(schema_ids) + 1
            data = t.definition.encode()
            rec = _record(0x03, struct.pack('<H', schema_ids[t.msgtype]) + _s(t.msgtype) + _s(t.encoding)
                          + struct.pack('<I', len(data)) + data)
            schemas.append(rec)
            out += rec
        rec = _record(0x04, struct.pack('<HH', cid, schema_ids[t.msgtype]) + _s(t.name) + _s('cdr')
                      + _map({'offered_qos_profiles': t.qos, 'topic_type_hash': t.type_hash}))
        channels.append(rec)
        out += rec

    messages = sorted((time, cid, data) for cid, t in enumerate(topics, start=1) for time, data in t.messages)
    chunk_indexes = []
    counts: dict[int, int] = {}
    sequence = 0
    i = 0
    while i < len(messages):
        body = bytearray()
        index: dict[int, list[tuple[int, int]]] = {}
        start = i
        while i < len(messages) and (len(body) < chunk_size or i == start):
            time, cid, data = messages[i]
            sequence += 1
            index.setdefault(cid, []).append((time, len(body)))
            body += _record(0x05, struct.pack('<HIQQ', cid, sequence, time, time) + data)
            counts[cid] = counts.get(cid, 0) + 1
            i += 1
        t0, t1 = messages[start][0], messages[i - 1][0]
        compressed = zstd.compress(bytes(body)) if compression else bytes(body)
        crc = zlib.crc32(body) if chunk_crc else 0
        chunk_start = len(out)
        out += _record(0x06, struct.pack('<QQQI', t0, t1, len(body), crc) + _s(compression)
                       + struct.pack('<Q', len(compressed)) + compressed)
        chunk_length = len(out) - chunk_start
        offsets = {}
        index_start = len(out)
        for cid in sorted(index):
            offsets[cid] = len(out)
            entries = b''.join(struct.pack('<QQ', t, o) for t, o in index[cid])
            out += _record(0x07, struct.pack('<HI', cid, len(entries)) + entries)
        offsets_body = b''.join(struct.pack('<HQ', c, o) for c, o in offsets.items())
        chunk_indexes.append(_record(0x08, struct.pack('<QQQQ', t0, t1, chunk_start, chunk_length)
                                     + struct.pack('<I', len(offsets_body)) + offsets_body
                                     + struct.pack('<Q', len(out) - index_start) + _s(compression)
                                     + struct.pack('<QQ', len(compressed), len(body))))

    t_first = messages[0][0] if messages else 0
    t_last = messages[-1][0] if messages else 0
    metadata = _metadata(folder.name, path.name, topics, counts, t_first, t_last)
    out += _record(0x0C, _s('rosbag2') + _map({'serialized_metadata': yaml.safe_dump(metadata)}))
    out += _record(0x0F, struct.pack('<I', 0))

    summary_start = len(out)
    groups = []
    for op, records in ((0x03, schemas), (0x04, channels)):
        groups.append((op, len(out), sum(len(r) for r in records)))
        for r in records:
            out += r
    stats_body = struct.pack('<QHIIIIQQ', len(messages), len(schemas), len(channels), 0, 1, len(chunk_indexes),
                             t_first, t_last)
    counts_body = b''.join(struct.pack('<HQ', c, n) for c, n in sorted(counts.items()))
    stats = _record(0x0B, stats_body + struct.pack('<I', len(counts_body)) + counts_body)
    groups.append((0x0B, len(out), len(stats)))
    out += stats
    groups.append((0x08, len(out), sum(len(r) for r in chunk_indexes)))
    for r in chunk_indexes:
        out += r
    offset_start = len(out)
    for op, start, length in groups:
        out += _record(0x0E, struct.pack('<BQQ', op, start, length))
    out += _record(0x02, struct.pack('<QQI', summary_start, offset_start, 0))
    out += MAGIC
    path.write_bytes(bytes(out))
    (folder / 'metadata.yaml').write_text(yaml.safe_dump({'rosbag2_bagfile_information': metadata}))
    return folder


def _metadata(name: str, file_name: str, topics: list[Topic], counts: dict[int, int], t_first: int,
              t_last: int) -> dict:
    total = sum(counts.values())
    qos = yaml.safe_load(QOS_YAML)
    return {
        'version': 9,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': t_last - t_first},
        'starting_time': {'nanoseconds_since_epoch': t_first},
        'message_count': total,
        'topics_with_message_count': [
            {'topic_metadata': {'name': t.name, 'type': t.msgtype, 'serialization_format': 'cdr',
                                'offered_qos_profiles': qos, 'type_description_hash': t.type_hash},
             'message_count': counts.get(cid, 0)}
            for cid, t in enumerate(topics, start=1)],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [file_name],
        'files': [{'path': file_name, 'starting_time': {'nanoseconds_since_epoch': t_first},
                   'duration': {'nanoseconds': t_last - t_first}, 'message_count': total}],
        'custom_data': {},
        'ros_distro': 'jazzy',
    }
