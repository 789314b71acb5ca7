"""Durable storage for rigs and jobs: the :class:`Store` interface, its SQLite implementation (embedded
default) and its PostgreSQL implementation (``S2H_DATABASE_URL``; imported only when configured)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from service.store.base import JobRow, RigQuota, RigRow, Store
from service.store.sqlite import SQLiteStore

if TYPE_CHECKING:
    from service.settings import Settings

__all__ = ["JobRow", "RigQuota", "RigRow", "SQLiteStore", "Store", "open_store"]


def open_store(settings: Settings) -> Store:
    """PostgreSQL when ``S2H_DATABASE_URL`` is set, else ``<S2H_DATA_DIR>/s2h.sqlite3``."""
    url = settings.database_url.get_secret_value()
    if url:
        from service.store.postgres import PostgresStore

        return PostgresStore(url, lease_s=settings.job_lease_s)
    return SQLiteStore(settings.data_dir)
