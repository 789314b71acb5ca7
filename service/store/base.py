"""The storage interface the API talks to: :class:`service.store.sqlite.SQLiteStore` (embedded default) and
:class:`service.store.postgres.PostgresStore` (``S2H_DATABASE_URL``, shared by replicas) implement it.

Every method takes the tenant first: rows of one tenant are invisible to every other tenant (a lookup of
another tenant's id returns ``None``, which the API answers with 404). Methods are synchronous and short; the
API calls them from a thread (never on the event loop).
"""

from __future__ import annotations

import hashlib
import hmac
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import Any, Literal, Protocol, cast

import orjson

from service.core.errors import IdempotencyKeyReused, StorageQuotaExceeded

JobStatus = Literal["queued", "running", "succeeded", "failed"]

#: the columns both backends select for a :class:`RigRow` / :class:`JobRow`, in ``from_row``'s order
RIG_COLUMNS = "tenant, id, name, format, created_at, content_sha256, size, filename, media_type, record, etag"
JOB_COLUMNS = "tenant, id, status, created_at, updated_at, request, error, frames, result_glb IS NOT NULL"
#: members of ``RigRecord.to_json()`` that say how the registration ran, not what it produced: kept in the
#: stored record, left out of the ETag (the same upload registered on a faster machine is the same entity)
UNHASHED_RECORD_KEYS = frozenset({"timings_ms"})


def tenant_rig_id(secret: bytes, tenant: str, content: bytes) -> str:
    """The rig id both backends give ``content`` for ``tenant``: an HMAC keyed by the store's secret, so ids
    are unguessable and never collide across tenants."""
    message = tenant.encode() + b"\x00" + hashlib.sha256(content).digest()
    return hmac.new(secret, message, hashlib.sha256).hexdigest()


def dumps(value: dict[str, Any]) -> str:
    """JSON text as both backends store it (orjson, key order kept)."""
    return orjson.dumps(value).decode()


def record_etag(name: str, record: dict[str, Any]) -> str:
    """The strong entity tag of a rig's name and record content: changes whenever either does, but not with
    the record's :data:`UNHASHED_RECORD_KEYS` (the registration's timings)."""
    content = {k: v for k, v in record.items() if k not in UNHASHED_RECORD_KEYS}
    digest = hashlib.sha256(orjson.dumps({"name": name, "record": content}, option=orjson.OPT_SORT_KEYS))
    return f'"{digest.hexdigest()[:32]}"'


def stored_record(name: str, record: dict[str, Any]) -> tuple[str, str]:
    """``(record text, ETag)``: what a backend writes to a rig row's ``record`` and ``etag`` columns."""
    return dumps(record), record_etag(name, record)


def request_digest(request: dict[str, Any]) -> str:
    """The digest an ``Idempotency-Key`` is bound to: the job request, keys sorted."""
    return hashlib.sha256(orjson.dumps(request, option=orjson.OPT_SORT_KEYS)).hexdigest()


@dataclass(frozen=True)
class RigRow:
    """One registered rig, without its original upload (see :meth:`Store.get_rig_file`)."""

    tenant: str
    id: str
    name: str
    format: str
    created_at: str  # RFC 3339, UTC
    content_sha256: str
    size: int
    filename: str | None
    media_type: str
    record_text: str | bytes  # RigRecord.to_json() as stored (JSON text): parsed on first use of `record`
    etag: str  # quoted strong entity tag; changes whenever the record changes

    @cached_property
    def record(self) -> dict[str, Any]:
        """``RigRecord.to_json()`` (a retarget whose worker holds the record never parses it here)."""
        record: dict[str, Any] = orjson.loads(self.record_text)
        return record

    @classmethod
    def from_row(cls, row: tuple[Any, ...], ts: Callable[[Any], str] = str) -> RigRow:
        """A row in the column order both backends select; ``ts`` renders the backend's timestamp."""
        tenant, rig_id, name, fmt, created_at, digest, size, filename, media_type, record, etag = row
        return cls(
            tenant=tenant,
            id=rig_id,
            name=name,
            format=fmt,
            created_at=ts(created_at),
            content_sha256=digest,
            size=int(size),
            filename=filename,
            media_type=media_type,
            record_text=record,
            etag=etag,
        )


@dataclass(frozen=True)
class JobRow:
    tenant: str
    id: str
    status: JobStatus
    created_at: str
    updated_at: str
    request: dict[str, Any]
    error: dict[str, Any] | None  # the problem when failed (or, when succeeded, why there is no GLB)
    frames: int | None
    has_glb: bool

    @classmethod
    def from_row(cls, row: tuple[Any, ...], ts: Callable[[Any], str] = str) -> JobRow:
        """A row in the column order both backends select; ``ts`` renders the backend's timestamp."""
        tenant, job_id, status, created_at, updated_at, request, error, frames, has_glb = row
        return cls(
            tenant=tenant,
            id=job_id,
            status=cast(JobStatus, status),
            created_at=ts(created_at),
            updated_at=ts(updated_at),
            request=orjson.loads(request),
            error=None if error is None else orjson.loads(error),
            frames=None if frames is None else int(frames),
            has_glb=bool(has_glb),
        )


class JobStatements(Protocol):
    """The statements :func:`create_job_in` runs, inside one transaction of a backend (each backend's SQL)."""

    def job_key(self, tenant: str, key: str, ttl_s: float | None) -> tuple[str, str] | None:
        """``(job id, request sha256)`` of the job created earlier with this ``Idempotency-Key``; a key
        older than ``ttl_s`` seconds is forgotten (deleted) and gives ``None``."""
        ...

    def active_jobs(self) -> int:
        """How many jobs, of every tenant, are ``queued`` or ``running``."""
        ...

    def insert_job(self, tenant: str, job_id: str, request_text: str) -> None:
        """A new ``queued`` job (and, where the backend has one, its queue entry)."""
        ...

    def insert_job_key(self, tenant: str, key: str, request_sha256: str, job_id: str) -> None: ...

    def job(self, tenant: str, job_id: str) -> JobRow | None: ...


@dataclass(frozen=True)
class RigQuota:
    """What one tenant may store (0 = no cap): rigs, and bytes of their uploads."""

    max_rigs: int = 0
    max_bytes: int = 0

    def check(self, rigs: int, stored: int, size: int) -> None:
        """Raise :class:`StorageQuotaExceeded` if one more rig of ``size`` bytes would pass a cap (the tenant
        has ``rigs`` rigs of ``stored`` bytes now)."""
        if self.max_rigs and rigs >= self.max_rigs:
            raise StorageQuotaExceeded(
                f"this tenant has {rigs} rigs stored; at most {self.max_rigs} are allowed "
                "(S2H_TENANT_MAX_RIGS): delete one to register another",
                quota="rigs",
                limit=self.max_rigs,
                used=rigs,
            )
        if self.max_bytes and stored + size > self.max_bytes:
            raise StorageQuotaExceeded(
                f"this tenant's rigs hold {stored} bytes; this upload of {size} would pass the limit of "
                f"{self.max_bytes} (S2H_TENANT_MAX_STORED_MB): delete rigs to make room",
                quota="stored-bytes",
                limit=self.max_bytes,
                used=stored,
            )


NO_QUOTA = RigQuota()


def create_job_in(
    sql: JobStatements,
    tenant: str,
    request: dict[str, Any],
    *,
    max_active: int,
    idempotency_key: str | None = None,
    idempotency_ttl_s: float | None = None,
) -> JobRow | None:
    """:meth:`Store.create_job` on one open transaction: a replay of ``idempotency_key`` (younger than
    ``idempotency_ttl_s``) answers the job it created (:class:`IdempotencyKeyReused` for another request),
    ``None`` past ``max_active`` active jobs, else a new ``queued`` job (bound to the key when one came)."""
    digest = request_digest(request)
    if idempotency_key is not None:
        known = sql.job_key(tenant, idempotency_key, idempotency_ttl_s)
        if known is not None:
            job_id, known_digest = known
            if known_digest != digest:
                raise IdempotencyKeyReused()
            return sql.job(tenant, job_id)
    if sql.active_jobs() >= max_active:
        return None
    job_id = uuid.uuid4().hex
    sql.insert_job(tenant, job_id, dumps(request))
    if idempotency_key is not None:
        sql.insert_job_key(tenant, idempotency_key, digest, job_id)
    return sql.job(tenant, job_id)


class Store(Protocol):
    def rig_id(self, tenant: str, content: bytes) -> str:
        """The id ``content`` gets for ``tenant``: a keyed hash, unguessable without the store's secret."""
        ...

    def ping(self) -> bool: ...

    def integrity_check(self) -> bool: ...

    def close(self) -> None: ...

    # rigs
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
        """Insert a rig atomically; ``(row, created)``; an existing id returns the stored row, ``False``.
        A new rig that would pass the tenant's ``quota`` raises :class:`StorageQuotaExceeded` (checked in
        the same transaction)."""
        ...

    def rig_usage(self, tenant: str) -> tuple[int, int]:
        """``(rigs, bytes of their uploads)`` the tenant has stored."""
        ...

    def get_rig(self, tenant: str, rig_id: str) -> RigRow | None: ...

    def get_rig_file(self, tenant: str, rig_id: str) -> tuple[bytes, str, str | None] | None:
        """``(original bytes, media type, filename)``."""
        ...

    def list_rigs(self, tenant: str) -> list[RigRow]: ...

    def update_rig_record(self, tenant: str, rig_id: str, record: dict[str, Any]) -> RigRow | None: ...

    def delete_rig(self, tenant: str, rig_id: str) -> bool: ...

    # jobs
    def create_job(
        self,
        tenant: str,
        request: dict[str, Any],
        *,
        max_active: int,
        idempotency_key: str | None = None,
        idempotency_ttl_s: float | None = None,
    ) -> JobRow | None:
        """A new queued job, or ``None`` when ``max_active`` jobs are already queued or running.

        With ``idempotency_key``: the job created earlier with that key and the same request (no new job),
        :class:`service.core.errors.IdempotencyKeyReused` when the key came with a different request; a key
        older than ``idempotency_ttl_s`` is forgotten (the request makes a new job).
        """
        ...

    def get_job(self, tenant: str, job_id: str) -> JobRow | None: ...

    def claim_next_job(self) -> JobRow | None:
        """Mark the oldest queued job (any tenant) running and return it."""
        ...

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
        """Store both representations; ``glb_error`` is the problem when only the GLB could not be written."""
        ...

    def fail_job(self, tenant: str, job_id: str, error: dict[str, Any]) -> None: ...

    def get_job_result(self, tenant: str, job_id: str, kind: Literal["json", "glb"]) -> bytes | None: ...

    def requeue_running_jobs(self) -> int:
        """At start-up: jobs left ``running`` by a previous process go back to ``queued`` (PostgreSQL: only
        jobs whose lease expired, since other replicas may be running theirs)."""
        ...
