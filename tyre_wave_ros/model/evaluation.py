"""Hub-force transfers, exact or from the certified surrogate, in a bounded cache.

The choice between the exact model (:mod:`.hubforce`) and the surrogate
(:mod:`.surrogate`, which samples the exact model) sits here, above both, so
neither imports the other back.  The quantities' own choice is in
:func:`.quantities.evaluate_detailed`.
"""

from __future__ import annotations

from collections.abc import Hashable
from dataclasses import fields

import numpy as np
from numpy.typing import ArrayLike

from . import surrogate as sg
from .array_types import FloatArray
from .cache import LruStore
from .hubforce import HubForceTransfer, hub_force_transfer
from .parameters import TyreParameters

__all__ = ['HubForceCache']


class HubForceCache(LruStore[HubForceTransfer]):
    """A bounded LRU cache of :func:`.hubforce.hub_force_transfer`, keyed by the (frozen) tyre and the grid.

    Parameters
    ----------
    maxsize : int
        Number of (tyre, grid) entries kept; the least recently used is dropped.
    chunk_size : int or None
        Passed to :func:`.hubforce.hub_force_transfer` (bounded working memory on long grids).
    method : str
        ``'exact'``, or ``'auto'``: use the certified surrogate (:mod:`.surrogate`) where it covers
        the grid; it is built (hub force and mobilities) once the new grids of a tyre have reached
        :data:`.surrogate.AUTO_BUILD_MIN_FREQUENCIES` frequencies in all (the exact work a build
        costs), unless ``tyre.surrogate.enabled`` is false.
    """

    def __init__(self, maxsize: int = 16, chunk_size: int | None = None, method: str = 'exact') -> None:
        if method not in ('exact', 'auto'):
            raise ValueError(f"method must be 'exact' or 'auto', not {method!r}")
        super().__init__(maxsize)
        self.chunk_size = chunk_size
        self.method = method
        self._new_grids: dict[TyreParameters, int] = {}

    @staticmethod
    def grid(frequency_hz: ArrayLike) -> FloatArray:
        """Return ``frequency_hz`` as the contiguous 1-D float array the cache keys on."""
        return np.ascontiguousarray(np.atleast_1d(np.asarray(frequency_hz, dtype=float)).reshape(-1))

    @staticmethod
    def key(tyre: TyreParameters, f: FloatArray) -> Hashable:
        """Return the cache key of ``tyre`` on the grid ``f`` (from :meth:`grid`)."""
        return (tyre, f.shape, f.tobytes())

    def compute(self, tyre: TyreParameters, f: FloatArray,
                surrogate: sg.TyreSurrogate | None = None) -> HubForceTransfer:
        """Compute the transfer of ``tyre`` on ``f`` with read-only arrays (not stored; see :meth:`get`).

        ``surrogate``: a :class:`.surrogate.TyreSurrogate` of ``tyre`` to use where it covers ``f``.
        """
        value = self._surrogate_transfer(tyre, f, surrogate) or hub_force_transfer(tyre, f, self.chunk_size)
        for fl in fields(value):
            if fl.name != 'includes_circumferential':
                getattr(value, fl.name).setflags(write=False)   # shared between callers: read-only
        return value

    def get(self, tyre: TyreParameters, frequency_hz: ArrayLike,
            surrogate: sg.TyreSurrogate | None = None) -> HubForceTransfer:
        """Return the transfer of ``tyre`` on ``frequency_hz``, computing it only on the first request."""
        f = self.grid(frequency_hz)
        key = self.key(tyre, f)
        value = self.lookup(key)
        if value is None:
            value = self.compute(tyre, f, surrogate)
            self.store(key, value)
        return value

    def _surrogate_transfer(self, tyre: TyreParameters, f: FloatArray,
                            surrogate: sg.TyreSurrogate | None) -> HubForceTransfer | None:
        if surrogate is None and self.method == 'auto':
            surrogate = sg.lookup(tyre)
            seen = self._new_grids[tyre] = self._new_grids.get(tyre, 0) + f.size
            if (surrogate is None or 'tyre' not in surrogate.families) and seen >= sg.AUTO_BUILD_MIN_FREQUENCIES:
                surrogate = sg.auto_build(tyre, 'hub_force_per_displacement', force=True)
        if surrogate is None or surrogate.tyre != tyre or not tyre.surrogate.enabled:
            return None
        return surrogate.hub_force_transfer(f)
