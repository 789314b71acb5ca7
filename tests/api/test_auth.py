"""Bearer keys on /v1, 401 with WWW-Authenticate, open probes."""

from __future__ import annotations

import httpx
import pytest

from tests.api.api_support import assert_problem
from tests.conftest import FIXTURES

pytestmark = pytest.mark.anyio


async def test_v1_needs_a_key(anonymous: httpx.AsyncClient) -> None:
    for method, path in [("GET", "/v1/rigs"), ("POST", "/v1/retarget"), ("GET", "/v1/jobs/" + "0" * 32)]:
        response = await anonymous.request(method, path)
        assert_problem(response, 401, slug="unauthorized")
        assert response.headers["www-authenticate"].startswith("Bearer")
    response = await anonymous.get("/v1/rigs", headers={"Authorization": "Bearer wrong-key"})
    assert_problem(response, 401)
    assert "wrong-key" not in response.text
    response = await anonymous.get("/v1/rigs", headers={"Authorization": "Basic abc"})
    assert_problem(response, 401)
    assert (await anonymous.get("/healthz")).status_code == 200


async def test_keys_map_to_tenants(alice: httpx.AsyncClient, bob: httpx.AsyncClient) -> None:
    """Each key is its own tenant: a rig alice registers is listed and readable for her, not for bob."""
    rig = FIXTURES / "rigs" / "godot-xr-hand" / "hand_l.gltf"
    response = await alice.post("/v1/rigs", files={"file": (rig.name, rig.read_bytes())})
    assert response.status_code in (200, 201), response.text
    rig_id = response.json()["id"]
    assert rig_id in {r["id"] for r in (await alice.get("/v1/rigs")).json()["data"]}
    assert rig_id not in {r["id"] for r in (await bob.get("/v1/rigs")).json()["data"]}
    assert_problem(await bob.get(f"/v1/rigs/{rig_id}"), 404)
