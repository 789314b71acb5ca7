"""Use case: a synchronous retarget, and the task arguments every retarget (sync or job) sends a worker."""

from __future__ import annotations

from typing import Any

import numpy as np

from service.core.errors import InvalidInput, NotFound, TooManyFrames
from service.retarget.landmarks import POINTS, positions_array
from service.retarget.timeline import pick_animation
from service.runtime.gcpause import gc_paused
from service.runtime.pool import Reservation, WorkerPool
from service.runtime.shared import Shared
from service.settings import Settings
from service.store import RigRow, Store
from service.tasks.retarget import RetargetTask, RigRef

#: what a rig record counts for in a worker's shared arguments (about its size as Python objects)
_RECORD_BYTES = 2**18


def get_rig(store: Store, tenant: str, rig_id: str, field: str) -> RigRow:
    """The stored rig the request field ``field`` names, or :class:`NotFound` naming the field."""
    row = store.get_rig(tenant, rig_id)
    if row is None:
        raise NotFound(f"{field}: no rig with id {rig_id!r}", field=field)
    return row


def check_target_animation(target: RigRow, selector: str | int | None) -> None:
    """Refuse a ``target_animation`` the target rig's record does not list, before any work (a record
    stored before records listed animations is left to the worker, which reads the file)."""
    if selector is not None and "animations" in target.record:  # the record is parsed only here
        names = [str(a["name"]) for a in target.record["animations"]]
        pick_animation(names, selector, "target_animation", "target")


def check_clip(
    frames: int | None, nodes: int | None, request: dict[str, Any], settings: Settings, *, sync: bool
) -> int:
    """The clip limit (sync or job); raises when a wire motion's size is over it. An ``{"animation": ...}``
    motion (``frames`` None) is checked by the worker task against the same limit."""
    max_frames = settings.max_frames(sync=sync)
    if nodes is not None and nodes > settings.max_nodes_per_motion:
        raise InvalidInput(
            f"the motion animates {nodes} nodes; at most {settings.max_nodes_per_motion} are allowed"
        )
    if frames is not None and frames > max_frames:
        raise TooManyFrames.for_clip(frames, max_frames, sync=sync)
    return max_frames


def task_arguments(
    store: Store,
    tenant: str,
    request: dict[str, Any],
    *,
    outputs: tuple[str, ...],
    max_frames: int,
    sync: bool,
) -> tuple[Any, ...]:
    """The arguments of the ``retarget`` worker task: the task, the two records and the files where needed
    (records and files as :class:`~service.runtime.shared.Shared`: a worker that has them is not sent them
    again, and a file it has is not even read from the store).

    Blocking (store reads; a stored job's lists become arrays): passed to the pool as ``prepare``, so it runs
    in the slot thread right before the task is sent, off the event loop without a thread hop of its own.
    A ``source_landmarks`` request has no source rig to read: the worker builds one from the landmarks.
    A ``target_animation`` needs the target's file for either output: its stored animation is the timeline."""
    landmarks = request.get("source_landmarks")
    fixing = request.get("target_animation") is not None
    target_file = "glb" in outputs or fixing
    if landmarks is not None:
        target = get_rig(store, tenant, request["target_rig"], "target_rig")
        check_target_animation(target, request.get("target_animation"))
        points = positions_array(landmarks["positions"], POINTS[landmarks["layout"]])  # a stored job: lists
        task = RetargetTask(
            source=None,
            target=RigRef((target.id, target.etag), target.filename),
            motion=None,
            outputs=outputs,
            max_frames=max_frames,
            sync=sync,
            source_landmarks={**landmarks, "positions": points},
            **RetargetTask.options(request),
        )
        return task, None, shared_record(target), None, _file(store, target) if target_file else None
    motion = request["motion"]
    source, target = (get_rig(store, tenant, request[field], field) for field in ("source_rig", "target_rig"))
    check_target_animation(target, request.get("target_animation"))
    task = RetargetTask(
        source=RigRef((source.id, source.etag), source.filename),
        target=RigRef((target.id, target.etag), target.filename),
        motion=_compact_motion(motion),
        outputs=outputs,
        max_frames=max_frames,
        sync=sync,
        **RetargetTask.options(request),
    )
    return (
        task,
        shared_record(source),
        shared_record(target),
        _file(store, source) if "animation" in motion else None,
        _file(store, target) if target_file else None,
    )


def shared_record(row: RigRow) -> Shared:
    """A rig's record as a worker's shared argument (sent only to a worker that lacks it)."""
    return Shared(("record", row.id, row.etag), _RECORD_BYTES, lambda: row.record)


def _file(store: Store, row: RigRow) -> Shared:
    def load() -> bytes:
        stored = store.get_rig_file(row.tenant, row.id)
        if stored is None:
            raise NotFound(f"no rig with id {row.id!r}")
        return stored[0]

    return Shared(("file", row.id), row.size, load)  # an id names its bytes (a keyed hash of them)


def _compact_motion(motion: dict[str, Any]) -> dict[str, Any]:
    """Rotation tracks as float64 arrays, pickled to the worker as one buffer each instead of ≈ 5 Python
    objects per frame (a stored job's request holds JSON lists; the synchronous route sends arrays)."""
    rotations = motion.get("rotations")
    if not isinstance(rotations, dict) or all(isinstance(q, np.ndarray) for q in rotations.values()):
        return motion
    try:
        with gc_paused():
            arrays = {name: np.asarray(q, dtype=np.float64) for name, q in rotations.items()}
    except (TypeError, ValueError):  # pragma: no cover - stored requests were validated; the worker reports
        return motion
    return {**motion, "rotations": arrays}


async def retarget(
    store: Store,
    pool: WorkerPool,
    settings: Settings,
    tenant: str,
    request: dict[str, Any],
    *,
    frames: int | None,
    nodes: int | None,
    output: str,
    reservation: Reservation | None = None,
) -> dict[str, Any]:
    """Retarget now: ``{"frames", "json" | "glb", "glb_warnings"}`` (the worker task's answer)."""
    max_frames = check_clip(frames, nodes, request, settings, sync=True)

    def arguments() -> tuple[Any, ...]:  # the stored rigs are read in the pool's slot thread
        return task_arguments(store, tenant, request, outputs=(output,), max_frames=max_frames, sync=True)

    out: dict[str, Any] = await pool.run(
        "retarget",
        timeout_s=settings.request_timeout_s,
        prepare=arguments,
        tenant=tenant,
        cost=frames or 0,
        reservation=reservation,
        express=frames is not None and frames <= settings.express_max_frames,
    )
    return out
