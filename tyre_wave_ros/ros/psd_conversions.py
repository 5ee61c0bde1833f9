"""Conversions of the time-sample and PSD messages (DisplacementSamples, DisplacementPsd, HubForcePsd).

Like :mod:`tyre_wave_ros.ros.conversions` (whose helpers this reuses): read by
attribute (rclpy and rosbags classes alike), builders take the message
classes' instances, no physics here.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .conversions import SpectrumError, check_frequencies, float_array, to_field

__all__ = [
    'HUB_FORCE_PSD_BAND_FIELDS',
    'HUB_FORCE_PSD_FIELDS',
    'displacement_psd_from_msg',
    'fill_displacement_psd',
    'fill_hub_force_psd',
    'fill_hub_force_psd_band',
    'hub_force_psd_band_from_msg',
    'hub_force_psd_from_msg',
    'no_band_fields',
    'samples_from_msg',
]

#: ``HubForcePsd`` field -> component of :func:`tyre_wave_ros.signal.hub_force_psd` (and of HubForceSpectrum).
HUB_FORCE_PSD_FIELDS: tuple[tuple[str, str], ...] = (
    ('total_n2_per_hz', 'total'),
    ('contact_patch_n2_per_hz', 'contact_patch'),
    ('free_belt_n2_per_hz', 'free_belt'),
    ('free_acoustic_n2_per_hz', 'free_acoustic'),
    ('forced_acoustic_n2_per_hz', 'forced_acoustic'),
    ('circumferential_n2_per_hz', 'circumferential'),
)

#: The optional trailing fields of ``HubForcePsd`` (the uncertainty band of ``total_level_db``); a message of a
#: bag recorded before they were added lacks them (docs/uncertainty.md).
HUB_FORCE_PSD_BAND_FIELDS = ('total_level_db_lower', 'total_level_db_upper', 'band_confidence')


def samples_from_msg(msg: Any) -> tuple[float, np.ndarray]:
    """Return ``(sample_rate_hz, displacement_m)`` of a ``DisplacementSamples`` (not validated: see the estimator)."""
    return float(msg.sample_rate_hz), float_array(msg.displacement_m)


def displacement_psd_from_msg(msg: Any, max_count: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(frequency_hz, psd_m2_per_hz)`` of a ``DisplacementPsd``, validated.

    Raises
    ------
    SpectrumError
        Empty, too many frequencies, bad frequencies (as
        :func:`~tyre_wave_ros.ros.conversions.check_frequencies`), lengths that
        differ, or a PSD value that is negative or not finite; the message
        names the field and the first bad index.
    """
    f = check_frequencies(msg.frequencies_hz, max_count)
    s = float_array(msg.psd_m2_per_hz)
    if s.size != f.size:
        raise SpectrumError(f'psd_m2_per_hz has {s.size} values but frequencies_hz has {f.size}; they must match')
    bad = ~(np.isfinite(s) & (s >= 0))
    if bad.any():
        i = int(np.argmax(bad))
        raise SpectrumError(f'psd_m2_per_hz[{i}] = {float(s[i])!r} is not allowed; a PSD must be finite and >= 0')
    return f, s


def fill_displacement_psd(msg: Any, header: Any, frequency_hz: np.ndarray, psd_m2_per_hz: np.ndarray,
                          averages: int, window: str) -> Any:
    """Store a displacement PSD into a ``DisplacementPsd`` (rclpy classes); return the message."""
    msg.header = header
    msg.frequencies_hz = to_field(frequency_hz)
    msg.psd_m2_per_hz = to_field(psd_m2_per_hz)
    msg.averages = int(averages)
    msg.window = str(window)
    return msg


def fill_hub_force_psd(msg: Any, header: Any, frequency_hz: np.ndarray, psd: dict[str, np.ndarray]) -> Any:
    """Store hub-force PSDs (``{component: N^2/Hz}``, :func:`tyre_wave_ros.signal.hub_force_psd`) into a HubForcePsd.

    ``total_level_db`` is ``10 log10(total / 1 N^2/Hz)`` (-inf where the total is 0).
    """
    from ..signal.force_psd import level_db_re_1

    msg.header = header
    msg.frequencies_hz = to_field(frequency_hz)
    for field, component in HUB_FORCE_PSD_FIELDS:
        setattr(msg, field, to_field(psd[component]))
    msg.total_level_db = to_field(level_db_re_1(psd['total']))
    return msg


def fill_hub_force_psd_band(msg: Any, lower_db: np.ndarray, upper_db: np.ndarray, confidence: float) -> Any:
    """Store the uncertainty band of ``total_level_db`` (dB re 1 N^2/Hz) at ``confidence``; return the message."""
    msg.total_level_db_lower = to_field(lower_db)
    msg.total_level_db_upper = to_field(upper_db)
    msg.band_confidence = float(confidence)
    return msg


def no_band_fields() -> dict[str, Any]:
    """Return the band fields of a ``HubForcePsd`` without a band (empty, confidence 0), as keyword arguments.

    For message classes that need every field (rosbags'); rclpy's default to these values.
    """
    return {'total_level_db_lower': np.empty(0), 'total_level_db_upper': np.empty(0), 'band_confidence': 0.0}


def hub_force_psd_band_from_msg(msg: Any) -> tuple[np.ndarray, np.ndarray, float] | None:
    """Return ``(lower_db, upper_db, confidence)`` of a ``HubForcePsd``, or None without a band.

    None also for a message of an older definition without the band fields.

    Raises
    ------
    SpectrumError
        A band whose length differs from ``frequencies_hz``, or a confidence outside (0, 1).
    """
    if not all(hasattr(msg, field) for field in HUB_FORCE_PSD_BAND_FIELDS):
        return None
    lower, upper = float_array(msg.total_level_db_lower), float_array(msg.total_level_db_upper)
    confidence = float(msg.band_confidence)
    if lower.size == 0 and upper.size == 0 and confidence == 0.0:
        return None
    n = len(msg.frequencies_hz)
    if lower.size != n or upper.size != n:
        raise SpectrumError(f'total_level_db_lower/upper have {lower.size}/{upper.size} values but frequencies_hz '
                            f'has {n}; they must match (or both be empty)')
    if not 0.0 < confidence < 1.0:
        raise SpectrumError(f'band_confidence = {confidence!r} is not allowed with a band; expected (0, 1)')
    return lower, upper, confidence


def hub_force_psd_from_msg(msg: Any) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Return ``(frequency_hz, {field: N^2/Hz})`` of a ``HubForcePsd`` (keys are the field names).

    Raises
    ------
    SpectrumError
        A field's length differs from ``frequencies_hz``.
    """
    f = float_array(msg.frequencies_hz)
    out = {}
    for field in [name for name, _ in HUB_FORCE_PSD_FIELDS] + ['total_level_db']:
        values = float_array(getattr(msg, field))
        if values.size != f.size:
            raise SpectrumError(f'{field} has {values.size} values but frequencies_hz has {f.size}; they must match')
        out[field] = values
    return f, out
