"""SQLite implementation of :class:`service.store.base.Store` (one file, ``<data_dir>/s2h.sqlite3``).

Durability: WAL journal with ``synchronous=FULL``; every write is one transaction, so a crash (even SIGKILL
mid-registration) leaves each rig either fully present — row, record and original upload, which is stored in
the same row as a BLOB — or absent. Disk-full and read-only errors become :class:`StoreUnavailable` (503).

Ids: ``rig id = HMAC-SHA256(store secret, tenant || 0x00 || sha256(content))`` in hex. The 32-byte secret is
generated when the database is created and kept in its ``meta`` table, so the same bytes uploaded twice by
one tenant give the same id (idempotent re-upload), while another tenant — even one who has the same file —
cannot compute or guess it. ``content_sha256`` is stored alongside for clients that want the plain digest.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import secrets
import sqlite3
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal, TypeVar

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

T = TypeVar("T")

SCHEMA_VERSION = 1

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value BLOB NOT NULL);
CREATE TABLE IF NOT EXISTS rigs (
    tenant TEXT NOT NULL,
    id TEXT NOT NULL,
    name TEXT NOT NULL,
    format TEXT NOT NULL,
    created_at TEXT NOT NULL,
    content_sha256 TEXT NOT NULL,
    size INTEGER NOT NULL,
    filename TEXT,
    media_type TEXT NOT NULL,
    record TEXT NOT NULL,
    etag TEXT NOT NULL,
    original BLOB NOT NULL,
    PRIMARY KEY (tenant, id)
);
CREATE TABLE IF NOT EXISTS jobs (
    tenant TEXT NOT NULL,
    id TEXT NOT NULL,
    status TEXT NOT NULL CHECK (status IN ('queued', 'running', 'succeeded', 'failed')),
    created_at TEXT NOT NULL,
    updated_at TEXT NOT NULL,
    request TEXT NOT NULL,
    error TEXT,
    frames INTEGER,
    result_json BLOB,
    result_glb BLOB,
    PRIMARY KEY (tenant, id)
);
CREATE INDEX IF NOT EXISTS jobs_by_status ON jobs (status, created_at);
CREATE TABLE IF NOT EXISTS job_keys (
    tenant TEXT NOT NULL,
    key TEXT NOT NULL,
    request_sha256 TEXT NOT NULL,
    job_id TEXT NOT NULL,
    PRIMARY KEY (tenant, key)
);
"""


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


class SQLiteStore:
    """Thread-safe (one connection behind a lock); every public method is one short transaction."""

    def __init__(self, data_dir: Path) -> None:
        data_dir.mkdir(parents=True, exist_ok=True)
        self.path = data_dir / "s2h.sqlite3"
        self._lock = threading.Lock()
        self.read_only = False
        """True when the data directory (or the file) cannot be written: reads are served, writes raise
        :class:`StoreUnavailable` (503), no job is claimed."""
        try:
            self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None, timeout=30)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=FULL")
            self._db.execute("PRAGMA foreign_keys=ON")
            with self._tx() as db:
                for statement in filter(None, (s.strip() for s in _SCHEMA.split(";"))):
                    db.execute(statement)
                row = db.execute("SELECT value FROM meta WHERE key = 'secret'").fetchone()
                if row is None:
                    db.execute("INSERT INTO meta VALUES ('secret', ?)", (secrets.token_bytes(32),))
                    db.execute("INSERT INTO meta VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),))
                    row = db.execute("SELECT value FROM meta WHERE key = 'secret'").fetchone()
                self._secret = bytes(row[0])
        except sqlite3.Error as exc:
            writable = os.access(data_dir, os.W_OK) and os.access(self.path, os.W_OK)
            if writable or not self.path.exists():
                raise StoreUnavailable(f"the registry cannot be opened ({_reason(exc)})") from exc
            self._open_read_only()

    def _open_read_only(self) -> None:
        """Open a registry on a read-only data directory for reading: ``mode=ro`` (which needs the WAL's
        shared-memory file to be there already), else ``immutable=1`` (the file cannot change under us)."""
        with contextlib.suppress(Exception):
            self._db.close()
        error: sqlite3.Error | None = None
        for query in ("mode=ro", "mode=ro&immutable=1"):
            try:
                db = sqlite3.connect(
                    f"file:{self.path}?{query}", uri=True, check_same_thread=False, isolation_level=None
                )
                row = db.execute("SELECT value FROM meta WHERE key = 'secret'").fetchone()
            except sqlite3.Error as exc:
                error = exc
                continue
            if row is None:
                raise StoreUnavailable("the registry on the read-only data directory has no secret")
            self._db, self._secret, self.read_only = db, bytes(row[0]), True
            return
        reason = _reason(error) if error is not None else "data directory unavailable"
        raise StoreUnavailable(f"the registry cannot be opened ({reason})") from error

    # -- plumbing ---------------------------------------------------------------------------------------
    @contextmanager
    def _tx(self) -> Iterator[sqlite3.Connection]:
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                yield self._db
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
            else:
                self._db.execute("COMMIT")

    def _run(self, fn: Callable[[sqlite3.Connection], T]) -> T:
        if self.read_only:
            raise StoreUnavailable(
                "the data directory is read-only: the registry is served, but nothing can be written"
            )
        try:
            with self._tx() as db:
                return fn(db)
        except sqlite3.Error as exc:
            raise StoreUnavailable(f"the registry cannot be written right now ({_reason(exc)})") from exc

    def _read(self, fn: Callable[[sqlite3.Connection], T]) -> T:
        try:
            with self._lock:
                return fn(self._db)
        except sqlite3.Error as exc:
            raise StoreUnavailable(f"the registry cannot be read right now ({_reason(exc)})") from exc

    def close(self) -> None:
        with self._lock:
            self._db.close()

    def ping(self) -> bool:
        try:
            return bool(self._read(lambda db: db.execute("SELECT 1").fetchone() == (1,)))
        except StoreUnavailable:
            return False

    def integrity_check(self) -> bool:
        rows = self._read(lambda db: db.execute("PRAGMA integrity_check").fetchall())
        return rows == [("ok",)]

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

        def insert(db: sqlite3.Connection) -> tuple[RigRow, bool]:
            existing = self._rig_row(db, tenant, rig_id)
            if existing is not None:
                return existing, False
            if quota != NO_QUOTA:
                quota.check(*self._usage(db, tenant), len(content))
            cur = db.execute(
                f"INSERT OR IGNORE INTO rigs ({RIG_COLUMNS}, original) VALUES (?,?,?,?,?,?,?,?,?,?,?,?)",
                (
                    tenant,
                    rig_id,
                    name,
                    format,
                    _now(),
                    digest,
                    len(content),
                    filename,
                    media_type,
                    record_text,
                    etag,
                    sqlite3.Binary(content),
                ),
            )
            row = self._rig_row(db, tenant, rig_id)
            assert row is not None
            return row, cur.rowcount == 1

        return self._run(insert)

    @staticmethod
    def _rig_row(db: sqlite3.Connection, tenant: str, rig_id: str) -> RigRow | None:
        row = db.execute(
            f"SELECT {RIG_COLUMNS} FROM rigs WHERE tenant = ? AND id = ?", (tenant, rig_id)
        ).fetchone()
        return None if row is None else RigRow.from_row(row)

    @staticmethod
    def _usage(db: sqlite3.Connection, tenant: str) -> tuple[int, int]:
        row = db.execute("SELECT COUNT(*), COALESCE(SUM(size), 0) FROM rigs WHERE tenant = ?", (tenant,))
        count, size = row.fetchone()
        return int(count), int(size)

    def rig_usage(self, tenant: str) -> tuple[int, int]:
        return self._read(lambda db: self._usage(db, tenant))

    def get_rig(self, tenant: str, rig_id: str) -> RigRow | None:
        return self._read(lambda db: self._rig_row(db, tenant, rig_id))

    def get_rig_file(self, tenant: str, rig_id: str) -> tuple[bytes, str, str | None] | None:
        row = self._read(
            lambda db: db.execute(
                "SELECT original, media_type, filename FROM rigs WHERE tenant = ? AND id = ?",
                (tenant, rig_id),
            ).fetchone()
        )
        return None if row is None else (bytes(row[0]), str(row[1]), row[2])

    def list_rigs(self, tenant: str) -> list[RigRow]:
        rows = self._read(
            lambda db: db.execute(
                f"SELECT {RIG_COLUMNS} FROM rigs WHERE tenant = ? ORDER BY rowid", (tenant,)
            ).fetchall()
        )
        return [RigRow.from_row(r) for r in rows]

    def update_rig_record(self, tenant: str, rig_id: str, record: dict[str, Any]) -> RigRow | None:
        def update(db: sqlite3.Connection) -> RigRow | None:
            current = self._rig_row(db, tenant, rig_id)
            if current is None:
                return None
            db.execute(
                "UPDATE rigs SET record = ?, etag = ? WHERE tenant = ? AND id = ?",
                (*stored_record(current.name, record), tenant, rig_id),
            )
            return self._rig_row(db, tenant, rig_id)

        return self._run(update)

    def delete_rig(self, tenant: str, rig_id: str) -> bool:
        return self._run(
            lambda db: (
                db.execute("DELETE FROM rigs WHERE tenant = ? AND id = ?", (tenant, rig_id)).rowcount == 1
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
        return self._run(
            lambda db: create_job_in(
                _JobStatements(db),
                tenant,
                request,
                max_active=max_active,
                idempotency_key=idempotency_key,
                idempotency_ttl_s=idempotency_ttl_s,
            )
        )

    @staticmethod
    def _job_row(db: sqlite3.Connection, tenant: str, job_id: str) -> JobRow | None:
        row = db.execute(
            f"SELECT {JOB_COLUMNS} FROM jobs WHERE tenant = ? AND id = ?", (tenant, job_id)
        ).fetchone()
        return None if row is None else JobRow.from_row(row)

    def get_job(self, tenant: str, job_id: str) -> JobRow | None:
        return self._read(lambda db: self._job_row(db, tenant, job_id))

    def claim_next_job(self) -> JobRow | None:
        if self.read_only:  # its result could not be stored
            return None

        def claim(db: sqlite3.Connection) -> JobRow | None:
            row = db.execute(
                "SELECT tenant, id FROM jobs WHERE status = 'queued' ORDER BY rowid LIMIT 1"
            ).fetchone()
            if row is None:
                return None
            db.execute(
                "UPDATE jobs SET status = 'running', updated_at = ? WHERE tenant = ? AND id = ?",
                (_now(), row[0], row[1]),
            )
            return self._job_row(db, row[0], row[1])

        return self._run(claim)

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
            lambda db: db.execute(
                "UPDATE jobs SET status = 'succeeded', updated_at = ?, frames = ?, result_json = ?,"
                " result_glb = ?, error = ? WHERE tenant = ? AND id = ?",
                (
                    _now(),
                    frames,
                    sqlite3.Binary(result_json),
                    None if result_glb is None else sqlite3.Binary(result_glb),
                    None if glb_error is None else dumps(glb_error),
                    tenant,
                    job_id,
                ),
            )
        )

    def fail_job(self, tenant: str, job_id: str, error: dict[str, Any]) -> None:
        self._run(
            lambda db: db.execute(
                "UPDATE jobs SET status = 'failed', updated_at = ?, error = ? WHERE tenant = ? AND id = ?",
                (_now(), dumps(error), tenant, job_id),
            )
        )

    def get_job_result(self, tenant: str, job_id: str, kind: Literal["json", "glb"]) -> bytes | None:
        column = "result_json" if kind == "json" else "result_glb"
        row = self._read(
            lambda db: db.execute(
                f"SELECT {column} FROM jobs WHERE tenant = ? AND id = ? AND status = 'succeeded'",
                (tenant, job_id),
            ).fetchone()
        )
        return None if row is None or row[0] is None else bytes(row[0])

    def requeue_running_jobs(self) -> int:
        if self.read_only:
            return 0
        return self._run(
            lambda db: (
                db.execute(
                    "UPDATE jobs SET status = 'queued', updated_at = ? WHERE status = 'running'", (_now(),)
                ).rowcount
            )
        )


class _JobStatements:
    """:class:`service.store.base.JobStatements` on one SQLite transaction."""

    def __init__(self, db: sqlite3.Connection) -> None:
        self.db = db

    def job_key(self, tenant: str, key: str, ttl_s: float | None) -> tuple[str, str] | None:
        # the key's age is its job's: both were inserted in one transaction
        row = self.db.execute(
            "SELECT k.job_id, k.request_sha256, j.created_at FROM job_keys k LEFT JOIN jobs j"
            " ON j.tenant = k.tenant AND j.id = k.job_id WHERE k.tenant = ? AND k.key = ?",
            (tenant, key),
        ).fetchone()
        if row is None:
            return None
        if ttl_s is not None and (row[2] is None or _age_s(row[2]) > ttl_s):
            self.db.execute("DELETE FROM job_keys WHERE tenant = ? AND key = ?", (tenant, key))
            return None
        return row[0], row[1]

    def active_jobs(self) -> int:
        row = self.db.execute("SELECT COUNT(*) FROM jobs WHERE status IN ('queued', 'running')").fetchone()
        return int(row[0])

    def insert_job(self, tenant: str, job_id: str, request_text: str) -> None:
        now = _now()
        self.db.execute(
            "INSERT INTO jobs (tenant, id, status, created_at, updated_at, request) VALUES (?,?,?,?,?,?)",
            (tenant, job_id, "queued", now, now, request_text),
        )

    def insert_job_key(self, tenant: str, key: str, request_sha256: str, job_id: str) -> None:
        self.db.execute(
            "INSERT INTO job_keys (tenant, key, request_sha256, job_id) VALUES (?,?,?,?)",
            (tenant, key, request_sha256, job_id),
        )

    def job(self, tenant: str, job_id: str) -> JobRow | None:
        return SQLiteStore._job_row(self.db, tenant, job_id)


def _age_s(stamp: str) -> float:
    """Seconds since a timestamp written by :func:`_now`."""
    return (datetime.now(UTC) - datetime.fromisoformat(stamp.replace("Z", "+00:00"))).total_seconds()


def _reason(exc: sqlite3.Error) -> str:
    """A short reason without paths: 'database or disk is full', 'readonly database', ..."""
    text = str(exc).lower()
    for needle, reason in (
        ("full", "disk full"),
        ("readonly", "read-only data directory"),
        ("read-only", "read-only data directory"),
        ("locked", "database busy"),
        ("unable to open", "data directory unavailable"),
        ("disk i/o", "disk I/O error"),
        ("malformed", "database corrupt"),
    ):
        if needle in text:
            return reason
    return type(exc).__name__
