"""``BytesLRU``: values by key, least recently used first, bounded by the bytes they are counted for.

What a worker keeps between tasks is bounded this way twice: the shared arguments it was sent
(:class:`service.runtime.shared.Shared`, mirrored key for key by its slot) and the rigs it parsed
(:class:`service.tasks.state.WorkerState`).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Hashable, Iterator
from typing import Generic, TypeVar

V = TypeVar("V")


class BytesLRU(Generic[V]):
    """At most ``limit()`` bytes of values in all, by the size each was put with; the most recent one always
    stays, however large. ``limit`` is read at each :meth:`put`, so a bound changed at run time applies."""

    def __init__(self, limit: Callable[[], int]) -> None:
        self._limit = limit
        self._items: OrderedDict[Hashable, tuple[V, int]] = OrderedDict()
        self.bytes = 0

    def __contains__(self, key: Hashable) -> bool:
        return key in self._items

    def __iter__(self) -> Iterator[Hashable]:
        """The keys, least recently used first."""
        return iter(self._items)

    def get(self, key: Hashable) -> V | None:
        """The value of ``key`` (now the most recent), or ``None``."""
        entry = self._items.get(key)
        if entry is None:
            return None
        self._items.move_to_end(key)
        return entry[0]

    def put(self, key: Hashable, value: V, size: int) -> None:
        """Insert or replace ``key`` as the most recent, then drop the least recent while over the bound."""
        old = self._items.pop(key, None)
        if old is not None:
            self.bytes -= old[1]
        self._items[key] = (value, size)
        self.bytes += size
        limit = self._limit()
        while self.bytes > limit and len(self._items) > 1:
            self.bytes -= self._items.popitem(last=False)[1][1]
