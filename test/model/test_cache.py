"""The shared LRU cache: bounded, least recently used out first, counts hits and misses."""

from __future__ import annotations

import pytest

from tyre_wave_ros.model.cache import LruCache


def test_lru_eviction_and_counts():
    cache = LruCache(2)
    calls = []

    def compute(key):
        return lambda: calls.append(key) or key * 10

    assert cache.get(1, compute(1)) == 10 and cache.get(2, compute(2)) == 20
    assert cache.get(1, compute(1)) == 10          # hit: 1 becomes the most recent
    cache.get(3, compute(3))                       # evicts 2, the least recently used
    assert cache.get(1, compute(1)) == 10 and calls == [1, 2, 3]
    cache.get(2, compute(2))
    assert calls == [1, 2, 3, 2] and len(cache) == 2
    assert (cache.hits, cache.misses) == (2, 4)
    cache.clear()
    assert len(cache) == 0


def test_bad_size():
    with pytest.raises(ValueError, match='maxsize'):
        LruCache(0)
