"""A synthetic, clearly labelled example recording: road excitation in, "measured" hub forces out.

Nothing here is measured.  The bag is labelled synthetic in three places: its
``metadata.yaml`` ``custom_data`` (``tyre_wave_ros.synthetic: 'true'`` and a
description), the frame id of every message (:data:`FRAME_ID`) and the topic
of the fake measurement (:data:`MEASURED_TOPIC`).

Contact-patch displacement (topic :data:`DISPLACEMENT_TOPIC`), per message
and frequency bin ``f_k = k df`` (``k = 1 .. bins``):

* road: ISO 8608 displacement PSD ``G_d(n) = G_d(n_0) (n / n_0)**-2`` with
  ``n_0 = 0.1`` cycle/m and ``G_d(n_0) = 64e-6`` m^3 (class B, a good road),
  seen at speed ``v`` (:data:`SPEED_M_PER_S`): ``G(f) = G_d(f / v) / v``
  (m^2/Hz), extrapolated with the same slope into the texture range;
* contact-patch enveloping: a first-order low-pass of corner ``v / l_ct``
  (patch length ``contact.length_m``) for the wavelengths the patch averages;
* amplitude ``sqrt(2 G(f) df)`` per bin times a complex Gaussian factor of unit
  mean square (a random road, Rayleigh magnitudes, uniform phases), times a
  slow level drift of +-2 dB over 20 s.

"Measured" hub force (topic :data:`MEASURED_TOPIC`): every component of the
model of a *perturbed* tyre (:data:`PERTURBATION`: pressure +15 %, side-wall
shear modulus +20 % of the nominal tyre) times the displacement, times
``1 + e`` with ``e`` complex Gaussian of relative rms :data:`NOISE_RELATIVE_RMS`
(2 %, -34 dB; the same factor on every component so that they still add up to
the total).  Validating the bag against the nominal tyre therefore shows the
level error of that perturbation (plus about ``10 log10(1 + 0.02**2)`` =
0.002 dB of noise).

Messages come every :data:`PERIOD_NS` (10 Hz).  The header stamp is the end
of the analysis window; the displacement is recorded :data:`RECORD_DELAY_NS`
(5 ms) later, the measured hub force :data:`MEASUREMENT_DELAY_NS` (7 ms)
later, with the same header stamp.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..model.hubforce import hub_force_spectrum, hub_force_transfer
from ..model.parameters import TyreParameters
from ..signal.iso8608 import ISO8608_CLASS_GD_N0_M3, road_psd_temporal
from .errors import BagError
from .messages import displacement_message, hub_force_message
from .typestore import DISPLACEMENT_SPECTRUM, HUB_FORCE_SPECTRUM, typestore
from .writer import atomic_bag_writer

__all__ = [
    'DISPLACEMENT_TOPIC',
    'FRAME_ID',
    'MEASURED_TOPIC',
    'NOISE_RELATIVE_RMS',
    'PERTURBATION',
    'ExampleSettings',
    'perturbed_tyre',
    'road_displacement_amplitude',
    'write_example_bag',
]

DISPLACEMENT_TOPIC = '/contact_patch/displacement_spectrum'
MEASURED_TOPIC = '/hub/force_spectrum_measured_synthetic'
FRAME_ID = 'synthetic_front_left'

#: Relative changes of the "measured" tyre against the nominal one: flat parameter -> factor.
PERTURBATION = {'pressure_pa': 1.15, 'sidewall.shear_modulus_pa': 1.20}
NOISE_RELATIVE_RMS = 0.02
SPEED_M_PER_S = 20.0
ISO8608_CLASS_B_M3 = ISO8608_CLASS_GD_N0_M3['B']
PERIOD_NS = 100_000_000
RECORD_DELAY_NS = 5_000_000
MEASUREMENT_DELAY_NS = 7_000_000
#: Record time of the first message: 2026-01-01T00:00:00Z.
START_NS = 1_767_225_600 * 1_000_000_000
#: Bytes of the bag per frequency bin of a message: the displacement's frequency, real and imaginary parts
#: and the six complex components of the hub force with their frequencies, plus the records around them.
BAG_BYTES_PER_BIN = 129
#: Most bins in all (``messages x bins``) of an example bag: about 13 GB.
MAX_TOTAL_BINS = 100_000_000


@dataclass(frozen=True)
class ExampleSettings:
    """Size and randomness of the example bag."""

    messages: int = 300
    bins: int = 1024
    bin_width_hz: float = 3.125
    seed: int = 2006

    def __post_init__(self) -> None:
        """Check the sizes."""
        if not 1 <= self.messages <= 1_000_000:
            raise BagError(f'--messages must be from 1 to 1000000, got {self.messages}')
        if not 1 <= self.bins <= 1_000_000:
            raise BagError(f'--bins must be from 1 to 1000000, got {self.bins}')
        if self.messages * self.bins > MAX_TOTAL_BINS:
            raise BagError(f'--messages {self.messages} x --bins {self.bins} = {self.messages * self.bins} bins; at '
                           f'most {MAX_TOTAL_BINS} are written (about {MAX_TOTAL_BINS * BAG_BYTES_PER_BIN / 1e9:.0f} '
                           'GB); ask for fewer messages or bins')
        if not 0 <= self.seed <= 2**64 - 1:
            raise BagError(f'--seed must be a whole number from 0 to {2**64 - 1}, got {self.seed}')
        if not (np.isfinite(self.bin_width_hz) and self.bin_width_hz > 0):
            raise BagError(f'--bin-width-hz must be > 0, got {self.bin_width_hz}')

    @property
    def frequency_hz(self) -> np.ndarray:
        """The analysis frequencies ``k df``, ``k = 1 .. bins``, Hz."""
        return np.arange(1, self.bins + 1) * self.bin_width_hz


def perturbed_tyre(nominal: TyreParameters) -> TyreParameters:
    """Return the "measured" tyre: ``nominal`` with :data:`PERTURBATION` applied."""
    values = nominal.to_flat()
    for name, factor in PERTURBATION.items():
        values[name] = values[name] * factor
    values['tyre_name'] = f'{nominal.name} (synthetic perturbation)'
    return TyreParameters.from_flat(values)


def road_displacement_amplitude(frequency_hz: np.ndarray, bin_width_hz: float, contact_length_m: float,
                                speed_m_per_s: float = SPEED_M_PER_S) -> np.ndarray:
    """Mean displacement amplitude per bin (m) of the documented road at the contact patch."""
    f = np.asarray(frequency_hz, dtype=float)
    g_temporal = road_psd_temporal(f, speed_m_per_s, 'B')                  # ISO 8608 class B, m^2/Hz
    envelope = 1.0 / np.sqrt(1.0 + (f * contact_length_m / speed_m_per_s) ** 2)
    return np.sqrt(2.0 * g_temporal * bin_width_hz) * envelope


def write_example_bag(out: str | os.PathLike[str], nominal: TyreParameters, storage: str = 'sqlite3',
                      settings: ExampleSettings | None = None) -> Path:
    """Write the synthetic example bag to ``out`` (a new rosbag2 folder) and return its path."""
    settings = settings or ExampleSettings()
    store = typestore()
    f = settings.frequency_hz
    rng = np.random.default_rng(settings.seed)
    measured_tyre = perturbed_tyre(nominal)
    transfer = hub_force_transfer(measured_tyre, f)
    amplitude = road_displacement_amplitude(f, settings.bin_width_hz, nominal.contact.length_m)
    out = Path(out)
    with atomic_bag_writer(out, storage) as writer:
        writer.set_custom_data('tyre_wave_ros.synthetic', 'true')
        writer.set_custom_data('tyre_wave_ros.description', (
            'SYNTHETIC example recording made by "tyre-wave make-example-bag", not a measurement: ISO 8608 '
            'class B road at 20 m/s on the contact patch; "measured" hub force = model of the nominal tyre '
            'perturbed as given, plus 2 % complex noise. See docs/bags.md.'))
        writer.set_custom_data('tyre_wave_ros.nominal_tyre', nominal.name)
        writer.set_custom_data('tyre_wave_ros.perturbation',
                               ', '.join(f'{k} x {v:g}' for k, v in PERTURBATION.items()))
        writer.set_custom_data('tyre_wave_ros.noise_relative_rms', f'{NOISE_RELATIVE_RMS:g}')
        writer.set_custom_data('tyre_wave_ros.seed', str(settings.seed))
        disp = writer.add_connection(DISPLACEMENT_TOPIC, DISPLACEMENT_SPECTRUM, typestore=store)
        meas = writer.add_connection(MEASURED_TOPIC, HUB_FORCE_SPECTRUM, typestore=store)
        for i in range(settings.messages):
            t = START_NS + i * PERIOD_NS
            drift = 10.0 ** (2.0 * np.sin(2.0 * np.pi * (i * PERIOD_NS * 1e-9) / 20.0) / 20.0)
            random_road = (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)) / np.sqrt(2.0)
            x = amplitude * drift * random_road
            noise = NOISE_RELATIVE_RMS * (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)) / np.sqrt(2)
            spectrum = hub_force_spectrum(transfer, x)
            noisy = dataclasses.replace(spectrum, **{fl.name: getattr(spectrum, fl.name) * (1.0 + noise)
                                                     for fl in dataclasses.fields(spectrum)
                                                     if fl.name != 'frequency_hz'})
            writer.write(disp, t + RECORD_DELAY_NS, store.serialize_cdr(displacement_message(t, FRAME_ID, f, x, store),
                                                      DISPLACEMENT_SPECTRUM))
            writer.write(meas, t + MEASUREMENT_DELAY_NS,
                         store.serialize_cdr(hub_force_message(t, FRAME_ID, noisy, store), HUB_FORCE_SPECTRUM))
    return out
