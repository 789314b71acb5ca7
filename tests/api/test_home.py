"""``GET /`` (links) and ``GET /docs`` (Swagger UI from vendored files: no other host)."""

from __future__ import annotations

import re

import httpx
import pytest

from service.api.routes.home import STATIC

pytestmark = pytest.mark.anyio

URL = re.compile(r"""(?:src|href)="([^"]+)\"""")


async def test_root_lists_the_way_in(anonymous: httpx.AsyncClient) -> None:
    r = await anonymous.get("/")
    assert r.status_code == 200
    links = r.json()["links"]
    assert {"/docs", "/preview", "/openapi.json", "/readyz"} <= links.keys()
    page = await anonymous.get("/", headers={"Accept": "text/html,application/xhtml+xml"})
    assert page.headers["content-type"].startswith("text/html")
    assert {"docs", "preview", "openapi.json", "readyz"} <= set(URL.findall(page.text))


async def test_docs_load_nothing_from_another_host(anonymous: httpx.AsyncClient) -> None:
    r = await anonymous.get("/docs")
    assert r.status_code == 200
    assert "//" not in r.text.replace("<!doctype html>", "")  # no absolute URL at all
    csp = r.headers["content-security-policy"]
    assert "script-src 'self'" in csp and "connect-src 'self'" in csp and "http" not in csp
    urls = URL.findall(r.text)
    assert urls and all(u.startswith("docs/assets/") for u in urls), urls
    for url in urls:
        asset = await anonymous.get(f"/{url}")
        assert asset.status_code == 200, url
        assert asset.content == (STATIC / url.rsplit("/", 1)[1]).read_bytes()
    init = (await anonymous.get("/docs/assets/init.js")).text
    assert "openapi.json" in init and "validatorUrl: null" in init
    assert (await anonymous.get("/redoc")).status_code == 404
    assert (await anonymous.get("/docs/assets/..%2Fpyproject.toml")).status_code == 404
    assert (await anonymous.get("/docs/assets/LICENSE")).status_code == 404  # only .js, .css, .png


def test_the_vendored_swagger_ui_keeps_its_licence_and_version() -> None:
    assert "Apache License" in (STATIC / "LICENSE").read_text()
    readme = (STATIC / "README.md").read_text()
    version = re.search(r"\*\*(\d+\.\d+\.\d+)\*\*", readme)
    assert version is not None
    assert f'PACKAGE_VERSION:"{version.group(1)}"' in (STATIC / "swagger-ui-bundle.js").read_text()


async def test_a_trailing_slash_or_an_unknown_path_is_a_404_naming_it(alice: httpx.AsyncClient) -> None:
    for method in ("GET", "DELETE"):
        r = await alice.request(method, "/v1/rigs/")
        assert r.status_code == 404 and r.headers["content-type"].startswith("application/problem+json")
        assert "no trailing slash (/v1/rigs)" in r.json()["detail"], r.text
    r = await alice.get("/v2/rigs")
    assert r.status_code == 404 and "GET / lists the ways in" in r.json()["detail"]
    missing = await alice.get("/v1/rigs/" + "0" * 64)  # a route, an unknown rig: its own detail
    assert missing.status_code == 404 and "trailing slash" not in missing.json()["detail"]
