"""Conversions between tyre_wave_interfaces messages and numpy arrays.

The functions read messages by attribute only (duck typing), so they serve
rclpy's generated classes and rosbags' typestore classes alike.  Builders take
the message classes as arguments for the same reason.  No physics here.
"""

from __future__ import annotations

import array
from typing import Any

import numpy as np

from ..core.errors import TyreWaveError

__all__ = [
    'HUB_FORCE_FIELDS',
    'SpectrumError',
    'check_frequencies',
    'complex_from_msg',
    'displacement_from_msg',
    'fill_complex',
    'fill_displacement',
    'fill_hub_force',
    'float_array',
    'hub_force_from_msg',
    'to_field',
]

#: ``HubForceSpectrum`` field -> attribute of the model's ``HubForceSpectrum``/``HubForceTransfer``.
HUB_FORCE_FIELDS: tuple[tuple[str, str], ...] = (
    ('total_n', 'total'),
    ('contact_patch_n', 'contact_patch'),
    ('free_belt_n', 'free_belt'),
    ('free_acoustic_n', 'free_acoustic'),
    ('forced_acoustic_n', 'forced_acoustic'),
    ('circumferential_n', 'circumferential'),
)


class SpectrumError(TyreWaveError, ValueError):
    """A spectrum message is malformed; the message names the field."""


def float_array(values: Any) -> np.ndarray:
    """Return a ``float64[]`` message field (array.array, list or numpy array) as a 1-D numpy array."""
    if isinstance(values, np.ndarray):
        return values.astype(float, copy=False).reshape(-1)
    if isinstance(values, array.array) and values.typecode == 'd':
        return np.frombuffer(values, dtype=float) if len(values) else np.zeros(0)
    return np.asarray(values, dtype=float).reshape(-1)


def to_field(values: np.ndarray) -> array.array[float]:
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
    out = np.empty(re.shape, dtype=complex)   # not re + 1j * im: 1j * inf is nan + inf j, with a RuntimeWarning
    out.real = re
    out.imag = im
    return out


def fill_complex(msg: Any, values: np.ndarray) -> Any:
    """Store a complex array into a ``ComplexSpectrum`` message (rclpy classes); return the message."""
    values = np.asarray(values, dtype=complex)
    msg.real = to_field(values.real)
    msg.imag = to_field(values.imag)
    return msg


def check_frequencies(frequency_hz: np.ndarray, max_count: int | None = None,
                      field: str = 'frequencies_hz') -> np.ndarray:
    """Return ``frequency_hz`` (1-D float array) if the model's frequency rule accepts it.

    The library's one frequency rule (non-empty, at most ``max_count``, each
    0 Hz or in the model's valid range), raised as :class:`SpectrumError`.

    Raises
    ------
    SpectrumError
        The message names the field, the first bad index and value and the allowed range, or the count.
    """
    from ..model.quantities import QuantityError, validate_frequencies

    f = float_array(frequency_hz)
    try:
        return validate_frequencies(f, max_count, field)
    except QuantityError as exc:
        raise SpectrumError(str(exc)) from None


def displacement_from_msg(msg: Any, max_count: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(frequency_hz, displacement_m)`` of a ``DisplacementSpectrum``, validated.

    ``max_count``, if given, is the largest number of frequencies accepted.

    Raises
    ------
    SpectrumError
        Empty spectrum, too many frequencies, length mismatch, non-finite
        values or negative frequencies; the message names the field and the
        first bad index.
    """
    f = check_frequencies(msg.frequencies_hz, max_count)
    x = complex_from_msg(msg.displacement_m, 'displacement_m')
    if x.size != f.size:
        raise SpectrumError(f'displacement_m has {x.size} values but frequencies_hz has {f.size}; they must match')
    bad = ~np.isfinite(x)
    if bad.any():
        i = int(np.argmax(bad))
        raise SpectrumError(f'displacement_m[{i}] = {complex(x[i])!r}; displacements must be finite')
    return f, x

def fill_displacement(msg: Any, frequency_hz: np.ndarray, displacement_m: np.ndarray,
                      header: Any = None) -> Any:
    """Store ``(frequency_hz, displacement_m)`` into a ``DisplacementSpectrum`` (rclpy classes); return it.

    ``header`` (a ``std_msgs/Header``) is copied into the message if given.
    No validation: use :func:`displacement_from_msg` on the receiving side.
    """
    if header is not None:
        msg.header = header
    msg.frequencies_hz = to_field(frequency_hz)
    fill_complex(msg.displacement_m, displacement_m)
    return msg


def fill_hub_force(msg: Any, header: Any, frequency_hz: np.ndarray, forces: Any) -> Any:
    """Store hub force spectra into a ``HubForceSpectrum`` (rclpy classes); return the message.

    Parameters
    ----------
    msg
        An empty ``HubForceSpectrum``.
    header
        The input spectrum's ``std_msgs/Header``, copied unchanged (stamp and frame).
    frequency_hz
        The frequencies, Hz, shape ``(n,)``.
    forces
        Any object with the complex ``(n,)`` arrays ``total``, ``contact_patch``,
        ``free_belt``, ``free_acoustic``, ``forced_acoustic`` and
        ``circumferential`` in newtons (the model's ``HubForceSpectrum``).
    """
    msg.header = header
    msg.frequencies_hz = to_field(frequency_hz)
    for field, attribute in HUB_FORCE_FIELDS:
        fill_complex(getattr(msg, field), getattr(forces, attribute))
    return msg


def hub_force_from_msg(msg: Any) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Return ``(frequency_hz, {field: complex force in N})`` of a ``HubForceSpectrum``.

    The keys are the message's field names (``total_n``, ``contact_patch_n``, ...).

    Raises
    ------
    SpectrumError
        A component's length differs from ``frequencies_hz`` (the message names it).
    """
    f = float_array(msg.frequencies_hz)
    out: dict[str, np.ndarray] = {}
    for field, _ in HUB_FORCE_FIELDS:
        values = complex_from_msg(getattr(msg, field), field)
        if values.size != f.size:
            raise SpectrumError(f'{field} has {values.size} values but frequencies_hz has {f.size}; they must match')
        out[field] = values
    return f, out
