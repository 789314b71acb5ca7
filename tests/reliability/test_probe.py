"""The security probe's smaller findings (issue 23, item 5), each on a real server (`s2h serve`, keys on).

Before: ``GET /v1/rigs/`` answered 307 with a ``Location`` built from the request's ``Host`` (a 404 naming
the path without the slash since fe44c5b, checked here); ``OPTIONS /v1/rigs`` was 405 with ``Allow: POST``
though GET works; ``/metrics`` was open without a key; the OpenAPI declared no security scheme; a 404/422
detail echoed a 100,000-character node name in full; an ``Idempotency-Key`` with 0x7f got uvicorn's
plain-text 400; JSON answers had no ``nosniff``.
"""

from __future__ import annotations

import socket
from collections.abc import Iterator
from pathlib import Path

import httpx
import orjson
import pytest

from service.core.errors import MAX_TEXT_CHARS
from service.main import create_app
from tests.reliability.conftest import rel_settings
from tests.reliability.motion import clip
from tests.reliability.support import KEYS, RIGS, Server, asgi_client, http_client, ready_server

GODOT_R = RIGS / "godot-xr-hand" / "hand_r.gltf"
LONG = 100_000


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory, tiny_model: Path) -> Iterator[Server]:
    with ready_server(tmp_path_factory.mktemp("rel-probe"), tiny_model) as srv:
        yield srv


@pytest.fixture(scope="module")
def client(server: Server) -> Iterator[httpx.Client]:
    with http_client(server.base) as c:
        yield c


def test_a_trailing_slash_never_redirects_to_the_host_header(client: httpx.Client) -> None:
    for method in ("GET", "POST", "DELETE"):
        r = client.request(method, "/v1/rigs/?x=1", headers={"Host": "evil.example"}, follow_redirects=False)
        assert r.status_code == 404 and "location" not in r.headers, (method, r.headers)
        assert "evil" not in r.text and "(/v1/rigs)" in r.json()["detail"], r.text
    r = client.get("/preview/", headers={"Host": "evil.example"}, follow_redirects=False)
    assert r.status_code == 308 and "evil" not in r.headers["location"], r.headers  # its own redirect


def test_options_and_405_list_every_method_the_path_takes(client: httpx.Client) -> None:
    r = client.options("/v1/rigs")
    assert r.status_code == 204, r.text
    assert r.headers["allow"] == "GET, HEAD, OPTIONS, POST"
    rig = client.post("/v1/rigs", files={"file": (GODOT_R.name, GODOT_R.read_bytes())}).json()
    r = client.options(f"/v1/rigs/{rig['id']}")
    assert r.headers["allow"] == "DELETE, GET, HEAD, OPTIONS, PATCH"
    r = client.put("/v1/rigs")
    assert r.status_code == 405
    assert r.headers["allow"] == "GET, HEAD, OPTIONS, POST"
    assert client.options("/v1/nothing").status_code == 404


def test_metrics_need_a_key_when_keys_are_on(server: Server) -> None:
    with http_client(server.base, None) as anonymous:
        r = anonymous.get("/metrics")
        assert r.status_code == 401 and "WWW-Authenticate" in r.headers
        bad = anonymous.get("/metrics", headers={"Authorization": "Bearer not-a-key"})
        assert bad.status_code == 401
    with http_client(server.base, "bob") as bob:
        r = bob.get("/metrics")
        assert r.status_code == 200 and "s2h_pool_workers" in r.text


@pytest.mark.anyio
async def test_metrics_key_and_public_settings(tmp_path: Path, tiny_model: Path) -> None:
    for overrides, anonymous_status, tenant_status, metrics_key_status in (
        ({"metrics_key": "scrape-key-0123456789"}, 401, 401, 200),
        ({"metrics_public": True}, 200, 200, 200),
    ):
        app = create_app(rel_settings(tmp_path / str(anonymous_status), tiny_model, **overrides))
        async with app.router.lifespan_context(app):
            async with asgi_client(app, None) as anonymous, asgi_client(app, "alice") as alice:
                assert (await anonymous.get("/metrics")).status_code == anonymous_status
                assert (await alice.get("/metrics")).status_code == tenant_status
                scrape = {"Authorization": "Bearer scrape-key-0123456789"}
                assert (await anonymous.get("/metrics", headers=scrape)).status_code == metrics_key_status


def test_the_openapi_declares_the_bearer_scheme(client: httpx.Client) -> None:
    document = client.get("/openapi.json").json()
    assert document["components"]["securitySchemes"]["apiKey"] == {
        "type": "http",
        "scheme": "bearer",
        "description": document["components"]["securitySchemes"]["apiKey"]["description"],
    }
    for path, operations in document["paths"].items():
        for method, operation in operations.items():
            needs = operation.get("security")
            if path.startswith("/v1") or path == "/metrics":
                assert needs == [{"apiKey": []}], (method, path, needs)
            else:
                assert needs is None, (method, path, needs)


def test_long_inputs_are_cut_in_error_details(client: httpx.Client) -> None:
    long_id = "a" * 30_000  # httpx refuses URLs over 64 KiB
    r = client.get(f"/v1/rigs/{long_id}")
    assert r.status_code == 404
    assert len(r.content) < 3 * MAX_TEXT_CHARS and "(30002 characters)" in r.json()["detail"], r.text
    rig = client.post("/v1/rigs", files={"file": (GODOT_R.name, GODOT_R.read_bytes())}).json()
    motion = clip(rig, 2)
    motion["rotations"] = {"n" * LONG: next(iter(motion["rotations"].values()))}
    body = {"source_rig": rig["id"], "target_rig": rig["id"], "mode": "copy", "motion": motion}
    r = client.post("/v1/retarget", json=body)
    assert r.status_code == 422, r.text[:300]
    assert len(r.content) < 3 * MAX_TEXT_CHARS, len(r.content)
    motion["rotations"] = {"n" * LONG: [[0, 0, 0]]}  # a 422 from the schema, naming the field
    r = client.post("/v1/retarget", json={**body, "motion": motion})
    assert r.status_code == 422 and len(r.content) < 3 * MAX_TEXT_CHARS, r.text[:300]


def _raw(server: Server, request: bytes) -> bytes:
    with socket.create_connection(("127.0.0.1", server.port), timeout=10) as s:
        s.sendall(request)
        out = b""
        while chunk := s.recv(65536):
            out += chunk
    return out


def test_a_header_byte_http_forbids_is_a_problem(server: Server) -> None:
    request = (
        b"POST /v1/jobs HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer " + KEYS["alice"].encode() + b"\r\n"
        b"Idempotency-Key: ab\x7fcd\r\nContent-Type: application/json\r\nContent-Length: 2\r\n\r\n{}"
    )
    head, _, body = _raw(server, request).partition(b"\r\n\r\n")
    assert head.startswith(b"HTTP/1.1 400 "), head
    assert b"content-type: application/problem+json" in head.lower(), head
    problem = orjson.loads(body)
    assert problem["status"] == 400 and problem["type"] == "urn:s2h:problem:bad-request", problem
    assert "0x7f" in problem["detail"]


def test_every_answer_says_nosniff(client: httpx.Client) -> None:
    for r in (client.get("/v1/rigs"), client.get("/v1/rigs/" + "0" * 64), client.get("/healthz")):
        assert r.headers["x-content-type-options"] == "nosniff", (r.url, r.headers)
