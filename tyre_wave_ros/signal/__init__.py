"""Signal processing for the tyre model: Welch PSDs, amplitude spectra, ISO 8608 roads, band levels.

This package holds the estimators and spectra that turn displacement records
into what the model takes and gives (:mod:`.spectral`: Welch PSD and the
windowed complex amplitude spectrum with their scalings; :mod:`.streaming`:
the ring-buffer estimator that the estimator node and ``tyre-wave estimate``
share; :mod:`.iso8608`: ISO 8608 road displacement PSDs by class, in space and
at a speed; :mod:`.bands`: IEC 61260-1 third-octave bands and band mean
squares of a PSD; :mod:`.force_psd`: hub-force PSDs ``|H|^2 S_xx`` from a
transfer function; :mod:`.errors`: :class:`SignalError`).  It may import
numpy, scipy and :mod:`tyre_wave_ros.core` only: no ROS, no Dask, no bag code
and not :mod:`tyre_wave_ros.model` (the two rank-1 packages do not import each
other).  The derivations are in ``docs/signal.md``.
"""

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:   # what the lazy names are, for type checkers (nothing is imported at run time)
    from .bands import ThirdOctaveBands, band_mean_square, bin_widths_hz, third_octave_bands
    from .errors import SignalError
    from .force_psd import HUB_FORCE_PSD_COMPONENTS, hub_force_psd, level_db_re_1
    from .iso8608 import (
        ISO8608_CLASS_GD_N0_M3,
        ISO8608_N0_CYCLES_PER_M,
        road_class_gd_n0,
        road_psd_spatial,
        road_psd_temporal,
    )
    from .spectral import DETRENDS, WINDOWS, WelchSettings, amplitude_spectrum, welch_psd, window_values
    from .streaming import ChunkError, Estimate, PushResult, StreamingEstimator

#: Public name -> submodule; imported on first use (PEP 562), so that ``import tyre_wave_ros.signal.errors``
#: (the tyre node, the CLI) does not pay for importing scipy.signal, which is slow.
_EXPORTS = {
    'ThirdOctaveBands': 'bands', 'band_mean_square': 'bands', 'bin_widths_hz': 'bands',
    'third_octave_bands': 'bands',
    'SignalError': 'errors',
    'HUB_FORCE_PSD_COMPONENTS': 'force_psd', 'hub_force_psd': 'force_psd', 'level_db_re_1': 'force_psd',
    'ISO8608_CLASS_GD_N0_M3': 'iso8608', 'ISO8608_N0_CYCLES_PER_M': 'iso8608', 'road_class_gd_n0': 'iso8608',
    'road_psd_spatial': 'iso8608', 'road_psd_temporal': 'iso8608',
    'DETRENDS': 'spectral', 'WINDOWS': 'spectral', 'WelchSettings': 'spectral', 'amplitude_spectrum': 'spectral',
    'welch_psd': 'spectral', 'window_values': 'spectral',
    'ChunkError': 'streaming', 'Estimate': 'streaming', 'PushResult': 'streaming', 'StreamingEstimator': 'streaming',
}


def __getattr__(name: str) -> Any:
    """Import the submodule that defines ``name`` on first use."""
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
    return getattr(importlib.import_module(f'.{module}', __name__), name)


def __dir__() -> list[str]:
    return sorted(list(globals()) + list(_EXPORTS))


__all__ = [
    'DETRENDS',
    'HUB_FORCE_PSD_COMPONENTS',
    'ISO8608_CLASS_GD_N0_M3',
    'ISO8608_N0_CYCLES_PER_M',
    'WINDOWS',
    'ChunkError',
    'Estimate',
    'PushResult',
    'SignalError',
    'StreamingEstimator',
    'ThirdOctaveBands',
    'WelchSettings',
    'amplitude_spectrum',
    'band_mean_square',
    'bin_widths_hz',
    'hub_force_psd',
    'level_db_re_1',
    'road_class_gd_n0',
    'road_psd_spatial',
    'road_psd_temporal',
    'third_octave_bands',
    'welch_psd',
    'window_values',
]
