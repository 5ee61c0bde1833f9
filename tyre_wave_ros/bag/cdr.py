"""Fast CDR codec of the spectrum messages: numpy views of the serialized buffers, no per-field Python objects.

``DisplacementSpectrum`` and ``HubForceSpectrum`` have a fixed CDR layout
(XCDR1 plain, as rclpy and rosbags write it): the 4-byte encapsulation
header, the ``std_msgs/Header`` (``int32 sec``, ``uint32 nanosec``,
``string frame_id``: ``uint32`` length including the NUL, then the bytes),
and then only ``float64[]`` sequences (``frequencies_hz`` and the ``real`` /
``imag`` of every ``ComplexSpectrum``), each a ``uint32`` count aligned to 4
bytes and, if the count is not zero, the values aligned to 8 bytes (both
relative to the end of the encapsulation header).

:class:`SpectrumLayout` derives that layout from a typestore's field
definitions, so it follows the ``.msg`` files; :meth:`SpectrumLayout.decode`
returns ``None`` for anything it does not handle (big-endian CDR, a
truncated or oversized buffer, an empty frame id length), and the caller then
uses the rosbags typestore, which handles or rejects it.
:meth:`SpectrumLayout.encode` serializes a message with the arrays given as
one ``(k, n)`` block, copying each value once.
"""

from __future__ import annotations

import struct
from typing import Any

import numpy as np

__all__ = ['SpectrumLayout', 'flat_fields']

#: CDR little endian, plain (XCDR1): what rclpy and rosbags write on little-endian hosts.
CDR_LE = b'\x00\x01'
_HEAD = (('header.stamp.sec', 'int32'), ('header.stamp.nanosec', 'uint32'), ('header.frame_id', 'string'))
_STAMP = struct.Struct('<iII')          # header.stamp.sec, header.stamp.nanosec, frame_id length
_EMPTY = np.zeros(0)
_EMPTY.setflags(write=False)


def _first_offsets(pos: int) -> tuple[int, int]:
    """Return where the first array's count and, if it is not empty, its values start after byte ``pos``.

    The count is aligned to 4 bytes, the values to 8, both counted from byte 4 (after the encapsulation header).
    """
    count = pos + -(pos - 4) % 4
    return count, count + 4 + -count % 8


def flat_fields(store: Any, msgtype: str, prefix: str = '') -> list[tuple[str, str]]:
    """Return the leaves of ``msgtype`` in serialization order: ``[(dotted path, type)]``.

    Types are the base type names (``int32``, ``string``, ...), ``T[]`` for a
    sequence of a base type, ``T[N]`` for an array, and ``<name>[]`` for a
    sequence of messages (not expanded).
    """
    from rosbags.interfaces import Nodetype

    out: list[tuple[str, str]] = []
    _, fields = store.fielddefs[msgtype]
    for name, (kind, spec) in fields:
        path = f'{prefix}{name}'
        if kind == Nodetype.BASE:
            out.append((path, spec[0]))
        elif kind == Nodetype.NAME:
            out.extend(flat_fields(store, spec, path + '.'))
        else:
            (sub_kind, sub_spec), size = spec
            base = sub_spec[0] if sub_kind == Nodetype.BASE else str(sub_spec)
            out.append((path, f'{base}[{size}]' if kind == Nodetype.ARRAY else f'{base}[]'))
    return out


class SpectrumLayout:
    """The fixed CDR layout of one spectrum message type: header, then ``float64[]`` sequences.

    Parameters
    ----------
    store : rosbags Typestore
        Holds the message definition.
    msgtype : str
        E.g. ``tyre_wave_interfaces/msg/HubForceSpectrum``.

    Attributes
    ----------
    supported : bool
        The definition is a header followed by ``float64[]`` sequences only.
    arrays : tuple of str
        The dotted paths of the sequences, in order (``frequencies_hz``,
        ``displacement_m.real``, ...).
    """

    def __init__(self, store: Any, msgtype: str) -> None:
        self.msgtype = msgtype
        fields = flat_fields(store, msgtype)
        self.supported = (tuple(fields[:3]) == _HEAD and len(fields) > 3
                          and all(t == 'float64[]' for _, t in fields[3:]))
        self.arrays = tuple(p for p, _ in fields[3:])
        #: Dotted path -> position in :attr:`arrays`.
        self.position = {p: i for i, p in enumerate(self.arrays)}
        self._templates: dict[tuple[int, int], tuple[bytes, tuple[int, ...]]] = {}
        self._count_structs: dict[int, struct.Struct] = {}
        #: (frame id length field, message size) -> (values offset, n, step, offset of the first count, Struct of
        #: all counts, the counts expected): a shape :meth:`decode_block` has read before.
        self._shapes: dict[tuple[int, int], tuple[int, int, int, int, struct.Struct, tuple[int, ...]]] = {}
        self._names: dict[bytes, str] = {}

    def _header(self, raw: bytes | memoryview) -> tuple[int, int, bytes, str, int] | None:
        """Return ``(sec, nanosec, frame id bytes, frame id, offset after it)``; None if not handled."""
        if len(raw) < 16 or raw[:2] != CDR_LE or not self.supported:
            return None
        sec, nanosec, length = _STAMP.unpack_from(raw, 4)
        pos = 16 + length
        if length == 0 or pos > len(raw):
            return None
        name = bytes(raw[16:pos - 1])
        try:
            return sec, nanosec, name, name.decode('utf-8'), pos
        except UnicodeDecodeError:
            return None

    def decode_block(self, raw: bytes | memoryview) -> tuple[int, int, bytes, str, np.ndarray] | None:
        """Return ``(sec, nanosec, frame id bytes, frame id, (k, n) view)`` if all arrays have one length n > 0.

        The usual case, read with two numpy calls; None otherwise (then :meth:`decode` handles or refuses it).
        """
        size = len(raw)
        if size < 16 or raw[:2] != CDR_LE or not self.supported:
            return None
        sec, nanosec, length = _STAMP.unpack_from(raw, 4)
        shape = self._shapes.get((length, size))
        if shape is None:
            return self._first_block(raw)
        # A shape read before: its frame-id length and size fix every offset; one unpack checks all the counts.
        start, n, step, first_count, counts, expected = shape
        if counts.unpack_from(raw, first_count) != expected:
            return None
        name = bytes(raw[16:15 + length])
        frame_id = self._names.get(name)
        if frame_id is None:
            try:
                frame_id = name.decode('utf-8')
            except UnicodeDecodeError:
                return None
            if len(self._names) < 256:
                self._names[name] = frame_id
        return sec, nanosec, name, frame_id, np.ndarray((len(self.arrays), n), '<f8', raw, start, (step, 8))

    def _first_block(self, raw: bytes | memoryview) -> tuple[int, int, bytes, str, np.ndarray] | None:
        """:meth:`decode_block` of a message of a shape not seen before: read it step by step, remember its shape."""
        head = self._header(raw)
        if head is None:
            return None
        sec, nanosec, name, frame_id, pos = head
        block = self._equal_lengths(raw, pos)
        if block is None:
            return None
        k, n = block.shape
        first_count, start = _first_offsets(pos)
        step = 8 * n + 8
        # The first count, then (after its values) the others as :meth:`_counts` reads them.
        fmt = '<I' + (f'{start + 8 * n - first_count - 4}x' + self._counts(n).format[1:] if k > 1 else '')
        if len(self._shapes) < 64:
            self._shapes[(len(name) + 1, len(raw))] = (start, n, step, first_count, struct.Struct(fmt), (n,) * k)
        return sec, nanosec, name, frame_id, block

    def decode(self, raw: bytes | memoryview) -> tuple[int, int, str, list[np.ndarray]] | None:
        """Return ``(sec, nanosec, frame_id, arrays)``, the arrays read-only views of ``raw``; None if not handled."""
        head = self._header(raw)
        if head is None:
            return None
        sec, nanosec, _, frame_id, pos = head
        size = len(raw)
        block = self._equal_lengths(raw, pos)
        if block is not None:
            return sec, nanosec, frame_id, list(block)
        arrays = []
        for _ in self.arrays:
            pos += -(pos - 4) % 4
            if pos + 4 > size:
                return None
            (count,) = struct.unpack_from('<I', raw, pos)
            pos += 4
            if count:
                pos += -(pos - 4) % 8
                end = pos + 8 * count
                if end > size:
                    return None
                arrays.append(np.frombuffer(raw, '<f8', count, pos))
                pos = end
            else:
                arrays.append(_EMPTY)
        if size - pos > 3:           # as rosbags: at most 3 bytes of padding after the last field
            return None
        return sec, nanosec, frame_id, arrays

    def _equal_lengths(self, raw: bytes | memoryview, pos: int) -> np.ndarray | None:
        """Return all arrays as one strided ``(k, n)`` view if they have one length ``n > 0`` (the usual case).

        Arrays of equal length are evenly spaced (count, 4 bytes of padding,
        ``8 n`` bytes of values), so two numpy calls read them all; otherwise
        (lengths differ or a length is 0) None, and :meth:`decode` walks them
        one by one.
        """
        size = len(raw)
        pos, start = _first_offsets(pos)
        if pos + 4 > size:
            return None
        (n,) = struct.unpack_from('<I', raw, pos)
        if n == 0:
            return None
        k = len(self.arrays)
        step = 8 * n + 8
        end = start + (k - 1) * step + 8 * n
        if end > size or size - end > 3:
            return None
        if k > 1 and self._counts(n).unpack_from(raw, start + 8 * n) != (n,) * (k - 1):
            return None
        return np.ndarray((k, n), '<f8', raw, start, (step, 8))

    def _counts(self, n: int) -> struct.Struct:
        """Return the Struct that reads the counts of arrays 2..k, all ``n`` long, from the end of the first one."""
        hit = self._count_structs.get(n)
        if hit is None:
            k = len(self.arrays)
            hit = struct.Struct('<' + f'I{8 * n + 4}x' * (k - 2) + 'I')
            if len(self._count_structs) < 64:
                self._count_structs[n] = hit
        return hit

    def template(self, frame_bytes: int, n: int) -> tuple[bytes, tuple[int, ...]]:
        """Return the serialized message with zero values and the byte offset of each array's values."""
        key = (frame_bytes, n)
        hit = self._templates.get(key)
        if hit is not None:
            return hit
        pos = 16 + frame_bytes + 1
        parts = bytearray(pos)
        offsets = []
        for _ in self.arrays:
            pad = -(pos - 4) % 4
            parts += bytes(pad) + struct.pack('<I', n)
            pos += pad + 4
            if n:
                pad = -(pos - 4) % 8
                parts += bytes(pad)
                pos += pad
                offsets.append(pos)
                parts += bytes(8 * n)
                pos += 8 * n
        parts[:4] = CDR_LE + b'\x00\x00'
        hit = (bytes(parts), tuple(offsets))
        if len(self._templates) < 64:
            self._templates[key] = hit
        return hit

    def allocate(self, sec: int, nanosec: int, frame_id: str, n: int) -> tuple[bytearray, np.ndarray]:
        """Return a serialized message with all arrays of length ``n`` and a writable ``(k, n)`` view of their values.

        Row i of the view is the i-th array of :attr:`arrays`; fill it in place.
        """
        name = frame_id.encode('utf-8')
        k = len(self.arrays)
        template, offsets = self.template(len(name), n)
        out = bytearray(template)
        struct.pack_into(f'<iII{len(name)}s', out, 4, sec, nanosec, len(name) + 1, name)
        if not n:
            return out, np.zeros((k, 0))
        step = offsets[1] - offsets[0] if k > 1 else 8 * n
        if any(offsets[i] != offsets[0] + i * step for i in range(k)):  # pragma: no cover - equal lengths
            raise ValueError('arrays of equal length must be evenly spaced')
        return out, np.ndarray((k, n), '<f8', out, offsets[0], (step, 8))

    def encode(self, sec: int, nanosec: int, frame_id: str, values: np.ndarray) -> bytearray:
        """Serialize one message; ``values`` is ``(k, n)`` float64, row i the i-th array of :attr:`arrays`."""
        k, n = values.shape
        if k != len(self.arrays):
            raise ValueError(f'{self.msgtype} has {len(self.arrays)} arrays; got {k}')
        out, view = self.allocate(sec, nanosec, frame_id, n)
        view[...] = values
        return out
