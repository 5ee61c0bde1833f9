"""Reading and writing rosbag2 bags of spectra with rosbags (no ROS graph, no rclpy).

* :class:`Bag` opens a rosbag2 bag (a directory with ``metadata.yaml``, or a
  single ``.db3`` / ``.mcap`` file) with rosbags' ``AnyReader``: type
  definitions stored in the bag are used; a bag without them falls back to
  :func:`.typestore.typestore`.  Every failure of the storage (missing,
  truncated or corrupt file, unknown storage plugin) becomes a
  :class:`.BagError` naming the bag, and while reading also the topic and the
  message index.
* :func:`decode_displacement` and :func:`decode_hub_force` turn one serialized
  message into arrays, reusing :mod:`tyre_wave_ros.conversions`; a malformed
  message raises :class:`~tyre_wave_ros.conversions.SpectrumError`, which the
  tools count and skip (or, with ``--strict``, report).
* :func:`atomic_bag_writer` writes a new bag under a temporary name and renames
  it only when complete, so an interrupted run never leaves a bag that looks
  finished.

``std_msgs/msg/Float64MultiArray`` layout accepted for displacement spectra
(rigs that cannot use custom types): ``data`` holds ``3 n`` values, row-major
rows ``[frequencies_hz (Hz), displacement real (m), displacement imag (m)]``,
from ``layout.data_offset``; ``layout.dim``, if given, is ``[3, n]``.  The
message has no header, so the bag's record time is the stamp and the frame id
is empty.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Connection
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys.store import Typestore

from ..conversions import (
    HUB_FORCE_FIELDS,
    SpectrumError,
    complex_from_msg,
    displacement_from_msg,
    float_array,
    hub_force_from_msg,
)
from .errors import BagError
from .typestore import DISPLACEMENT_SPECTRUM, FLOAT64_MULTI_ARRAY, HUB_FORCE_SPECTRUM, typestore

__all__ = [
    'BAG_VERSION',
    'HUB_FORCE_COMPONENTS',
    'STORAGES',
    'Bag',
    'BagTopic',
    'Spectrum',
    'atomic_bag_writer',
    'decode_displacement',
    'decode_hub_force',
    'decode_measured_total',
    'displacement_message',
    'hub_force_message',
    'stamp_ns',
]

#: rosbag2 metadata version written (the one ROS 2 Jazzy's rosbag2 writes).
BAG_VERSION = 9

#: ``--storage`` choices and their rosbags plugins.
STORAGES = {'sqlite3': StoragePlugin.SQLITE3, 'mcap': StoragePlugin.MCAP}

#: HubForceSpectrum fields and the matching attributes of the model's HubForceSpectrum (from conversions).
HUB_FORCE_COMPONENTS = HUB_FORCE_FIELDS

DISPLACEMENT_TYPES = (DISPLACEMENT_SPECTRUM, FLOAT64_MULTI_ARRAY)


def _short(exc: BaseException) -> str:
    text = ' '.join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 300 else text[:297] + '...'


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


@dataclass(frozen=True)
class Spectrum:
    """One decoded spectrum message.

    ``values`` is the displacement in m (DisplacementSpectrum) or a mapping of
    HubForceSpectrum field name to complex force in N (HubForceSpectrum).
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


class Bag:
    """A rosbag2 bag opened for reading (a context manager).

    Raises
    ------
    BagError
        On opening: the path is missing, not a bag, truncated or corrupt, or
        uses an unknown storage plugin or metadata version.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self._reader: AnyReader | None = None

    def __enter__(self) -> Bag:
        if not self.path.exists():
            raise BagError(f'bag {self.path}: no such file or directory')
        if self.path.is_dir() and not (self.path / 'metadata.yaml').is_file():
            raise BagError(f'bag {self.path}: not a rosbag2 bag (no metadata.yaml in the folder)')
        try:
            reader = AnyReader([self.path], default_typestore=typestore())
            reader.open()
        except BagError:
            raise
        except Exception as exc:  # rosbags and sqlite3/mcap raise many kinds on a damaged bag
            raise BagError(f'bag {self.path}: cannot open ({_short(exc)})') from None
        self._reader = reader
        self._add_missing_types()
        return self

    def __exit__(self, *exc: object) -> None:
        reader, self._reader = self._reader, None
        if reader is not None:
            with contextlib.suppress(Exception):
                reader.close()

    @property
    def reader(self) -> AnyReader:
        """The open rosbags reader."""
        if self._reader is None:
            raise BagError(f'bag {self.path}: not open')
        return self._reader

    def _add_missing_types(self) -> None:
        """Let connections without a stored definition use this project's (a partly described bag)."""
        store = self.reader.typestore
        ours = typestore()
        missing = {c.msgtype for c in self.reader.connections if c.msgtype not in store.fielddefs}
        wanted: dict[str, Any] = {}
        for name in missing:
            if name in ours.fielddefs:
                wanted[name] = ours.fielddefs[name]
        if wanted:
            # Register the dependencies too (register() ignores identical ones).
            for name in list(ours.fielddefs):
                if name.startswith(('std_msgs/', 'builtin_interfaces/', 'tyre_wave_interfaces/')):
                    wanted.setdefault(name, ours.fielddefs[name])
            with contextlib.suppress(Exception):
                store.register(wanted)

    @property
    def topics(self) -> dict[str, str]:
        """Topic name -> message type."""
        return {c.topic: c.msgtype for c in self.reader.connections}

    def topic(self, name: str, allowed_types: Sequence[str]) -> BagTopic:
        """Return topic ``name``, checking it exists with one of ``allowed_types``.

        Raises
        ------
        BagError
            The topic is absent (the message lists the topics present) or of
            another type.
        """
        name = name if name.startswith('/') else '/' + name
        connections = tuple(c for c in self.reader.connections if c.topic == name)
        if not connections:
            present = ', '.join(f'{t} ({m})' for t, m in sorted(self.topics.items())) or 'none'
            raise BagError(f'bag {self.path}: topic {name} not found; topics in the bag: {present}')
        types = sorted({c.msgtype for c in connections})
        bad = [t for t in types if t not in allowed_types]
        if bad:
            raise BagError(f'bag {self.path}: topic {name} has type {", ".join(types)}; expected '
                           + ' or '.join(allowed_types))
        return BagTopic(name, types[0], sum(c.msgcount for c in connections), connections)

    @property
    def start_ns(self) -> int:
        """Record time of the first message, ns (0 for an empty bag)."""
        return self.reader.start_time if self.reader.message_count else 0

    def messages(self, topics: Sequence[BagTopic], start_ns: int | None = None,
                 stop_ns: int | None = None) -> Iterator[tuple[BagTopic, int, int, bytes]]:
        """Yield ``(topic, index on that topic, record time ns, serialized bytes)`` in record-time order.

        The index counts from 0 on each topic over the messages yielded.

        Raises
        ------
        BagError
            The storage fails while reading (truncated or corrupt); the message
            names the bag, the topic and the index of the message being read.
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
                where = f'topic {last.name} message {counts[last.name]}' if last else 'first message'
                raise BagError(f'bag {self.path}: {where} (or later) cannot be read ({_short(exc)})') from None
            topic = by_conn[connection.id]
            last = topic
            index = counts[topic.name]
            counts[topic.name] = index + 1
            yield topic, index, timestamp, raw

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
            return self.reader.typestore.deserialize_cdr(raw, msgtype)
        except Exception as exc:
            raise SpectrumError(f'cannot deserialize {msgtype} ({_short(exc)})') from None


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


def decode_displacement(bag: Bag, msgtype: str, raw: bytes, timestamp_ns: int, index: int) -> Spectrum:
    """Decode one DisplacementSpectrum (or Float64MultiArray in the documented layout).

    Raises
    ------
    SpectrumError
        The message cannot be deserialized, or its arrays are inconsistent
        (lengths, non-finite values, negative frequencies).
    """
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


def decode_measured_total(bag: Bag, msgtype: str, raw: bytes, timestamp_ns: int, index: int) -> Spectrum:
    """Decode a HubForceSpectrum for comparison: ``values`` is ``total_n`` only (complex, N).

    The other components are checked for their lengths but not converted (a
    measuring rig often knows only the total).

    Raises
    ------
    SpectrumError
        Not deserializable, empty, a length differs from ``frequencies_hz``, or
        the total is not finite.
    """
    msg = bag.deserialize(raw, msgtype)
    f = float_array(msg.frequencies_hz)
    if f.size == 0:
        raise SpectrumError('frequencies_hz is empty')
    for field, _ in HUB_FORCE_FIELDS:
        part = getattr(msg, field)
        if len(part.real) != f.size or len(part.imag) != f.size:
            raise SpectrumError(f'{field} has {len(part.real)} real and {len(part.imag)} imaginary values but '
                                f'frequencies_hz has {f.size}; they must match')
    total = complex_from_msg(msg.total_n, 'total_n')
    if not float(np.abs(total.view(float)).max()) < 1e150:        # also rejects NaN
        i = int(np.argmax(~(np.abs(total) < 1e150)))
        raise SpectrumError(f'total_n[{i}] = {complex(total[i])!r}; forces must be finite (and below 1e150 N)')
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


@contextlib.contextmanager
def atomic_bag_writer(path: str | os.PathLike[str], storage: str = 'sqlite3',
                      overwrite: bool = False) -> Iterator[Writer]:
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
    writer = Writer(tmp_dir / path.name, version=BAG_VERSION, storage_plugin=STORAGES[storage])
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
