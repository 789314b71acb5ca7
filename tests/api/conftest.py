"""One real app per session (spawned worker, tiny ONNX model, SQLite in a temp dir), driven over ASGI."""

from __future__ import annotations

from collections.abc import AsyncIterator
from pathlib import Path

import httpx
import pytest
from api_support import build_tiny_model
from fastapi import FastAPI

from service.main import create_app
from service.settings import Settings

KEYS = {"alice": "alice-key-0123456789", "bob": "bob-key-9876543210"}
SYNC_MAX_FRAMES = 40
MAX_UPLOAD_MB = 4


@pytest.fixture(scope="session")
def anyio_backend() -> str:
    return "asyncio"


@pytest.fixture(scope="session")
def tiny_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_tiny_model(tmp_path_factory.mktemp("model"))


def api_settings(data_dir: Path, model: Path, **overrides: object) -> Settings:
    values: dict[str, object] = {
        "data_dir": data_dir,
        "model": model,
        "workers": 1,
        "queue_size": 8,
        "api_keys": ",".join(f"{t}:{k}" for t, k in KEYS.items()),
        "sync_max_frames": SYNC_MAX_FRAMES,
        "max_upload_mb": MAX_UPLOAD_MB,
    }
    values.update(overrides)
    return Settings(**values)  # type: ignore[arg-type]


@pytest.fixture(scope="session")
async def app(tmp_path_factory: pytest.TempPathFactory, tiny_model: Path) -> AsyncIterator[FastAPI]:
    app = create_app(api_settings(tmp_path_factory.mktemp("data"), tiny_model))
    async with app.router.lifespan_context(app):
        yield app


def client_for(app: FastAPI, tenant: str | None = "alice") -> httpx.AsyncClient:
    headers = {"Authorization": f"Bearer {KEYS[tenant]}"} if tenant else {}
    transport = httpx.ASGITransport(app=app, raise_app_exceptions=False)
    return httpx.AsyncClient(transport=transport, base_url="http://test", headers=headers, timeout=120)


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


def assert_problem(response: httpx.Response, status: int, *, slug: str | None = None) -> dict[str, object]:
    assert response.status_code == status, response.text
    assert response.headers["content-type"].startswith("application/problem+json"), response.headers
    body = response.json()
    assert isinstance(body, dict)
    assert body["status"] == status
    assert isinstance(body["title"], str) and body["title"]
    assert isinstance(body["detail"], str) and body["detail"]
    assert str(body["type"]).startswith("urn:s2h:problem:")
    if slug is not None:
        assert body["type"] == f"urn:s2h:problem:{slug}", body
    text = response.text
    assert "Traceback" not in text and "/work/" not in text and ".py" not in text
    return body
