"""A per-process cache bounded in bytes, for arrays read or computed again and again (trials, reference poses).

Values are made read-only when stored, since every later caller shares them; the oldest entry goes first when
the bound is reached. Keys should include what identifies the content (e.g. file path and content hash), so a
changed file is never served from the cache.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from typing import Any, Generic, TypeVar

import numpy as np

V = TypeVar("V")


def _arrays(value: Any) -> list[np.ndarray]:
    if isinstance(value, np.ndarray):
        return [value]
    return [v for v in vars(value).values() if isinstance(v, np.ndarray)]


class BytesBoundedCache(Generic[V]):
    """``get_or_make(key, make)``: the stored value of ``key``, else ``make()`` stored (its arrays read-only),
    keeping at most ``max_bytes`` of array data (an array, or an object's array attributes)."""

    def __init__(self, max_bytes: int):
        self.max_bytes = int(max_bytes)
        self._items: dict[Hashable, tuple[V, int]] = {}
        self._bytes = 0

    def get_or_make(self, key: Hashable, make: Callable[[], V]) -> V:
        if key in self._items:
            return self._items[key][0]
        value = make()
        arrays = _arrays(value)
        for arr in arrays:
            arr.flags.writeable = False  # shared: a caller that writes into it fails loudly
        size = sum(int(a.nbytes) for a in arrays)
        while self._items and self._bytes + size > self.max_bytes:
            self._bytes -= self._items.pop(next(iter(self._items)))[1]
        self._items[key] = (value, size)
        self._bytes += size
        return value

    def __len__(self) -> int:
        return len(self._items)
