"""``/v1/jobs`` across replicas: the job queue is procrastinate on the shared PostgreSQL database.

With the PostgreSQL store, :class:`ProcrastinateRunner` takes the place of
:class:`service.jobs.runner.JobRunner`'s polling loop (same :class:`~service.jobs.runner.Runner` interface:
``start``/``stop``/``wake``) while the work itself is the same (:func:`service.app.jobs.run_job`: load the
rigs, run the retarget on this replica's worker pool, store JSON + GLB):

* ``PostgresStore.create_job`` defers a procrastinate job (task ``s2h.retarget_job``, queue ``s2h``) in the
  same transaction as the job row; any replica's procrastinate worker fetches it (``LISTEN/NOTIFY``, with a
  one-second polling fallback) and runs it on the replica's event loop, at most ``pool.size - 1`` at once
  (at least one) so synchronous requests keep a worker.
* Each procrastinate worker sends heartbeats; every few seconds each replica asks procrastinate for jobs
  whose worker stopped beating for ``S2H_JOB_LEASE_S`` (a replica killed mid-job) and retries them, so
  another replica runs them. The job row counts attempts: past the store's ``max_attempts`` the job fails
  with a ``worker-lost`` problem instead of being retried forever.
* A graceful stop (SIGTERM) aborts the jobs in flight with procrastinate's shutdown reason, which retries
  them at once on another replica, and the store hands their rows back.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging

import procrastinate

from service.jobs.runner import RunJob, until_stored
from service.settings import Settings
from service.store.postgres import QUEUE, TASK_NAME, PostgresStore

log = logging.getLogger("s2h.jobs")


class ProcrastinateRunner:
    def __init__(self, store: PostgresStore, run: RunJob, concurrency: int, settings: Settings) -> None:
        self.store = store
        self.run = run
        self.lease_s = settings.job_lease_s
        self.concurrency = concurrency
        self.app = procrastinate.App(
            connector=procrastinate.PsycopgConnector(
                conninfo=settings.database_url.get_secret_value(), min_size=1, max_size=4
            )
        )
        self.app.task(name=TASK_NAME, queue=QUEUE, retry=procrastinate.RetryStrategy(max_attempts=10))(
            self._retarget_job
        )
        self._worker: asyncio.Task[None] | None = None
        self._reaper: asyncio.Task[None] | None = None

    async def _retarget_job(self, tenant: str, job_id: str) -> None:
        job = await until_stored(lambda: self.store.start_job(tenant, job_id), f"job {job_id}")
        if job is None:  # finished already (a retry after the fact), unknown, or out of attempts
            return
        await self.run(job)

    def wake(self) -> None:
        """Nothing to do: procrastinate's LISTEN/NOTIFY wakes every replica's worker."""

    async def start(self) -> None:
        await self.app.open_async()
        self._worker = asyncio.create_task(self._supervise(), name="s2h-procrastinate-worker")
        self._reaper = asyncio.create_task(self._retry_stalled(), name="s2h-stalled-jobs")

    async def _supervise(self) -> None:
        """Run the procrastinate worker; if it stops on an error (the database went away), start it again."""
        while True:
            try:
                await self.app.run_worker_async(
                    queues=[QUEUE],
                    concurrency=self.concurrency,
                    name="s2h",
                    wait=True,
                    install_signal_handlers=False,
                    listen_notify=True,
                    fetch_job_polling_interval=1.0,
                    abort_job_polling_interval=5.0,
                    update_heartbeat_interval=max(0.2, self.lease_s / 4),
                    stalled_worker_timeout=self.lease_s,
                    shutdown_graceful_timeout=0.0,
                    delete_jobs="successful",
                )
            except asyncio.CancelledError:
                raise
            except Exception:
                log.exception("the job worker stopped; restarting it in 2 s")
            await asyncio.sleep(2.0)

    async def _retry_stalled(self) -> None:
        """Jobs of workers without a heartbeat for a lease (their replica died) go back to the queue."""
        while True:
            await asyncio.sleep(max(0.5, self.lease_s / 2))
            try:
                stalled = await self.app.job_manager.get_stalled_jobs(
                    queue=QUEUE, seconds_since_heartbeat=self.lease_s
                )
                for job in stalled:
                    log.warning("retrying job %s: its replica stopped sending heartbeats", job.id)
                    await self.app.job_manager.retry_job(job)
            except asyncio.CancelledError:
                raise
            except Exception:
                log.exception("cannot look for stalled jobs; trying again")

    async def stop(self) -> None:
        for task in (self._reaper, self._worker):
            if task is not None:
                task.cancel()
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await task
        with contextlib.suppress(Exception):
            await self.app.close_async()
