"""Signal processing for the tyre model, ROS-free: Welch PSDs, amplitude spectra, ISO 8608 roads, band levels.

* :mod:`.spectral`: Welch PSD (scipy.signal) and the windowed complex
  amplitude spectrum, with their scalings;
* :mod:`.streaming`: the ring-buffer estimator that the estimator node and
  ``tyre-wave estimate`` share;
* :mod:`.iso8608`: ISO 8608 road displacement PSDs by class, in space and at a speed;
* :mod:`.bands`: IEC 61260-1 third-octave bands and band mean squares of a PSD;
* :mod:`.force_psd`: hub-force PSDs ``|H|^2 S_xx`` from a transfer function.

numpy and scipy only; no ROS import.  The derivations are in ``docs/signal.md``.
"""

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
