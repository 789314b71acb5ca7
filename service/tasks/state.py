"""What one worker process holds between tasks: the ASRN session and a byte-bounded cache of parsed rigs.

Every task is ``task(state, ...)`` with plain, picklable arguments and results (bytes, dicts, arrays): the
server process never needs numpy for a result, and the worker caches parsed rig records by ``(id, etag)`` so
a record is deserialised once per worker, not once per request.
"""

from __future__ import annotations

import dataclasses
import logging
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from service.core.lru import BytesLRU
from service.geometry import native
from service.inference import AsrnModel, ModelContractError
from service.retarget import Rig, rig_from_record
from service.rigs.limits import ReadLimits
from service.rigs.readers import read_rig
from service.rigs.register import RigRecord
from service.rigs.scene import Scene
from service.rigs.writer import GlbTemplate, glb_template

log = logging.getLogger("s2h.tasks")

CACHE_BYTES = 48 * 2**20
"""What a worker's parsed rigs (records, scenes, GLB templates) may hold in all, by :func:`held_bytes`: a few
large avatars (a VRM's GLB template keeps its textures) or many small rigs, the most recent one always."""
_ENTRY_BYTES = 2**14  # each entry's Python objects, besides its arrays and buffers
_UNBOUNDED = 2**62
_STORED_LIMITS = ReadLimits(
    max_file_bytes=_UNBOUNDED,
    max_json_bytes=_UNBOUNDED,
    max_json_depth=512,
    max_json_values=_UNBOUNDED,
    max_data_uri_bytes=_UNBOUNDED,
    max_nodes=_UNBOUNDED,
    max_vertices=_UNBOUNDED,
    max_faces=_UNBOUNDED,
    max_accessor_elements=_UNBOUNDED,
    max_skin_joints=_UNBOUNDED,
    max_animations=_UNBOUNDED,
    max_keyframes=_UNBOUNDED,
)


class WorkerState:
    """What one worker process holds: the ASRN session (loaded once) and the parsed rigs of recent tasks (an
    LRU of at most :data:`CACHE_BYTES`)."""

    def __init__(self, model_path: str, intra_op_threads: int) -> None:
        native.library()  # the compiled kernel every mode needs: a missing build fails start-up, not requests
        self.model: AsrnModel | None = None
        self.model_error: str | None = None
        try:
            self.model = AsrnModel(Path(model_path), intra_op_threads=intra_op_threads)
            self.model.warmup()
        except ModelContractError as exc:
            self.model_error = str(exc)
            log.warning("ASRN model not loaded: %s", exc)
        self._cache: BytesLRU[Any] = BytesLRU(lambda: CACHE_BYTES)

    def info(self) -> dict[str, Any]:
        return {
            "pid": os.getpid(),
            "model_loaded": self.model is not None,
            "model_sha256": None if self.model is None else self.model.sha256,
            "model_error": self.model_error,
        }

    def _cached(self, key: tuple[str, ...], build: Callable[[], Any]) -> Any:
        value = self._cache.get(key)
        if value is None:
            value = build()
            self._cache.put(key, value, held_bytes(value) + _ENTRY_BYTES)
        return value

    def rig(self, key: tuple[str, str], record_json: dict[str, Any]) -> Rig:
        """The stored record as the pipeline's :class:`~service.retarget.Rig`, cached by (id, etag)."""
        rig: Rig = self._cached(("rig", *key), lambda: rig_from_record(RigRecord.from_json(record_json)))
        return rig

    def stream_rig(self, stream: str, build: Callable[[], Rig]) -> Rig:
        """A live landmark stream's source rig (built from its first frame), cached by stream id."""
        rig: Rig = self._cached(("stream", stream), build)
        return rig

    def scene(self, key: tuple[str, str], data: bytes, filename: str | None) -> Scene:
        """The parsed original upload (for stored animations and GLB output), cached by id."""
        # the file passed the limits in force when it was registered: re-reading it applies none of the
        # count limits, so that changing S2H_MAX_RIG_* never makes a registered rig unreadable
        scene: Scene = self._cached(("scene", key[0]), lambda: read_rig(data, filename, _STORED_LIMITS))
        return scene

    def glb_template(self, key: tuple[str, str], data: bytes, scene: Scene) -> GlbTemplate:
        """The rig re-emitted for GLB output (``rigs.writer.glb_template``), cached by id like the scene."""
        template: GlbTemplate = self._cached(("glb", key[0]), lambda: glb_template(data, scene.format, scene))
        return template


def held_bytes(value: Any) -> int:
    """The bytes of the arrays and buffers ``value`` holds (through dataclasses, objects, lists, tuples and
    dicts, each object counted once, depth-first without recursion: a rig's glTF document may nest deeply):
    what a cached rig costs, the rest of its Python objects aside."""
    total, seen, stack = 0, set(), [value]
    while stack:
        item = stack.pop()
        if id(item) in seen:
            continue
        seen.add(id(item))
        if isinstance(item, np.ndarray):
            total += int(item.nbytes)
        elif isinstance(item, bytes | bytearray | memoryview | str):
            total += len(item)
        elif isinstance(item, dict):
            stack.extend(item.values())
        elif isinstance(item, list | tuple | set | frozenset):
            stack.extend(item)
        elif dataclasses.is_dataclass(item) and not isinstance(item, type):
            stack.extend(getattr(item, f.name) for f in dataclasses.fields(item))
        elif hasattr(item, "__dict__") and not isinstance(item, type):
            stack.extend(vars(item).values())
    return total
