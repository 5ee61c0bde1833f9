"""Writing rosbag2 bags as Jazzy's rosbag2 writes them, with batched writes and atomic completion.

* :class:`BagWriter` is rosbags' ``Writer`` with ``ros_distro: jazzy`` in
  the metadata, each topic's ``offered_qos_profiles`` (:func:`node_qos`) as
  Jazzy's rosbag2 writes them, and :meth:`BagWriter.write_many` storing many
  messages of one connection at once; MCAP goes through rosbags' MCAP storage
  writer with one copy of each message and, for batched outputs, the page
  cache dropped behind (:mod:`.drop_behind`).
* :func:`atomic_bag_writer` writes a new bag under a temporary name and renames
  it only when complete, so an interrupted run never leaves a bag that looks
  finished.
"""

from __future__ import annotations

import contextlib
import os
import struct
from collections import defaultdict
from collections.abc import Iterator, Sequence
from io import BytesIO
from pathlib import Path
from typing import Any

from rosbags.interfaces import (
    Connection,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.storage_mcap import McapWriter as McapStorageWriter

from ..core.outputs import WRITE_ERRORS, Staging, write_failed
from .drop_behind import DropBehind
from .errors import BagError
from .typestore import shared_definition, typestore

__all__ = [
    'BAG_VERSION',
    'NODE_QOS_DEPTH',
    'ROS_DISTRO',
    'STORAGES',
    'BagWriter',
    'atomic_bag_writer',
    'node_qos',
    'write_all',
]

#: rosbag2 metadata version written (the one ROS 2 Jazzy's rosbag2 writes).
BAG_VERSION = 9

#: ``--storage`` choices and their rosbags plugins.
STORAGES = {'sqlite3': StoragePlugin.SQLITE3, 'mcap': StoragePlugin.MCAP}

#: ``ros_distro`` written into the metadata of every bag of this package.
ROS_DISTRO = 'jazzy'

#: History depth of the node's topics (its ``qos_depth`` parameter's default) and of ``replay``'s endpoints.
NODE_QOS_DEPTH = 1000

#: RMW_DURATION_INFINITE (2**63 - 1 ns) as rosbag2 writes it: what rmw reports for an unset deadline or lifespan.
_INFINITE = QosTime(9223372036, 854775807)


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


def write_all(fd: int, pieces: list[bytes | bytearray | memoryview]) -> None:
    """Write ``pieces`` to ``fd`` in order with ``os.writev`` (at most 512 at a time), resuming short writes.

    The MCAP storage writer behind :meth:`BagWriter.write_many` lays a chunk's records out as ``pieces``
    and writes them with this, so each message is copied once, into the file.
    """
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
    stay cached: they are inputs, usually read next, and reading a bag from
    the disk is slower than from the page cache (docs/bags.md).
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
            write_all(self.bio.fileno(), pieces)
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
        hash are computed once per type and process (:func:`.typestore.shared_definition`; rosbags would
        compute them again for every connection).
        """
        profiles = [node_qos()] if offered_qos_profiles is None else list(offered_qos_profiles)
        if kwargs.get('typestore') is typestore() and kwargs.get('msgdef') is None and kwargs.get('rihs01') is None:
            kwargs['msgdef'], kwargs['rihs01'] = shared_definition(msgtype)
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
    to ``path`` after the writer closed successfully; on any error (SIGTERM
    and Ctrl-C too) the partial bag, and the parent folders made for it, are
    deleted.  A run killed outright leaves only the hidden ``.partial``
    folder, never a bag at ``path``.

    Raises
    ------
    BagError
        ``path`` exists (and not ``overwrite``), the storage is unknown, or the
        folder cannot be created.
    tyre_wave_ros.core.outputs.OutputWriteError
        A write failed (full disk, file-size limit, I/O error, read-only file
        system): one line, and nothing is left at ``path``.
    """
    path = Path(path)
    if storage not in STORAGES:
        raise BagError(f'bag {path}: unknown storage {storage!r}; expected one of {", ".join(STORAGES)}')
    if path.exists() and not overwrite:
        raise BagError(f'bag {path}: exists already; choose another name or remove it')
    staging = Staging(path.parent, path.name)
    try:
        staging.create()
    except OSError as exc:
        staging.cleanup()
        raise BagError(f'bag {path}: cannot create it ({exc.strerror or exc})') from None
    writer = BagWriter(staging.path / path.name, version=BAG_VERSION, storage_plugin=STORAGES[storage])
    try:
        writer.open()
        yield writer
        writer.close()
        staging.commit([path.name])     # overwrite: the old bag is moved into the hidden folder, deleted with it
    except WRITE_ERRORS as exc:
        with contextlib.suppress(Exception):
            writer.abort()
        raise write_failed(exc, path.parent, f'the bag {path.name}') from None
    except BaseException:
        with contextlib.suppress(Exception):
            writer.abort()
        raise
    finally:
        staging.cleanup()
