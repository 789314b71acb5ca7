"""One real app per session (spawned worker, tiny ONNX model, SQLite in a temp dir), driven over ASGI."""

from __future__ import annotations

from collections.abc import AsyncIterator
from pathlib import Path

import httpx
import pytest
from fastapi import FastAPI

from service.main import create_app
from tests.api.api_support import api_settings, client_for


@pytest.fixture(scope="session")
async def app(tmp_path_factory: pytest.TempPathFactory, tiny_model: Path) -> AsyncIterator[FastAPI]:
    app = create_app(api_settings(tmp_path_factory.mktemp("data"), tiny_model))
    async with app.router.lifespan_context(app):
        yield app


@pytest.fixture
async def alice(app: FastAPI) -> AsyncIterator[httpx.AsyncClient]:
    async with client_for(app, "alice") as client:
        yield client


@pytest.fixture
async def bob(app: FastAPI) -> AsyncIterator[httpx.AsyncClient]:
    async with client_for(app, "bob") as client:
        yield client


@pytest.fixture
async def anonymous(app: FastAPI) -> AsyncIterator[httpx.AsyncClient]:
    async with client_for(app, None) as client:
        yield client
