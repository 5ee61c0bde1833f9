"""One frequency grid of ``tyre-wave validate``: its cached transfer function and its third-octave band membership."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..signal.bands import ThirdOctaveBands

__all__ = ['Grid']


class Grid:
    """One frequency grid: its cached transfer function and its band membership (bins sorted once).

    ``sum_pred`` and ``sum_meas`` are the per-bin energies (N^2) summed over the ``count`` messages
    accumulated on this grid (the spectrum plot of the report).
    """

    def __init__(self, frequency_hz: np.ndarray, bands: ThirdOctaveBands, transfer: Any) -> None:
        self.frequency_hz = frequency_hz
        self.transfer = transfer
        t_max = max(float(np.max(np.abs(getattr(transfer, name)), initial=0.0))
                    for name in ('total', 'contact_patch', 'free_belt', 'free_acoustic', 'forced_acoustic',
                                 'circumferential'))
        self.max_energy_m2 = (1e150 / t_max) ** 2 if t_max > 0 else math.inf
        self.order = None if np.all(np.diff(frequency_hz) >= 0) else np.argsort(frequency_hz, kind='stable')
        f = frequency_hz if self.order is None else frequency_hz[self.order]
        lo = np.searchsorted(f, bands.lower_hz, side='left')
        hi = np.searchsorted(f, bands.upper_hz, side='left')
        self.has_bins = hi > lo
        # Bands are contiguous, so the starts of the non-empty ones partition [first start, last end).
        self._starts = lo[self.has_bins]
        self._span = (int(self._starts[0]), int(hi[self.has_bins][-1])) if self.has_bins.any() else (0, 0)
        self._all_bands = bool(self.has_bins.all())
        self.sum_pred = np.zeros(frequency_hz.size)
        self.sum_meas = np.zeros(frequency_hz.size)
        self.count = 0

    def band_energy(self, energy: np.ndarray) -> np.ndarray:
        """Return the energy (N^2) per band from per-bin energies ``energy`` (..., n); 0 for a band without bins."""
        if self._span[1] == self._span[0]:
            return np.zeros(energy.shape[:-1] + (self.has_bins.size,))
        e = energy if self.order is None else energy[..., self.order]
        a, b = self._span
        sums = np.add.reduceat(e[..., a:b], self._starts - a, axis=-1)
        if self._all_bands:
            return sums
        out = np.zeros(energy.shape[:-1] + (self.has_bins.size,))
        out[..., self.has_bins] = sums
        return out
