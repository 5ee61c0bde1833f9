"""Small bounded least-recently-used caches with hit and miss counts.

:class:`LruStore` holds the entries (:meth:`~LruStore.lookup`, :meth:`~LruStore.store`);
:class:`LruCache` adds :meth:`~LruCache.get`, which computes a missing value.
Used by :class:`tyre_wave_ros.model.evaluation.HubForceCache` (an :class:`LruStore`
keyed by tyre and grid) and by the node's service-answer cache. Not
thread-safe: callers that share one lock it.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import Generic, TypeVar

__all__ = ['LruCache', 'LruStore']

ValueT = TypeVar('ValueT')


class LruStore(Generic[ValueT]):
    """A mapping of at most ``maxsize`` entries; the least recently used is dropped first."""

    def __init__(self, maxsize: int) -> None:
        if maxsize < 1:
            raise ValueError(f'maxsize must be >= 1, got {maxsize!r}')
        self.maxsize = maxsize
        self._store: OrderedDict[Hashable, ValueT] = OrderedDict()
        self.hits = 0
        self.misses = 0

    def lookup(self, key: Hashable) -> ValueT | None:
        """Return the value of ``key`` (counted as a hit) or None (counted as a miss).

        For callers that compute outside their lock and :meth:`store` the result afterwards.
        """
        hit = self._store.get(key)
        if hit is None:
            self.misses += 1
            return None
        self._store.move_to_end(key)
        self.hits += 1
        return hit

    def store(self, key: Hashable, value: ValueT) -> None:
        """Store ``value`` under ``key`` (not None), dropping the least recently used entry beyond ``maxsize``."""
        self._store[key] = value
        self._store.move_to_end(key)
        if len(self._store) > self.maxsize:
            self._store.popitem(last=False)

    def clear(self) -> None:
        """Drop every entry (the counts are kept)."""
        self._store.clear()

    def __len__(self) -> int:
        return len(self._store)


class LruCache(LruStore[ValueT]):
    """An :class:`LruStore` that computes a missing value on :meth:`get`."""

    def get(self, key: Hashable, compute: Callable[[], ValueT]) -> ValueT:
        """Return the value of ``key``, calling ``compute()`` only if it is not stored."""
        hit = self._store.get(key)
        if hit is not None:
            self._store.move_to_end(key)
            self.hits += 1
            return hit
        self.misses += 1
        value = compute()
        self._store[key] = value
        if len(self._store) > self.maxsize:
            self._store.popitem(last=False)
        return value
