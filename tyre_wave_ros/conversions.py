"""Conversions between tyre_wave_interfaces messages and numpy arrays.

The functions read messages by attribute only (duck typing), so they serve
rclpy's generated classes and rosbags' typestore classes alike.  Builders take
the message classes as arguments for the same reason.  No physics here.
"""

from __future__ import annotations

import array
from typing import Any

import numpy as np

__all__ = ['SpectrumError', 'complex_from_msg', 'displacement_from_msg', 'fill_complex', 'float_array']


class SpectrumError(ValueError):
    """A spectrum message is malformed; the message names the field."""


def float_array(values: Any) -> np.ndarray:
    """Return a ``float64[]`` message field (array.array, list or numpy array) as a 1-D numpy array."""
    if isinstance(values, np.ndarray):
        return values.astype(float, copy=False).reshape(-1)
    if isinstance(values, array.array) and values.typecode == 'd':
        return np.frombuffer(values, dtype=float) if len(values) else np.zeros(0)
    return np.asarray(values, dtype=float).reshape(-1)


def to_field(values: np.ndarray) -> array.array:
    """Return a float array as the ``array.array('d')`` rclpy stores in ``float64[]`` fields (fast path)."""
    out = array.array('d')
    out.frombytes(np.ascontiguousarray(values, dtype=float).tobytes())
    return out


def complex_from_msg(msg: Any, field: str = 'spectrum') -> np.ndarray:
    """Return a ``ComplexSpectrum`` as a complex array; ``field`` names it in errors."""
    re = float_array(msg.real)
    im = float_array(msg.imag)
    if re.shape != im.shape:
        raise SpectrumError(f'{field}: real has {re.size} values but imag has {im.size}; they must match')
    return re + 1j * im


def fill_complex(msg: Any, values: np.ndarray) -> Any:
    """Store a complex array into a ``ComplexSpectrum`` message (rclpy classes); return the message."""
    values = np.asarray(values, dtype=complex)
    msg.real = to_field(values.real)
    msg.imag = to_field(values.imag)
    return msg


def displacement_from_msg(msg: Any) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(frequency_hz, displacement_m)`` of a ``DisplacementSpectrum``, validated.

    Raises
    ------
    SpectrumError
        Empty spectrum, length mismatch, non-finite values or negative
        frequencies; the message names the field and the first bad index.
    """
    f = float_array(msg.frequencies_hz)
    x = complex_from_msg(msg.displacement_m, 'displacement_m')
    if f.size == 0:
        raise SpectrumError('frequencies_hz is empty; a spectrum needs at least one frequency')
    if x.size != f.size:
        raise SpectrumError(f'displacement_m has {x.size} values but frequencies_hz has {f.size}; they must match')
    bad = ~np.isfinite(f) | (f < 0)
    if bad.any():
        i = int(np.argmax(bad))
        raise SpectrumError(f'frequencies_hz[{i}] = {f[i]!r}; frequencies must be finite and >= 0 Hz')
    bad = ~np.isfinite(x)
    if bad.any():
        i = int(np.argmax(bad))
        raise SpectrumError(f'displacement_m[{i}] = {x[i]!r}; displacements must be finite')
    return f, x
