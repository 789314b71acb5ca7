"""A basic retarget through the whole service (the lead's test_retarget.py covers every rig and mode)."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import struct
from pathlib import Path

import httpx
import numpy as np
import pytest
from fastapi import FastAPI

from service.api.schemas import Job, RetargetResponse
from service.main import create_app
from tests.api.api_support import api_settings, assert_problem, build_tiny_model, client_for

pytestmark = pytest.mark.anyio

FIXTURES = Path(__file__).resolve().parents[2] / "fixtures"
GODOT_L = FIXTURES / "rigs" / "godot-xr-hand" / "hand_l.gltf"
TARGET_L = FIXTURES / "rigs" / "webxr-generic-hand" / "left.glb"
SUPERHERO = FIXTURES / "rigs" / "quaternius-superhero-male" / "Superhero_Male_FullBody.glb"


def read(path: Path) -> bytes:
    return path.read_bytes()


def godot_clip(frames: int = 6) -> dict[str, object]:
    """Interpolates nothing: holds 'Default pose' then 'Pinch Tight' (real poses, node-local xyzw)."""
    poses = json.loads(read(FIXTURES / "motions" / "godot-xr-hand-poses" / "poses.json"))["poses"]["left"]
    a, b = poses["Default pose"], poses["Pinch Tight"]
    names = sorted(set(a) & set(b))
    return {
        "fps": 30,
        "rotations": {n: [a[n]] * (frames // 2) + [b[n]] * (frames - frames // 2) for n in names},
    }


async def _register(client: httpx.AsyncClient, path: Path) -> str:
    response = await client.post("/v1/rigs", files={"file": (path.name, read(path))})
    assert response.status_code in (200, 201), response.text
    return str(response.json()["id"])


def _glb_json(data: bytes) -> dict[str, object]:
    magic, version, _ = struct.unpack_from("<4sII", data, 0)
    assert magic == b"glTF" and version == 2
    length, kind = struct.unpack_from("<I4s", data, 12)
    assert kind == b"JSON"
    result: dict[str, object] = json.loads(data[20 : 20 + length])
    return result


@pytest.mark.parametrize("mode", ["copy", "tbs_copy", "asrn"])
async def test_retarget_json_and_glb(alice: httpx.AsyncClient, mode: str) -> None:
    source, target = await _register(alice, GODOT_L), await _register(alice, TARGET_L)
    body = {"source_rig": source, "target_rig": target, "motion": godot_clip(), "mode": mode}
    response = await alice.post("/v1/retarget", json=body)
    assert response.status_code == 200, response.text
    result = response.json()
    RetargetResponse.model_validate(result)  # the body matches the published schema
    assert (result["mode"], result["fps"], result["frames"]) == (mode, 30, 6)
    assert len(result["rotations"]) == 15
    assert all(len(track) == 6 and all(len(q) == 4 for q in track) for track in result["rotations"].values())
    assert result["translations"], "the WebXR hand is flat: its joints need translations"
    assert all(
        len(track) == 6 and all(len(p) == 3 for p in track) for track in result["translations"].values()
    )
    assert set(result["scores"]) == {"left"}
    fingers = ("middle", "ring", "pinky", "index", "thumb")
    scores = result["scores"]["left"]
    assert set(scores) == {
        "s_palm",
        "s_finger",
        "s_finger_offdiag",
        *(f"s_finger_{f}" for f in fingers),
        "contact_precision",
        "contact_recall",
        "contact_f1",
        "contact_threshold",
        "contacts",
    }
    # every finger's rows hold 4 × 19 of the 380 off-diagonal pairs: their mean is the whole
    assert np.mean([scores[f"s_finger_{f}"] for f in fingers]) == pytest.approx(scores["s_finger_offdiag"])

    glb = await alice.post("/v1/retarget", json=body, headers={"Accept": "model/gltf-binary"})
    assert glb.status_code == 200, glb.text
    assert glb.headers["content-type"] == "model/gltf-binary"
    doc = _glb_json(glb.content)
    animations = doc["animations"]
    assert isinstance(animations, list) and len(animations) == 1


async def test_full_body_rig_and_explicit_hands(alice: httpx.AsyncClient) -> None:
    source, target = await _register(alice, GODOT_L), await _register(alice, SUPERHERO)
    body = {"source_rig": source, "target_rig": target, "motion": godot_clip(2), "mode": "tbs_copy"}
    result = (await alice.post("/v1/retarget", json=body)).json()
    assert set(result["scores"]) == {"left"} and len(result["rotations"]) == 15
    mirrored = await alice.post("/v1/retarget", json={**body, "hands": {"left": "right"}})
    assert mirrored.status_code == 200, mirrored.text
    assert set(mirrored.json()["scores"]) == {"right"} and mirrored.json()["warnings"]
    missing = await alice.post("/v1/retarget", json={**body, "hands": {"right": "right"}})
    assert_problem(missing, 422)
    unknown = await alice.post(
        "/v1/retarget", json={**body, "motion": {"fps": 30, "rotations": {"No_Such_Bone": [[0, 0, 0, 1]]}}}
    )
    assert "No_Such_Bone" in str(assert_problem(unknown, 422)["detail"])


async def test_animation_stored_in_the_source_file(alice: httpx.AsyncClient) -> None:
    """A GLB the service wrote (godot hand + the clip as an animation) is a source with {"animation": ...}."""
    godot = await _register(alice, GODOT_L)
    body = {"source_rig": godot, "target_rig": godot, "motion": godot_clip(), "mode": "copy"}
    animated = await alice.post("/v1/retarget", json=body, headers={"Accept": "model/gltf-binary"})
    assert animated.status_code == 200
    upload = await alice.post("/v1/rigs", files={"file": ("animated.glb", animated.content)})
    assert upload.status_code == 201, upload.text
    source = upload.json()["id"]
    target = await _register(alice, TARGET_L)
    for selector in (0, "s2h"):
        request = {
            "source_rig": source,
            "target_rig": target,
            "motion": {"animation": selector},
            "mode": "copy",
        }
        response = await alice.post("/v1/retarget", json=request)
        assert response.status_code == 200, response.text
        assert response.json()["frames"] == 6 and response.json()["fps"] == 30
    missing = {"source_rig": source, "target_rig": target, "motion": {"animation": "nope"}}
    assert_problem(await alice.post("/v1/retarget", json=missing), 404)
    assert_problem(await alice.post("/v1/retarget", json={**missing, "motion": {"animation": 5}}), 404)


async def test_job_to_completion(alice: httpx.AsyncClient, bob: httpx.AsyncClient) -> None:
    source, target = await _register(alice, GODOT_L), await _register(alice, TARGET_L)
    body = {"source_rig": source, "target_rig": target, "motion": godot_clip(60), "mode": "asrn"}
    assert_problem(await alice.post("/v1/retarget", json=body), 413)  # over the sync limit of the test app
    created = await alice.post("/v1/jobs", json=body)
    assert created.status_code == 202, created.text
    assert (
        created.headers["location"] == f"/v1/jobs/{created.json()['id']}" and created.headers["retry-after"]
    )
    url = created.headers["location"]
    assert_problem(await bob.get(url), 404)
    for _ in range(600):
        job = (await alice.get(url)).json()
        if job["status"] in ("succeeded", "failed"):
            break
        assert_problem(await alice.get(f"{url}/result"), 409)
        await asyncio.sleep(0.1)
    assert job["status"] == "succeeded", job
    assert job["frames"] == 60 and job["result"] == f"{url}/result"
    Job.model_validate(job)
    result = await alice.get(f"{url}/result")
    assert result.status_code == 200 and result.json()["frames"] == 60
    glb = await alice.get(f"{url}/result", headers={"Accept": "model/gltf-binary"})
    assert glb.status_code == 200 and glb.content[:4] == b"glTF"
    assert_problem(await alice.get(f"{url}/result", headers={"Accept": "image/png"}), 406)
    assert_problem(await bob.get(f"{url}/result"), 404)


async def test_failed_job_reports_its_problem(alice: httpx.AsyncClient) -> None:
    source = await _register(alice, GODOT_L)
    body = {
        "source_rig": source,
        "target_rig": source,
        "motion": {"fps": 30, "rotations": {"Nope": [[0, 0, 0, 1]]}},
    }
    created = await alice.post("/v1/jobs", json=body)
    url = created.headers["location"]
    for _ in range(600):
        job = (await alice.get(url)).json()
        if job["status"] in ("succeeded", "failed"):
            break
        await asyncio.sleep(0.1)
    assert job["status"] == "failed" and job["error"]["status"] == 422 and "Nope" in job["error"]["detail"]
    assert_problem(await alice.get(f"{url}/result"), 409)


async def test_overload_is_503_with_retry_after(tmp_path: Path, tiny_model: Path) -> None:
    app: FastAPI = create_app(api_settings(tmp_path, tiny_model, queue_size=0))
    async with app.router.lifespan_context(app), client_for(app) as client:
        data = read(FIXTURES / "rigs" / "rocketbox-male-adult-01" / "Male_Adult_01.fbx")

        async def upload() -> httpx.Response:
            return await client.post(
                "/v1/rigs", content=data, headers={"Content-Type": "application/octet-stream"}
            )

        responses = await asyncio.gather(*(upload() for _ in range(6)))
        codes = sorted(r.status_code for r in responses)
        assert 201 in codes and 503 in codes, codes
        for response in responses:
            if response.status_code == 503:
                assert_problem(response, 503, slug="overloaded")
                assert int(response.headers["retry-after"]) >= 1
        assert (await upload()).status_code == 200  # recovered
        metrics = (await client.get("/metrics")).text
        assert 's2h_http_requests_total{method="POST",route="/v1/rigs",status="503"}' in metrics
        assert 's2h_task_duration_seconds_count{task="register"}' in metrics
        overloaded = next(line for line in metrics.splitlines() if line.startswith("s2h_overloaded_total"))
        assert float(overloaded.split()[-1]) >= 1


async def test_model_missing_means_not_ready_and_asrn_503(tmp_path: Path) -> None:
    model_dir = tmp_path / "model"
    build_tiny_model(model_dir)
    (model_dir / "manifest.json").unlink()
    app = create_app(api_settings(tmp_path / "data", model_dir / "asrn.onnx"))
    async with app.router.lifespan_context(app), client_for(app) as client:
        ready = await client.get("/readyz")
        assert ready.status_code == 503 and ready.json()["checks"]["model"] is False
        source = await _register(client, GODOT_L)
        body = {"source_rig": source, "target_rig": source, "motion": godot_clip(2)}
        assert_problem(await client.post("/v1/retarget", json=body), 503, slug="model-unavailable")
        assert (await client.post("/v1/retarget", json={**body, "mode": "copy"})).status_code == 200


async def test_frame_policy_keeps_the_request_frames(alice: httpx.AsyncClient) -> None:
    source, target = await _register(alice, GODOT_L), await _register(alice, TARGET_L)
    body = {"source_rig": source, "target_rig": target, "motion": godot_clip(30), "frame_policy": "resample"}
    response = await alice.post("/v1/retarget", json=body)
    assert response.status_code == 200, response.text
    assert response.json()["frames"] == 30
    assert_problem(await alice.post("/v1/retarget", json={**body, "frame_policy": "fast"}), 422)


async def test_task_timeout_is_504_and_the_worker_comes_back(tmp_path: Path, tiny_model: Path) -> None:
    app = create_app(api_settings(tmp_path, tiny_model, request_timeout_s=0.01))
    async with app.router.lifespan_context(app), client_for(app) as client:
        data = read(FIXTURES / "rigs" / "rocketbox-male-adult-01" / "Male_Adult_01.fbx")
        response = await client.post(
            "/v1/rigs", content=data, headers={"Content-Type": "application/octet-stream"}
        )
        assert_problem(response, 504, slug="timeout")
        for _ in range(600):
            if (await client.get("/readyz")).status_code == 200:
                break
            await asyncio.sleep(0.1)
        assert (await client.get("/readyz")).status_code == 200
        assert app.state.pool.restarts == 1


async def _wait_busy(app: FastAPI) -> int:
    for _ in range(600):
        if app.state.pool.busy:  # killed at once (the requests take ≈ 2 s sync and ≈ 4 s as a job)
            (pid,) = app.state.pool.pids()
            return int(pid)
        await asyncio.sleep(0.02)
    raise AssertionError("the task never started")


async def test_worker_killed_mid_request_fails_cleanly_then_jobs_retry(
    tmp_path: Path, tiny_model: Path
) -> None:
    app = create_app(api_settings(tmp_path, tiny_model, sync_max_frames=10_000, max_upload_mb=32))
    async with app.router.lifespan_context(app), client_for(app) as client:
        source = await _register(client, GODOT_L)
        body = {"source_rig": source, "target_rig": source, "motion": godot_clip(10_000), "mode": "tbs_copy"}
        request = asyncio.ensure_future(client.post("/v1/retarget", json=body))
        os.kill(await _wait_busy(app), signal.SIGKILL)
        response = await request
        assert_problem(response, 503, slug="worker-crashed")
        assert response.headers["retry-after"]
        small = {**body, "motion": godot_clip(2)}
        assert (await client.post("/v1/retarget", json=small)).status_code == 200  # a fresh worker serves

        created = await client.post("/v1/jobs", json=body)
        url = created.headers["location"]
        os.kill(await _wait_busy(app), signal.SIGKILL)
        for _ in range(1200):
            job = (await client.get(url)).json()
            if job["status"] in ("succeeded", "failed"):
                break
            await asyncio.sleep(0.1)
        assert job["status"] == "succeeded", job  # retried once on a fresh worker
        assert app.state.pool.restarts == 2
