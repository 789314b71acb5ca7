"""PostgreSQL implementation of :class:`service.store.base.Store`, selected by ``S2H_DATABASE_URL``.

Same behaviour as :class:`service.store.sqlite.SQLiteStore`, shared by every replica of the service:

* **Schema**: versioned SQL files (:mod:`service.store.pg_migrate`), applied at start-up under an advisory
  lock. The keyed-id secret is created once (``INSERT … ON CONFLICT DO NOTHING``) and read back, so every
  replica derives the same rig ids.
* **Rigs**: one row per rig — record (orjson text, key order kept) and the original upload (``bytea``) in
  the same row, written by one ``INSERT … ON CONFLICT DO NOTHING``: a rig is fully present or absent, and two
  replicas registering the same bytes at once produce one record (the loser gets the winner's row and
  ``created = False``).
* **Jobs**: the row (request, status, attempts, results) is the source of truth for the API; the queue entry
  is procrastinate's (:mod:`service.jobs.postgres`), deferred in the same transaction as the row. The replica
  that procrastinate hands a job to marks it running with :meth:`PostgresStore.start_job` (attempt + 1; past
  ``max_attempts`` it fails with a ``worker-lost`` problem) and holds a lease that a heartbeat thread renews
  until ``finish_job``/``fail_job``. :meth:`claim_next_job` (``SELECT … FOR UPDATE SKIP LOCKED`` over queued
  rows and rows whose lease expired) keeps the :class:`service.store.base.Store` contract for the in-process
  runner and the contract tests.
* **Idempotency**: ``job_keys`` maps ``(tenant, Idempotency-Key)`` to the job and the sha256 of its request;
  job creation is serialised by a transaction-scoped advisory lock, so the bound on active jobs and the key
  check hold across replicas.
"""

from __future__ import annotations

import hashlib
import logging
import math
import secrets
import threading
import time
import uuid
from collections.abc import Callable
from datetime import UTC, datetime
from functools import partial
from typing import Any, Literal, TypeVar

import psycopg
from psycopg_pool import ConnectionPool

from service.core.errors import StoreUnavailable
from service.store.base import (
    JOB_COLUMNS,
    NO_QUOTA,
    RIG_COLUMNS,
    JobRow,
    RigQuota,
    RigRow,
    create_job_in,
    dumps,
    stored_record,
    tenant_rig_id,
)
from service.store.pg_migrate import latest_version, migrate

log = logging.getLogger("s2h.store")

T = TypeVar("T")

_CREATE_LOCK = 0x5332485F4A4F42  # "S2H_JOB": serialises job creation (active bound, idempotency keys)
_QUOTA_LOCK = 0x53324852  # "S2HR" (with the tenant's hash): one tenant's registrations under a quota
#: after a failure to reach the database, for this long a transaction waits at most _DOWN_WAIT_S for a
#: connection (seconds)
_DOWN_WINDOW_S = 30.0
_DOWN_WAIT_S = 0.5
#: procrastinate queue and task that run jobs (service.jobs.postgres), deferred in create_job's transaction
QUEUE = "s2h"
TASK_NAME = "s2h.retarget_job"


def _ts(value: datetime) -> str:
    return value.astimezone(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


class PostgresStore:
    """Thread-safe (a psycopg connection pool); every public method is one short transaction."""

    def __init__(
        self,
        conninfo: str,
        *,
        lease_s: float = 30.0,
        max_attempts: int = 3,
        pool_size: int = 8,
        connect_timeout_s: float = 10.0,
    ) -> None:
        self.lease_s = float(lease_s)
        self.max_attempts = max_attempts
        self._timeout_s = connect_timeout_s
        self._failed_at = -math.inf  # time.monotonic() of the last failure to reach the database
        self.owner = uuid.uuid4().hex
        self._held: set[tuple[str, str]] = set()
        self._held_lock = threading.Lock()
        self._stop = threading.Event()
        try:
            migrate(conninfo)
            self._pool = ConnectionPool(
                conninfo,
                min_size=1,
                max_size=pool_size,
                timeout=connect_timeout_s,
                kwargs={"connect_timeout": max(1, int(connect_timeout_s))},
                open=False,
                name="s2h-store",
            )
            self._pool.open(wait=True, timeout=connect_timeout_s)
            self._secret = self._run(self._load_secret)
        except (psycopg.Error, OSError) as exc:
            raise StoreUnavailable(f"the registry database cannot be opened ({_reason(exc)})") from exc
        self._heartbeat = threading.Thread(target=self._beat, name="s2h-job-lease", daemon=True)
        self._heartbeat.start()

    # -- plumbing ---------------------------------------------------------------------------------------
    def _run(self, fn: Callable[[psycopg.Connection[Any]], T]) -> T:
        """One transaction (committed on return, rolled back on an exception). While the database was
        unreachable in the last :data:`_DOWN_WINDOW_S`, a connection is waited for :data:`_DOWN_WAIT_S`
        only: requests answer 503 at once during an outage instead of each waiting the connect timeout."""
        down = time.monotonic() - self._failed_at < _DOWN_WINDOW_S
        try:
            with self._pool.connection(timeout=_DOWN_WAIT_S if down else self._timeout_s) as conn:
                return fn(conn)
        except psycopg.Error as exc:
            if exc.sqlstate is None or exc.sqlstate[:2] in ("08", "57"):  # no connection, or shut down
                self._failed_at = time.monotonic()
            raise StoreUnavailable(
                f"the registry database is unavailable right now ({_reason(exc)})"
            ) from exc
        except TimeoutError as exc:  # psycopg_pool.PoolTimeout
            self._failed_at = time.monotonic()
            raise StoreUnavailable("the registry database is unavailable right now (pool timeout)") from exc

    @staticmethod
    def _load_secret(conn: psycopg.Connection[Any]) -> bytes:
        conn.execute(
            "INSERT INTO meta (key, value) VALUES ('secret', %s) ON CONFLICT (key) DO NOTHING",
            (secrets.token_bytes(32),),
        )
        row = conn.execute("SELECT value FROM meta WHERE key = 'secret'").fetchone()
        assert row is not None
        return bytes(row[0])

    def close(self, *, release_jobs: bool = True) -> None:
        """Stop the heartbeat; a graceful stop hands the jobs it holds back to the queue at once (their claim
        not counted as an attempt) instead of letting their leases run out."""
        self._stop.set()
        self._heartbeat.join(timeout=5)
        with self._held_lock:
            held = list(self._held)
            self._held.clear()
        if release_jobs and held:
            try:
                self._run(partial(self._release_held, [t for t, _ in held], [j for _, j in held]))
                log.info("handed %d running job(s) back to the queue", len(held))
            except StoreUnavailable:
                log.warning("cannot hand %d job(s) back; their leases will expire", len(held))
        self._pool.close()

    def _release_held(self, tenants: list[str], job_ids: list[str], conn: psycopg.Connection[Any]) -> None:
        conn.execute(
            "UPDATE jobs SET status = 'queued', owner = NULL, lease_until = NULL, updated_at = now(),"
            " attempts = greatest(attempts - 1, 0)"
            " WHERE status = 'running' AND owner = %s AND (tenant, id) IN"
            " (SELECT * FROM unnest(%s::text[], %s::text[]))",
            (self.owner, tenants, job_ids),
        )

    def ping(self) -> bool:
        try:
            return bool(self._run(lambda c: c.execute("SELECT 1").fetchone() == (1,)))
        except StoreUnavailable:
            return False

    def integrity_check(self) -> bool:
        row = self._run(lambda c: c.execute("SELECT max(version) FROM schema_version").fetchone())
        return row is not None and row[0] == latest_version()

    # -- rigs -------------------------------------------------------------------------------------------
    def rig_id(self, tenant: str, content: bytes) -> str:
        return tenant_rig_id(self._secret, tenant, content)

    def put_rig(
        self,
        tenant: str,
        rig_id: str,
        *,
        name: str,
        format: str,
        content: bytes,
        filename: str | None,
        media_type: str,
        record: dict[str, Any],
        quota: RigQuota = NO_QUOTA,
    ) -> tuple[RigRow, bool]:
        record_text, etag = stored_record(name, record)
        digest = hashlib.sha256(content).hexdigest()

        def insert(conn: psycopg.Connection[Any]) -> tuple[RigRow, bool]:
            existing = self._rig_row(conn, tenant, rig_id)
            if existing is not None:
                return existing, False
            if quota != NO_QUOTA:  # one tenant's registrations in turn: the count holds across replicas
                conn.execute("SELECT pg_advisory_xact_lock(%s, hashtext(%s))", (_QUOTA_LOCK, tenant))
                quota.check(*self._usage(conn, tenant), len(content))
            cur = conn.execute(
                "INSERT INTO rigs (tenant, id, name, format, content_sha256, size, filename, media_type,"
                " record, etag, original) VALUES (%s, %s, %s, %s, %s, %s, %s, %s, %s, %s, %s)"
                " ON CONFLICT (tenant, id) DO NOTHING",
                (
                    tenant,
                    rig_id,
                    name,
                    format,
                    digest,
                    len(content),
                    filename,
                    media_type,
                    record_text,
                    etag,
                    content,
                ),
            )
            created = cur.rowcount == 1
            row = self._rig_row(conn, tenant, rig_id)
            assert row is not None
            return row, created

        return self._run(insert)

    @staticmethod
    def _usage(conn: psycopg.Connection[Any], tenant: str) -> tuple[int, int]:
        row = conn.execute(
            "SELECT count(*), COALESCE(sum(size), 0) FROM rigs WHERE tenant = %s", (tenant,)
        ).fetchone()
        return (0, 0) if row is None else (int(row[0]), int(row[1]))

    def rig_usage(self, tenant: str) -> tuple[int, int]:
        return self._run(lambda conn: self._usage(conn, tenant))

    @staticmethod
    def _rig_row(conn: psycopg.Connection[Any], tenant: str, rig_id: str) -> RigRow | None:
        row = conn.execute(
            f"SELECT {RIG_COLUMNS} FROM rigs WHERE tenant = %s AND id = %s", (tenant, rig_id)
        ).fetchone()
        return None if row is None else RigRow.from_row(row, _ts)

    def get_rig(self, tenant: str, rig_id: str) -> RigRow | None:
        return self._run(lambda c: self._rig_row(c, tenant, rig_id))

    def get_rig_file(self, tenant: str, rig_id: str) -> tuple[bytes, str, str | None] | None:
        row = self._run(
            lambda c: c.execute(
                "SELECT original, media_type, filename FROM rigs WHERE tenant = %s AND id = %s",
                (tenant, rig_id),
            ).fetchone()
        )
        return None if row is None else (bytes(row[0]), str(row[1]), row[2])

    def list_rigs(self, tenant: str) -> list[RigRow]:
        rows = self._run(
            lambda c: c.execute(
                f"SELECT {RIG_COLUMNS} FROM rigs WHERE tenant = %s ORDER BY seq", (tenant,)
            ).fetchall()
        )
        return [RigRow.from_row(r, _ts) for r in rows]

    def update_rig_record(self, tenant: str, rig_id: str, record: dict[str, Any]) -> RigRow | None:
        def update(conn: psycopg.Connection[Any]) -> RigRow | None:
            current = conn.execute(
                "SELECT name FROM rigs WHERE tenant = %s AND id = %s FOR UPDATE", (tenant, rig_id)
            ).fetchone()
            if current is None:
                return None
            conn.execute(
                "UPDATE rigs SET record = %s, etag = %s WHERE tenant = %s AND id = %s",
                (*stored_record(current[0], record), tenant, rig_id),
            )
            return self._rig_row(conn, tenant, rig_id)

        return self._run(update)

    def delete_rig(self, tenant: str, rig_id: str) -> bool:
        return self._run(
            lambda c: (
                c.execute("DELETE FROM rigs WHERE tenant = %s AND id = %s", (tenant, rig_id)).rowcount == 1
            )
        )

    # -- jobs -------------------------------------------------------------------------------------------
    def create_job(
        self,
        tenant: str,
        request: dict[str, Any],
        *,
        max_active: int,
        idempotency_key: str | None = None,
        idempotency_ttl_s: float | None = None,
    ) -> JobRow | None:
        def create(conn: psycopg.Connection[Any]) -> JobRow | None:
            conn.execute("SELECT pg_advisory_xact_lock(%s)", (_CREATE_LOCK,))
            return create_job_in(
                _JobStatements(conn),
                tenant,
                request,
                max_active=max_active,
                idempotency_key=idempotency_key,
                idempotency_ttl_s=idempotency_ttl_s,
            )

        return self._run(create)

    @staticmethod
    def _job_row(conn: psycopg.Connection[Any], tenant: str, job_id: str) -> JobRow | None:
        row = conn.execute(
            f"SELECT {JOB_COLUMNS} FROM jobs WHERE tenant = %s AND id = %s", (tenant, job_id)
        ).fetchone()
        return None if row is None else JobRow.from_row(row, _ts)

    def get_job(self, tenant: str, job_id: str) -> JobRow | None:
        return self._run(lambda c: self._job_row(c, tenant, job_id))

    def claim_next_job(self) -> JobRow | None:
        lost = self._lost_problem()

        def claim(conn: psycopg.Connection[Any]) -> JobRow | None:
            conn.execute(
                "UPDATE jobs SET status = 'failed', error = %s, updated_at = now(), owner = NULL,"
                " lease_until = NULL WHERE status = 'running' AND lease_until < now() AND attempts >= %s",
                (dumps(lost), self.max_attempts),
            )
            row = conn.execute(
                "WITH next AS ("
                "  SELECT tenant, id FROM jobs"
                "  WHERE status = 'queued' OR (status = 'running' AND lease_until < now())"
                "  ORDER BY seq LIMIT 1 FOR UPDATE SKIP LOCKED)"
                " UPDATE jobs j SET status = 'running', attempts = j.attempts + 1, owner = %s,"
                "  lease_until = now() + make_interval(secs => %s), updated_at = now()"
                " FROM next WHERE j.tenant = next.tenant AND j.id = next.id"
                " RETURNING j.tenant, j.id",
                (self.owner, self.lease_s),
            ).fetchone()
            if row is None:
                return None
            with self._held_lock:
                self._held.add((row[0], row[1]))
            return self._job_row(conn, row[0], row[1])

        return self._run(claim)

    def start_job(self, tenant: str, job_id: str) -> JobRow | None:
        """The queue hands this replica job ``job_id``: mark it running here (one more attempt). ``None`` when
        there is nothing to run: unknown, already finished, or failed now because its attempts ran out."""

        def start(conn: psycopg.Connection[Any]) -> JobRow | None:
            row = conn.execute(
                "UPDATE jobs SET status = 'running', attempts = attempts + 1, owner = %s,"
                " lease_until = now() + make_interval(secs => %s), updated_at = now()"
                " WHERE tenant = %s AND id = %s AND status IN ('queued', 'running') RETURNING attempts",
                (self.owner, self.lease_s, tenant, job_id),
            ).fetchone()
            if row is None:
                return None
            if row[0] > self.max_attempts:
                conn.execute(
                    "UPDATE jobs SET status = 'failed', error = %s, owner = NULL, lease_until = NULL"
                    " WHERE tenant = %s AND id = %s",
                    (dumps(self._lost_problem()), tenant, job_id),
                )
                return None
            with self._held_lock:
                self._held.add((tenant, job_id))
            return self._job_row(conn, tenant, job_id)

        return self._run(start)

    def _lost_problem(self) -> dict[str, Any]:
        return {
            "type": "urn:s2h:problem:worker-lost",
            "title": "Worker lost",
            "status": 503,
            "detail": f"the replica running this job stopped {self.max_attempts} times; not retried again",
        }

    def _release(self, tenant: str, job_id: str) -> None:
        with self._held_lock:
            self._held.discard((tenant, job_id))

    def _beat(self) -> None:
        """Extend the lease of every job this store holds, every third of the lease."""
        while not self._stop.wait(self.lease_s / 3):
            with self._held_lock:
                held = list(self._held)
            if not held:
                continue
            try:
                self._run(partial(self._renew, [t for t, _ in held], [j for _, j in held]))
            except StoreUnavailable:
                log.warning("cannot renew the leases of %d job(s); retrying", len(held))

    def _renew(self, tenants: list[str], job_ids: list[str], conn: psycopg.Connection[Any]) -> None:
        conn.execute(
            "UPDATE jobs SET lease_until = now() + make_interval(secs => %s)"
            " WHERE status = 'running' AND owner = %s AND (tenant, id) IN"
            " (SELECT * FROM unnest(%s::text[], %s::text[]))",
            (self.lease_s, self.owner, tenants, job_ids),
        )

    def finish_job(
        self,
        tenant: str,
        job_id: str,
        *,
        frames: int,
        result_json: bytes,
        result_glb: bytes | None,
        glb_error: dict[str, Any] | None = None,
    ) -> None:
        self._run(
            lambda c: c.execute(
                "UPDATE jobs SET status = 'succeeded', updated_at = now(), frames = %s, result_json = %s,"
                " result_glb = %s, error = %s, owner = NULL, lease_until = NULL"
                " WHERE tenant = %s AND id = %s",
                (
                    frames,
                    result_json,
                    result_glb,
                    None if glb_error is None else dumps(glb_error),
                    tenant,
                    job_id,
                ),
            )
        )
        self._release(tenant, job_id)

    def fail_job(self, tenant: str, job_id: str, error: dict[str, Any]) -> None:
        self._run(
            lambda c: c.execute(
                "UPDATE jobs SET status = 'failed', updated_at = now(), error = %s, owner = NULL,"
                " lease_until = NULL WHERE tenant = %s AND id = %s AND status <> 'succeeded'",
                (dumps(error), tenant, job_id),
            )
        )
        self._release(tenant, job_id)

    def get_job_result(self, tenant: str, job_id: str, kind: Literal["json", "glb"]) -> bytes | None:
        column = "result_json" if kind == "json" else "result_glb"
        row = self._run(
            lambda c: c.execute(
                f"SELECT {column} FROM jobs WHERE tenant = %s AND id = %s AND status = 'succeeded'",
                (tenant, job_id),
            ).fetchone()
        )
        return None if row is None or row[0] is None else bytes(row[0])

    def requeue_running_jobs(self) -> int:
        """Jobs whose lease expired (their replica died) go back to ``queued``; live replicas' jobs stay."""
        return self._run(
            lambda c: (
                c.execute(
                    "UPDATE jobs SET status = 'queued', owner = NULL, lease_until = NULL, updated_at = now()"
                    " WHERE status = 'running' AND lease_until < now() AND attempts < %s",
                    (self.max_attempts,),
                ).rowcount
            )
        )


class _JobStatements:
    """:class:`service.store.base.JobStatements` on one PostgreSQL transaction (holding the creation lock)."""

    def __init__(self, conn: psycopg.Connection[Any]) -> None:
        self.conn = conn

    def job_key(self, tenant: str, key: str, ttl_s: float | None) -> tuple[str, str] | None:
        if ttl_s is not None:
            self.conn.execute(
                "DELETE FROM job_keys WHERE tenant = %s AND key = %s"
                " AND created_at < now() - make_interval(secs => %s)",
                (tenant, key, ttl_s),
            )
        row = self.conn.execute(
            "SELECT job_id, request_sha256 FROM job_keys WHERE tenant = %s AND key = %s", (tenant, key)
        ).fetchone()
        return None if row is None else (row[0], row[1])

    def active_jobs(self) -> int:
        row = self.conn.execute("SELECT count(*) FROM jobs WHERE status IN ('queued', 'running')").fetchone()
        return 0 if row is None else int(row[0])

    def insert_job(self, tenant: str, job_id: str, request_text: str) -> None:
        self.conn.execute(
            "INSERT INTO jobs (tenant, id, status, request) VALUES (%s, %s, 'queued', %s)",
            (tenant, job_id, request_text),
        )
        # the queue entry commits with the job row: never a job without its queue entry or vice versa
        self.conn.execute(
            "SELECT procrastinate_defer_jobs_v1(ARRAY[ROW(%s, %s, 0, NULL, NULL, %s::jsonb, NULL)"
            "::procrastinate_job_to_defer_v1])",
            (QUEUE, TASK_NAME, dumps({"tenant": tenant, "job_id": job_id})),
        )

    def insert_job_key(self, tenant: str, key: str, request_sha256: str, job_id: str) -> None:
        self.conn.execute(
            "INSERT INTO job_keys (tenant, key, request_sha256, job_id) VALUES (%s, %s, %s, %s)",
            (tenant, key, request_sha256, job_id),
        )

    def job(self, tenant: str, job_id: str) -> JobRow | None:
        return PostgresStore._job_row(self.conn, tenant, job_id)


def _reason(exc: BaseException) -> str:
    """A short reason without host names, users or passwords."""
    if isinstance(exc, psycopg.OperationalError):
        return "connection failed"
    sqlstate = getattr(exc, "sqlstate", None)
    return f"SQLSTATE {sqlstate}" if sqlstate else type(exc).__name__
