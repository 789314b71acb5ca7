"""Versioned SQL migrations for the PostgreSQL store: ``service/store/migrations/NNN_<what>.sql``.

``schema_version`` holds one row per applied file; the job queue's tables (procrastinate's schema) are
created in the same locked section when absent. :func:`migrate` takes a session advisory lock, so replicas
starting together apply each file exactly once (the others wait, then find nothing to do); each file runs in
its own transaction together with its ``schema_version`` row, so a crash mid-migration leaves the previous
version. Files are never edited once applied: a change is a new file with the next number.

``python -m service.store.pg_migrate`` (with ``S2H_DATABASE_URL``) applies them and exits — the Kubernetes
migration Job runs exactly that; the service also runs it at start-up, which is then a no-op.
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

import psycopg

MIGRATIONS = Path(__file__).resolve().parent / "migrations"
_LOCK_KEY = 0x5332485F4D4947  # "S2H_MIG"
_NAME = re.compile(r"^(\d{3})_[a-z0-9_]+\.sql$")


def migration_files() -> list[tuple[int, str, str]]:
    """``(version, file name, sql)`` in order; versions must be 1..n without gaps."""
    out = []
    for path in sorted(MIGRATIONS.glob("*.sql")):
        match = _NAME.match(path.name)
        if match is None:
            raise RuntimeError(f"migration file {path.name!r} is not NNN_<name>.sql")
        out.append((int(match.group(1)), path.name, path.read_text(encoding="utf-8")))
    if [v for v, _, _ in out] != list(range(1, len(out) + 1)):
        raise RuntimeError("migration versions must run 1, 2, 3 ... without gaps")
    return out


def procrastinate_schema() -> str:
    """The job queue's own schema (procrastinate, pinned in requirements.lock), applied once when absent.

    Upgrading procrastinate past a schema change means applying its shipped migration files first
    (``procrastinate schema --migrations-path``); the pin makes that a deliberate step."""
    from procrastinate.schema import SchemaManager

    return str(SchemaManager.get_schema())


def latest_version() -> int:
    return len(migration_files())


def migrate(conninfo: str) -> list[str]:
    """Apply every pending migration; returns the names applied (empty when up to date)."""
    applied: list[str] = []
    with psycopg.connect(conninfo, autocommit=True) as conn:
        conn.execute("SELECT pg_advisory_lock(%s)", (_LOCK_KEY,))
        try:
            conn.execute(
                "CREATE TABLE IF NOT EXISTS schema_version (version integer PRIMARY KEY,"
                " name text NOT NULL, applied_at timestamptz NOT NULL DEFAULT now())"
            )
            row = conn.execute("SELECT coalesce(max(version), 0) FROM schema_version").fetchone()
            current = int(row[0]) if row else 0
            files = migration_files()
            if current > len(files):
                raise RuntimeError(
                    f"the database is at schema version {current}, newer than this code ({len(files)})"
                )
            for version, name, sql in files[current:]:
                with conn.transaction():
                    conn.execute(sql.encode())
                    conn.execute(
                        "INSERT INTO schema_version (version, name) VALUES (%s, %s)", (version, name)
                    )
                applied.append(name)
            row = conn.execute("SELECT to_regclass('procrastinate_jobs') IS NULL").fetchone()
            if row is not None and row[0]:
                with conn.transaction():
                    conn.execute(procrastinate_schema().encode())
                applied.append("procrastinate schema")
        finally:
            conn.execute("SELECT pg_advisory_unlock(%s)", (_LOCK_KEY,))
    return applied


def main() -> int:
    url = os.environ.get("S2H_DATABASE_URL", "")
    if not url:
        sys.stderr.write("s2h: set S2H_DATABASE_URL to the PostgreSQL database to migrate\n")
        return 2
    applied = migrate(url)
    sys.stdout.write(
        f"applied {', '.join(applied)}\n" if applied else f"schema up to date (version {latest_version()})\n"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
