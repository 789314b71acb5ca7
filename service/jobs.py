"""Retarget requests as tasks (sync and async) and the background runner for ``/v1/jobs``.

A job is a row in the store (queued → running → succeeded | failed), so jobs survive a restart: at start-up
jobs left ``running`` go back to ``queued``. The runner claims the oldest queued job whenever a worker is
free (at most ``pool.size - 1`` jobs in flight, at least one, so with two or more workers synchronous requests
always keep a worker; with one worker a running job delays them), computes both
representations (JSON and GLB) and stores them; a job refused by a full pool is retried, a job whose worker
died is retried once, every other failure is stored as the job's problem body.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from functools import partial
from typing import Any

import numpy as np
from starlette.concurrency import run_in_threadpool

from service.errors import (
    NotFound,
    Overloaded,
    WorkerCrashed,
    internal_error_response,
    problem_from_exception,
)
from service.gcutil import gc_paused
from service.settings import Settings
from service.store import JobRow, RigRow, Store
from service.workers import Shared, WorkerPool

log = logging.getLogger("s2h.jobs")

_ATTEMPTS_AFTER_CRASH = 2


def get_rig(store: Store, tenant: str, rig_id: str, field: str) -> RigRow:
    """The stored rig the request field ``field`` names, or :class:`NotFound` naming the field."""
    row = store.get_rig(tenant, rig_id)
    if row is None:
        raise NotFound(f"{field}: no rig with id {rig_id!r}", field=field)
    return row


async def load_rig(store: Store, tenant: str, rig_id: str, field: str) -> RigRow:
    """:func:`get_rig` off the event loop."""
    return await run_in_threadpool(get_rig, store, tenant, rig_id, field)


def task_args(
    store: Store, tenant: str, request: dict[str, Any], *, outputs: list[str], max_frames: int, sync: bool
) -> tuple[Any, ...]:
    """The arguments of ``service.usecases.retarget``: the request, the two records and the files where needed
    (the records and files as :class:`~service.workers.Shared`: a worker that has them is not sent them
    again, and a file it has is not even read from the store).

    Blocking (store reads; a long stored job's lists become arrays): the retarget tasks pass it to the pool
    as ``prepare``, so it runs in the slot thread right before the task is sent, off the event loop without
    a thread hop of its own (each hop costs a wake-up on a busy 2-core box; docs/performance.md)."""
    motion = request["motion"]
    source, target = (get_rig(store, tenant, request[field], field) for field in ("source_rig", "target_rig"))
    payload = {
        # every request field as validated (mode, hands, frame_policy, anatomical_clamp, keep_contacts, ...):
        # a new RetargetRequest field reaches the worker without a change here; the worker applies the
        # defaults of fields that a job stored by an older version lacks
        **{k: v for k, v in request.items() if k not in ("source_rig", "target_rig", "motion")},
        "source": {"key": [source.id, source.etag], "filename": source.filename},
        "target": {"key": [target.id, target.etag], "filename": target.filename},
        "motion": _compact_motion(motion),
        "outputs": outputs,
        "max_frames": max_frames,
        "sync": sync,
    }
    return (
        payload,
        _record(source),
        _record(target),
        _file(store, source) if "animation" in motion else None,
        _file(store, target) if "glb" in outputs else None,
    )


#: what a rig record counts for in a worker's shared arguments (about its size as Python objects)
_RECORD_BYTES = 2**18


def _record(row: RigRow) -> Shared:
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


def _problem(exc: BaseException) -> dict[str, Any]:
    rendered = problem_from_exception(exc)
    if rendered is not None:
        return rendered[0]
    log.error("job failed unexpectedly", exc_info=exc)
    import orjson

    body: dict[str, Any] = orjson.loads(internal_error_response().body)
    return body


class JobRunner:
    def __init__(self, store: Store, pool: WorkerPool, settings: Settings) -> None:
        self.store = store
        self.pool = pool
        self.settings = settings
        self._wake = asyncio.Event()
        self._task: asyncio.Task[None] | None = None
        self._inflight: set[asyncio.Task[None]] = set()

    def wake(self) -> None:
        self._wake.set()

    async def start(self) -> None:
        requeued = await run_in_threadpool(self.store.requeue_running_jobs)
        if requeued:
            log.info("requeued %d job(s) interrupted by a restart", requeued)
        self._task = asyncio.create_task(self._loop(), name="s2h-job-runner")

    async def stop(self) -> None:
        tasks = [t for t in (self._task, *self._inflight) if t is not None]
        for task in tasks:
            task.cancel()
        for task in tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task

    async def _loop(self) -> None:
        slots = asyncio.Semaphore(max(1, self.pool.size - 1))  # keep a worker for synchronous requests
        while True:
            await slots.acquire()
            try:
                job = await run_in_threadpool(self.store.claim_next_job)
            except Exception:
                log.exception("cannot claim a job")
                job = None
            if job is None:
                slots.release()
                self._wake.clear()
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(self._wake.wait(), timeout=1.0)
                continue
            task = asyncio.create_task(self._run(job))
            self._inflight.add(task)
            task.add_done_callback(self._inflight.discard)
            task.add_done_callback(lambda _: slots.release())

    async def _run(self, job: JobRow) -> None:
        try:
            arguments = partial(
                task_args,
                self.store,
                job.tenant,
                job.request,
                outputs=["json", "glb"],
                max_frames=self.settings.max_frames(job.request, sync=False),
                sync=False,
            )
            crashes = 0
            while True:
                try:
                    out = await self.pool.run(
                        "service.usecases:retarget", timeout_s=self.settings.job_timeout_s, prepare=arguments
                    )
                    break
                except Overloaded:
                    await asyncio.sleep(0.5)
                except WorkerCrashed:
                    crashes += 1
                    if crashes >= _ATTEMPTS_AFTER_CRASH:
                        raise
            await run_in_threadpool(
                lambda: self.store.finish_job(
                    job.tenant,
                    job.id,
                    frames=int(out["frames"]),
                    result_json=out["json"],
                    result_glb=out.get("glb"),
                    glb_error=out.get("glb_error"),
                )
            )
        except asyncio.CancelledError:
            raise
        except BaseException as exc:
            problem = _problem(exc)
            try:
                await run_in_threadpool(self.store.fail_job, job.tenant, job.id, problem)
            except Exception:
                log.exception("cannot record the failure of job %s", job.id)
