"""Reading rosbag2 bags with rosbags (no ROS graph, no rclpy): :class:`Bag` and its topics.

:class:`Bag` opens a rosbag2 bag (a directory with ``metadata.yaml``, or a
single ``.db3`` / ``.mcap`` file) with rosbags' ``Reader``, MCAP through
:class:`.mcap_fast.FastMcapReader`.  Only the definitions of the topics
selected with :meth:`Bag.topic` are parsed and registered (a recording of
``ros2 bag record -a`` also holds service-event topics whose stored
definitions rosbags cannot parse: a ``SRV:`` block in ``ros2msg``, or encoding
``unknown``); a topic without a stored definition uses
:func:`.typestore.typestore`.  A stored definition of this package's messages
that lacks a field or types it differently is refused, naming the field; one
that lacks only the optional trailing fields added since (:data:`OPTIONAL_FIELDS`,
the uncertainty band of ``HubForcePsd``) is read, its messages without them.
Every failure of the storage (missing, truncated or corrupt file, unknown
storage plugin) becomes a :class:`.BagError` naming the bag, and while reading
also the topic and the message index.  Decoding the messages read is
:mod:`.messages`' job.
"""

from __future__ import annotations

import contextlib
import itertools
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from rosbags.interfaces import Connection, MessageDefinitionFormat
from rosbags.rosbag2 import Reader
from rosbags.rosbag2.reader import DirectoryReader
from rosbags.typesys import Stores, get_types_from_idl, get_typestore
from rosbags.typesys.store import Typestore

from ..core.errors import short_reason
from ..core.safe_files import file_kind, yaml_loader
from ..ros.conversions import SpectrumError
from ..ros.psd_conversions import HUB_FORCE_PSD_BAND_FIELDS
from .cdr import SpectrumLayout, flat_fields
from .errors import BagError
from .mcap_fast import FastMcapReader
from .typestore import (
    COMPLEX_SPECTRUM,
    DISPLACEMENT_PSD,
    DISPLACEMENT_SPECTRUM,
    HUB_FORCE_PSD,
    HUB_FORCE_SPECTRUM,
    register_types,
    types_from_msg,
    typestore,
)
from .writer import STORAGES

__all__ = ['CHECKED_TYPES', 'MESSAGE_LIST', 'OPTIONAL_FIELDS', 'OUR_TYPES', 'Bag', 'BagTopic', 'bag_storage',
           'topic_holds']

#: The messages whose stored definitions are compared with this package's (the fast decoder relies on them).
OUR_TYPES = (DISPLACEMENT_SPECTRUM, HUB_FORCE_SPECTRUM, COMPLEX_SPECTRUM)
#: Further messages whose stored definitions must have the fields this package reads (decoded by the typestore).
CHECKED_TYPES = (DISPLACEMENT_PSD, HUB_FORCE_PSD)
#: Trailing fields added to a message after bags were recorded with it: a stored definition may lack all of them
#: (a bag recorded before), and a message of it then has none of them.
OPTIONAL_FIELDS: dict[str, tuple[str, ...]] = {HUB_FORCE_PSD: HUB_FORCE_PSD_BAND_FIELDS}

#: Messages per list of :meth:`Bag.message_lists` where not one per MCAP chunk.
MESSAGE_LIST = 256


def _lists(items: Iterator[Any], size: int = MESSAGE_LIST) -> Iterator[list[Any]]:
    """Yield ``items`` in lists of ``size`` (the last one shorter)."""
    while True:
        chunk = list(itertools.islice(items, size))
        if not chunk:
            return
        yield chunk


class _DirectoryReader(DirectoryReader):
    STORAGE_PLUGINS = {**DirectoryReader.STORAGE_PLUGINS, 'mcap': FastMcapReader}


class _Reader(Reader):
    """rosbags' Reader with :class:`.mcap_fast.FastMcapReader` for MCAP."""

    STORAGE_PLUGINS = {**Reader.STORAGE_PLUGINS, 'dir': _DirectoryReader, '.mcap': FastMcapReader}


@dataclass(frozen=True)
class BagTopic:
    """One topic of an open bag: its name, message type, message count and connections."""

    name: str
    msgtype: str
    count: int
    connections: tuple[Connection, ...]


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
        if not (self.path.is_dir() or self.path.is_file()):      # opening a FIFO would wait for a writer
            raise BagError(f'bag {self.path}: {file_kind(self.path.stat().st_mode)}, not a bag; refused')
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
                types = dict(types_from_msg(msgdef.data, msgtype))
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
            register_types(self._store, types)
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

        A definition lacking all the :data:`OPTIONAL_FIELDS` of its type (an older one) is accepted.

        Raises
        ------
        BagError
            A field this package reads is missing or has another type.
        """
        if msgtype not in OUR_TYPES + CHECKED_TYPES:
            return None
        ours = typestore()
        mine = dict(flat_fields(ours, msgtype))
        try:
            theirs = dict(flat_fields(self._store, msgtype))
        except Exception as exc:  # noqa: BLE001 - a dependency missing from the stored definition
            raise BagError(f'{where}: its stored definition of {msgtype} is incomplete ({short_reason(exc)})') from None
        optional = OPTIONAL_FIELDS.get(msgtype, ())
        if optional and not any(p in theirs for p in optional):
            mine = {p: t for p, t in mine.items() if p not in optional}     # recorded before they were added
        if any(p not in theirs or theirs[p] != t for p, t in mine.items()):
            short = msgtype.rsplit('/', 1)[-1]
            raise BagError(f'{where}: its stored {short} definition differs from this package\'s: '
                           f'{_describe(theirs, mine)}; cannot read it')
        if msgtype not in OUR_TYPES:
            return None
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
        compressed one by one, chunks that overlap in time or lie out of order).
        """
        storage = self.reader.storage
        if isinstance(storage, _DirectoryReader):
            if len(storage.storages) != 1 or storage.metadata.compression_mode == 'message':
                return None
            storage = storage.storages[0]
        if not isinstance(storage, FastMcapReader) or not storage.chunks:
            return None
        by_storage: dict[int, BagTopic] = {}
        for x in storage.connections:
            for t in topics:
                if any(y.topic == x.topic and y.msgtype == x.msgtype and y.ext == x.ext
                       and (not x.digest or not y.digest or y.digest == x.digest) for y in t.connections):
                    by_storage[x.id] = t
                    break
        wanted = [x for x in storage.connections if x.id in by_storage]
        lists = storage.chunk_lists(wanted)
        return None if lists is None else (lists, by_storage)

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


def topic_holds(bag_path: str | os.PathLike[str], topic: str, msgtype: str) -> bool:
    """Whether ``topic`` (``/`` added if missing) of the bag holds ``msgtype``; False if the bag cannot be read."""
    try:
        with Bag(bag_path) as bag:
            return bag.topics.get(topic if topic.startswith('/') else '/' + topic) == msgtype
    except BagError:
        return False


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
            # libyaml's parser when PyYAML has it (the PyPI wheels and Debian's do): far faster than pure Python.
            info = yaml.load(fh, Loader=yaml_loader())['rosbag2_bagfile_information']  # noqa: S506 - a safe loader
        storage = str(info['storage_identifier'])
    except Exception:  # noqa: BLE001 - the reader reports a broken metadata.yaml when it opens the bag
        return 'sqlite3'
    return storage if storage in STORAGES else 'sqlite3'

