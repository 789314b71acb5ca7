"""Which job runner an app gets: procrastinate on the PostgreSQL store, the in-process one otherwise."""

from __future__ import annotations

import sys

from service.jobs.runner import JobRunner, RunJob, Runner
from service.settings import Settings
from service.store import Store


def job_runner_for(store: Store, run: RunJob, concurrency: int, settings: Settings) -> Runner:
    """procrastinate on the PostgreSQL store; the in-process runner on the embedded SQLite store.

    ``service.jobs.postgres`` (procrastinate, psycopg: the ``[postgres]`` extra) is imported only for a
    PostgreSQL store, whose module is loaded already when the store is one."""
    pg = sys.modules.get("service.store.postgres")
    if pg is not None and isinstance(store, pg.PostgresStore):
        from service.jobs.postgres import ProcrastinateRunner

        return ProcrastinateRunner(store, run, concurrency, settings)
    return JobRunner(store, run, concurrency)
