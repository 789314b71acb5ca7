"""Every error class answers application/problem+json with its status, and never a stack trace."""

from __future__ import annotations

import json

import httpx
import pytest

from tests.api.api_support import MAX_UPLOAD_MB, SYNC_MAX_FRAMES, assert_problem

pytestmark = pytest.mark.anyio

UNKNOWN = "0" * 64
IDENTITY = [0.0, 0.0, 0.0, 1.0]


def body(motion: object, **extra: object) -> dict[str, object]:
    return {"source_rig": UNKNOWN, "target_rig": UNKNOWN, "motion": motion, **extra}


async def test_unknown_routes_and_methods(alice: httpx.AsyncClient) -> None:
    assert_problem(await alice.get("/v1/nope"), 404)
    assert_problem(await alice.put("/v1/rigs"), 405)
    assert_problem(await alice.get(f"/v1/rigs/{UNKNOWN}"), 404, slug="not-found")
    assert_problem(await alice.get("/v1/rigs/not-an-id"), 404, slug="not-found")
    assert_problem(await alice.get(f"/v1/rigs/{UNKNOWN}/file"), 404)
    assert_problem(await alice.delete(f"/v1/rigs/{UNKNOWN}"), 404)
    assert_problem(await alice.get("/v1/jobs/" + "0" * 32), 404)
    assert_problem(await alice.get("/v1/jobs/" + "0" * 32 + "/result"), 404)


async def test_unknown_rigs_in_retarget(alice: httpx.AsyncClient) -> None:
    response = await alice.post("/v1/retarget", json=body({"fps": 30, "rotations": {"a": [IDENTITY]}}))
    problem = assert_problem(response, 404)
    assert "source_rig" in str(problem["detail"])


@pytest.mark.parametrize(
    ("motion", "needle"),
    [
        ({"fps": 0, "rotations": {"a": [IDENTITY]}}, "fps"),
        ({"fps": -3, "rotations": {"a": [IDENTITY]}}, "fps"),
        ({"fps": 30, "rotations": {"a": [[0, 0, 1]]}}, "3 components"),
        ({"fps": 30, "rotations": {"a": [IDENTITY, IDENTITY], "b": [IDENTITY]}}, "ragged"),
        ({"fps": 30, "rotations": {"a": [[0, 0, 0, 0]]}}, "zero-length"),
        ({"fps": 30, "rotations": {"a": []}}, "no frames"),
        ({"fps": 30, "rotations": {}}, "rotations"),
        ({"fps": 30, "rotations": {"a": "nope"}}, "rotations"),
        ({"rotations": {"a": [IDENTITY]}}, "fps"),
        ({"animation": -1}, "animation"),
        ({"animation": 0, "fps": 3}, "fps"),
        (7, "motion"),
    ],
)
async def test_bad_motions_are_422_naming_the_problem(
    alice: httpx.AsyncClient, motion: object, needle: str
) -> None:
    problem = assert_problem(await alice.post("/v1/retarget", json=body(motion)), 422, slug="validation")
    assert needle in str(problem["detail"]), problem
    assert problem["errors"]


async def test_nan_and_infinity_are_422(alice: httpx.AsyncClient) -> None:
    for token in ("NaN", "Infinity", "-Infinity"):
        raw = json.dumps(body({"fps": 30, "rotations": {"a": [[0, 0, 0.5, 1]]}})).replace("0.5", token)
        response = await alice.post("/v1/retarget", content=raw, headers={"Content-Type": "application/json"})
        problem = assert_problem(response, 422)
        assert "NaN or infinity" in str(problem["detail"])
    response = await alice.post(
        "/v1/retarget", json=body({"fps": 30, "rotations": {"a": [IDENTITY]}}, mode="magic")
    )
    assert "mode" in str(assert_problem(response, 422)["detail"])


async def test_malformed_json_and_wrong_content_type(alice: httpx.AsyncClient) -> None:
    response = await alice.post(
        "/v1/retarget", content=b"{nope", headers={"Content-Type": "application/json"}
    )
    assert_problem(response, 400, slug="malformed-json")
    assert_problem(await alice.post("/v1/rigs", content=b"abc", headers={"Content-Type": "text/plain"}), 415)
    assert_problem(
        await alice.post("/v1/rigs", content=b"", headers={"Content-Type": "model/gltf-binary"}), 400
    )


async def test_too_many_frames_points_to_jobs(alice: httpx.AsyncClient) -> None:
    frames = [IDENTITY] * (SYNC_MAX_FRAMES + 1)
    problem = assert_problem(
        await alice.post("/v1/retarget", json=body({"fps": 30, "rotations": {"a": frames}})),
        413,
        slug="too-many-frames",
    )
    assert problem["jobs"] == "/v1/jobs" and "/v1/jobs" in str(problem["detail"])


async def test_not_acceptable(alice: httpx.AsyncClient) -> None:
    response = await alice.post(
        "/v1/retarget", json=body({"fps": 30, "rotations": {"a": [IDENTITY]}}), headers={"Accept": "text/csv"}
    )
    assert_problem(response, 406, slug="not-acceptable")


async def test_upload_size_limit_by_header_and_while_streaming(alice: httpx.AsyncClient) -> None:
    big = b"x" * (MAX_UPLOAD_MB * 1024 * 1024 + 1)
    response = await alice.post("/v1/rigs", content=big, headers={"Content-Type": "model/gltf-binary"})
    assert_problem(response, 413, slug="payload-too-large")

    async def chunks():  # no Content-Length: counted while streaming
        for _ in range(MAX_UPLOAD_MB + 1):
            yield b"x" * (1024 * 1024)

    response = await alice.post("/v1/rigs", content=chunks(), headers={"Content-Type": "model/gltf-binary"})
    assert_problem(response, 413, slug="payload-too-large")
    response = await alice.post("/v1/rigs", files={"file": ("big.glb", big)})
    assert_problem(response, 413)
    response = await alice.post(
        "/v1/retarget", content=chunks(), headers={"Content-Type": "application/json"}
    )
    assert_problem(response, 413)


async def test_unexpected_errors_are_bare_500s() -> None:
    """An injected failure (dependency override) answers a 500 problem that names no path or exception."""
    from service.api.deps import get_store
    from service.main import create_app
    from service.settings import Settings

    def broken_store() -> None:
        raise RuntimeError("/var/secret/s2h.sqlite3 exploded at service/store/sqlite.py:42")

    app = create_app(Settings(api_keys=""))
    app.dependency_overrides[get_store] = broken_store
    transport = httpx.ASGITransport(app=app, raise_app_exceptions=False)
    async with httpx.AsyncClient(transport=transport, base_url="http://test") as client:
        response = await client.get("/v1/rigs")
    problem = assert_problem(response, 500, slug="internal")
    assert "exploded" not in response.text and "RuntimeError" not in response.text
    assert problem["instance"] == "/v1/rigs"
