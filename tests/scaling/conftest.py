"""A private PostgreSQL cluster per test session (started on loopback, stopped at the end), a fresh database
per test, and the ``store`` fixture that runs the contract suite on both backends."""

from __future__ import annotations

import uuid
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from service.store import SQLiteStore, Store
from service.store.postgres import PostgresStore
from tests.scaling.pgcluster import Cluster


@pytest.fixture(scope="session")
def pg_cluster() -> Iterator[Cluster]:
    cluster = Cluster().start()
    try:
        yield cluster
    finally:
        cluster.stop()


@pytest.fixture
def pg_url(pg_cluster: Cluster) -> str:
    return pg_cluster.create_database(f"t_{uuid.uuid4().hex[:12]}")


StoreFactory = Callable[..., Store]  # tests.scaling.test_store_contract repeats this alias


@pytest.fixture(params=["sqlite", "postgres"])
def backend(request: pytest.FixtureRequest) -> str:
    return str(request.param)


@pytest.fixture
def open_store(backend: str, request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[StoreFactory]:
    """``open_store(**kw)`` opens (another handle on) the same database; every handle is closed at the end."""
    opened: list[Store] = []
    url = request.getfixturevalue("pg_url") if backend == "postgres" else ""

    def factory(**kwargs: object) -> Store:
        store: Store
        if backend == "postgres":
            store = PostgresStore(url, **kwargs)  # type: ignore[arg-type]
        else:
            store = SQLiteStore(tmp_path / "data")
        opened.append(store)
        return store

    yield factory
    for store in opened:
        try:
            store.close()
        except Exception:
            pass


@pytest.fixture
def store(open_store: StoreFactory) -> Store:
    return open_store()
