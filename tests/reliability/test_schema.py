"""API-schema testing (schemathesis) against the live OpenAPI of a real server (uvicorn on loopback).

For every operation of ``/openapi.json`` schemathesis generates requests from the schema (valid and invalid
data), sends them with a valid tenant key to ``python -m service serve`` and checks: no 5xx, the status code
is documented, the content type is declared, the body matches the response schema, the headers conform.
Every error body also passes the suite's leak check. ``REL_SCHEMA_EXAMPLES`` sets the examples per operation
(``make test``: 25; ``make fuzz``: 150).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from pydantic import SecretStr
from schemathesis import checks

from service.main import create_app
from service.settings import Settings
from tests.reliability.support import KEYS, RIGS, Server, check_error_body

EXAMPLES = int(os.environ.get("REL_SCHEMA_EXAMPLES", "25"))
SKIP = {"/preview", "/docs", "/redoc", "/openapi.json", "/docs/oauth2-redirect"}
SPEC = create_app(Settings(api_keys=SecretStr("x:y"))).openapi()  # no lifespan: nothing starts
OPERATIONS = [
    (path, method)
    for path, item in sorted(SPEC["paths"].items())
    if path not in SKIP and not path.startswith("/preview")
    for method in sorted(item)
    if method in ("get", "post", "patch", "delete", "put")
]
AUTH = {"Authorization": f"Bearer {KEYS['alice']}"}
CHECKS = [
    checks.not_a_server_error,
    checks.status_code_conformance,
    checks.content_type_conformance,
    checks.response_schema_conformance,
    checks.response_headers_conformance,
]
SENT: dict[str, int] = {}


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory, tiny_model: Path) -> Iterator[Server]:
    tmp = tmp_path_factory.mktemp("schema")
    srv = Server(tmp / "data", tiny_model, tmp / "server.log", env={"S2H_SYNC_MAX_FRAMES": "50"})
    try:
        srv.wait_ready()
        rig = RIGS / "godot-xr-hand" / "hand_r.gltf"  # one real rig so that some ids resolve
        r = httpx.post(f"{srv.base}/v1/rigs", files={"file": (rig.name, rig.read_bytes())}, headers=AUTH)
        assert r.status_code == 201, r.text
        yield srv
    finally:
        srv.stop()
        print(f"\nschemathesis: {sum(SENT.values())} requests over {len(SENT)} operations: {SENT}")


@pytest.fixture(scope="module")
def schema(server: Server) -> schemathesis.BaseSchema:
    return schemathesis.openapi.from_url(f"{server.base}/openapi.json", headers=AUTH)


@pytest.mark.parametrize("path,method", OPERATIONS, ids=[f"{m.upper()} {p}" for p, m in OPERATIONS])
def test_operation_conforms(server: Server, schema: schemathesis.BaseSchema, path: str, method: str) -> None:
    operation = schema[path][method.upper()]

    @settings(
        max_examples=EXAMPLES,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    @given(case=operation.as_strategy())
    def run(case: schemathesis.Case) -> None:  # type: ignore[type-arg]
        response = case.call(base_url=server.base, headers=AUTH, timeout=60)
        SENT[f"{method.upper()} {path}"] = SENT.get(f"{method.upper()} {path}", 0) + 1
        check_error_body(
            response.status_code,
            httpx.Headers([(k, v) for k, vs in response.headers.items() for v in vs]),
            response.content,
            context=f"{method.upper()} {path}",
        )
        case.validate_response(response, checks=CHECKS, headers=AUTH)

    run()
