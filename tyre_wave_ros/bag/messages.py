"""Decoding and building the spectrum messages: serialized bytes to arrays, arrays to rosbags messages.

* :func:`decode_displacement`, :func:`decode_hub_force` and
  :func:`decode_measured_total` turn one serialized message of a
  :class:`.reader.Bag` into a :class:`Spectrum` (numpy views of the CDR
  buffer, :mod:`.cdr`, when the stored definition is this package's; the bag's
  typestore otherwise), reusing :mod:`tyre_wave_ros.ros.conversions`; a
  malformed message raises
  :class:`~tyre_wave_ros.ros.conversions.SpectrumError`, which the tools count
  and skip (or, with ``--strict``, report).
* :func:`displacement_message`, :func:`hub_force_message` and
  :func:`header_message` build rosbags messages to serialize and write.

``std_msgs/msg/Float64MultiArray`` layout accepted for displacement spectra
(rigs that cannot use custom types): ``data`` holds ``3 n`` values, row-major
rows ``[frequencies_hz (Hz), displacement real (m), displacement imag (m)]``,
from ``layout.data_offset``; ``layout.dim``, if given, is ``[3, n]``.  The
message has no header, so the bag's record time is the stamp and the frame id
is empty.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np
from rosbags.typesys.store import Typestore

from ..model.quantities import MAX_FREQUENCY_HZ, MIN_FREQUENCY_HZ
from ..ros.conversions import (
    HUB_FORCE_FIELDS,
    SpectrumError,
    complex_from_msg,
    displacement_from_msg,
    float_array,
    hub_force_from_msg,
)
from .reader import Bag
from .typestore import DISPLACEMENT_SPECTRUM, FLOAT64_MULTI_ARRAY, HUB_FORCE_SPECTRUM, typestore

__all__ = [
    'DISPLACEMENT_TYPES',
    'HUB_FORCE_COMPONENTS',
    'Spectrum',
    'decode_displacement',
    'decode_hub_force',
    'decode_measured_total',
    'displacement_message',
    'header_message',
    'hub_force_message',
    'stamp_ns',
]

#: HubForceSpectrum fields and the matching attributes of the model's HubForceSpectrum (from conversions).
HUB_FORCE_COMPONENTS = HUB_FORCE_FIELDS

#: The message types :func:`decode_displacement` reads.
DISPLACEMENT_TYPES = (DISPLACEMENT_SPECTRUM, FLOAT64_MULTI_ARRAY)


def stamp_ns(stamp: Any) -> int:
    """Return a ``builtin_interfaces/Time`` as integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


@dataclass(slots=True)
class Spectrum:
    """One decoded spectrum message.

    ``values`` is the displacement in m (DisplacementSpectrum) or a mapping of
    HubForceSpectrum field name to complex force in N (HubForceSpectrum); the
    measured total of validate's batch path has none (:class:`.batch.Measured`).
    Not frozen: a frozen dataclass is several times slower to build, and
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


def header_message(store: Typestore, stamp: int, frame_id: str) -> Any:
    """Return a rosbags ``std_msgs/Header`` of ``store``: ``stamp`` in ns since the epoch, and ``frame_id``."""
    t = store.types
    sec, nanosec = divmod(int(stamp), 1_000_000_000)
    return t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec),
                                    frame_id=frame_id)


def _complex(store: Typestore, values: np.ndarray) -> Any:
    """Return a rosbags ``ComplexSpectrum`` of ``store`` holding ``values``."""
    values = np.asarray(values, dtype=complex)
    return store.types['tyre_wave_interfaces/msg/ComplexSpectrum'](
        real=np.ascontiguousarray(values.real), imag=np.ascontiguousarray(values.imag))


def displacement_message(stamp: int, frame_id: str, frequency_hz: np.ndarray, displacement_m: np.ndarray,
                         store: Typestore | None = None) -> Any:
    """Return a rosbags DisplacementSpectrum (stamp in ns since the epoch)."""
    store = store or typestore()
    return store.types[DISPLACEMENT_SPECTRUM](
        header=header_message(store, stamp, frame_id), frequencies_hz=np.asarray(frequency_hz, dtype=float),
        displacement_m=_complex(store, displacement_m))


def hub_force_message(stamp: int, frame_id: str, spectrum: Any, store: Typestore | None = None) -> Any:
    """Return a rosbags HubForceSpectrum from a model ``HubForceSpectrum`` (stamp in ns since the epoch)."""
    store = store or typestore()
    parts = {field: _complex(store, getattr(spectrum, attr)) for field, attr in HUB_FORCE_COMPONENTS}
    return store.types[HUB_FORCE_SPECTRUM](
        header=header_message(store, stamp, frame_id),
        frequencies_hz=np.asarray(spectrum.frequency_hz, dtype=float), **parts)

