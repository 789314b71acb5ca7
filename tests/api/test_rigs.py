"""The rig registry over HTTP: every public fixture rig, idempotency, ETags, files, PATCH, DELETE, tenants."""

from __future__ import annotations

from pathlib import Path

import httpx
import numpy as np
import pytest
from fastapi import FastAPI

from service.api.schemas import Rig
from tests.api.api_support import KEYS, assert_problem, client_for

pytestmark = pytest.mark.anyio

RIGS = Path(__file__).resolve().parents[2] / "fixtures" / "rigs"
FILES = sorted(p for p in RIGS.glob("*/*") if p.suffix in (".glb", ".gltf", ".fbx", ".vrm"))
FORMATS = {".glb": "glb", ".gltf": "gltf", ".fbx": "fbx", ".vrm": "vrm"}
FINGERS = {"thumb", "index", "middle", "ring", "pinky"}


def read(path: Path) -> bytes:
    return path.read_bytes()


def test_fixture_rigs_are_there() -> None:
    assert len(FILES) >= 10, FILES


@pytest.mark.parametrize("path", FILES, ids=[p.name for p in FILES])
async def test_register_every_fixture_rig(alice: httpx.AsyncClient, path: Path) -> None:
    data = read(path)
    first = await alice.post("/v1/rigs", files={"file": (path.name, data)}, data={"name": path.stem})
    assert first.status_code in (200, 201), first.text  # 200 if an earlier test registered it already
    rig = first.json()
    assert first.headers["location"] == f"/v1/rigs/{rig['id']}"
    assert first.headers["etag"].startswith('"')
    assert rig["format"] == FORMATS[path.suffix] and rig["name"] == path.stem
    assert set(rig) == {"id", "name", "format", "created_at", "hands", "animations", "warnings"}
    Rig.model_validate(rig)  # the body matches the published schema
    hands = [h for h in rig["hands"].values() if h is not None]
    assert hands, rig["hands"]
    for hand in hands:
        assert set(hand["fingers"]) == FINGERS
        assert all(len(chain) == 4 for chain in hand["fingers"].values())
        assert set(hand["tip_source"].values()) <= {"joint", "mesh", "extrapolated"}
        assert hand["annotation"] in ("mesh", "skeleton", "override")
        for frames in hand["tbs_frames"].values():
            assert len(frames) == 4 and all(len(m) == 3 and all(len(r) == 3 for r in m) for m in frames)
        assert hand["hand_size"] > 0 and hand["shape"]

    again = await alice.post("/v1/rigs", content=data, headers={"Content-Type": "application/octet-stream"})
    assert again.status_code == 200, again.text
    assert again.json()["id"] == rig["id"] and again.headers["etag"] == first.headers["etag"]


async def _register(client: httpx.AsyncClient, path: Path) -> dict[str, object]:
    response = await client.post("/v1/rigs", files={"file": (path.name, read(path))})
    assert response.status_code in (200, 201), response.text
    body: dict[str, object] = response.json()
    return body


async def test_new_upload_is_201_then_200(app: FastAPI) -> None:
    path = RIGS / "webxr-generic-hand" / "left.glb"
    async with client_for(app, "bob") as bob:
        listed = (await bob.get("/v1/rigs")).json()
        for rig in listed["data"]:
            await bob.delete(f"/v1/rigs/{rig['id']}")
        first = await bob.post("/v1/rigs", content=read(path), headers={"Content-Type": "model/gltf-binary"})
        assert first.status_code == 201, first.text
        second = await bob.post("/v1/rigs", files={"file": ("other-name.glb", read(path))})
        assert second.status_code == 200 and second.json()["id"] == first.json()["id"]
        assert (await bob.get("/v1/rigs")).json()["count"] == 1
        assert (await bob.delete(f"/v1/rigs/{first.json()['id']}")).status_code == 204


async def test_etag_304_file_and_delete(alice: httpx.AsyncClient) -> None:
    path = RIGS / "godot-xr-hand" / "hand_r.gltf"
    rig = await _register(alice, path)
    url = f"/v1/rigs/{rig['id']}"
    got = await alice.get(url)
    assert got.status_code == 200 and got.json() == rig
    etag = got.headers["etag"]
    cached = await alice.get(url, headers={"If-None-Match": etag})
    assert cached.status_code == 304 and cached.headers["etag"] == etag and cached.content == b""
    assert (await alice.get(url, headers={"If-None-Match": '"other"'})).status_code == 200

    file = await alice.get(f"{url}/file")
    assert file.status_code == 200 and file.content == read(path)
    assert file.headers["content-type"].startswith("model/gltf+json")

    listed = (await alice.get("/v1/rigs")).json()
    assert rig["id"] in {r["id"] for r in listed["data"]} and listed["count"] == len(listed["data"])

    assert (await alice.delete(url)).status_code == 204
    assert_problem(await alice.get(url), 404)
    assert_problem(await alice.delete(url), 404)
    again = await alice.post("/v1/rigs", files={"file": (path.name, read(path))})
    assert again.status_code == 201 and again.json()["id"] == rig["id"]


async def test_patch_changes_frames_and_etag(alice: httpx.AsyncClient) -> None:
    rig = await _register(alice, RIGS / "godot-xr-hand" / "hand_l.gltf")
    url = f"/v1/rigs/{rig['id']}"
    before = await alice.get(url)
    patch = {"overrides": {"left": {"thumb": {"splay_rotation_deg": 12.5}}}}
    patched = await alice.patch(url, json=patch, headers={"If-Match": before.headers["etag"]})
    assert patched.status_code == 200, patched.text
    assert patched.headers["etag"] != before.headers["etag"]
    hand_before, hand_after = before.json()["hands"]["left"], patched.json()["hands"]["left"]
    assert hand_after["annotation"] == "override"
    assert hand_after["tbs_frames"]["thumb"] != hand_before["tbs_frames"]["thumb"]
    np.testing.assert_allclose(
        hand_after["tbs_frames"]["index"], hand_before["tbs_frames"]["index"], atol=1e-9
    )
    stored = await alice.get(url)
    assert stored.json() == patched.json() and stored.headers["etag"] == patched.headers["etag"]

    stale = await alice.patch(url, json=patch, headers={"If-Match": before.headers["etag"]})
    assert_problem(stale, 412)
    assert_problem(
        await alice.patch(url, json={"overrides": {"right": {"thumb": {"splay_rotation_deg": 1}}}}), 422
    )
    bad = await alice.patch(url, json={"overrides": {"left": {"toe": {"splay_rotation_deg": 1}}}})
    assert_problem(bad, 422)
    assert_problem(await alice.patch(url, json={"overrides": {}}), 422)

    reset = await alice.patch(url, json={"overrides": {"left": {"thumb": {"splay_rotation_deg": 0}}}})
    reset_thumb = reset.json()["hands"]["left"]["tbs_frames"]["thumb"]
    np.testing.assert_allclose(reset_thumb, hand_before["tbs_frames"]["thumb"], atol=1e-9)


async def test_tenant_isolation(
    alice: httpx.AsyncClient, bob: httpx.AsyncClient, anonymous: httpx.AsyncClient
) -> None:
    rig = await _register(alice, RIGS / "ultraleap-lopoly-hand" / "LoPoly_Rigged_Hand_Left.assimp.glb")
    url = f"/v1/rigs/{rig['id']}"
    for method, path in [("GET", url), ("GET", f"{url}/file"), ("DELETE", url)]:
        assert_problem(await bob.request(method, path), 404)
        assert_problem(await anonymous.request(method, path), 401)
    patch = {"overrides": {"left": {"thumb": {"splay_rotation_deg": 3}}}}
    assert_problem(await bob.patch(url, json=patch), 404)
    assert rig["id"] not in {r["id"] for r in (await bob.get("/v1/rigs")).json()["data"]}
    body = {
        "source_rig": rig["id"],
        "target_rig": rig["id"],
        "motion": {"fps": 30, "rotations": {"x": [[0, 0, 0, 1]]}},
    }
    assert_problem(await bob.post("/v1/retarget", json=body), 404)
    assert_problem(await bob.post("/v1/jobs", json=body), 404)
    # the same bytes registered by bob get a different id
    other = await _register(bob, RIGS / "ultraleap-lopoly-hand" / "LoPoly_Rigged_Hand_Left.assimp.glb")
    assert other["id"] != rig["id"]
    assert (await alice.get(url)).status_code == 200
    assert KEYS["alice"] not in str(rig)


@pytest.mark.parametrize(
    ("content", "content_type", "status"),
    [
        (b"glTF\x02\x00\x00\x00garbage", "model/gltf-binary", 400),
        (b"PK\x03\x04 a zip file", "application/octet-stream", 415),
        (
            b'{"asset": {"version": "2.0"}, "buffers": [{"uri": "file:///etc/passwd", "byteLength": 4}]}',
            "model/gltf+json",
            422,
        ),
        (
            b'{"asset": {"version": "2.0"}, "nodes": [{"name": "cube"}], "scenes": [{"nodes": [0]}]}',
            "model/gltf+json",
            422,
        ),
    ],
    ids=["truncated-glb", "not-a-rig", "external-uri", "no-hand"],
)
async def test_bad_uploads_are_4xx_problems(
    alice: httpx.AsyncClient, content: bytes, content_type: str, status: int
) -> None:
    body = assert_problem(
        await alice.post("/v1/rigs", content=content, headers={"Content-Type": content_type}), status
    )
    assert "passwd" not in str(body.get("instance", ""))


async def test_multipart_without_file_part(alice: httpx.AsyncClient) -> None:
    assert_problem(await alice.post("/v1/rigs", data={"name": "x"}, files={"other": ("a", b"b")}), 400)
