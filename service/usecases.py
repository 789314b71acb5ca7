"""The tasks the worker processes run (``service.workers``): registration, overrides, retargeting, GLB output.

Each task is ``task(state, ...)`` with plain, picklable arguments and results (bytes, dicts, lists): the
server process never needs numpy for a result, and the worker caches parsed rig records by ``(id, etag)`` so
a record is deserialised once per worker, not once per request. Everything here runs off the event loop.
"""

from __future__ import annotations

import dataclasses
import logging
import os
from pathlib import Path
from typing import Any

import numpy as np
import orjson

from service.errors import InvalidInput, ModelUnavailable, NotFound, TooManyFrames
from service.lru import BytesLRU
from service.rigs.limits import ReadLimits
from service.settings import semantic_refinement_on

log = logging.getLogger("s2h.usecases")

CACHE_BYTES = 48 * 2**20
"""What a worker's parsed rigs (records, scenes, GLB templates) may hold in all, by :func:`held_bytes`: a few
large avatars (a VRM's GLB template keeps its textures) or many small rigs, the most recent one always."""
_ENTRY_BYTES = 2**14  # each entry's Python objects, besides its arrays and buffers
_UNBOUNDED = 2**62
_STORED_LIMITS = ReadLimits(
    max_file_bytes=_UNBOUNDED,
    max_json_bytes=_UNBOUNDED,
    max_json_depth=512,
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
        from service.geometry import native
        from service.inference import AsrnModel, ModelContractError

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

    def _cached(self, key: tuple[str, ...], build: Any) -> Any:
        value = self._cache.get(key)
        if value is None:
            value = build()
            self._cache.put(key, value, held_bytes(value) + _ENTRY_BYTES)
        return value

    def rig(self, key: tuple[str, str], record_json: dict[str, Any]) -> Any:
        """The stored record as a ``RigRecord`` (what the pipeline takes), cached by (id, etag)."""
        from service.rigs.register import RigRecord

        return self._cached(("rig", *key), lambda: RigRecord.from_json(record_json))

    def scene(self, key: tuple[str, str], data: bytes, filename: str | None) -> Any:
        """The parsed original upload (for stored animations and GLB output), cached by id."""
        from service.rigs.readers import read_rig

        # the file passed the limits in force when it was registered: re-reading it applies none of the
        # count limits, so that changing S2H_MAX_RIG_* never makes a registered rig unreadable
        return self._cached(("scene", key[0]), lambda: read_rig(data, filename, _STORED_LIMITS))

    def glb_template(self, key: tuple[str, str], data: bytes, scene: Any) -> Any:
        """The rig re-emitted for GLB output (``rigs.writer.glb_template``), cached by id like the scene."""
        from service.rigs.writer import glb_template

        return self._cached(("glb", key[0]), lambda: glb_template(data, scene.format, scene))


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


def init_worker(model_path: str, intra_op_threads: int) -> WorkerState:
    return WorkerState(model_path, intra_op_threads)


def ping(state: WorkerState) -> dict[str, Any]:
    return state.info()


# -- rigs --------------------------------------------------------------------------------------------------
def register(
    state: WorkerState, data: bytes, filename: str | None, limits: ReadLimits | None = None
) -> dict[str, Any]:
    """Parse, map, annotate: ``{"record": RigRecord.to_json(), "format": ...}``. Raises RigError (4xx)."""
    from service.rigs.register import register_rig

    record = register_rig(data, filename, limits)
    record_json = record.to_json()
    return {"record": record_json, "format": getattr(record, "format", None) or record_json.get("format")}


def override(
    state: WorkerState, record_json: dict[str, Any], overrides: dict[str, dict[str, float]]
) -> dict[str, Any]:
    """Apply ``{side: {finger: splay_rotation_deg}}`` in order; returns the new record JSON."""
    from service.rigs.register import RigRecord, apply_override

    record = RigRecord.from_json(record_json)
    for side, fingers in overrides.items():
        if side not in record.hands:
            present = ", ".join(sorted(record.hands)) or "none"
            raise InvalidInput(f"overrides.{side}: the rig has no {side} hand (hands: {present})")
        for finger, degrees in fingers.items():
            try:
                record = apply_override(record, side, finger, degrees)
            except (KeyError, ValueError) as exc:
                raise InvalidInput(f"overrides.{side}.{finger}: {exc}") from None
    result: dict[str, Any] = record.to_json()
    return result


# -- retargeting -------------------------------------------------------------------------------------------
def motion_from_animation(scene: Any, selector: str | int, fps: float | None = None) -> Any:
    """Sample the rotation tracks of one stored animation uniformly (slerp) into a ``Motion``.

    The rate is the animation's own key rate (median key spacing) rounded to a whole fps, clamped to
    [1, 120]; a single-key animation gives one frame.
    """
    from service.geometry.quat import quat_normalize, quat_slerp
    from service.retarget import Motion

    names = list(scene.animations)
    if isinstance(selector, int):
        if selector >= len(names):
            raise NotFound(
                f"the source rig's file has {len(names)} animation(s); there is no index {selector}"
            )
        animation = scene.animations[names[selector]]
    else:
        if selector not in scene.animations:
            raise NotFound(
                f"the source rig's file has no animation named {selector!r}"
                + (f" (it has {', '.join(map(repr, names[:10]))})" if names else " (it has none)")
            )
        animation = scene.animations[selector]
    if not animation.rotations:
        raise InvalidInput(f"animation {animation.name!r} has no rotation tracks")
    if fps is None:
        spacings = np.concatenate(
            [np.diff(t.times) for t in animation.rotations.values() if len(t.times) > 1] or [[]]
        )
        spacings = spacings[spacings > 1e-6]
        fps = float(np.clip(np.round(1.0 / np.median(spacings)), 1, 120)) if spacings.size else 30.0
    start = min(float(t.times[0]) for t in animation.rotations.values())
    end = max(float(t.times[-1]) for t in animation.rotations.values())
    frames = max(1, round((end - start) * fps) + 1)
    times = start + np.arange(frames) / fps
    rotations: dict[str, np.ndarray] = {}
    for node, track in animation.rotations.items():
        values = quat_normalize(track.values)
        if len(track.times) == 1:
            rotations[scene.names[node]] = np.repeat(values[:1], frames, axis=0)
            continue
        if track.interpolation == "STEP":
            idx = np.clip(np.searchsorted(track.times, times, side="right") - 1, 0, len(track.times) - 1)
            rotations[scene.names[node]] = values[idx]
            continue
        idx = np.clip(np.searchsorted(track.times, times, side="right") - 1, 0, len(track.times) - 2)
        t0, t1 = track.times[idx], track.times[idx + 1]
        u = np.clip((times - t0) / np.maximum(t1 - t0, 1e-12), 0.0, 1.0)
        rotations[scene.names[node]] = quat_slerp(values[idx], values[idx + 1], u)
    return Motion.parse(fps, rotations)


def _motion(state: WorkerState, spec: dict[str, Any], source: dict[str, Any]) -> Any:
    from service.retarget import Motion

    if "animation" in spec:
        if source.get("file") is None:  # pragma: no cover - the API always sends it for animation motions
            raise InvalidInput("the source rig's file is needed for an animation motion")
        scene = state.scene(tuple(source["key"]), source["file"], source.get("filename"))
        return motion_from_animation(scene, spec["animation"])
    return Motion.parse(spec["fps"], spec["rotations"])


def retarget(
    state: WorkerState,
    request: dict[str, Any],
    source_record: dict[str, Any],
    target_record: dict[str, Any],
    source_file: bytes | None = None,
    target_file: bytes | None = None,
) -> dict[str, Any]:
    """Run one retarget (the arguments of :func:`service.jobs.task_args`). ``request``::

        {"source": {"key": [id, etag], "filename": str | None}, "target": {... same ...},
         "motion": {...wire motion...}, "mode": str, "hands": {...} | None,
         "frame_policy": "native" | "resample", "outputs": ["json"] | ["glb"] | ["json", "glb"],
         "max_frames": int}

    The records are ``RigRecord.to_json()``; the source's file comes with an ``{"animation": ...}`` motion,
    the target's with GLB output.

    Returns ``{"frames": T, "json": bytes | None, "glb": bytes | None, "glb_warnings": [...],
    "glb_error": problem | None}``.
    """
    from service.retarget import retarget as run_retarget

    source = {**request["source"], "record": source_record, "file": source_file}
    target = {**request["target"], "record": target_record, "file": target_file}
    motion = _motion(state, request["motion"], source)
    max_frames = int(request["max_frames"])
    if motion.frames > max_frames:  # known only now for {"animation": ...} motions
        sync, semantic = bool(request.get("sync", True)), semantic_refinement_on(request)
        raise TooManyFrames.for_clip(motion.frames, max_frames, sync=sync, semantic=semantic)
    mode = request["mode"]
    if mode == "asrn" and state.model is None:
        raise ModelUnavailable(
            "mode 'asrn' needs the ASRN model, which is not loaded"
            + (f" ({state.model_error})" if state.model_error else "")
            + "; modes 'tbs_copy' and 'copy' work without it"
        )
    src = state.rig(tuple(source["key"]), source["record"])
    dst = state.rig(tuple(target["key"]), target["record"])
    result = run_retarget(
        src,
        dst,
        motion,
        mode=mode,
        hands=request.get("hands"),
        model=state.model,
        frame_policy=request.get("frame_policy", "native"),
        anatomical_clamp=bool(request.get("anatomical_clamp", True)),
        keep_contacts=bool(request.get("keep_contacts", True)),
        semantic_refinement=bool(request.get("semantic_refinement", False)),
        scores="json" in request["outputs"],  # a GLB carries no scores: skip them (docs/performance.md)
    )
    out: dict[str, Any] = {"frames": int(result.frames), "json": None, "glb": None, "glb_warnings": []}
    outputs = request["outputs"]
    if "glb" in outputs:
        try:
            out["glb"], out["glb_warnings"] = _write_glb(state, target, result)
        except Exception as exc:
            if "json" not in outputs:
                raise
            from service.workers import problem_of

            out["glb_error"] = problem_of(exc)
    if "json" in outputs:
        body: dict[str, Any] = {
            "mode": result.mode,
            "fps": float(result.fps),
            "frames": int(result.frames),
            "rotations": {name: np.asarray(q, dtype=np.float64) for name, q in result.rotations.items()},
        }
        if result.translations:
            body["translations"] = {
                name: np.asarray(p, np.float64) for name, p in result.translations.items()
            }
        body["scores"] = {side: {k: float(v) for k, v in s.items()} for side, s in result.scores.items()}
        body["warnings"] = list(result.warnings)
        out["json"] = orjson.dumps(body, option=orjson.OPT_SERIALIZE_NUMPY)
    return out


def _write_glb(state: WorkerState, target: dict[str, Any], result: Any) -> tuple[bytes, list[str]]:
    """The target rig's file with one animation holding the result (validator-clean; see rigs.writer)."""
    from service.rigs.writer import write_animated_glb

    if target.get("file") is None:  # pragma: no cover - the API always sends it for GLB output
        raise InvalidInput("the target rig's file is needed for GLB output")
    key = tuple(target["key"])
    scene = state.scene(key, target["file"], target.get("filename"))
    glb, warnings = write_animated_glb(
        target["file"],
        scene.format,
        scene,
        {scene.node_index(name): q for name, q in result.rotations.items()},
        {scene.node_index(name): p for name, p in result.translations.items()} or None,
        fps=float(result.fps),
        template=state.glb_template(key, target["file"], scene),
    )
    return glb, [*result.warnings, *warnings]
