"""The fast MCAP path: rosbags' MCAP storage reader yielding each message as a view of its chunk.

:class:`FastMcapReader` is the ``mcap`` storage plugin of the rosbags reader
behind :class:`.reader.Bag`: it parses the chunk and message records itself,
yields each message as a ``memoryview`` of its chunk (a read-only memory map
of the file for uncompressed chunks) and, with
:meth:`FastMcapReader.chunk_lists`, hands out a whole chunk at a time.
Importing this module also lets rosbags open MCAP files whose schemas have an
encoding it does not know (:func:`tolerate_unknown_mcap_encodings`).
"""

from __future__ import annotations

import binascii
import heapq
import itertools
import mmap
import operator
import os
import struct
from collections.abc import Iterator
from typing import Any

from rosbags.interfaces import Connection, MessageDefinition, MessageDefinitionFormat
from rosbags.rosbag2.errors import ReaderError as McapReaderError
from rosbags.rosbag2.storage_mcap import McapReader as McapStorageReader
from rosbags.rosbag2.storage_mcap import Msg as McapMsg
from rosbags.rosbag2.storage_mcap import decompress as mcap_decompress
from rosbags.rosbag2.storage_mcap import read_exact as mcap_read_exact

__all__ = ['FastMcapReader', 'tolerate_unknown_mcap_encodings']

#: The schema encodings rosbags' MCAP reader understands (rosbag2 also writes ``unknown``).
_MCAP_ENCODINGS = frozenset({'ros2msg', 'ros2idl', 'omgidl', ''})


def tolerate_unknown_mcap_encodings() -> None:
    """Let rosbags open MCAP files whose schemas have an encoding it does not know (Jazzy's ``unknown``).

    rosbags 0.11 looks every schema encoding up while opening the file and
    fails on ``unknown``, which Jazzy's rosbag2 writes for service-event
    topics of services with primitive fields only.  Such a schema is read as
    "no stored definition"; only the selected topics' definitions are used.
    Called once when this module is imported; calling it again changes nothing.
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


tolerate_unknown_mcap_encodings()


class FastMcapReader(McapStorageReader):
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

    def chunk_lists(self, connections: Any) -> Iterator[list[tuple[Any, int, Any]]] | None:
        """Return the messages of :meth:`messages` (all times) as one list per chunk, or None.

        One list per chunk when the chunks lie in the file in the summary's
        order and each ends no later than the next one begins, as rosbag2 and
        rosbags write them: then the merge of :meth:`messages` is that
        concatenation (a tie in record time goes to the chunk earlier in the
        file there too).  None otherwise: the caller then takes the merge of
        :meth:`messages`.
        """
        channel_map = {conn.id: conn for conn in connections}
        chunks = [x for x in self.chunks if any(x.channel_count.get(cid, 0) for cid in channel_map)]
        if any(a.message_end_time > b.message_start_time or a.chunk_start_offset > b.chunk_start_offset
               for a, b in itertools.pairwise(chunks)):
            return None
        return self._chunk_lists(chunks, channel_map)

    def _chunk_lists(self, chunks: list[Any], channel_map: dict[int, Connection]) -> Iterator[list[Any]]:
        mapped = self._file_view()
        for chunk in chunks:
            records = _chunk_records(chunk, channel_map, chunk.message_start_time, chunk.message_end_time + 1,
                                     self.bio, mapped)
            if records:
                yield [(connection, timestamp, data) for timestamp, _, connection, data in records]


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
    """Return the chunk's messages in ``[start, stop)`` of the channels of ``channel_map``, sorted by record time.

    Each is ``(record time ns, the chunk's offset in the file, connection, data)``, ``data`` a memoryview
    of the chunk's records (of ``mapped``, the file's memory map, when the chunk is stored uncompressed);
    the chunk's CRC is checked when it has one.

    Raises
    ------
    rosbags.rosbag2.errors.ReaderError
        A record exceeds its chunk, a message record is too short, the chunk's size or checksum does not
        match, or the file became shorter since it was mapped.
    """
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

