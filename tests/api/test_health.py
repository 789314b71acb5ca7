from pathlib import Path

import httpx
import pytest

from service.main import create_app
from service.settings import Settings


@pytest.mark.anyio
async def test_healthz_and_readyz(tmp_path: Path) -> None:
    app = create_app(Settings(data_dir=tmp_path / "data"))
    async with app.router.lifespan_context(app):
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://test") as client:
            assert (await client.get("/healthz")).json() == {"status": "ok"}
            ready = await client.get("/readyz")
            assert ready.status_code == 200
            assert ready.json()["checks"]["data_dir"] is True


@pytest.fixture
def anyio_backend() -> str:
    return "asyncio"
