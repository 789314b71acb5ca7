"""``GET /preview`` serves the committed bundle; it stays out of the API contract (OpenAPI)."""

from __future__ import annotations

from pathlib import Path

import httpx
import pytest

from service.main import create_app
from service.settings import Settings

pytestmark = pytest.mark.anyio


@pytest.fixture
async def client(tmp_path: Path) -> httpx.AsyncClient:
    app = create_app(Settings(data_dir=tmp_path))  # no lifespan needed: the page touches no store or pool
    transport = httpx.ASGITransport(app=app, raise_app_exceptions=False)
    async with httpx.AsyncClient(transport=transport, base_url="http://test") as c:
        yield c


async def test_page_and_assets(client: httpx.AsyncClient) -> None:
    page = await client.get("/preview")
    assert page.status_code == 200
    assert page.headers["content-type"].startswith("text/html")
    csp = page.headers["content-security-policy"]
    assert "script-src 'self'" in csp and "default-src 'self'" in csp
    assert 'src="preview/assets/preview.js"' in page.text
    for name, media in [
        ("preview.js", "text/javascript"),
        ("preview.css", "text/css"),
        ("poses.json", "application/json"),
        ("License.md", "text/markdown"),
    ]:
        r = await client.get(f"/preview/assets/{name}")
        assert r.status_code == 200, name
        assert r.headers["content-type"].startswith(media)
    poses = (await client.get("/preview/assets/poses.json")).json()
    assert "OK" in poses["poses"]["left"]


async def test_trailing_slash_redirects(client: httpx.AsyncClient) -> None:
    r = await client.get("/preview/")
    assert r.status_code == 308
    assert httpx.URL("http://test/preview/").join(r.headers["location"]).path == "/preview"


@pytest.mark.parametrize("name", ["nope.js", "..%2Fmain.py", ".hidden.js", "index.py", "%2e%2e"])
async def test_unknown_assets_are_404_problems(client: httpx.AsyncClient, name: str) -> None:
    r = await client.get(f"/preview/assets/{name}")
    assert r.status_code == 404
    assert r.headers["content-type"].startswith("application/problem+json")


async def test_not_in_the_api_contract(client: httpx.AsyncClient) -> None:
    spec = (await client.get("/openapi.json")).json()
    assert not [p for p in spec["paths"] if p.startswith("/preview")]
