"""The Python client (clients/python, package ``s2h_client``) against the real service.

Three ways in, all running the real app: FastAPI's ``TestClient`` injected as the sync client's
``httpx.Client``, ``httpx.ASGITransport`` under the async client, and a real uvicorn process on loopback.
Retry behaviour is checked with ``httpx.MockTransport`` (a fake network, not a fake of our code).
"""

from __future__ import annotations

import dataclasses
import json
import math
import warnings
from collections.abc import AsyncIterator, Iterator
from pathlib import Path
from typing import Any

import anyio
import httpx
import numpy as np
import pytest
import s2h_client
from fastapi import FastAPI
from s2h_client import (
    AsyncS2HClient,
    Conflict,
    JobFailed,
    MotionAnimation,
    MotionTracks,
    NotFound,
    Overloaded,
    PayloadTooLarge,
    RetargetOptions,
    RetargetResult,
    Retry,
    Rig,
    S2HClient,
    S2HError,
    Unauthorized,
    Unprocessable,
)
from s2h_client._options import RetargetFields
from starlette.exceptions import StarletteDeprecationWarning

from service.main import create_app
from service.settings import Settings
from tests.conftest import FIXTURES, REPO
from tests.rigs.animated_rigs import animated_quaternius, animations_of
from tests.servers import service_env, serving

with warnings.catch_warnings():  # starlette asks for httpx2; with httpx it is still an httpx.Client
    warnings.simplefilter("ignore", StarletteDeprecationWarning)
    from fastapi.testclient import TestClient

GODOT = FIXTURES / "rigs" / "godot-xr-hand"
WEBXR = FIXTURES / "rigs" / "webxr-generic-hand"
SUPERHERO = FIXTURES / "rigs" / "quaternius-superhero-male" / "Superhero_Male_FullBody.glb"
POSES = json.loads((FIXTURES / "motions" / "godot-xr-hand-poses" / "poses.json").read_text())["poses"]
KEYS = {"alice": "alice-client-key-0123", "bob": "bob-client-key-4567"}
API_KEYS = ",".join(f"{tenant}:{key}" for tenant, key in KEYS.items())
SYNC_MAX_FRAMES = 40
FINGERS = ("thumb", "index", "middle", "ring", "pinky")


def left_pose(name: str = "Grip") -> MotionTracks:
    return MotionTracks.from_pose(POSES["left"][name], fps=30)


def left_clip(frames: int) -> MotionTracks:
    """``frames`` frames cycling through the left-hand poses (only the nodes every pose names)."""
    poses = list(POSES["left"].values())
    nodes = set.intersection(*(set(p) for p in poses))
    cycle = [{n: p[n] for n in sorted(nodes)} for p in poses]
    return MotionTracks.from_poses([cycle[t % len(cycle)] for t in range(frames)], fps=30)


def finger_nodes(rig: Rig, side: str) -> set[str]:
    hand = getattr(rig.hands, side)
    assert hand is not None, f"{rig.name} has no {side} hand"
    return {node for finger in FINGERS for node in hand.fingers[finger][:3] if node}


def assert_unit_quats(result: RetargetResult) -> None:
    for node, track in result.rotations.items():
        assert len(track) == result.frames, node
        for q in track:
            assert len(q) == 4 and math.isclose(math.fsum(c * c for c in q), 1.0, abs_tol=1e-5), (node, q)


@pytest.fixture(scope="module")
def app(tmp_path_factory: pytest.TempPathFactory, tiny_model: Path) -> FastAPI:
    settings = Settings(
        data_dir=tmp_path_factory.mktemp("data"),
        model=tiny_model,
        workers=1,
        api_keys=API_KEYS,  # type: ignore[arg-type]
        sync_max_frames=SYNC_MAX_FRAMES,
    )
    return create_app(settings)


@pytest.fixture(scope="module")
def http(app: FastAPI) -> Iterator[TestClient]:
    with TestClient(app) as test_client:  # runs the lifespan: store, worker pool, job runner
        yield test_client


@pytest.fixture
def alice(http: TestClient) -> Iterator[S2HClient]:
    with S2HClient(http=http, api_key=KEYS["alice"]) as client:
        yield client


@pytest.fixture
def rigs(alice: S2HClient) -> dict[str, Rig]:
    return {
        "godot_l": alice.register_rig(GODOT / "hand_l.gltf"),
        "godot_r": alice.register_rig((GODOT / "hand_r.gltf").read_bytes(), name="godot right"),
    }


# -- the package surface -----------------------------------------------------------------------------------
def test_all_public_names_are_exported_and_sorted() -> None:
    public = {n for n in vars(s2h_client) if not n.startswith("_")} | {"__version__"}
    assert set(s2h_client.__all__) == public

    def isort_style(name: str) -> tuple[int, str]:  # ruff RUF022: CONSTANTS, Classes, then the rest
        return (0 if name.isupper() else 1 if name[:1].isupper() else 2, name)

    assert s2h_client.__all__ == sorted(s2h_client.__all__, key=isort_style)
    assert (Path(s2h_client.__file__).parent / "py.typed").is_file()


# -- rigs --------------------------------------------------------------------------------------------------
def test_register_get_list_file_delete(alice: S2HClient, rigs: dict[str, Rig]) -> None:
    left, right = rigs["godot_l"], rigs["godot_r"]
    assert left.format == right.format == "gltf"
    assert left.name == "hand_l" and right.name == "godot right"
    assert left.hands.left is not None and left.hands.right is None
    assert right.hands.right is not None and right.hands.right.wrist == "Wrist_R"
    frames = right.hands.right.tbs_frames["index"]
    assert len(frames) == 4 and all(len(m) == 3 and all(len(r) == 3 for r in m) for m in frames)

    again = alice.register_rig(GODOT / "hand_l.gltf")  # content-addressed: same bytes, same rig
    assert again.id == left.id
    assert alice.get_rig(left) == left
    assert {r.id for r in alice.list_rigs()} >= {left.id, right.id}
    assert alice.get_rig_file(right.id) == (GODOT / "hand_r.gltf").read_bytes()

    extra = alice.register_rig(WEBXR / "left.glb")
    assert extra.format == "glb"
    alice.delete_rig(extra)
    with pytest.raises(NotFound):
        alice.get_rig(extra.id)
    with pytest.raises(NotFound):
        alice.delete_rig(extra.id)


def test_patch_rig_changes_frames_and_result(alice: S2HClient, rigs: dict[str, Rig]) -> None:
    target = alice.register_rig(GODOT / "hand_r.gltf")
    motion = left_pose("Peace")
    before = alice.retarget(rigs["godot_l"], target, motion, mode="tbs_copy", hands={"left": "right"})
    patched = alice.patch_rig(target, {"right": {"index": 20.0}})
    assert patched.hands.right is not None and patched.hands.right.annotation == "override"
    assert patched.hands.right.tbs_frames["index"] != target.hands.right.tbs_frames["index"]  # type: ignore[union-attr]
    after = alice.retarget(rigs["godot_l"], target, motion, mode="tbs_copy", hands={"left": "right"})
    assert after.rotations != before.rotations
    alice.patch_rig(target, {"right": {"index": {"splay_rotation_deg": -20.0}}})


# -- retarget ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("mode", ["asrn", "tbs_copy", "copy", "direction_copy"])
def test_retarget_pose_left_to_right_json(alice: S2HClient, rigs: dict[str, Rig], mode: str) -> None:
    result = alice.retarget(rigs["godot_l"], rigs["godot_r"], left_pose(), mode=mode)  # type: ignore[arg-type]
    assert result.mode == mode and result.frames == 1 and result.fps == 30
    assert set(result.rotations) == finger_nodes(rigs["godot_r"], "right")  # one-hand rigs map mirrored
    assert set(result.scores) == {"right"}
    scores = result.scores["right"]
    assert 0.0 <= scores.contact_recall <= 1.0 and scores.contact_threshold == 0.25
    assert all(0.0 <= c.kept <= 1.0 and c.frames == 1 for c in scores.contacts)
    assert_unit_quats(result)


def test_retarget_onto_a_flat_webxr_hand_carries_translations(alice: S2HClient, rigs: dict[str, Rig]) -> None:
    target = alice.register_rig(WEBXR / "right.glb")
    result = alice.retarget(rigs["godot_l"], target, left_pose("Pinch Tight"), mode="tbs_copy")
    assert set(result.rotations) == finger_nodes(target, "right")
    assert result.translations, "WebXR joints are not parented along the finger: positions come too"
    for node, track in result.translations.items():
        assert len(track) == result.frames and all(len(p) == 3 for p in track), node
    assert_unit_quats(result)


@pytest.mark.parametrize("frame_policy", ["native", "resample"])
def test_asrn_frame_policy(alice: S2HClient, rigs: dict[str, Rig], frame_policy: str) -> None:
    clip = left_clip(8)
    result = alice.retarget(rigs["godot_l"], rigs["godot_r"], clip, frame_policy=frame_policy)  # type: ignore[arg-type]
    assert result.mode == "asrn" and result.frames == 8


def test_the_decode_side_switches_reach_the_service(alice: S2HClient, rigs: dict[str, Rig]) -> None:
    """anatomical_clamp / keep_contacts / semantic_refinement: omitted = the service's default (on); all
    False = the raw network; semantic_refinement=False (the faster setting) changes the result."""
    target = alice.register_rig(SUPERHERO)
    pose = left_pose("Pinch Tight")
    default = alice.retarget(rigs["godot_l"], target, pose)
    on = alice.retarget(
        rigs["godot_l"], target, pose, anatomical_clamp=True, keep_contacts=True, semantic_refinement=True
    )
    off = {"anatomical_clamp": False, "keep_contacts": False, "semantic_refinement": False}
    raw = alice.retarget(rigs["godot_l"], target, pose, **off)  # type: ignore[arg-type]
    assert default.rotations == on.rotations
    assert default.rotations != raw.rotations
    fast = alice.retarget(rigs["godot_l"], target, pose, semantic_refinement=False)
    assert fast.rotations != default.rotations


def test_retarget_clip_as_glb(alice: S2HClient, rigs: dict[str, Rig]) -> None:
    glb = alice.retarget(rigs["godot_l"], rigs["godot_r"], left_clip(12), mode="copy", accept="glb")
    assert isinstance(glb, bytes) and glb[:4] == b"glTF"
    as_json = alice.retarget(rigs["godot_l"], rigs["godot_r"], left_clip(12), mode="copy")
    assert as_json.frames == 12


def test_retarget_accepts_a_plain_mapping_motion(alice: S2HClient, rigs: dict[str, Rig]) -> None:
    pose = POSES["left"]["OK"]
    motion = {"fps": 24, "rotations": {name: [q] for name, q in pose.items()}}
    result = alice.retarget(rigs["godot_l"].id, rigs["godot_r"].id, motion, mode="tbs_copy")
    assert result.fps == 24 and result.frames == 1


def test_target_animation_fixes_the_fingers_of_a_stored_animation(
    alice: S2HClient, rigs: dict[str, Rig]
) -> None:
    """The keyword reaches the service, for retarget and jobs: the answer is the stored animation's key times
    with the fingers retargeted, and its GLB keeps the body's channels."""
    animated = animated_quaternius(keys=30)
    target = alice.register_rig(animated.glb, filename="animated.glb")
    assert [a.name for a in target.animations] == ["Body", "Idle"]
    result = alice.retarget(
        rigs["godot_l"], target, left_pose("Pinch Tight"), mode="tbs_copy", target_animation="Body"
    )
    assert result.frames == 30 and result.times == pytest.approx(animated.times.tolist(), abs=0)
    options = RetargetOptions(mode="tbs_copy", hands={"left": "left"}, target_animation=0)
    job = alice.wait_job(alice.submit_job(rigs["godot_l"], target, left_pose("Pinch Tight"), options=options))
    assert alice.job_result(job).rotations == result.rotations
    [(name, channels)] = animations_of(alice.job_result(job, accept="glb"))
    assert name == "Body" and all(
        np.array_equal(channels[key][2], values) for key, (_, _, values) in animated.body.items()
    )
    with pytest.raises(NotFound) as unknown:
        alice.retarget(rigs["godot_l"], target, left_pose(), target_animation="Walk")
    assert "0: 'Body', 1: 'Idle'" in unknown.value.detail


# -- jobs --------------------------------------------------------------------------------------------------
def test_job_submit_wait_result(alice: S2HClient, rigs: dict[str, Rig]) -> None:
    clip = left_clip(SYNC_MAX_FRAMES + 10)  # too long for /v1/retarget
    with pytest.raises(PayloadTooLarge) as too_long:
        alice.retarget(rigs["godot_l"], rigs["godot_r"], clip, mode="copy")
    assert too_long.value.status == 413 and too_long.value.problem.get("jobs") == "/v1/jobs"

    job = alice.submit_job(rigs["godot_l"], rigs["godot_r"], clip, mode="copy")
    assert job.status in ("queued", "running", "succeeded")
    done = alice.wait_job(job, timeout=120)
    assert done.status == "succeeded" and done.done and done.frames == SYNC_MAX_FRAMES + 10
    result = alice.job_result(done)
    assert result.frames == SYNC_MAX_FRAMES + 10
    assert set(result.rotations) == finger_nodes(rigs["godot_r"], "right")
    glb = alice.job_result(done.id, accept="glb")
    assert glb[:4] == b"glTF"


# -- errors ------------------------------------------------------------------------------------------------
def test_not_found_carries_the_problem(alice: S2HClient) -> None:
    with pytest.raises(NotFound) as caught:
        alice.get_rig("0" * 64)
    error = caught.value
    assert isinstance(error, S2HError)
    assert error.status == 404 and error.title and "0" * 64 in error.detail
    assert error.type == "urn:s2h:problem:not-found"
    with pytest.raises(NotFound):
        alice.get_job("f" * 32)


def test_unprocessable_motion(alice: S2HClient, rigs: dict[str, Rig]) -> None:
    with pytest.raises(Unprocessable) as unknown_node:
        alice.retarget(rigs["godot_l"], rigs["godot_r"], MotionTracks.from_pose({"NoSuchNode": (0, 0, 0, 1)}))
    assert unknown_node.value.status == 422 and "NoSuchNode" in unknown_node.value.detail
    bad_shape = {"fps": 30, "rotations": {"Index_Proximal_L": [[0.0, 0.0, 1.0]]}}
    with pytest.raises(Unprocessable):
        alice.retarget(rigs["godot_l"], rigs["godot_r"], bad_shape)
    with pytest.raises(NotFound) as no_animation:  # the service answers an unknown animation with 404
        alice.retarget(rigs["godot_l"], rigs["godot_r"], MotionAnimation(animation="no such animation"))
    assert "no such animation" in no_animation.value.detail


def test_unauthorized_and_tenant_isolation(http: TestClient, rigs: dict[str, Rig]) -> None:
    with S2HClient(http=http) as anonymous, pytest.raises(Unauthorized) as caught:
        anonymous.list_rigs()
    assert caught.value.status == 401
    with S2HClient(http=http, api_key="not-a-key") as wrong, pytest.raises(Unauthorized):
        wrong.get_rig(rigs["godot_l"].id)
    with S2HClient(http=http, api_key=KEYS["bob"]) as bob:
        with pytest.raises(NotFound):
            bob.get_rig(rigs["godot_l"].id)
        assert rigs["godot_l"].id not in {r.id for r in bob.list_rigs()}


def test_failed_job_raises_job_failed_and_its_result_conflicts(
    alice: S2HClient, rigs: dict[str, Rig]
) -> None:
    bad = MotionTracks.from_pose({"NoSuchNode": (0.0, 0.0, 0.0, 1.0)})
    job = alice.submit_job(rigs["godot_l"], rigs["godot_r"], bad, mode="copy")
    with pytest.raises(JobFailed) as caught:
        alice.wait_job(job, timeout=120, poll_interval=0.1)
    assert caught.value.job.status == "failed" and caught.value.status == 422
    assert "NoSuchNode" in caught.value.detail
    with pytest.raises(Conflict) as conflict:
        alice.job_result(job)
    assert conflict.value.status == 409


# -- retries (fake network) --------------------------------------------------------------------------------
def _flaky(fail: int, status: int = 503, retry_after: str = "0") -> tuple[httpx.MockTransport, list[str]]:
    seen: list[str] = []

    def handler(request: httpx.Request) -> httpx.Response:
        seen.append(f"{request.method} {request.url.path}")
        if len(seen) <= fail:
            problem = {"type": "urn:s2h:problem:overloaded", "title": "Overloaded", "status": status}
            return httpx.Response(status, json=problem, headers={"Retry-After": retry_after})
        return httpx.Response(200, json={"data": [], "count": 0})

    return httpx.MockTransport(handler), seen


def test_idempotent_calls_retry_on_503_honouring_retry_after() -> None:
    transport, seen = _flaky(fail=2)
    with S2HClient("http://s2h.test", transport=transport, retry=Retry(attempts=3)) as client:
        assert client.list_rigs() == []
    assert seen == ["GET /v1/rigs"] * 3

    transport, seen = _flaky(fail=5, retry_after="0")
    with S2HClient("http://s2h.test", transport=transport, retry=2) as client:
        with pytest.raises(Overloaded) as caught:
            client.list_rigs()
    assert caught.value.retry_after == 0 and len(seen) == 3

    transport, seen = _flaky(fail=1, retry_after="3600")  # longer than Retry.max_retry_after: give up
    with S2HClient("http://s2h.test", transport=transport) as client:
        with pytest.raises(Overloaded) as caught:
            client.list_rigs()
    assert caught.value.retry_after == 3600 and len(seen) == 1


def test_retarget_is_not_retried_and_jobs_are_with_one_idempotency_key() -> None:
    keys: list[str | None] = []

    def handler(request: httpx.Request) -> httpx.Response:
        keys.append(request.headers.get("idempotency-key"))
        if len(keys) <= 2:
            return httpx.Response(503, headers={"Retry-After": "0"})
        job = {"id": "j", "status": "queued", "created_at": "2026-01-01T00:00:00Z"}
        return httpx.Response(202, json=job | {"updated_at": "2026-01-01T00:00:00Z"})

    with S2HClient("http://s2h.test", transport=httpx.MockTransport(handler)) as client:
        with pytest.raises(Overloaded):
            client.retarget("a", "b", left_pose())
        assert client.submit_job("a", "b", left_pose()).id == "j"
    assert keys[0] is None, "retarget carries no key and is tried once"
    assert len(keys) == 3 and keys[1] and keys[1] == keys[2], "the job's retry reuses its key"


def test_retarget_options_and_keywords_build_the_same_body() -> None:
    """``options=`` (a :class:`RetargetOptions`), its fields as keywords, or both (keywords on top): one body,
    for ``retarget`` and ``submit_job`` of both clients."""
    bodies: list[dict[str, Any]] = []

    def handler(request: httpx.Request) -> httpx.Response:
        bodies.append(json.loads(request.content))
        if request.url.path == "/v1/jobs":
            job = {"id": "j", "status": "queued", "created_at": "2026-01-01T00:00:00Z"}
            return httpx.Response(202, json=job | {"updated_at": "2026-01-01T00:00:00Z"})
        return httpx.Response(200, json={"mode": "copy", "frames": 1, "fps": 30.0, "rotations": {}})

    keywords: dict[str, Any] = {"mode": "tbs_copy", "hands": {"left": "right"}, "keep_contacts": False}
    options = RetargetOptions(mode="tbs_copy", hands={"left": "right"}, keep_contacts=False)
    with S2HClient("http://s2h.test", transport=httpx.MockTransport(handler)) as client:
        client.retarget("a", "b", left_pose(), **keywords)
        client.retarget("a", "b", left_pose(), options=options)
        client.retarget("a", "b", left_pose(), options=RetargetOptions(mode="copy"), **keywords)
        client.submit_job("a", "b", left_pose(), options=options)
        client.retarget("a", "b", left_pose())
        with pytest.raises(TypeError):
            client.retarget("a", "b", left_pose(), frame_polcy="native")  # type: ignore[call-overload]

    async def run_async() -> None:
        async with AsyncS2HClient("http://s2h.test", transport=httpx.MockTransport(handler)) as client:
            await client.submit_job("a", "b", left_pose(), options=options.replace(mode="copy"), **keywords)

    anyio.run(run_async)
    plain = {"source_rig": "a", "target_rig": "b", "motion": left_pose().model_dump(mode="json")}
    assert bodies == [plain | keywords] * 4 + [plain | {"mode": "asrn"}, plain | keywords]
    assert list(bodies[0]) == ["source_rig", "target_rig", "motion", "mode", "hands", "keep_contacts"]
    assert set(RetargetFields.__annotations__) == {f.name for f in dataclasses.fields(RetargetOptions)}


def test_same_idempotency_key_same_job(alice: S2HClient, rigs: dict[str, Rig]) -> None:
    first = alice.submit_job(
        rigs["godot_l"], rigs["godot_r"], left_clip(2), mode="copy", idempotency_key="k-1"
    )
    again = alice.submit_job(
        rigs["godot_l"], rigs["godot_r"], left_clip(2), mode="copy", idempotency_key="k-1"
    )
    other = alice.submit_job(rigs["godot_l"], rigs["godot_r"], left_clip(2), mode="copy")
    assert first.id == again.id != other.id
    with pytest.raises(Unprocessable):  # same key, different body
        alice.submit_job(rigs["godot_l"], rigs["godot_r"], left_clip(3), mode="copy", idempotency_key="k-1")


def test_rig_upload_is_retried_because_it_is_content_addressed() -> None:
    seen: list[str] = []

    def handler(request: httpx.Request) -> httpx.Response:
        seen.append(request.headers["content-type"].split(";")[0])
        if len(seen) == 1:
            raise httpx.ConnectError("connection refused", request=request)
        return httpx.Response(503, headers={"Retry-After": "0"}) if len(seen) == 2 else httpx.Response(500)

    with S2HClient("http://s2h.test", transport=httpx.MockTransport(handler)) as client:
        with pytest.raises(s2h_client.ServerError) as caught:
            client.register_rig(b"glTF....")
    assert seen == ["multipart/form-data"] * 3 and caught.value.status == 500


# -- async client over ASGI --------------------------------------------------------------------------------
@pytest.fixture
async def async_alice(tmp_path: Path, tiny_model: Path) -> AsyncIterator[AsyncS2HClient]:
    app = create_app(Settings(data_dir=tmp_path, model=tiny_model, workers=1, api_keys=API_KEYS))  # type: ignore[arg-type]
    async with app.router.lifespan_context(app):
        transport = httpx.ASGITransport(app=app)
        async with AsyncS2HClient("http://s2h.test", transport=transport, api_key=KEYS["alice"]) as client:
            yield client


@pytest.mark.anyio
async def test_async_client_end_to_end(async_alice: AsyncS2HClient) -> None:
    source = await async_alice.register_rig(GODOT / "hand_l.gltf")
    target = await async_alice.register_rig(GODOT / "hand_r.gltf")
    assert {r.id for r in await async_alice.list_rigs()} == {source.id, target.id}
    result = await async_alice.retarget(source, target, left_pose("Pistol"), mode="asrn")
    assert set(result.rotations) == finger_nodes(target, "right")
    job = await async_alice.submit_job(source, target, left_clip(5), mode="tbs_copy")
    done = await async_alice.wait_job(job, timeout=120, poll_interval=0.1)
    assert (await async_alice.job_result(done)).frames == 5
    assert (await async_alice.job_result(done, accept="glb"))[:4] == b"glTF"
    patched = await async_alice.patch_rig(target, {"right": {"thumb": 5.0}})
    assert patched.id == target.id
    await async_alice.delete_rig(source)
    with pytest.raises(NotFound):
        await async_alice.get_rig(source)


# -- a real server on loopback -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory, tiny_model: Path) -> Iterator[str]:
    """``python -m service serve`` on a free loopback port; yields its base URL."""
    tmp = tmp_path_factory.mktemp("server")
    env = service_env(
        S2H_DATA_DIR=str(tmp / "data"), S2H_MODEL=str(tiny_model), S2H_WORKERS="1", S2H_API_KEYS=API_KEYS
    )
    with serving(env, tmp / "server.log", path="/healthz") as base:
        yield base


def test_sync_client_over_loopback(server: str) -> None:
    with S2HClient(server, api_key=KEYS["alice"], timeout=120) as client:
        source = client.register_rig(GODOT / "hand_l.gltf")
        target = client.register_rig(GODOT / "hand_r.gltf")
        result = client.retarget(source, target, left_pose("Thumb"), mode="tbs_copy")
        assert set(result.rotations) == finger_nodes(target, "right")
        assert result.frames == 1 and set(result.scores) == {"right"}
        assert_unit_quats(result)
        job = client.submit_job(source, target, left_clip(3), mode="copy")
        assert client.job_result(client.wait_job(job, timeout=120)).frames == 3
    with S2HClient(server) as anonymous, pytest.raises(Unauthorized):
        anonymous.list_rigs()


def test_models_keep_unknown_fields_out() -> None:
    job: dict[str, Any] = {"id": "x", "status": "queued", "created_at": "2026-01-01T00:00:00Z"}
    job |= {"updated_at": "2026-01-01T00:00:00Z", "new_member": 1}
    assert not s2h_client.Job.model_validate(job).done


def test_readme_python_example_runs(server: str, monkeypatch: pytest.MonkeyPatch) -> None:
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    section = readme.split("## Clients", 1)[1]
    code = section.split("```python\n", 1)[1].split("```", 1)[0]
    code = code.replace(
        'S2HClient("http://127.0.0.1:8000")', f'S2HClient("{server}", api_key="{KEYS["alice"]}")'
    )
    monkeypatch.chdir(REPO)  # the example's fixture paths are relative to the repository root
    exec(compile(code, "README.md", "exec"), {})
