"""``gc_paused()``: build many acyclic containers (parsed JSON, lists of floats) without the cyclic GC.

Parsing a 3000-frame motion creates ≈ 100,000 small lists; each 700 new containers trigger a collection and
the older generations are scanned again and again as they grow (orjson.loads of a 7.5 MB motion takes less
than half the time with the collector paused; CHANGELOG.md). Such trees have no cycles, so nothing is
left for the collector to find afterwards.
"""

from __future__ import annotations

import gc
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def gc_paused() -> Iterator[None]:
    """Pause the cyclic GC for the block (left off if it was off before)."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()
