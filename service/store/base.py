"""The storage interface the API talks to: :class:`service.store.sqlite.SQLiteStore` (embedded default) and
:class:`service.store.postgres.PostgresStore` (``S2H_DATABASE_URL``, shared by replicas) implement it.

Every method takes the tenant first: rows of one tenant are invisible to every other tenant (a lookup of
another tenant's id returns ``None``, which the API answers with 404). Methods are synchronous and short; the
API calls them from a thread (never on the event loop).
"""

from __future__ import annotations

import hashlib
import hmac
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import Any, Literal, Protocol, cast

import orjson

JobStatus = Literal["queued", "running", "succeeded", "failed"]


def tenant_rig_id(secret: bytes, tenant: str, content: bytes) -> str:
    """The rig id both backends give ``content`` for ``tenant``: an HMAC keyed by the store's secret, so ids
    are unguessable and never collide across tenants."""
    message = tenant.encode() + b"\x00" + hashlib.sha256(content).digest()
    return hmac.new(secret, message, hashlib.sha256).hexdigest()


def record_etag(name: str, record: dict[str, Any]) -> str:
    """The strong entity tag of a rig's name and record (changes whenever either does)."""
    digest = hashlib.sha256(orjson.dumps({"name": name, "record": record}, option=orjson.OPT_SORT_KEYS))
    return f'"{digest.hexdigest()[:32]}"'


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
    ) -> tuple[RigRow, bool]:
        """Insert a rig atomically; ``(row, created)``; an existing id returns the stored row, ``False``."""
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
    ) -> JobRow | None:
        """A new queued job, or ``None`` when ``max_active`` jobs are already queued or running.

        With ``idempotency_key``: the job created earlier with that key and the same request (no new job),
        :class:`service.errors.IdempotencyKeyReused` when the key came with a different request.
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
