"""What a validation yields: a row per input message, the result with its overall error measures, and dB levels.

The error measures are defined in :mod:`.validate`; :class:`.prediction.Validator`
fills the rows and the sums, :mod:`.report` writes them out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..signal.bands import ThirdOctaveBands
from .errors import BagError

if TYPE_CHECKING:
    from .grid import Grid

__all__ = ['MessageRow', 'ValidationResult', 'level_db', 'level_diff_db']


def level_db(energy_n2: np.ndarray | float) -> np.ndarray:
    """Return ``10 log10(energy / 1 N**2)``; zero energy gives -inf."""
    with np.errstate(divide='ignore'):
        return 10.0 * np.log10(np.asarray(energy_n2, dtype=float))


def level_diff_db(energy_a: np.ndarray, energy_b: np.ndarray) -> np.ndarray:
    """Return ``10 log10(a / b)``, NaN where either energy is zero (a band without bins)."""
    a, b = np.broadcast_arrays(np.asarray(energy_a, dtype=float), np.asarray(energy_b, dtype=float))
    ok = (a > 0) & (b > 0)
    out = np.full(a.shape, np.nan)
    out[ok] = 10.0 * np.log10(a[ok] / b[ok])
    return out


@dataclass(slots=True)
class MessageRow:
    """The per-message line of the report."""

    index: int
    timestamp_ns: int
    stamp_ns: int
    frame_id: str
    status: str
    reason: str = ''
    level_pred_db: float = math.nan
    level_meas_db: float = math.nan
    level_diff_db: float = math.nan
    band_mean_diff_db: float = math.nan
    band_rms_diff_db: float = math.nan
    band_max_abs_diff_db: float = math.nan
    accumulate: bool = False


@dataclass
class ValidationResult:
    """Everything the report is made of."""

    bag: str
    topic: str
    measured_topic: str | None
    tyre: str
    bands: ThirdOctaveBands
    rows: list[MessageRow] = field(default_factory=list)
    band_pred: np.ndarray | None = None
    band_meas: np.ndarray | None = None
    skipped_measured: int = 0
    unpaired_measured: int = 0
    grids: dict[bytes, Grid] = field(default_factory=dict)
    predictions_bag: str | None = None

    def require_usable(self) -> None:
        """Raise unless at least one input message was not skipped.

        Raises
        ------
        BagError
            Every input message was skipped (or there was none); the text names the bag and the topic.
        """
        if not any(r.status != 'skipped' for r in self.rows):
            raise BagError(f'bag {self.bag}: topic {self.topic}: no usable message '
                           f'({len(self.rows)} read, all skipped)')

    def counts(self) -> dict[str, int]:
        """Messages by status, plus the measured ones skipped or unpaired."""
        out = {'inputs': len(self.rows), 'compared': 0, 'predicted_only': 0, 'skipped': 0}
        for row in self.rows:
            out[row.status] = out.get(row.status, 0) + 1
        out['skipped_measured'] = self.skipped_measured
        out['unpaired_measured'] = self.unpaired_measured
        return out

    def overall(self) -> dict[str, Any]:
        """Return the overall error measures (see the module docstring) as JSON-able values (None for NaN)."""
        diffs = np.array([r.level_diff_db for r in self.rows if r.status == 'compared'])
        out: dict[str, Any] = {'compared_messages': int(diffs.size)}
        if not diffs.size:
            return out
        e_pred = sum(10 ** (r.level_pred_db / 10) for r in self.rows if r.status == 'compared')
        e_meas = sum(10 ** (r.level_meas_db / 10) for r in self.rows if r.status == 'compared')
        band_diff = level_diff_db(self.band_pred, self.band_meas)
        valid = np.isfinite(band_diff)
        out.update({
            'level_diff_db': float(level_db(e_pred) - level_db(e_meas)),
            'message_level_diff_mean_db': float(diffs.mean()),
            'message_level_diff_std_db': float(diffs.std()),
            'message_level_diff_rms_db': float(np.sqrt(np.mean(diffs ** 2))),
            'message_level_diff_max_abs_db': float(np.max(np.abs(diffs))),
            'band_diff_mean_db': float(band_diff[valid].mean()) if valid.any() else None,
            'band_diff_rms_db': float(np.sqrt(np.mean(band_diff[valid] ** 2))) if valid.any() else None,
            'band_diff_db': {self.bands.nominal[i]: (float(band_diff[i]) if valid[i] else None)
                             for i in range(band_diff.size)},
        })
        return out
