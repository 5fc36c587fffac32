"""Bounded caches of compiled programs and neighbour-search closures.

Every cache of the package is a :class:`BoundedCache`: least recently used entries are dropped
beyond ``maxsize``, so a long notebook session that runs many scene shapes does not hold every
compiled program it ever built. :func:`clear_caches` empties all of them.
"""

from __future__ import annotations

from collections import OrderedDict

__all__ = ["BoundedCache", "clear_caches"]

_ALL: list = []


class BoundedCache:
    """A least-recently-used mapping of at most ``maxsize`` entries."""

    def __init__(self, maxsize: int):
        if maxsize < 1:
            raise ValueError(f"maxsize must be >= 1, got {maxsize}")
        self.maxsize = int(maxsize)
        self._data: OrderedDict = OrderedDict()
        _ALL.append(self)

    def get(self, key, default=None):
        if key not in self._data:
            return default
        self._data.move_to_end(key)
        return self._data[key]

    def put(self, key, value):
        self._data[key] = value
        self._data.move_to_end(key)
        while len(self._data) > self.maxsize:
            self._data.popitem(last=False)
        return value

    def setdefault(self, key, value):
        hit = self.get(key)
        return self.put(key, value) if hit is None else hit

    def clear(self):
        self._data.clear()

    def __len__(self):
        return len(self._data)


def clear_caches() -> None:
    """Empty every cache of the package (compiled chunks, planned runs, search closures);
    ``jax.clear_caches()`` drops JAX's own."""
    for cache in _ALL:
        cache.clear()
