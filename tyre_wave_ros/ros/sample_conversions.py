"""Conversions of the time-sample messages (DisplacementSamples in, HubForceSamples out) to arrays and back.

Like :mod:`tyre_wave_ros.ros.conversions`: messages are read by attribute (rclpy
and rosbags classes alike), builders take the message instances and a field
converter (rclpy's ``array.array`` by default, numpy arrays for rosbags), no
physics here.  :func:`checked_samples` is the one check of a chunk that the
node and the bag tools share.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from ..core.errors import TyreWaveError
from ..signal.streaming import MAX_ABS_DISPLACEMENT_M, MAX_SAMPLE_RATE_HZ
from .conversions import HUB_FORCE_FIELDS, float_array, to_field

__all__ = [
    'GAP_TOLERANCE_SAMPLES',
    'HUB_FORCE_SAMPLES_FIELDS',
    'MAX_ABS_DISPLACEMENT_M',
    'MAX_CHUNK_SAMPLES',
    'MAX_SAMPLE_RATE_HZ',
    'SampleError',
    'checked_samples',
    'fill_displacement_samples',
    'fill_hub_force_samples',
    'hub_force_samples_from_msg',
    'next_stamp_ns',
    'stamp_mismatch_samples',
    'stamp_ns',
]

#: ``HubForceSamples`` field -> output of :class:`tyre_wave_ros.model.time_domain.HubForceSamples`: the fields and
#: component names of ``HubForceSpectrum``.
HUB_FORCE_SAMPLES_FIELDS: tuple[tuple[str, str], ...] = HUB_FORCE_FIELDS
#: Longest chunk accepted, samples (the estimator's default ``max_chunk_samples``).
MAX_CHUNK_SAMPLES = 1 << 20
#: Largest mismatch between a chunk's stamp and the expected one (the previous stamp + its length / rate)
#: still taken as continuous, sample periods (the estimator's default ``gap_tolerance_samples``); more is a
#: gap, an overlap or a jump back.
GAP_TOLERANCE_SAMPLES = 0.5


class SampleError(TyreWaveError, ValueError):
    """A sample message is malformed; the message names the field and what is allowed."""


def stamp_ns(stamp: Any) -> int:
    """Return a ``builtin_interfaces/Time`` as integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def next_stamp_ns(stamp: int, samples: int, sample_rate_hz: float) -> int:
    """Return the stamp (ns) the chunk after one of ``samples`` samples stamped ``stamp`` (ns) should have."""
    return int(stamp) + round(int(samples) * 1e9 / float(sample_rate_hz))


def stamp_mismatch_samples(expected_ns: int, stamp: int, sample_rate_hz: float) -> float:
    """Return how far (sample periods, signed) ``stamp`` is from ``expected_ns``; a gap if beyond the tolerance."""
    return (int(stamp) - int(expected_ns)) * float(sample_rate_hz) / 1e9


def checked_samples(msg: Any, max_samples: int = MAX_CHUNK_SAMPLES) -> tuple[float, np.ndarray]:
    """Return ``(sample_rate_hz, displacement_m)`` of a ``DisplacementSamples``, checked.

    Raises
    ------
    SampleError
        ``sample_rate_hz`` not finite or not in (0, :data:`MAX_SAMPLE_RATE_HZ`] Hz; ``displacement_m``
        empty, longer than ``max_samples``, or with a sample that is not finite or beyond
        +-:data:`MAX_ABS_DISPLACEMENT_M` m (the message names the first bad index).
    """
    rate = float(msg.sample_rate_hz)
    if not (math.isfinite(rate) and 0.0 < rate <= MAX_SAMPLE_RATE_HZ):
        raise SampleError(f'sample_rate_hz = {rate!r} is not allowed; expected a finite rate in '
                          f'(0, {MAX_SAMPLE_RATE_HZ:g}] Hz')
    x = float_array(msg.displacement_m)
    if x.size == 0:
        raise SampleError('displacement_m is empty; a chunk needs at least one sample')
    if x.size > max_samples:
        raise SampleError(f'displacement_m has {x.size} samples; at most {max_samples} are allowed in one chunk')
    if not np.abs(x).max() <= MAX_ABS_DISPLACEMENT_M:          # also NaN (a NaN maximum compares False)
        i = int(np.argmax(~(np.abs(x) <= MAX_ABS_DISPLACEMENT_M)))
        raise SampleError(f'displacement_m[{i}] = {float(x[i])!r} is not allowed; expected a finite displacement '
                          f'within +-{MAX_ABS_DISPLACEMENT_M:g} m')
    return rate, x


def fill_displacement_samples(msg: Any, header: Any, sample_rate_hz: float, displacement_m: np.ndarray,
                              field: Callable[[np.ndarray], Any] = to_field) -> Any:
    """Store a chunk of displacement samples (m) into a ``DisplacementSamples``; return the message."""
    msg.header = header
    msg.sample_rate_hz = float(sample_rate_hz)
    msg.displacement_m = field(np.asarray(displacement_m, dtype=float))
    return msg


def fill_hub_force_samples(msg: Any, header: Any, sample_rate_hz: float, outputs: Mapping[str, np.ndarray],
                           field: Callable[[np.ndarray], Any] = to_field) -> Any:
    """Store hub-force samples (``{output: N}``, every name of :data:`HUB_FORCE_SAMPLES_FIELDS`) into a message.

    ``field`` converts each array (default :func:`~.conversions.to_field` for rclpy; the bag tools pass
    ``numpy.ascontiguousarray``).  The total is stored as given: the library computed it as the exact sum.
    """
    msg.header = header
    msg.sample_rate_hz = float(sample_rate_hz)
    for name, output in HUB_FORCE_SAMPLES_FIELDS:
        setattr(msg, name, field(np.asarray(outputs[output], dtype=float)))
    return msg


def hub_force_samples_from_msg(msg: Any) -> tuple[float, dict[str, np.ndarray]]:
    """Return ``(sample_rate_hz, {output: N})`` of a ``HubForceSamples`` (keys: the library's output names).

    Raises
    ------
    SampleError
        A rate that is not finite and > 0, ``total_n`` empty or not finite, or a field whose length
        differs from ``total_n``.
    """
    rate = float(msg.sample_rate_hz)
    if not (math.isfinite(rate) and rate > 0.0):
        raise SampleError(f'sample_rate_hz = {rate!r} is not allowed; expected a finite rate > 0 Hz')
    out = {output: float_array(getattr(msg, name)) for name, output in HUB_FORCE_SAMPLES_FIELDS}
    n = out['total'].size
    if n == 0 or not np.isfinite(out['total']).all():
        raise SampleError('total_n must be non-empty and finite')
    for name, output in HUB_FORCE_SAMPLES_FIELDS:
        if out[output].size != n:
            raise SampleError(f'{name} has {out[output].size} values but total_n has {n}; they must match')
    return rate, out
