"""Task arguments a worker keeps between tasks (a rig's record or file), sent only while it lacks them.

An argument wrapped in :class:`Shared` is kept by the worker, by key: the slot sends its value only while
its worker does not hold it (slot and worker keep the same LRU of keys, touched in the same order; a worker
that lacks one anyway answers ``missing`` and gets the values again).
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from dataclasses import dataclass
from typing import Any

from service.core.lru import BytesLRU

#: the bytes of shared arguments a worker keeps (:class:`Shared`; least recently used out first)
SHARED_BYTES = 32 * 2**20


@dataclass(frozen=True)
class Shared:
    """A task argument its worker keeps, by ``key``, for later tasks; the task function gets its value.
    ``load()`` gives the value (called in the slot thread, only when its worker does not hold it; what it
    raises fails the task). ``size``: about its bytes, counted against :data:`SHARED_BYTES`."""

    key: Hashable
    size: int
    load: Callable[[], Any]


@dataclass(frozen=True)
class Sent:
    """A :class:`Shared` argument as it crosses the pipe: with its value, or ``held`` (the worker has it)."""

    key: Hashable
    size: int
    value: Any
    held: bool


def with_shared(args: tuple[Any, ...], held: BytesLRU[Any]) -> tuple[Any, ...] | list[Hashable]:
    """``args`` with every :class:`Sent` replaced by its value (kept in ``held``, most recent last), or the
    keys of those sent ``held`` that the worker does not have."""
    missing = [a.key for a in args if isinstance(a, Sent) and a.held and a.key not in held]
    if missing:
        return missing
    out = []
    for a in args:
        if isinstance(a, Sent):
            value = held.get(a.key) if a.held else a.value
            held.put(a.key, value, a.size)
            a = value
        out.append(a)
    return tuple(out)


def held_arguments() -> BytesLRU[Any]:
    """The shared arguments a worker holds (:data:`SHARED_BYTES` in all); its slot keeps the same LRU of keys
    without the values, touched in the same order, so that it knows what the worker holds."""
    return BytesLRU(lambda: SHARED_BYTES)


def wire(args: tuple[Any, ...], holds: Callable[[Hashable], bool]) -> tuple[Any, ...]:
    """``args`` as sent: each :class:`Shared` without its value where ``holds(key)``, else loaded."""
    return tuple(
        (Sent(a.key, a.size, None, True) if holds(a.key) else Sent(a.key, a.size, a.load(), False))
        if isinstance(a, Shared)
        else a
        for a in args
    )
