"""``target_animation`` over HTTP on the real app: the fingers of an animation stored in the target file
fixed in place. The animated Quaternius (tests/rigs/animated_rigs.py: body channels of every kind, scrambled
fingers) comes back with every channel but the retargeted fingers equal to the upload's, its fingers equal to
the JSON answer at the animation's key times, validator-clean; from a clip or from the source file's own
animation, synchronously or as a job; and the bodies that cannot work answer a 4xx naming the fix."""

from __future__ import annotations

import asyncio
import json
from typing import Any

import httpx
import numpy as np
import pytest

from tests.api.api_support import assert_problem
from tests.conftest import FIXTURES
from tests.rigs.animated_rigs import (
    QUATERNIUS,
    AnimatedRig,
    animated_quaternius,
    animations_of,
    finger_joints,
)
from tests.rigs.gltf_validator import errors_of, validate_many

pytestmark = pytest.mark.anyio

GLB = {"Accept": "model/gltf-binary"}


@pytest.fixture(scope="module")
def animated() -> AnimatedRig:
    return animated_quaternius()


async def upload(client: httpx.AsyncClient, data: bytes, name: str) -> dict[str, Any]:
    response = await client.post("/v1/rigs", files={"file": (name, data)})
    assert response.status_code in (200, 201), response.text
    record: dict[str, Any] = response.json()
    return record


def pose_clip(*names: str, hold: int = 1, fps: float = 30) -> dict[str, Any]:
    """The godot left-hand poses ``names``, each held ``hold`` frames (node-local xyzw)."""
    poses = json.loads((FIXTURES / "motions/godot-xr-hand-poses/poses.json").read_text())["poses"]["left"]
    default = poses["Default pose"]
    rotations = {n: [poses[p].get(n, q) for p in names for _ in range(hold)] for n, q in default.items()}
    return {"fps": fps, "rotations": rotations}


async def ids(client: httpx.AsyncClient, animated: AnimatedRig) -> tuple[str, str]:
    source = await upload(client, (FIXTURES / "rigs/godot-xr-hand/hand_l.gltf").read_bytes(), "hand_l.gltf")
    target = await upload(client, animated.glb, "animated.glb")
    return source["id"], target["id"]


def same_rotations(a: np.ndarray, b: np.ndarray) -> float:
    """The largest component difference between two (K, 4) quaternion tracks, q and -q counting the same."""
    return float(np.minimum(np.abs(a - b).max(axis=1), np.abs(a + b).max(axis=1)).max())


async def test_the_rig_record_lists_the_stored_animations(
    alice: httpx.AsyncClient, animated: AnimatedRig
) -> None:
    record = await upload(alice, animated.glb, "animated.glb")
    body, idle = record["animations"]
    assert (body["name"], body["frames"], body["fps"], idle["name"]) == ("Body", 60, 30.0, "Idle")
    assert body["duration_s"] == pytest.approx(59 / 30, abs=1e-6)
    moved = {node for node, _ in [*animated.body, *animated.fingers]}  # the face's morph weights included
    assert "Eyebrows" in moved and set(body["nodes"]) == moved and body["hands"] == ["left", "right"]
    assert idle["nodes"] == ["spine_02"] and idle["hands"] == []


async def test_fixing_the_fingers_keeps_every_other_channel_exactly(
    alice: httpx.AsyncClient, animated: AnimatedRig
) -> None:
    source, target = await ids(alice, animated)
    request = {
        "source_rig": source,
        "target_rig": target,
        "hands": {"left": "left"},
        "motion": pose_clip("Default pose", "Pinch Tight", hold=5),
        "target_animation": "Body",
    }
    response = await alice.post("/v1/retarget", json=request)
    assert response.status_code == 200, response.text
    answer = response.json()
    assert answer["frames"] == 60 and answer["times"] == pytest.approx(animated.times, abs=0)
    assert set(answer["rotations"]) == set(finger_joints("l"))
    glb = await alice.post("/v1/retarget", json=request, headers=GLB)
    assert glb.status_code == 200, glb.text
    assert "removed the file's 1 other animation(s)" in json.loads(glb.headers["S2H-Warnings"])
    [(name, channels)] = animations_of(glb.content)
    assert name == "Body"
    assert set(channels) == set(animated.body) | set(animated.fingers)
    for key, (
        interp,
        times,
        values,
    ) in animated.body.items():  # body, wrist, other hand, weights: as uploaded
        kept = channels[key]
        assert kept[0] == interp and np.array_equal(kept[1], times) and np.array_equal(kept[2], values), key
    for node in finger_joints("l"):
        interp, times, values = channels[(node, "rotation")]
        assert interp == "LINEAR" and np.array_equal(times, animated.times)
        assert same_rotations(values, np.array(answer["rotations"][node])) < 1e-6, node
        assert same_rotations(values, animated.fingers[(node, "rotation")][2]) > 0.1, (
            node
        )  # no longer scrambled
    reports = validate_many({"in": animated.glb, "out": glb.content})
    assert errors_of(reports["in"]) == [] and errors_of(reports["out"]) == []


async def test_the_motion_is_laid_on_the_timeline(alice: httpx.AsyncClient, animated: AnimatedRig) -> None:
    """Frame k at k / fps: a 2-frame motion holds its last frame over the rest of the 2 s animation, a 3 s one
    at 10 fps is slerped between its frames at the 30 fps keys and cut, with a warning."""
    source, target = await ids(alice, animated)
    request = {"source_rig": source, "target_rig": target, "mode": "tbs_copy", "target_animation": 0}
    short = (
        await alice.post("/v1/retarget", json={**request, "motion": pose_clip("Default pose", "OK")})
    ).json()
    alone = (await alice.post("/v1/retarget", json={**request, "motion": pose_clip("OK")})).json()
    for node in finger_joints("l"):
        track, held = np.array(short["rotations"][node]), np.array(alone["rotations"][node])
        assert same_rotations(track[1:], held[1:]) < 1e-9, node  # keys from 1/30 s on: the last frame
    assert not any("cut" in w for w in short["warnings"])
    poses = ("Default pose", "OK", "Pinch Tight")
    long = await alice.post("/v1/retarget", json={**request, "motion": pose_clip(*poses, hold=10, fps=10)})
    assert long.status_code == 200, long.text
    answer = long.json()
    assert answer["frames"] == 60
    assert any("(30 frames, 2.900 s" in w and "its last 9 frames were cut" in w for w in answer["warnings"])
    plain = request.copy()
    del plain["target_animation"]
    frames = (
        await alice.post("/v1/retarget", json={**plain, "motion": pose_clip(*poses, hold=10, fps=10)})
    ).json()
    for node in finger_joints("l"):
        on_keys, at_frames = np.array(answer["rotations"][node]), np.array(frames["rotations"][node])
        assert same_rotations(on_keys[::3], at_frames[:20]) < 1e-9, node  # key 3k is frame k (k / 10 s)


async def test_from_the_source_files_animation_as_a_job(
    alice: httpx.AsyncClient, animated: AnimatedRig
) -> None:
    """One request (a job: the stored 60-frame clip is over these tests' synchronous limit) fixes the fingers
    from an animation stored in the source file; its JSON and GLB results agree."""
    source = await upload(
        alice, (FIXTURES / "examples/hand_l_ok_pinch.glb").read_bytes(), "hand_l_ok_pinch.glb"
    )
    target = (await upload(alice, animated.glb, "animated.glb"))["id"]
    request = {
        "source_rig": source["id"],
        "target_rig": target,
        "mode": "tbs_copy",
        "motion": {"animation": source["animations"][0]["name"]},
        "target_animation": "Body",
    }
    job = await alice.post("/v1/jobs", json=request)
    assert job.status_code == 202, job.text
    for _ in range(400):
        state = (await alice.get(job.headers["location"])).json()
        if state["status"] in ("succeeded", "failed"):
            break
        await asyncio.sleep(0.05)
    assert state["status"] == "succeeded", state
    answer = (await alice.get(f"{job.headers['location']}/result")).json()
    assert answer["frames"] == 60 and answer["times"] == pytest.approx(animated.times, abs=0)
    glb = await alice.get(f"{job.headers['location']}/result", headers=GLB)
    [(name, channels)] = animations_of(glb.content)
    assert name == "Body"
    assert np.array_equal(channels[("pelvis", "translation")][2], animated.body[("pelvis", "translation")][2])
    for node in finger_joints("l"):
        assert same_rotations(channels[(node, "rotation")][2], np.array(answer["rotations"][node])) < 1e-6


@pytest.mark.parametrize(
    ("selector", "status", "says"),
    [
        ("Run", 404, "no animation named 'Run'; send a name or an index of 0: 'Body', 1: 'Idle'"),
        (2, 404, "has 2 animation(s), so there is no index 2"),
        ("", 422, "target_animation"),
        (-1, 422, "target_animation"),
    ],
)
async def test_an_animation_the_target_lacks_names_those_it_has(
    alice: httpx.AsyncClient, animated: AnimatedRig, selector: object, status: int, says: str
) -> None:
    source, target = await ids(alice, animated)
    request = {
        "source_rig": source,
        "target_rig": target,
        "motion": pose_clip("OK"),
        "target_animation": selector,
    }
    for path in ("/v1/retarget", "/v1/jobs"):  # a job is refused at once, not failed later
        problem = assert_problem(await alice.post(path, json=request), status)
        assert says in json.dumps(problem), problem


async def test_a_target_without_animations_says_what_to_do(alice: httpx.AsyncClient) -> None:
    source = await upload(alice, (FIXTURES / "rigs/godot-xr-hand/hand_l.gltf").read_bytes(), "hand_l.gltf")
    target = await upload(alice, QUATERNIUS.read_bytes(), QUATERNIUS.name)
    assert target["animations"] == []
    request = {"source_rig": source["id"], "target_rig": target["id"], "motion": pose_clip("OK")}
    problem = assert_problem(
        await alice.post("/v1/retarget", json={**request, "target_animation": "Body"}), 404
    )
    detail = str(problem["detail"])
    assert (
        "target rig's file holds no animation (so no animation named 'Body'); omit target_animation" in detail
    )
    assert problem["field"] == "target_animation"
