"""Durable storage for rigs and jobs: the :class:`Store` interface and its SQLite implementation."""

from service.store.base import JobRow, RigRow, Store
from service.store.sqlite import SQLiteStore

__all__ = ["JobRow", "RigRow", "SQLiteStore", "Store"]
