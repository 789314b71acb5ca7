"""The in-process job runner (embedded SQLite store): polls the store for queued jobs.

A job is a row in the store (queued → running → succeeded | failed), so jobs survive a restart: at start-up
jobs left ``running`` go back to ``queued``. The runner claims the oldest queued job whenever a worker is
free (at most ``concurrency`` jobs in flight: ``pool.size - 1``, at least one, so with two or more workers
synchronous requests always keep a worker) and hands it to ``run`` (:func:`service.app.jobs.run_job`).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Callable, Coroutine
from typing import Any, Protocol, TypeVar

from starlette.concurrency import run_in_threadpool

from service.core.errors import StoreUnavailable
from service.store import JobRow, Store

T = TypeVar("T")

log = logging.getLogger("s2h.jobs")

RunJob = Callable[[JobRow], Coroutine[Any, Any, None]]
"""Compute and store one claimed job (its result or its problem); never raises but on cancellation."""

#: how long an idle runner waits before it looks at the store again without being woken
_POLL_S = 1.0
#: a job whose store is unreachable (a database outage) asks again this often, for this long in all (s)
STORE_RETRY_S = 1.0
STORE_PATIENCE_S = 600.0


async def until_stored(fn: Callable[[], T], what: str) -> T:
    """``fn()`` (a store call) in a thread, called again while the store is unavailable, for up to
    :data:`STORE_PATIENCE_S`: a job waits out a database outage instead of failing or being lost. Then the
    last :class:`StoreUnavailable` is raised."""
    waited = 0.0
    while True:
        try:
            return await run_in_threadpool(fn)
        except StoreUnavailable:
            if waited >= STORE_PATIENCE_S:
                raise
            if waited == 0.0:
                log.warning("the store is unavailable: %s waits for it", what)
            await asyncio.sleep(STORE_RETRY_S)
            waited += STORE_RETRY_S


class Runner(Protocol):
    """What the app holds of a job runner, whichever it is."""

    def wake(self) -> None: ...

    async def start(self) -> None: ...

    async def stop(self) -> None: ...


def job_concurrency(pool_size: int) -> int:
    """Jobs in flight at once: one worker is kept for synchronous requests (with two or more)."""
    return max(1, pool_size - 1)


class JobRunner:
    def __init__(self, store: Store, run: RunJob, concurrency: int) -> None:
        self.store = store
        self.run = run
        self.concurrency = concurrency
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
        slots = asyncio.Semaphore(self.concurrency)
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
                    await asyncio.wait_for(self._wake.wait(), timeout=_POLL_S)
                continue
            task = asyncio.create_task(self.run(job))
            self._inflight.add(task)
            task.add_done_callback(self._inflight.discard)
            task.add_done_callback(lambda _: slots.release())
