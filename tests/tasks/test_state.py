"""What a worker keeps between tasks (``tasks.state.WorkerState``): parsed rigs in an LRU bounded by bytes;
and the heap handed back once a process has grown (``runtime.heap``, the server's and the workers')."""

from __future__ import annotations

import ctypes
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from service.core.lru import BytesLRU
from service.rigs.readers import read_rig
from service.rigs.register import register_rig
from service.tasks import state as worker_state
from service.tasks.state import WorkerState, held_bytes

REPO = Path(__file__).resolve().parents[2]
RIGS = REPO / "fixtures" / "rigs"
SMALL = RIGS / "webxr-generic-hand" / "right.glb"
LARGE = RIGS / "quaternius-superhero-male" / "Superhero_Male_FullBody.glb"


@pytest.fixture(scope="module")
def state(tiny_model: Path) -> WorkerState:
    return WorkerState(str(tiny_model), 1)


@dataclass
class _Holder:
    arrays: list[np.ndarray]
    blob: bytes
    more: dict[str, object]


class _Plain:
    def __init__(self, buffer: bytearray) -> None:
        self.buffer = buffer
        self.again = buffer  # the same object twice: counted once


def test_held_bytes_counts_arrays_and_buffers_once() -> None:
    a = np.zeros((10, 4))
    value = _Holder([a, a[:5]], b"x" * 100, {"plain": _Plain(bytearray(50)), "n": 3, "name": "abc"})
    assert held_bytes(value) == 320 + 160 + 100 + 50 + 3
    cyclic: list[object] = [np.zeros(8, np.uint8)]
    cyclic.append(cyclic)
    assert held_bytes(cyclic) == 8
    deep: dict[str, object] = {"leaf": b"abcd"}
    for _ in range(5000):  # deeper than Python's recursion limit
        deep = {"child": deep}
    assert held_bytes(deep) == 4


def test_a_rig_is_built_once_per_record_version(state: WorkerState) -> None:
    record = register_rig(SMALL.read_bytes(), SMALL.name).to_json()
    rig = state.rig(("id", "etag-1"), record)
    assert state.rig(("id", "etag-1"), record) is rig
    assert not rig.tree.rest_world_rotations().flags.writeable
    other = state.rig(("id", "etag-2"), record)  # a patched rig is a new etag: built again
    assert other is not rig and other.hands.keys() == rig.hands.keys()


def test_the_scene_cache_is_bounded_by_bytes(state: WorkerState, monkeypatch: pytest.MonkeyPatch) -> None:
    large, small = LARGE.read_bytes(), SMALL.read_bytes()
    large_bytes = held_bytes(read_rig(large, LARGE.name)) + worker_state._ENTRY_BYTES
    small_bytes = held_bytes(read_rig(small, SMALL.name)) + worker_state._ENTRY_BYTES
    assert large_bytes > 4 * small_bytes
    monkeypatch.setattr(worker_state, "CACHE_BYTES", large_bytes + small_bytes)
    monkeypatch.setattr(state, "_cache", BytesLRU(lambda: worker_state.CACHE_BYTES))  # empty

    first = state.scene(("large", "e1"), large, LARGE.name)
    assert state.scene(("large", "e1"), large, LARGE.name) is first  # kept
    state.scene(("small-a", "e1"), small, SMALL.name)
    assert state.scene(("large", "e1"), large, LARGE.name) is first  # both fit
    state.scene(("small-b", "e1"), small, SMALL.name)  # over the bound: the least recent (small-a) goes
    assert state._cache.bytes <= worker_state.CACHE_BYTES
    assert [k[1] for k in state._cache] == ["large", "small-b"]
    assert state.scene(("large", "e1"), large, LARGE.name) is first

    monkeypatch.setattr(worker_state, "CACHE_BYTES", small_bytes)  # smaller than one large scene
    again = state.scene(("large-2", "e1"), large, LARGE.name)
    assert [k[1] for k in state._cache] == ["large-2"]  # the most recent always stays
    assert state._cache.bytes == large_bytes
    assert state.scene(("large-2", "e1"), large, LARGE.name) is again


_HEAP_SCRIPT = """
import sys
from pathlib import Path
from service.runtime.heap import heap_trimmer
def rss():
    return int(Path("/proc/self/statm").read_text().split()[1]) * 4096 // 2**20
del bytearray(16 * 2**20)[:]  # one large block freed: glibc's threshold rises to 16 MiB
lazy, trim = heap_trimmer(100.0), heap_trimmer()
before = rss()
blocks = [bytearray(2 * 2**20) for _ in range(32)]  # 64 MiB from the heap, touched by their zeroing
pin = bytearray(200_000)  # a live block above them, as a server has
during = rss()
del blocks
freed = rss()
lazy()  # grown by less than its 100 MiB: no trim
lazy_after = rss()
trim()
print(during - before, freed - before, lazy_after - before, rss() - before)
"""


def test_the_heap_is_trimmed_once_the_process_has_grown() -> None:
    """After one large block has been freed, glibc serves 2 MiB blocks from the heap and keeps them once freed
    (64 MiB here); a trimmer gives them back once the growth passes its threshold, and not before."""
    if not hasattr(ctypes.CDLL(None), "malloc_trim"):
        pytest.skip("not glibc")
    out = subprocess.run(
        [sys.executable, "-c", _HEAP_SCRIPT], capture_output=True, text=True, check=True, cwd=REPO
    ).stdout
    during, freed, lazy, trimmed = map(int, out.split())
    assert during >= 60 and freed >= 60 and lazy >= 60, out
    assert trimmed <= 4, out
