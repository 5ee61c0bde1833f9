"""Reading and writing rosbag2 bags of spectra with rosbags (no ROS graph, no rclpy).

* :class:`Bag` opens a rosbag2 bag (a directory with ``metadata.yaml``, or a
  single ``.db3`` / ``.mcap`` file) with rosbags' ``Reader``.  Only the
  definitions of the topics selected with :meth:`Bag.topic` are parsed and
  registered (a recording of ``ros2 bag record -a`` also holds service-event
  topics whose stored definitions rosbags cannot parse: a ``SRV:`` block in
  ``ros2msg``, or encoding ``unknown``); a topic without a stored definition
  uses :func:`.typestore.typestore`.  A stored definition of this package's
  messages that lacks a field or types it differently is refused, naming the
  field.  Every failure of the storage (missing, truncated or corrupt file,
  unknown storage plugin) becomes a :class:`.BagError` naming the bag, and
  while reading also the topic and the message index.
* :func:`decode_displacement` and :func:`decode_hub_force` turn one serialized
  message into arrays (numpy views of the CDR buffer, :mod:`.cdr`, when the
  stored definition is this package's; the typestore otherwise), reusing
  :mod:`tyre_wave_ros.ros.conversions`; a malformed
  message raises :class:`~tyre_wave_ros.ros.conversions.SpectrumError`, which the
  tools count and skip (or, with ``--strict``, report).
* :func:`atomic_bag_writer` writes a new bag under a temporary name and renames
  it only when complete, so an interrupted run never leaves a bag that looks
  finished.  Its metadata say ``ros_distro: jazzy`` and give each topic's
  ``offered_qos_profiles`` (:func:`node_qos`) as Jazzy's rosbag2 writes them.

``std_msgs/msg/Float64MultiArray`` layout accepted for displacement spectra
(rigs that cannot use custom types): ``data`` holds ``3 n`` values, row-major
rows ``[frequencies_hz (Hz), displacement real (m), displacement imag (m)]``,
from ``layout.data_offset``; ``layout.dim``, if given, is ``[3, n]``.  The
message has no header, so the bag's record time is the stamp and the frame id
is empty.
"""

from __future__ import annotations

import binascii
import contextlib
import functools
import heapq
import itertools
import mmap
import operator
import os
import shutil
import struct
import tempfile
from collections import defaultdict
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import yaml
from rosbags.interfaces import (
    Connection,
    MessageDefinition,
    MessageDefinitionFormat,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.rosbag2.errors import ReaderError as McapReaderError
from rosbags.rosbag2.reader import DirectoryReader
from rosbags.rosbag2.storage_mcap import McapReader as McapStorageReader
from rosbags.rosbag2.storage_mcap import McapWriter as McapStorageWriter
from rosbags.rosbag2.storage_mcap import Msg as McapMsg
from rosbags.rosbag2.storage_mcap import decompress as mcap_decompress
from rosbags.rosbag2.storage_mcap import read_exact as mcap_read_exact
from rosbags.typesys import Stores, TypesysError, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from ..core.errors import short_reason
from ..core.safe_files import yaml_loader
from ..model.quantities import MAX_FREQUENCY_HZ, MIN_FREQUENCY_HZ
from ..ros.conversions import (
    HUB_FORCE_FIELDS,
    SpectrumError,
    complex_from_msg,
    displacement_from_msg,
    float_array,
    hub_force_from_msg,
)
from .cdr import SpectrumLayout, flat_fields
from .drop_behind import DropBehind
from .errors import BagError
from .typestore import COMPLEX_SPECTRUM, DISPLACEMENT_SPECTRUM, FLOAT64_MULTI_ARRAY, HUB_FORCE_SPECTRUM, typestore

__all__ = [
    'BAG_VERSION',
    'HUB_FORCE_COMPONENTS',
    'STORAGES',
    'Bag',
    'BagTopic',
    'BagWriter',
    'Spectrum',
    'atomic_bag_writer',
    'bag_storage',
    'decode_displacement',
    'decode_hub_force',
    'decode_measured_total',
    'displacement_message',
    'hub_force_message',
    'node_qos',
    'stamp_ns',
]

#: rosbag2 metadata version written (the one ROS 2 Jazzy's rosbag2 writes).
BAG_VERSION = 9

#: ``--storage`` choices and their rosbags plugins.
STORAGES = {'sqlite3': StoragePlugin.SQLITE3, 'mcap': StoragePlugin.MCAP}

#: HubForceSpectrum fields and the matching attributes of the model's HubForceSpectrum (from conversions).
HUB_FORCE_COMPONENTS = HUB_FORCE_FIELDS

DISPLACEMENT_TYPES = (DISPLACEMENT_SPECTRUM, FLOAT64_MULTI_ARRAY)

#: ``ros_distro`` written into the metadata of every bag of this package.
ROS_DISTRO = 'jazzy'

#: History depth of the node's topics (its ``qos_depth`` parameter's default) and of ``replay``'s endpoints.
NODE_QOS_DEPTH = 1000

#: RMW_DURATION_INFINITE (2**63 - 1 ns) as rosbag2 writes it: what rmw reports for an unset deadline or lifespan.
_INFINITE = QosTime(9223372036, 854775807)

#: The messages whose stored definitions are compared with this package's (the fast decoder relies on them).
OUR_TYPES = (DISPLACEMENT_SPECTRUM, HUB_FORCE_SPECTRUM, COMPLEX_SPECTRUM)

#: The schema encodings rosbags' MCAP reader understands (rosbag2 also writes ``unknown``).
_MCAP_ENCODINGS = frozenset({'ros2msg', 'ros2idl', 'omgidl', ''})


def node_qos(depth: int = NODE_QOS_DEPTH) -> Qos:
    """Return the QoS the node offers on its topics, as rosbag2 records it in ``offered_qos_profiles``.

    Reliable, volatile, keep last ``depth``; deadline, lifespan and liveliness
    lease as rmw reports them for a profile that leaves them unset (infinite,
    ``sec: 9223372036, nsec: 854775807``), liveliness automatic.  (A real
    ``ros2 bag record`` of the node writes ``history: unknown, depth: 0``,
    since rmw's endpoint information carries neither.)
    """
    return Qos(QosHistory.KEEP_LAST, int(depth), QosReliability.RELIABLE, QosDurability.VOLATILE, _INFINITE,
               _INFINITE, QosLiveliness.AUTOMATIC, _INFINITE, False)


def _tolerate_unknown_mcap_encodings() -> None:
    """Let rosbags open MCAP files whose schemas have an encoding it does not know (Jazzy's ``unknown``).

    rosbags 0.11 looks every schema encoding up while opening the file and
    fails on ``unknown``, which Jazzy's rosbag2 writes for service-event
    topics of services with primitive fields only.  Such a schema is read as
    "no stored definition"; only the selected topics' definitions are used.
    """
    from rosbags.rosbag2 import storage_mcap

    original = storage_mcap.get_msgdef
    if getattr(original, 'tolerant', False):
        return

    def get_msgdef(schema: Any) -> MessageDefinition:
        if schema is not None and schema.encoding not in _MCAP_ENCODINGS:
            return MessageDefinition(MessageDefinitionFormat.NONE, '')
        return original(schema)

    get_msgdef.tolerant = True  # type: ignore[attr-defined]
    storage_mcap.get_msgdef = get_msgdef


_tolerate_unknown_mcap_encodings()


class _McapReader(McapStorageReader):
    """rosbags' MCAP storage reader, yielding each message as a ``memoryview`` of its chunk (no copies).

    The same records, order and checks as rosbags' ``msgsrc`` (each message
    record must lie inside its chunk, a chunk's CRC is checked when it has
    one); rosbags copies each message twice.  Uncompressed chunks are read
    from a read-only memory map of the file, so their messages are views of
    the page cache, not copies (:meth:`_file_view`); compressed ones are read
    and decompressed as by rosbags.  A file that grows meanwhile (a recording
    still being written: rosbag2 only appends) is fine, chunks beyond the
    mapped length are read; a file found shorter than mapped before a chunk
    is an error, but one truncated while a chunk is being read ends the
    process with SIGBUS instead of an error message.
    """

    _mapped: Any = None

    def close(self) -> None:
        """Close the file; the memory map goes with the last view of it (messages may outlive the reader)."""
        self._mapped = None
        super().close()

    def _file_view(self) -> memoryview | None:
        """Return a memoryview of the whole file (mapped once, read-only), or None where it cannot be mapped."""
        if self._mapped is None:
            try:
                self._mapped = memoryview(mmap.mmap(self.bio.fileno(), 0, access=mmap.ACCESS_READ))
            except (OSError, ValueError, AttributeError):
                self._mapped = False
        return self._mapped or None

    def messages(self, connections: Any, start: int | None = None, stop: int | None = None) -> Iterator[Any]:
        """Yield ``(connection, record time ns, data)`` in record-time order, as rosbags' reader."""
        if not self.chunks:
            yield from super().messages(connections, start, stop)
            return
        channel_map = {conn.id: conn for conn in connections}
        mapped = self._file_view()
        sources = [
            _chunk_messages(x, channel_map, x.message_start_time if start is None else start,
                            x.message_end_time + 1 if stop is None else stop, self.bio, mapped)
            for x in self.chunks
            if (start is None or start < x.message_end_time + 1)
            and (stop is None or x.message_start_time < stop)
            and any(x.channel_count.get(cid, 0) for cid in channel_map)
        ]
        for timestamp, offset, connection, data in heapq.merge(*sources):
            if offset:
                yield connection, timestamp, data

    def message_lists(self, connections: Any) -> Iterator[list[tuple[Any, int, Any]]]:
        """Yield the messages of :meth:`messages` (all times) in lists, in the same order.

        One list per chunk when the chunks lie in the file in the summary's
        order and each ends no later than the next one begins, as rosbag2 and
        rosbags write them: then the merge of :meth:`messages` is that
        concatenation (a tie in record time goes to the chunk earlier in the
        file there too).  Otherwise lists of :data:`MESSAGE_LIST` messages of
        :meth:`messages`.
        """
        channel_map = {conn.id: conn for conn in connections}
        chunks = [x for x in self.chunks if any(x.channel_count.get(cid, 0) for cid in channel_map)]
        if not chunks or any(a.message_end_time > b.message_start_time or a.chunk_start_offset > b.chunk_start_offset
                             for a, b in itertools.pairwise(chunks)):
            yield from _lists(self.messages(connections))
            return
        mapped = self._file_view()
        for chunk in chunks:
            records = _chunk_records(chunk, channel_map, chunk.message_start_time, chunk.message_end_time + 1,
                                     self.bio, mapped)
            if records:
                yield [(connection, timestamp, data) for timestamp, _, connection, data in records]


#: Messages per list of :meth:`_McapReader.message_lists` and :meth:`Bag.message_lists` where not one per chunk.
MESSAGE_LIST = 256


def _lists(items: Iterator[Any], size: int = MESSAGE_LIST) -> Iterator[list[Any]]:
    """Yield ``items`` in lists of ``size`` (the last one shorter)."""
    while True:
        chunk = list(itertools.islice(items, size))
        if not chunk:
            return
        yield chunk


def _chunk_data(chunk: Any, bio: Any, mapped: memoryview | None) -> bytes | memoryview:
    """Return the uncompressed records of ``chunk``: a view of ``mapped`` if it is stored uncompressed."""
    head = chunk.chunk_start_offset + 9
    name = len(chunk.compression)
    start = head + 40 + name
    if mapped is not None and not chunk.compression and start + chunk.compressed_size <= len(mapped):
        if os.fstat(bio.fileno()).st_size < len(mapped):     # shrunk since mapped: its pages would raise SIGBUS
            raise McapReaderError('The file became shorter while it was read.')
        (crc,) = struct.unpack_from('<I', mapped, head + 24)
        raw = mapped[start:start + chunk.compressed_size]
        if chunk.uncompressed_size != len(raw):       # rosbags' words for the same check
            raise McapReaderError(f'Chunk size mismatch: expected {chunk.uncompressed_size} bytes, got {len(raw)}.')
        if crc and binascii.crc32(raw) != crc:
            raise McapReaderError('Chunk checksum mismatch.')
        return raw
    bio.seek(head + 24)
    (crc,) = struct.unpack('<I', mcap_read_exact(bio, 4))
    bio.seek(start)
    return mcap_decompress(mcap_read_exact(bio, chunk.compressed_size), chunk.compression, chunk.uncompressed_size,
                           crc)


def _chunk_messages(chunk: Any, channel_map: dict[int, Connection], start: int, stop: int,
                    bio: Any, mapped: memoryview | None = None) -> Iterator[Any]:
    """Yield a sentinel, then the chunk's messages sorted by record time (``Msg`` tuples; data as memoryviews)."""
    yield McapMsg(chunk.message_start_time, 0, None, None)
    yield from _chunk_records(chunk, channel_map, start, stop, bio, mapped)


#: An MCAP record's opcode and length; a message record's head (opcode, length, channel id, sequence, log time).
_RECORD_HEAD = struct.Struct('<BQ')
_MESSAGE_HEAD = struct.Struct('<BQHIQ')


def _chunk_records(chunk: Any, channel_map: dict[int, Connection], start: int, stop: int,
                   bio: Any, mapped: memoryview | None = None) -> list[Any]:
    """Return the chunk's messages in ``[start, stop)`` of the channels of ``channel_map``, sorted by record time."""
    raw = _chunk_data(chunk, bio, mapped)
    view = raw if isinstance(raw, memoryview) else memoryview(raw)
    size = len(raw)
    pos = 0
    messages = []
    head, message_head = _RECORD_HEAD.unpack_from, _MESSAGE_HEAD.unpack_from
    offset = chunk.chunk_start_offset
    while pos < size:
        if pos + 23 <= size:             # room for a message record's head: read it at once (op, length, ...)
            op, length, cid, _, log_time = message_head(view, pos)
        elif pos + 9 <= size:
            op, length = head(view, pos)
        else:
            raise McapReaderError('A record header exceeds its chunk.')
        end = pos + 9 + length
        if end > size:
            raise McapReaderError('A record exceeds its chunk.')
        if op == 0x05:
            if length < 22:
                raise McapReaderError(f'Invalid message record length {length}.')
            if start <= log_time < stop and cid in channel_map:
                messages.append((log_time, offset, channel_map[cid], view[pos + 31:end]))
        pos = end
    messages.sort(key=operator.itemgetter(0))          # by record time
    return messages


class _DirectoryReader(DirectoryReader):
    STORAGE_PLUGINS = {**DirectoryReader.STORAGE_PLUGINS, 'mcap': _McapReader}


class _Reader(Reader):
    """rosbags' Reader with :class:`_McapReader` for MCAP."""

    STORAGE_PLUGINS = {**Reader.STORAGE_PLUGINS, 'dir': _DirectoryReader, '.mcap': _McapReader}


def stamp_ns(stamp: Any) -> int:
    """Return a ``builtin_interfaces/Time`` as integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


@dataclass(frozen=True)
class BagTopic:
    """One topic of an open bag: its name, message type, message count and connections."""

    name: str
    msgtype: str
    count: int
    connections: tuple[Connection, ...]


@dataclass(slots=True)
class Spectrum:
    """One decoded spectrum message.

    ``values`` is the displacement in m (DisplacementSpectrum) or a mapping of
    HubForceSpectrum field name to complex force in N (HubForceSpectrum); the
    measured total of validate's batch path has none (:class:`.batch.Measured`).
    Not frozen: a frozen dataclass takes 0.8 us to build against 0.18 us, and
    validate builds two a spectrum pair.
    """

    index: int
    timestamp_ns: int
    stamp_ns: int
    frame_id: str
    frequency_hz: np.ndarray
    values: Any

    @property
    def key(self) -> tuple[int, str]:
        """``(stamp_ns, frame_id)``: what pairs an input with its answer or measurement."""
        return self.stamp_ns, self.frame_id


def _describe(fields: dict[str, str], ours: dict[str, str]) -> str:
    """Say how a stored definition's leaves ``fields`` differ from ``ours`` (both path -> type)."""
    parts = [f'field {p} missing' for p in ours if p not in fields]
    parts += [f'field {p} is {fields[p]}, expected {t}' for p, t in ours.items() if p in fields and fields[p] != t]
    parts += [f'extra field {p}' for p in fields if p not in ours]
    text = '; '.join(parts[:4]) + (f'; and {len(parts) - 4} more differences' if len(parts) > 4 else '')
    return text or 'the fields are in another order'


def _list_topics(topics: dict[str, str], limit: int = 12) -> str:
    """Return the topics of a bag in one line: ordinary topics first, service-event topics only counted."""
    ordinary = sorted((t, m) for t, m in topics.items() if not t.endswith('/_service_event'))
    events = len(topics) - len(ordinary)
    text = ', '.join(f'{t} ({m})' for t, m in ordinary[:limit]) or 'none'
    if len(ordinary) > limit:
        text += f' and {len(ordinary) - limit} more'
    if events:
        text += f'; and {events} service-event topic{"s" if events > 1 else ""}'
    return text


class Bag:
    """A rosbag2 bag opened for reading (a context manager).

    Only the topics asked for with :meth:`topic` have their stored message
    definitions parsed (into a typestore of this bag); the others are listed
    but never decoded.

    Raises
    ------
    BagError
        On opening: the path is missing, not a bag, truncated or corrupt, or
        uses an unknown storage plugin or metadata version.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self._reader: Reader | None = None
        self._store: Typestore = get_typestore(Stores.EMPTY)
        self._layouts: dict[str, SpectrumLayout | None] = {}
        self._registered: set[str] = set()

    def __enter__(self) -> Bag:
        if not self.path.exists():
            raise BagError(f'bag {self.path}: no such file or directory')
        if self.path.is_dir() and not (self.path / 'metadata.yaml').is_file():
            raise BagError(f'bag {self.path}: not a rosbag2 bag (no metadata.yaml in the folder)')
        try:
            reader = _Reader(self.path)
            reader.open()
        except BagError:
            raise
        except KeyError as exc:
            if exc.args and isinstance(exc.args[0], str) and bag_storage(self.path) == 'sqlite3':
                # rosbags 0.11's sqlite3 reader looks every stored definition's encoding up while opening.
                raise BagError(f'bag {self.path}: cannot open: it stores a message definition of encoding '
                               f'{exc.args[0]!r}, which rosbags 0.11 cannot read from sqlite3 (Jazzy writes '
                               "'unknown' for service events of services with primitive fields only); record in "
                               'MCAP (-s mcap) or without service events (ros2 bag record --all-topics)') from None
            raise BagError(f'bag {self.path}: cannot open ({short_reason(exc)})') from None
        except Exception as exc:  # rosbags and sqlite3/mcap raise many kinds on a damaged bag
            raise BagError(f'bag {self.path}: cannot open ({short_reason(exc)})') from None
        self._reader = reader
        return self

    def __exit__(self, *exc: object) -> None:
        reader, self._reader = self._reader, None
        if reader is not None:
            with contextlib.suppress(Exception):
                reader.close()

    @property
    def reader(self) -> _Reader:
        """The open rosbags reader."""
        if self._reader is None:
            raise BagError(f'bag {self.path}: not open')
        return self._reader

    @property
    def storage_identifier(self) -> str:
        """The storage plugin of the bag: ``storage_identifier`` of ``metadata.yaml``, else the file's suffix."""
        return bag_storage(self.path)

    @property
    def topics(self) -> dict[str, str]:
        """Topic name -> message type."""
        return {c.topic: c.msgtype for c in self.reader.connections}

    def topic(self, name: str, allowed_types: Sequence[str]) -> BagTopic:
        """Return topic ``name``, checking it exists with one of ``allowed_types``, and register its definition.

        Raises
        ------
        BagError
            The topic is absent (the message lists the topics present), of
            another type, or its stored definition cannot be parsed or differs
            from this package's (the message names the field).
        """
        name = name if name.startswith('/') else '/' + name
        connections = tuple(c for c in self.reader.connections if c.topic == name)
        if not connections:
            raise BagError(f'bag {self.path}: topic {name} not found; topics in the bag: {_list_topics(self.topics)}')
        types = sorted({c.msgtype for c in connections})
        bad = [t for t in types if t not in allowed_types]
        if bad:
            raise BagError(f'bag {self.path}: topic {name} has type {", ".join(types)}; expected '
                           + ' or '.join(allowed_types))
        for c in connections:
            self._register(name, c)
        return BagTopic(name, types[0], sum(c.msgcount for c in connections), connections)

    def _register(self, topic: str, connection: Connection) -> None:
        """Parse the stored definition of ``connection`` (or take this package's) into the bag's typestore."""
        msgtype = connection.msgtype
        if msgtype in self._registered:
            return
        where = f'bag {self.path}: topic {topic}'
        ours = typestore()
        msgdef = connection.msgdef
        try:
            if msgdef.format == MessageDefinitionFormat.MSG and msgdef.data.strip():
                types = dict(_types_from_msg(msgdef.data, msgtype))
            elif msgdef.format == MessageDefinitionFormat.IDL and msgdef.data.strip():
                types = {}
                sep = '=' * 80 + '\n'
                if msgdef.data.startswith(f'{sep}IDL: '):
                    for part in msgdef.data.split(sep)[1:]:
                        types.update(get_types_from_idl(part.split('\n', 1)[1]))
                else:
                    types = get_types_from_idl(msgdef.data)
            else:
                types = None
        except Exception as exc:  # noqa: BLE001 - rosbags' parsers raise several kinds
            raise BagError(f'{where}: its stored definition of {msgtype} cannot be parsed '
                           f'({short_reason(exc)})') from None
        if types is None:                  # no stored definition: this package's typestore (Jazzy + ours)
            if msgtype not in ours.fielddefs:
                raise BagError(f'{where}: the bag stores no definition of {msgtype}, and it is not a known type')
            types = {k: v for k, v in ours.fielddefs.items()
                     if k == msgtype or k.startswith(('std_msgs/', 'builtin_interfaces/', 'tyre_wave_interfaces/'))}
        try:
            _register_types(self._store, types)
        except Exception as exc:  # noqa: BLE001 - a conflicting definition of a type already registered
            raise BagError(f'{where}: its definition of {msgtype} conflicts with another topic\'s '
                           f'({short_reason(exc)})') from None
        digest = connection.digest
        if digest and digest.startswith('RIHS01_'):
            try:
                have = self._store.hash_rihs01(msgtype)
            except Exception:  # noqa: BLE001 - rosbags cannot hash every definition; the hash is only a check
                have = digest
            if have != digest:
                raise BagError(f'{where}: the stored definition of {msgtype} does not match its stored type '
                               f'hash ({have} != {digest}); the bag is inconsistent')
        self._registered.add(msgtype)
        self._layouts[msgtype] = self._check_definition(where, msgtype)

    def _check_definition(self, where: str, msgtype: str) -> SpectrumLayout | None:
        """Compare the stored definition of one of this package's types with ours; return the fast layout or None.

        Raises
        ------
        BagError
            A field this package reads is missing or has another type.
        """
        if msgtype not in OUR_TYPES:
            return None
        ours = typestore()
        mine = dict(flat_fields(ours, msgtype))
        try:
            theirs = dict(flat_fields(self._store, msgtype))
        except Exception as exc:  # noqa: BLE001 - a dependency missing from the stored definition
            raise BagError(f'{where}: its stored definition of {msgtype} is incomplete ({short_reason(exc)})') from None
        if any(p not in theirs or theirs[p] != t for p, t in mine.items()):
            short = msgtype.rsplit('/', 1)[-1]
            raise BagError(f'{where}: its stored {short} definition differs from this package\'s: '
                           f'{_describe(theirs, mine)}; cannot read it')
        if flat_fields(self._store, msgtype) == flat_fields(ours, msgtype):
            layout = SpectrumLayout(ours, msgtype)
            return layout if layout.supported else None
        return None                         # extra fields: decoded by the typestore

    def layout(self, msgtype: str) -> SpectrumLayout | None:
        """Return the fast CDR layout of ``msgtype`` if its stored definition is this package's, else None."""
        return self._layouts.get(msgtype)

    @property
    def start_ns(self) -> int:
        """Record time of the first message, ns (0 for an empty bag)."""
        return self.reader.start_time if self.reader.message_count else 0

    def messages(self, topics: Sequence[BagTopic], start_ns: int | None = None,
                 stop_ns: int | None = None) -> Iterator[tuple[BagTopic, int, int, bytes]]:
        """Yield ``(topic, index on that topic, record time ns, serialized bytes)`` in record-time order.

        The index counts from 0 on each topic over the messages yielded.
        After a full read (no ``start_ns``/``stop_ns``) the count per topic is
        compared with the bag's own.

        Raises
        ------
        BagError
            The storage fails while reading (truncated or corrupt), or fewer
            messages can be read than the bag lists; the message names the bag,
            the topic and the index of the message being read.
        """
        by_conn = {c.id: t for t in topics for c in t.connections}
        conns = [c for t in topics for c in t.connections]
        counts = {t.name: 0 for t in topics}
        last = topics[0] if topics else None
        iterator = self.reader.messages(connections=conns, start=start_ns, stop=stop_ns)
        while True:
            try:
                connection, timestamp, raw = next(iterator)
            except StopIteration:
                if start_ns is None and stop_ns is None:
                    self._check_counts(topics, counts)
                return
            except Exception as exc:
                raise self._unreadable(last, counts, exc) from None
            topic = by_conn[connection.id]
            last = topic
            index = counts[topic.name]
            counts[topic.name] = index + 1
            yield topic, index, timestamp, raw

    def message_lists(self, topics: Sequence[BagTopic]) -> Iterator[list[tuple[BagTopic, int, int, Any]]]:
        """Yield every message of :meth:`messages` (the whole bag), in lists, in the same order and with its checks.

        A list per MCAP chunk when the bag is one MCAP file whose chunks follow
        each other in time (as rosbag2 writes them): three generator steps
        less per message than :meth:`messages`.  Otherwise lists of
        :data:`MESSAGE_LIST` messages of :meth:`messages`.

        Raises
        ------
        BagError
            As :meth:`messages`.
        """
        source = self._mcap_lists(topics)
        if source is None:
            yield from _lists(self.messages(topics))
            return
        lists, by_storage = source
        counts = {t.name: 0 for t in topics}
        last = topics[0] if topics else None
        while True:
            try:
                items = next(lists)
            except StopIteration:
                self._check_counts(topics, counts)
                return
            except Exception as exc:
                raise self._unreadable(last, counts, exc) from None
            out = []
            for connection, timestamp, raw in items:
                topic = by_storage[connection.id]
                index = counts[topic.name]
                counts[topic.name] = index + 1
                out.append((topic, index, timestamp, raw))
            last = out[-1][0]
            yield out

    def _mcap_lists(self, topics: Sequence[BagTopic]) -> tuple[Iterator[list[Any]], dict[int, BagTopic]] | None:
        """Return the chunk lists of the bag's one MCAP storage and its connection id -> topic, or None.

        The storage's connections are matched to the topics' as rosbags'
        ``DirectoryReader.messages`` matches them (topic, type, extension,
        digest); None for anything else (sqlite3, several files, messages
        compressed one by one).
        """
        storage = self.reader.storage
        if isinstance(storage, _DirectoryReader):
            if len(storage.storages) != 1 or storage.metadata.compression_mode == 'message':
                return None
            storage = storage.storages[0]
        if not isinstance(storage, _McapReader) or not storage.chunks:
            return None
        by_storage: dict[int, BagTopic] = {}
        for x in storage.connections:
            for t in topics:
                if any(y.topic == x.topic and y.msgtype == x.msgtype and y.ext == x.ext
                       and (not x.digest or not y.digest or y.digest == x.digest) for y in t.connections):
                    by_storage[x.id] = t
                    break
        wanted = [x for x in storage.connections if x.id in by_storage]
        return storage.message_lists(wanted), by_storage

    def _unreadable(self, last: BagTopic | None, counts: dict[str, int], exc: Exception) -> BagError:
        """Return the error of a read that failed after ``counts`` messages, the last one on topic ``last``."""
        where = f'topic {last.name} message {counts[last.name]}' if last else 'first message'
        return BagError(f'bag {self.path}: {where} (or later) cannot be read ({short_reason(exc)})')

    def _check_counts(self, topics: Sequence[BagTopic], counts: dict[str, int]) -> None:
        """After a full read, compare the messages read with the bag's own count (damage loses messages)."""
        for t in topics:
            if t.count and counts[t.name] != t.count:
                raise BagError(f'bag {self.path}: topic {t.name}: {counts[t.name]} messages could be read but the '
                               f'bag lists {t.count}; it is truncated or corrupt after message '
                               f'{max(counts[t.name] - 1, 0)}')

    def deserialize(self, raw: bytes, msgtype: str) -> Any:
        """Deserialize one CDR message with the bag's typestore; raise SpectrumError if it is garbled."""
        try:
            return self._store.deserialize_cdr(raw, msgtype)
        except Exception as exc:
            raise SpectrumError(f'cannot deserialize {msgtype} ({short_reason(exc)})') from None




@functools.lru_cache(maxsize=64)
def _shared_definition(msgtype: str) -> tuple[str, str]:
    """Return ``(message definition, RIHS01 hash)`` of ``msgtype`` in the shared typestore, as rosbags' writer."""
    store = typestore()
    return store.generate_msgdef(msgtype, ros_version=2)[0], store.hash_rihs01(msgtype)


@functools.lru_cache(maxsize=64)
def _types_from_msg(text: str, msgtype: str) -> dict[str, Any]:
    """Return rosbags' ``get_types_from_msg``, remembered: a campaign worker parses the same definitions again.

    Its parser takes about 7 ms for a spectrum's definition (with std_msgs/Header); the result is only read.
    """
    return get_types_from_msg(text, msgtype)


#: rosbags' generated classes of a set of definitions (by its repr): ``(fielddefs, classes)``.
_GENERATED: dict[str, tuple[dict[str, Any], dict[str, Any]]] = {}


def _register_types(store: Typestore, types: dict[str, Any]) -> None:
    """``store.register(types)``, generating each set of definitions' classes once per process.

    ``Typestore.register`` writes and runs the Python source of every type it is given, each time:
    1.6 ms for a spectrum's definition with its dependencies, twice for every bag a campaign worker
    validates.  Here a scratch store does that once per set of definitions, and its fields and classes
    go into ``store`` under ``register``'s own rule: a type already there must have the same fields
    (names compared in lower case), else :class:`rosbags.typesys.TypesysError`.
    """
    key = repr(sorted(types.items()))
    hit = _GENERATED.get(key)
    if hit is None:
        scratch = get_typestore(Stores.EMPTY)
        scratch.register(types)
        hit = (dict(scratch.fielddefs), dict(scratch.types))
        if len(_GENERATED) < 64:
            _GENERATED[key] = hit
    fielddefs, classes = hit
    for name, (_, fields) in fielddefs.items():
        have = store.fielddefs.get(name)
        if have and [(f[0].lower(), f[1]) for f in have[1]] != [(f[0].lower(), f[1]) for f in fields]:
            raise TypesysError(f'Type {name!r} is already present with different definition.')
    for name in fielddefs.keys() - store.fielddefs.keys():
        store.fielddefs[name] = fielddefs[name]
        store.types[name] = classes[name]


def bag_storage(path: str | os.PathLike[str]) -> str:
    """Return the storage plugin of a bag: ``storage_identifier`` in its ``metadata.yaml``, else the file suffix.

    A single storage file without ``metadata.yaml`` is ``mcap`` for ``.mcap``
    and ``sqlite3`` otherwise; a folder whose metadata cannot be read, or
    name a plugin this package cannot write, gives ``sqlite3``.
    """
    path = Path(path)
    if path.is_file():
        return 'mcap' if path.suffix == '.mcap' else 'sqlite3'
    try:
        with (path / 'metadata.yaml').open(encoding='utf-8') as fh:
            # libyaml's parser when PyYAML has it (the PyPI wheels and Debian's do): 0.3 ms, not 20 ms.
            info = yaml.load(fh, Loader=yaml_loader())['rosbag2_bagfile_information']  # noqa: S506 - a safe loader
        storage = str(info['storage_identifier'])
    except Exception:  # noqa: BLE001 - the reader reports a broken metadata.yaml when it opens the bag
        return 'sqlite3'
    return storage if storage in STORAGES else 'sqlite3'


def _decode_multiarray(msg: Any, timestamp_ns: int, index: int) -> Spectrum:
    data = float_array(msg.data)[int(msg.layout.data_offset):]
    dims = [int(d.size) for d in msg.layout.dim]
    if data.size % 3:
        raise SpectrumError(f'Float64MultiArray data has {data.size} values; expected 3 rows '
                            '(frequencies_hz, real, imag) of equal length')
    n = data.size // 3
    if dims and dims != [3, n]:
        raise SpectrumError(f'Float64MultiArray layout.dim sizes are {dims}; expected [3, {n}]')

    flat = SimpleNamespace(frequencies_hz=data[:n],
                           displacement_m=SimpleNamespace(real=data[n:2 * n], imag=data[2 * n:]))
    f, x = displacement_from_msg(flat)
    return Spectrum(index, timestamp_ns, timestamp_ns, '', f, x)


def _complex_if_valid(f: np.ndarray, re: np.ndarray, im: np.ndarray) -> np.ndarray | None:
    """Return ``re + j im`` if all frequencies lie in the model's range and all values are finite, else None.

    A few numpy calls; the same array
    :func:`~tyre_wave_ros.ros.conversions.displacement_from_msg` returns.  A grid
    with a 0 Hz bin (allowed: the static limit) or anything out of range goes
    to :func:`~tyre_wave_ros.ros.conversions.displacement_from_msg`, whose
    frequency rule is the library's (:func:`~tyre_wave_ros.model.quantities.validate_frequencies`).
    """
    if not (f.size and re.size == f.size and im.size == f.size and f.min() >= MIN_FREQUENCY_HZ
            and f.max() <= MAX_FREQUENCY_HZ):
        return None                # NaN fails both comparisons
    x = np.empty(f.size, complex)
    x.real = re
    x.imag = im
    return x if np.isfinite(x.view(float)).all() else None


def decode_displacement(bag: Bag, msgtype: str, raw: bytes, timestamp_ns: int, index: int) -> Spectrum:
    """Decode one DisplacementSpectrum (or Float64MultiArray in the documented layout).

    The arrays are numpy views of ``raw`` when the bag's definition is this
    package's and the CDR is little-endian (:mod:`.cdr`); otherwise the bag's
    typestore decodes the message.

    Raises
    ------
    SpectrumError
        The message cannot be deserialized, or its arrays are inconsistent
        (lengths, non-finite values, negative frequencies).
    """
    layout = bag.layout(msgtype)
    fast = layout.decode(raw) if layout is not None else None
    if fast is not None:
        sec, nanosec, frame_id, arrays = fast
        at = layout.position
        f, re, im = arrays[at['frequencies_hz']], arrays[at['displacement_m.real']], arrays[at['displacement_m.imag']]
        x = _complex_if_valid(f, re, im)
        if x is None:              # something is wrong: the library's checks say what, in its words
            f, x = displacement_from_msg(SimpleNamespace(frequencies_hz=f, displacement_m=SimpleNamespace(real=re,
                                                                                                          imag=im)))
        return Spectrum(index, timestamp_ns, sec * 1_000_000_000 + nanosec, frame_id, f, x)
    msg = bag.deserialize(raw, msgtype)
    if msgtype == FLOAT64_MULTI_ARRAY:
        return _decode_multiarray(msg, timestamp_ns, index)
    f, x = displacement_from_msg(msg)
    return Spectrum(index, timestamp_ns, stamp_ns(msg.header.stamp), msg.header.frame_id, f, x)


def decode_hub_force(bag: Bag, msgtype: str, raw: bytes, timestamp_ns: int, index: int) -> Spectrum:
    """Decode one HubForceSpectrum: ``values`` maps each field (``total_n``, ...) to a complex array.

    Raises
    ------
    SpectrumError
        Not deserializable, empty, or a component's length differs from
        ``frequencies_hz``.
    """
    msg = bag.deserialize(raw, msgtype)
    f, values = hub_force_from_msg(msg)
    if f.size == 0:
        raise SpectrumError('frequencies_hz is empty')
    return Spectrum(index, timestamp_ns, stamp_ns(msg.header.stamp), msg.header.frame_id, f, values)


def _check_total(total: np.ndarray) -> np.ndarray:
    if not float(np.abs(total.view(float)).max()) < 1e150:        # also rejects NaN
        i = int(np.argmax(~(np.abs(total) < 1e150)))
        raise SpectrumError(f'total_n[{i}] = {complex(total[i])!r}; forces must be finite (and below 1e150 N)')
    return total


def decode_measured_total(bag: Bag, msgtype: str, raw: bytes, timestamp_ns: int, index: int) -> Spectrum:
    """Decode a HubForceSpectrum for comparison: ``values`` is ``total_n`` only (complex, N).

    The other components are checked for their lengths but not converted (a
    measuring rig often knows only the total).  Numpy views of ``raw`` as in
    :func:`decode_displacement` when the definition is this package's.

    Raises
    ------
    SpectrumError
        Not deserializable, empty, a length differs from ``frequencies_hz``, or
        the total is not finite.
    """
    layout = bag.layout(msgtype)
    fast = layout.decode(raw) if layout is not None else None
    if fast is not None:
        sec, nanosec, frame_id, arrays = fast
        at = layout.position
        f = arrays[at['frequencies_hz']]
        if f.size == 0:
            raise SpectrumError('frequencies_hz is empty')
        for field, _ in HUB_FORCE_FIELDS:
            re, im = arrays[at[f'{field}.real']], arrays[at[f'{field}.imag']]
            if re.size != f.size or im.size != f.size:
                raise SpectrumError(f'{field} has {re.size} real and {im.size} imaginary values but '
                                    f'frequencies_hz has {f.size}; they must match')
        total = np.empty(f.size, complex)
        total.real = arrays[at['total_n.real']]
        total.imag = arrays[at['total_n.imag']]
        total = _check_total(total)
        return Spectrum(index, timestamp_ns, sec * 1_000_000_000 + nanosec, frame_id, f, total)
    msg = bag.deserialize(raw, msgtype)
    f = float_array(msg.frequencies_hz)
    if f.size == 0:
        raise SpectrumError('frequencies_hz is empty')
    for field, _ in HUB_FORCE_FIELDS:
        part = getattr(msg, field)
        if len(part.real) != f.size or len(part.imag) != f.size:
            raise SpectrumError(f'{field} has {len(part.real)} real and {len(part.imag)} imaginary values but '
                                f'frequencies_hz has {f.size}; they must match')
    total = _check_total(complex_from_msg(msg.total_n, 'total_n'))
    return Spectrum(index, timestamp_ns, stamp_ns(msg.header.stamp), msg.header.frame_id, f, total)


def _header(store: Typestore, stamp: int, frame_id: str) -> Any:
    t = store.types
    sec, nanosec = divmod(int(stamp), 1_000_000_000)
    return t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec),
                                    frame_id=frame_id)


def _complex(store: Typestore, values: np.ndarray) -> Any:
    values = np.asarray(values, dtype=complex)
    return store.types['tyre_wave_interfaces/msg/ComplexSpectrum'](
        real=np.ascontiguousarray(values.real), imag=np.ascontiguousarray(values.imag))


def displacement_message(stamp: int, frame_id: str, frequency_hz: np.ndarray, displacement_m: np.ndarray,
                         store: Typestore | None = None) -> Any:
    """Return a rosbags DisplacementSpectrum (stamp in ns since the epoch)."""
    store = store or typestore()
    return store.types[DISPLACEMENT_SPECTRUM](
        header=_header(store, stamp, frame_id), frequencies_hz=np.asarray(frequency_hz, dtype=float),
        displacement_m=_complex(store, displacement_m))


def hub_force_message(stamp: int, frame_id: str, spectrum: Any, store: Typestore | None = None) -> Any:
    """Return a rosbags HubForceSpectrum from a model ``HubForceSpectrum`` (stamp in ns since the epoch)."""
    store = store or typestore()
    parts = {field: _complex(store, getattr(spectrum, attr)) for field, attr in HUB_FORCE_COMPONENTS}
    return store.types[HUB_FORCE_SPECTRUM](
        header=_header(store, stamp, frame_id), frequencies_hz=np.asarray(spectrum.frequency_hz, dtype=float),
        **parts)


def _write_all(fd: int, pieces: list[bytes | bytearray | memoryview]) -> None:
    """Write ``pieces`` to ``fd`` in order with ``os.writev`` (at most 512 at a time), resuming short writes."""
    views = [memoryview(p).cast('B') for p in pieces]
    while views:
        done = os.writev(fd, views[:512])
        while views and done >= len(views[0]):
            done -= len(views[0])
            views.pop(0)
        if done:
            views[0] = views[0][done:]


class _McapWriter(McapStorageWriter):
    """rosbags' MCAP storage writer with one copy of each message instead of five.

    The record header and the data are written straight into the pending
    chunk, and the chunk record straight into the file (rosbags builds each
    record in a ``BytesIO`` of its own first).  Same records, same layout.
    The chunks of :meth:`write_batch` (validate's predictions: final outputs,
    as long as the recording) leave the page cache behind the writer
    (:class:`.drop_behind.DropBehind`, off with ``TYRE_WAVE_DROP_BEHIND=0``).
    Bags written a message at a time (example bags, the estimator's spectra)
    stay cached: they are inputs, usually read next, and a bag read from the
    disk is slower (docs/bags.md, "Fifth round").
    """

    _drop_behind: DropBehind | None = None
    _drop_behind_started = False

    def _dropper(self) -> DropBehind | None:
        if not self._drop_behind_started:
            self._drop_behind_started = True
            self._drop_behind = DropBehind.start(self.bio.fileno())
        return self._drop_behind

    def _stop_dropping(self) -> None:
        drop, self._drop_behind = self._drop_behind, None
        if drop is not None:
            drop.close()

    def close(self, version: int, metadata: str) -> None:
        """Write the summary and close the file (the drop-behind thread stopped first)."""
        self._stop_dropping()
        super().close(version, metadata)

    def abort(self) -> None:
        """Close without the summary (the drop-behind thread stopped first)."""
        self._stop_dropping()
        super().abort()

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        """Write one message record into the pending chunk."""
        self.message_start_time = min(timestamp, self.message_start_time)
        self.message_end_time = max(timestamp, self.message_end_time)
        self.channel_stats[connection.id] += 1
        chunk = self.chunk
        chunk.message_start_time = min(timestamp, chunk.message_start_time)
        chunk.message_end_time = max(timestamp, chunk.message_end_time)
        bio = chunk.bio
        chunk.msgs[connection.id].append((timestamp, bio.tell()))
        bio.write(struct.pack('<BQHIQQ', 0x05, 22 + len(data), connection.id, 0, timestamp, timestamp))
        bio.write(data)
        if bio.tell() > 2**20:
            self.close_chunk()

    def write_batch(self, connection: Connection, timestamps: Sequence[int],
                    data: Sequence[bytes | bytearray | memoryview]) -> None:
        """Write messages of one connection as chunks of about 1 MB, each message copied once (into the file).

        The records of a chunk are laid out first and written with one ``writev``.
        """
        if self.chunk.msgs:
            self.close_chunk()           # a pending chunk with messages goes first
        # Schema and channel records waiting in the pending chunk open the first chunk written here.
        prefix = bytes(self.chunk.bio.getbuffer())
        self.chunk = type(self.chunk)(2**63 - 1, 0, BytesIO(), defaultdict(list))
        cid = connection.id
        position = self.bio.tell()
        i = 0
        while i < len(data):
            j, size = i, len(prefix)
            while j < len(data) and (size < 2**20 or j == i):
                size += 31 + len(data[j])
                j += 1
            times = timestamps[i:j]
            t0, t1 = min(times), max(times)
            self.message_start_time = min(t0, self.message_start_time)
            self.message_end_time = max(t1, self.message_end_time)
            self.channel_stats[cid] += j - i
            head = struct.pack('<QQQI', t0, t1, size, 0) + struct.pack('<I', 0) + struct.pack('<Q', size)
            chunk_start = position
            pieces: list[bytes | bytearray | memoryview] = [struct.pack('<BQ', 0x06, len(head) + size) + head + prefix]
            entries = []
            offset = len(prefix)
            prefix = b''
            for t, d in zip(times, data[i:j], strict=True):
                entries.append(struct.pack('<QQ', t, offset))
                pieces.append(struct.pack('<BQHIQQ', 0x05, 22 + len(d), cid, 0, t, t))
                pieces.append(d)
                offset += 31 + len(d)
            chunk_end = chunk_start + 9 + len(head) + size
            index = b''.join(entries)
            pieces.append(struct.pack('<BQHI', 0x07, 6 + len(index), cid, len(index)) + index)
            position = chunk_end + 15 + len(index)
            record = BytesIO()
            record.write(struct.pack('<QQQQ', t0, t1, chunk_start, chunk_end - chunk_start))
            record.write(struct.pack('<I', 10) + struct.pack('<HQ', cid, chunk_end))
            record.write(struct.pack('<Q', position - chunk_end) + struct.pack('<I', 0))
            record.write(struct.pack('<QQ', size, size))
            self.chunks.append(record)
            self.bio.flush()
            _write_all(self.bio.fileno(), pieces)
            drop = self._dropper()
            if drop is not None:
                drop.written(chunk_start, position - chunk_start)
            i = j
        self.bio.seek(0, os.SEEK_END)          # the buffered writer's position after the writes past it
        if self.bio.tell() != position:        # pragma: no cover - a short write raises before
            raise OSError(f'MCAP file is {self.bio.tell()} bytes long; {position} were laid out')

    def close_chunk(self) -> None:
        """Write the pending chunk, its message indexes and keep its chunk index (as rosbags, fewer copies)."""
        chunk = self.chunk
        body = chunk.bio.getbuffer()
        size = len(body)
        compressed = self.compressor(bytes(body)) if self.compression else body
        compressed_size = len(compressed)
        name = self.compression.encode()
        head = struct.pack('<QQQI', chunk.message_start_time, chunk.message_end_time, size, 0)
        head += struct.pack('<I', len(name)) + name + struct.pack('<Q', compressed_size)
        chunk_start = self.bio.tell()
        self.bio.write(struct.pack('<BQ', 0x06, len(head) + compressed_size) + head)
        self.bio.write(compressed)
        del body, compressed                  # release the chunk's buffer before it is replaced
        chunk_end = self.bio.tell()
        offsets = []
        for cid, msgs in chunk.msgs.items():
            offsets.append((cid, self.bio.tell()))
            entries = b''.join(struct.pack('<QQ', ts, off) for ts, off in msgs)
            self.bio.write(struct.pack('<BQHI', 0x07, 6 + len(entries), cid, len(entries)) + entries)
        index = BytesIO()
        index.write(struct.pack('<QQQQ', chunk.message_start_time, chunk.message_end_time, chunk_start,
                                chunk_end - chunk_start))
        index.write(struct.pack('<I', len(offsets) * 10) + b''.join(struct.pack('<HQ', c, o) for c, o in offsets))
        index.write(struct.pack('<Q', self.bio.tell() - chunk_end) + struct.pack('<I', len(name)) + name)
        index.write(struct.pack('<QQ', compressed_size, size))
        self.chunks.append(index)
        self.chunk = type(chunk)(2**63 - 1, 0, BytesIO(), defaultdict(list))


class BagWriter(Writer):
    """rosbags' Writer, writing what Jazzy's rosbag2 writes: ``ros_distro: jazzy``, batched writes.

    MCAP goes through :class:`_McapWriter` (fewer copies of each message).

    * ``ros_distro`` is ``jazzy`` in ``metadata.yaml``, in the metadata
      stored in the storage file, and (sqlite3) in its ``schema`` table;
    * :meth:`add_connection` gives each topic :func:`node_qos` as its
      ``offered_qos_profiles`` unless told otherwise;
    * :meth:`write_many` stores many messages of one connection in one call
      (one ``executemany`` for sqlite3; chunks of about 1 MB written straight
      into the MCAP file);
    * sqlite3 is written without a rollback journal (``journal_mode=OFF``,
      ``synchronous=OFF``): the bag is written under a temporary name by
      :func:`atomic_bag_writer` and is never used if the run dies.
    """

    STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: _McapWriter}

    def open(self) -> None:
        """Open for writing (see the class docstring for the sqlite3 settings)."""
        super().open()
        conn = getattr(self.storage, 'conn', None)
        if conn is not None:             # sqlite3
            conn.execute('PRAGMA journal_mode=OFF')
            conn.execute('PRAGMA synchronous=OFF')
            conn.execute('UPDATE schema SET ros_distro = ?', (ROS_DISTRO,))

    def add_connection(self, topic: str, msgtype: str, *, offered_qos_profiles: Sequence[Qos] | None = None,
                       **kwargs: Any) -> Connection:
        """Add a topic; ``offered_qos_profiles`` defaults to ``[node_qos()]``.

        With the package's shared :func:`.typestore.typestore` (and no ``msgdef``), its definition and
        hash are computed once per type and process (rosbags would take 1-2 ms each time).
        """
        profiles = [node_qos()] if offered_qos_profiles is None else list(offered_qos_profiles)
        if kwargs.get('typestore') is typestore() and kwargs.get('msgdef') is None and kwargs.get('rihs01') is None:
            kwargs['msgdef'], kwargs['rihs01'] = _shared_definition(msgtype)
        return super().add_connection(topic, msgtype, offered_qos_profiles=profiles, **kwargs)

    def write_many(self, connection: Connection, timestamps: Sequence[int], data: Sequence[bytes | bytearray]) -> None:
        """Write ``data[i]`` at ``timestamps[i]`` (ns) on ``connection``; as many :meth:`write` calls, faster."""
        if not timestamps:
            return
        cursor = getattr(self.storage, 'cursor', None)
        batch = getattr(self.storage, 'write_batch', None)
        if (cursor is None and batch is None) or connection not in self.connections \
                or self.compression_mode.name != 'NONE':
            for t, d in zip(timestamps, data, strict=True):
                self.write(connection, t, d)
            return
        if batch is not None:
            batch(connection, list(timestamps), list(data))
        else:
            cursor.executemany('INSERT INTO messages (topic_id, timestamp, data) VALUES(?, ?, ?)',
                               [(connection.id, t, d) for t, d in zip(timestamps, data, strict=True)])
        self.counts[connection.id] += len(timestamps)
        self.min_timestamp = min(self.min_timestamp, min(timestamps))
        self.max_timestamp = max(self.max_timestamp, max(timestamps))

    def close(self) -> None:
        """Close the storage and write ``metadata.yaml``, saying ``ros_distro: jazzy``."""
        storage = self.storage
        if storage is not None:
            close_storage = storage.close

            def close(version: int, metadata: str) -> None:
                close_storage(version, metadata.replace('ros_distro: rosbags', f'ros_distro: {ROS_DISTRO}'))

            storage.close = close
        super().close()
        text = self.metapath.read_text(encoding='utf-8')
        fixed = text.replace('ros_distro: rosbags', f'ros_distro: {ROS_DISTRO}')
        if fixed != text:
            tmp = self.metapath.with_suffix('.yaml.tmp')
            tmp.write_text(fixed, encoding='utf-8')
            tmp.replace(self.metapath)


@contextlib.contextmanager
def atomic_bag_writer(path: str | os.PathLike[str], storage: str = 'sqlite3',
                      overwrite: bool = False) -> Iterator[BagWriter]:
    """Yield an open rosbags Writer whose bag appears at ``path`` only once it is complete.

    The bag is written as ``<parent>/.<name>.partial-XXXX/<name>`` and renamed
    to ``path`` after the writer closed successfully; on any error the partial
    bag is deleted.  A run killed outright leaves only the hidden
    ``.partial`` folder, never a bag at ``path``.

    Raises
    ------
    BagError
        ``path`` exists (and not ``overwrite``), the storage is unknown, or the
        folder cannot be written.
    """
    path = Path(path)
    if storage not in STORAGES:
        raise BagError(f'bag {path}: unknown storage {storage!r}; expected one of {", ".join(STORAGES)}')
    if path.exists() and not overwrite:
        raise BagError(f'bag {path}: exists already; choose another name or remove it')
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp_dir = Path(tempfile.mkdtemp(prefix=f'.{path.name}.partial-', dir=path.parent))
    except OSError as exc:
        raise BagError(f'bag {path}: cannot create it ({exc.strerror or exc})') from None
    writer = BagWriter(tmp_dir / path.name, version=BAG_VERSION, storage_plugin=STORAGES[storage])
    try:
        writer.open()
        yield writer
        writer.close()
        if path.exists():  # overwrite: move the old bag aside first, delete it after the rename
            old = tmp_dir / '.old'
            path.rename(old)
        (tmp_dir / path.name).rename(path)
    except BaseException:
        with contextlib.suppress(Exception):
            writer.abort()
        raise
    finally:
        shutil.rmtree(tmp_dir, ignore_errors=True)
