"""Use cases: submit a retarget job, and run one (whichever runner claimed it: in-process or PostgreSQL)."""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from typing import Any

from starlette.concurrency import run_in_threadpool

from service.app.retarget import check_clip, check_target_animation, get_rig, task_arguments
from service.core.errors import (
    INTERNAL_ERROR,
    Overloaded,
    StoreUnavailable,
    WorkerCrashed,
    problem_from_exception,
)
from service.jobs.runner import STORE_PATIENCE_S, STORE_RETRY_S, until_stored
from service.runtime.pool import WorkerPool
from service.settings import Settings
from service.store import JobRow, Store

log = logging.getLogger("s2h.jobs")

#: a job whose worker died is tried this many times in all
_ATTEMPTS_AFTER_CRASH = 2
#: how long a job refused by a full pool waits before it asks again
_OVERLOADED_WAIT_S = 0.5


async def submit_job(
    store: Store,
    settings: Settings,
    tenant: str,
    request: dict[str, Any],
    stored_request: dict[str, Any],
    *,
    frames: int | None,
    nodes: int | None,
    idempotency_key: str | None,
    wake: Callable[[], None],
) -> JobRow:
    """Queue a job: ``stored_request`` is the validated request as JSON (another replica may run it);
    unknown rigs (and a ``target_animation`` the target lacks) are a 4xx now, not later in the job; ``wake``
    tells the runner."""
    check_clip(frames, nodes, request, settings, sync=False)
    for field in [f for f in ("source_rig", "target_rig") if f in request]:  # landmarks: no source rig
        rig = await run_in_threadpool(get_rig, store, tenant, request[field], field)
        if field == "target_rig" and request.get("target_animation") is not None:  # parses the record
            await run_in_threadpool(check_target_animation, rig, request["target_animation"])
    row = await run_in_threadpool(
        lambda: store.create_job(
            tenant,
            stored_request,
            max_active=settings.max_queued_jobs,
            idempotency_key=idempotency_key,
            idempotency_ttl_s=settings.idempotency_key_ttl_s,
        )
    )
    if row is None:
        raise Overloaded(f"{settings.max_queued_jobs} jobs are already queued or running", retry_after=10)
    wake()
    return row


async def run_job(store: Store, pool: WorkerPool, settings: Settings, job: JobRow) -> None:
    """Compute both representations (JSON and GLB) of a claimed job and store them, or store its problem.
    A job refused by a full pool or by its tenant's quota (429) waits and asks again; a job whose worker
    died is tried once more."""
    try:
        max_frames = settings.max_frames(sync=False)

        def arguments() -> tuple[Any, ...]:
            return task_arguments(
                store, job.tenant, job.request, outputs=("json", "glb"), max_frames=max_frames, sync=False
            )

        crashes, stalled = 0, 0.0
        while True:
            try:
                out = await pool.run(
                    "retarget",
                    timeout_s=settings.job_timeout_s,
                    prepare=arguments,
                    tenant=job.tenant,
                    cost=_frames(job.request),
                )
                break
            except Overloaded:
                await asyncio.sleep(_OVERLOADED_WAIT_S)
            except WorkerCrashed:
                crashes += 1
                if crashes >= _ATTEMPTS_AFTER_CRASH:
                    raise
            except StoreUnavailable:  # its rigs could not be read: wait for the database
                await asyncio.sleep(STORE_RETRY_S)
                if (stalled := stalled + STORE_RETRY_S) > STORE_PATIENCE_S:
                    raise
        await until_stored(
            lambda: store.finish_job(
                job.tenant,
                job.id,
                frames=int(out["frames"]),
                result_json=out["json"],
                result_glb=out.get("glb"),
                glb_error=out.get("glb_error"),
            ),
            f"the result of job {job.id}",
        )
    except asyncio.CancelledError:
        raise
    except BaseException as exc:
        problem = _problem(exc)
        try:
            failure = f"the failure of job {job.id}"
            await until_stored(lambda: store.fail_job(job.tenant, job.id, problem), failure)
        except Exception:
            log.exception("cannot record the failure of job %s", job.id)


def _frames(request: dict[str, Any]) -> int:
    """The frames of a stored job's wire motion (0 for an ``{"animation"}`` motion: its worker counts)."""
    landmarks = request.get("source_landmarks")
    if isinstance(landmarks, dict):
        return len(landmarks.get("positions") or ())
    rotations = request.get("motion", {}).get("rotations")
    if not isinstance(rotations, dict) or not rotations:
        return 0
    return len(next(iter(rotations.values())))


def _problem(exc: BaseException) -> dict[str, Any]:
    rendered = problem_from_exception(exc)
    if rendered is not None:
        return rendered[0]
    log.error("job failed unexpectedly", exc_info=exc)
    return dict(INTERNAL_ERROR)
