"""Every input limit through the real app over ASGI: configurable (S2H_*), answered with problem+json 4xx."""

from __future__ import annotations

import asyncio
import base64
import json
import time
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from fastapi import FastAPI

from service.api.views import rig_view
from service.main import create_app
from service.rigs.register import register_rig
from service.settings import Settings
from tests.reliability.conftest import MAX_UPLOAD_MB, rel_settings
from tests.reliability.motion import clip
from tests.reliability.support import RIGS, asgi_client
from tests.rigs.gltf_factory import minimal_gltf_json, minimal_rig, pack_glb

pytestmark = pytest.mark.anyio

LIMIT = int(MAX_UPLOAD_MB * 1024 * 1024)
GODOT_R = RIGS / "godot-xr-hand" / "hand_r.gltf"


def problem(response: httpx.Response, status: int, slug: str | None = None) -> dict[str, Any]:
    assert response.status_code == status, response.text
    body: dict[str, Any] = response.json()
    if slug is not None:
        assert body["type"] == f"urn:s2h:problem:{slug}", body
    return body


async def register(client: httpx.AsyncClient, path: Path) -> dict[str, Any]:
    data = await asyncio.to_thread(path.read_bytes)
    r = await client.post("/v1/rigs", files={"file": (path.name, data)})
    assert r.status_code in (200, 201), r.text
    body: dict[str, Any] = r.json()
    return body


# ------------------------------------------------------------------------------------------ upload size
def test_upload_limit_is_a_setting(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("S2H_MAX_UPLOAD_MB", "0.5")
    assert Settings().max_upload_bytes == 512 * 1024


async def test_declared_content_length_over_the_limit_is_refused_before_reading(
    alice: httpx.AsyncClient,
) -> None:
    pulled = 0

    async def body() -> AsyncIterator[bytes]:
        nonlocal pulled
        for _ in range(64):
            pulled += 65536
            yield b"\0" * 65536

    headers = {"content-type": "model/gltf-binary", "content-length": str(LIMIT + 1)}
    r = await alice.post("/v1/rigs", content=body(), headers=headers)
    assert "bytes" in problem(r, 413, "payload-too-large")["detail"]
    assert pulled <= 65536  # refused on the header: not one chunk was needed


@pytest.mark.parametrize("declared", [None, "10"])
async def test_streamed_body_over_the_limit_is_cut_while_streaming(
    alice: httpx.AsyncClient, declared: str | None
) -> None:
    """A chunked body without Content-Length, and one whose Content-Length lies (says 10 bytes)."""
    pulled = 0
    chunk = 64 * 1024

    async def body() -> AsyncIterator[bytes]:
        nonlocal pulled
        for _ in range(4 * LIMIT // chunk):  # 4x the limit on offer
            pulled += chunk
            yield b"g" * chunk

    headers = {"content-type": "model/gltf-binary"}
    if declared is not None:
        headers["content-length"] = declared
    r = await alice.post("/v1/rigs", content=body(), headers=headers)
    problem(r, 413, "payload-too-large")
    assert pulled <= LIMIT + 2 * chunk  # nothing far past the limit was read, let alone buffered


async def test_multipart_upload_over_the_limit(alice: httpx.AsyncClient) -> None:
    r = await alice.post("/v1/rigs", files={"file": ("big.glb", b"\0" * (LIMIT + 10))})
    problem(r, 413, "payload-too-large")


async def test_json_request_body_over_the_limit(alice: httpx.AsyncClient) -> None:
    """The same streaming limit bounds every JSON body (the request-size limit)."""
    filler = "x" * (LIMIT + 1)
    r = await alice.post("/v1/retarget", json={"source_rig": filler, "target_rig": "t", "motion": {}})
    problem(r, 413, "payload-too-large")


# ----------------------------------------------------------------------------------------- JSON depth
@pytest.mark.parametrize("opener,closer", [(b"[", b"]"), (b'{"a":', b"}")])
async def test_deeply_nested_request_json_is_a_400(
    alice: httpx.AsyncClient, opener: bytes, closer: bytes
) -> None:
    deep = opener * 100_000 + b"1" + closer * 100_000
    r = await alice.post("/v1/retarget", content=deep, headers={"content-type": "application/json"})
    assert r.status_code == 400, r.text


async def test_gltf_json_depth_limit(alice: httpx.AsyncClient) -> None:
    gltf = json.loads(GODOT_R.read_bytes())
    nested: Any = 1
    for _ in range(200):
        nested = {"x": nested}
    gltf["extras"] = nested
    r = await alice.post("/v1/rigs", content=json.dumps(gltf), headers={"content-type": "model/gltf+json"})
    assert "nest" in problem(r, 413)["detail"]


# ------------------------------------------------------------------------------- counts and data: URIs
def _with_nodes(n: int) -> bytes:
    gltf, data = minimal_rig()
    gltf["nodes"] += [{"name": f"n{k}"} for k in range(n)]
    gltf["scenes"][0]["nodes"] += list(range(4, 4 + n))
    return pack_glb(gltf, data)


async def test_node_count_limit(alice: httpx.AsyncClient) -> None:
    r = await alice.post(
        "/v1/rigs", content=_with_nodes(20_001), headers={"content-type": "model/gltf-binary"}
    )
    assert "nodes" in problem(r, 413)["detail"]


async def test_animation_count_limit(alice: httpx.AsyncClient) -> None:
    gltf, data = minimal_rig()
    gltf["animations"] = [{"samplers": [], "channels": []}] * 257
    r = await alice.post(
        "/v1/rigs", content=pack_glb(gltf, data), headers={"content-type": "model/gltf-binary"}
    )
    assert "animations" in problem(r, 413)["detail"]


async def test_accessor_count_beyond_the_buffer(alice: httpx.AsyncClient) -> None:
    gltf, data = minimal_rig()
    gltf["accessors"][0]["count"] = 2_000_000_000
    r = await alice.post(
        "/v1/rigs", content=pack_glb(gltf, data), headers={"content-type": "model/gltf-binary"}
    )
    assert 400 <= r.status_code < 500


async def test_data_uri_not_base64_and_oversized(alice: httpx.AsyncClient) -> None:
    gltf, _ = minimal_rig()
    gltf["buffers"][0]["uri"] = "data:application/octet-stream;base64,@@@not-base64@@@"
    r = await alice.post("/v1/rigs", content=json.dumps(gltf), headers={"content-type": "model/gltf+json"})
    assert 400 <= r.status_code < 500
    # a data: URI bigger than the upload limit never reaches the decoder
    gltf["buffers"][0]["uri"] = (
        "data:application/octet-stream;base64," + base64.b64encode(b"\0" * LIMIT).decode()
    )
    r = await alice.post("/v1/rigs", content=json.dumps(gltf), headers={"content-type": "model/gltf+json"})
    problem(r, 413, "payload-too-large")
    ok = await alice.post(
        "/v1/rigs", content=minimal_gltf_json(), headers={"content-type": "model/gltf+json"}
    )
    assert ok.status_code in (201, 422), ok.text  # a valid data: URI is read (the strip has no hand: 422)


# ---------------------------------------------------------------------------------- frames and motion
async def test_frames_per_request_limits(alice: httpx.AsyncClient, app: FastAPI) -> None:
    settings: Settings = app.state.settings
    rig = await register(alice, GODOT_R)
    body = {"source_rig": rig["id"], "target_rig": rig["id"], "mode": "copy"}
    r = await alice.post("/v1/retarget", json={**body, "motion": clip(rig, settings.sync_max_frames + 1)})
    p = problem(r, 413, "too-many-frames")
    assert p["jobs"] == "/v1/jobs" and p["max_frames"] == settings.sync_max_frames
    r = await alice.post("/v1/jobs", json={**body, "motion": clip(rig, settings.job_max_frames + 1)})
    assert problem(r, 413, "too-many-frames")["max_frames"] == settings.job_max_frames
    ok = await alice.post("/v1/retarget", json={**body, "motion": clip(rig, settings.sync_max_frames)})
    assert ok.status_code == 200 and ok.json()["frames"] == settings.sync_max_frames


async def test_nodes_per_motion_limit(alice: httpx.AsyncClient, app: FastAPI) -> None:
    settings: Settings = app.state.settings
    rig = await register(alice, GODOT_R)
    motion = {
        "fps": 30,
        "rotations": {f"n{k}": [[0, 0, 0, 1]] for k in range(settings.max_nodes_per_motion + 1)},
    }
    r = await alice.post(
        "/v1/retarget",
        json={"source_rig": rig["id"], "target_rig": rig["id"], "mode": "copy", "motion": motion},
    )
    assert "nodes" in problem(r, 422)["detail"]


# ------------------------------------------------------------------------- reader limits from S2H_MAX_RIG_*
def test_reader_limits_are_settings(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("S2H_MAX_RIG_NODES", "30")
    monkeypatch.setenv("S2H_MAX_RIG_DATA_URI_MB", "0.5")
    limits = Settings().read_limits()
    assert limits.max_nodes == 30 and limits.max_data_uri_bytes == 512 * 1024
    assert Settings(max_rig_vertices=7).read_limits().max_vertices == 7


@pytest.fixture(scope="module")
async def strict_app(tmp_path_factory: pytest.TempPathFactory, tiny_model: Path) -> AsyncIterator[FastAPI]:
    settings = rel_settings(
        tmp_path_factory.mktemp("rel-strict"),
        tiny_model,
        max_rig_nodes=30,
        max_rig_vertices=500,
        max_rig_faces=500,
        max_rig_skin_joints=200,
        max_rig_animations=1,
        max_rig_json_depth=8,
        max_rig_json_values=5000,
        max_rig_data_uri_mb=0.01,
    )
    app = create_app(settings)
    async with app.router.lifespan_context(app):
        yield app


def _glb(edit: Any) -> bytes:
    gltf, data = minimal_rig()
    edit(gltf)
    return pack_glb(gltf, data)


@pytest.mark.parametrize(
    "what,body,media,says",
    [
        ("nodes", lambda: _with_nodes(40), "model/gltf-binary", "30"),
        (
            "vertices",
            lambda: (RIGS / "webxr-generic-hand" / "right.glb").read_bytes(),
            "model/gltf-binary",
            "500",
        ),
        ("skin joints", lambda: _glb(lambda g: g.update(skins=g["skins"] * 70)), "model/gltf-binary", "200"),
        (
            "animations",
            lambda: _glb(lambda g: g.update(animations=[{"samplers": [], "channels": []}] * 2)),
            "model/gltf-binary",
            "1",
        ),
        (
            "json depth",
            lambda: _glb(
                lambda g: g.update(extras={"a": {"b": {"c": {"d": {"e": {"f": {"g": {"h": 1}}}}}}}})
            ),
            "model/gltf-binary",
            "8",
        ),
        ("json values", lambda: _glb(lambda g: g.update(extras=[{}] * 6000)), "model/gltf-binary", "5000"),
        ("data uri", lambda: GODOT_R.read_bytes(), "model/gltf+json", "data"),
    ],
)
async def test_configured_reader_limits_answer_413(
    strict_app: FastAPI, what: str, body: Any, media: str, says: str
) -> None:
    async with asgi_client(strict_app) as client:
        r = await client.post("/v1/rigs", content=body(), headers={"content-type": media})
        assert says in problem(r, 413)["detail"], (what, r.text)


# ------------------------------------------------------------------------------------------- timeouts
@pytest.fixture(scope="module")
async def slow_app(tmp_path_factory: pytest.TempPathFactory, tiny_model: Path) -> AsyncIterator[FastAPI]:
    settings = rel_settings(
        tmp_path_factory.mktemp("rel-timeouts"),
        tiny_model,
        request_timeout_s=0.02,
        job_timeout_s=0.05,
        max_upload_mb=32,
        job_max_frames=100_000,
    )
    app = create_app(settings)
    async with app.router.lifespan_context(app):
        yield app


async def test_request_timeout_is_a_504_and_the_worker_is_replaced(slow_app: FastAPI) -> None:
    pool = slow_app.state.pool
    before = pool.restarts
    fbx = (
        RIGS / "rocketbox-male-adult-01" / "Male_Adult_01.fbx"
    )  # conversion (assimp) + annotation: well past 20 ms
    async with asgi_client(slow_app) as client:
        t0 = time.monotonic()
        r = await client.post("/v1/rigs", files={"file": (fbx.name, fbx.read_bytes())})
        assert time.monotonic() - t0 < 10
        assert "0.02 s" in problem(r, 504, "timeout")["detail"]
        deadline = time.monotonic() + 10
        while pool.restarts == before:  # the slot replaces the worker right after failing the task
            assert time.monotonic() < deadline
            await asyncio.sleep(0.05)
        assert (await client.get("/v1/rigs")).json()["count"] == 0  # nothing half-registered
        assert pool.wait_ready(60)


async def test_job_timeout_fails_the_job_cleanly(slow_app: FastAPI) -> None:
    store = slow_app.state.store
    data = GODOT_R.read_bytes()
    record = register_rig(data, GODOT_R.name).to_json()
    rig_id = store.rig_id("alice", data)
    row, _ = store.put_rig(
        "alice",
        rig_id,
        name="g",
        format="gltf",
        content=data,
        filename=GODOT_R.name,
        media_type="model/gltf+json",
        record=record,
    )
    rig = rig_view(row)
    async with asgi_client(slow_app) as client:
        motion = clip(rig, 3000)
        r = await client.post("/v1/jobs", json={"source_rig": rig_id, "target_rig": rig_id, "motion": motion})
        assert r.status_code == 202, r.text
        location = r.headers["location"]
        deadline = time.monotonic() + 60
        while (job := (await client.get(location)).json())["status"] in ("queued", "running"):
            assert time.monotonic() < deadline
            await asyncio.sleep(0.1)
        assert job["status"] == "failed", job
        assert "timeout" in json.dumps(job["error"]), job
        problem(await client.get(location + "/result"), 409, "conflict")


def test_frame_limits_per_request() -> None:
    """The sync and the job limit, whatever the request's options."""
    s = Settings(sync_max_frames=3000, job_max_frames=200)
    assert s.max_frames(sync=True) == 3000 and s.max_frames(sync=False) == 200
