"""The reliability suite's real app: spawned worker, tiny ONNX model (same I/O contract), SQLite in a temp
dir, two tenants; every response any client here receives is checked for leaks (see ``support``)."""

from __future__ import annotations

from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from fastapi import FastAPI

from service.main import create_app
from service.settings import Settings
from tests.reliability.support import API_KEYS, asgi_client

MAX_UPLOAD_MB = 2


def rel_settings(data_dir: Path, model: Path, **overrides: Any) -> Settings:
    values: dict[str, Any] = {
        "data_dir": data_dir,
        "model": model,
        "workers": 1,
        "queue_size": 4,
        "api_keys": API_KEYS,
        "sync_max_frames": 50,
        "job_max_frames": 400,
        "max_upload_mb": MAX_UPLOAD_MB,
        "max_nodes_per_motion": 64,
        "request_timeout_s": 60,
    }
    values.update(overrides)
    return Settings(**values)


@pytest.fixture(scope="session")
async def app(tmp_path_factory: pytest.TempPathFactory, tiny_model: Path) -> AsyncIterator[FastAPI]:
    app = create_app(rel_settings(tmp_path_factory.mktemp("rel-data"), tiny_model))
    async with app.router.lifespan_context(app):
        yield app


@pytest.fixture
async def alice(app: FastAPI) -> AsyncIterator[httpx.AsyncClient]:
    async with asgi_client(app, "alice") as client:
        yield client


@pytest.fixture
async def bob(app: FastAPI) -> AsyncIterator[httpx.AsyncClient]:
    async with asgi_client(app, "bob") as client:
        yield client


@pytest.fixture
async def anonymous(app: FastAPI) -> AsyncIterator[httpx.AsyncClient]:
    async with asgi_client(app, None) as client:
        yield client


def pytest_terminal_summary(terminalreporter: Any) -> None:
    from tests.reliability.support import AUDIT

    if AUDIT.responses:
        statuses = ", ".join(f"{k}: {v}" for k, v in sorted(AUDIT.by_status.items()))
        terminalreporter.write_line(
            f"reliability: {AUDIT.responses} responses checked, "
            f"{AUDIT.errors} error bodies free of leaks and exception names ({statuses})"
        )
