"""``source_landmarks`` over HTTP: the wire format (fast and reference parse), jobs, the 422s that name the
fix; and with the shipped model, landmarks made from the godot poses against the same poses sent as
rotations, and the iwer WebXR pinch onto every fixture target."""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator
from typing import Any

import httpx
import numpy as np
import pytest
from fastapi import FastAPI

from service.api.body import _from_model as from_model
from service.api.body import parse_fast, reference_parse
from service.main import create_app
from service.settings import Settings
from tests.api.api_support import assert_problem, client_for
from tests.conftest import FIXTURES, REPO
from tests.retarget.landmark_support import godot_hand_positions, iwer_positions, similarity, to_layout

pytestmark = pytest.mark.anyio

GODOT_L = "godot-xr-hand/hand_l.gltf"
QUATERNIUS = "quaternius-superhero-male/Superhero_Male_FullBody.glb"
TARGETS = [
    "godot-xr-hand/hand_l.gltf",
    "godot-xr-hand/hand_r.gltf",
    QUATERNIUS,
    "rocketbox-male-adult-01/Male_Adult_01.fbx",
    "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Left.fbx",
    "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Right.assimp.glb",
    "webxr-generic-hand/left.glb",
    "webxr-generic-hand/right.glb",
]


def landmarks(positions: np.ndarray, layout: str = "mediapipe-21", side: str = "left", **extra: Any) -> dict:
    return {"layout": layout, "side": side, "fps": 30, "positions": positions.tolist(), **extra}


def godot_poses(hold: int = 1) -> dict[str, Any]:
    """The 12 left godot poses as node-local rotations, each held for ``hold`` frames."""
    poses = json.loads((FIXTURES / "motions/godot-xr-hand-poses/poses.json").read_text())["poses"]["left"]
    default = poses["Default pose"]
    return {
        "fps": 30,
        "rotations": {
            n: [p.get(n, q) for p in poses.values() for _ in range(hold)] for n, q in default.items()
        },
    }


async def register(client: httpx.AsyncClient, rel: str) -> str:
    path = FIXTURES / "rigs" / rel
    response = await client.post("/v1/rigs", files={"file": (path.name, path.read_bytes())})
    assert response.status_code in (200, 201), response.text
    return str(response.json()["id"])


# -- the wire format, on the tiny model ---------------------------------------------------------------------
def test_the_fast_parse_and_the_reference_parse_agree() -> None:
    positions = to_layout(godot_hand_positions("left")[:3]).tolist()
    positions[1] = None
    body = {
        "target_rig": "t",
        "mode": "tbs_copy",
        "source_landmarks": {**landmarks(np.zeros(1)), "positions": positions},
    }
    raw = json.dumps(body).encode()
    fast = parse_fast(raw, "application/json")
    assert fast is not None and fast.frames == 3 and fast.nodes is None
    slow = from_model(reference_parse(raw, "application/json"))
    for parsed in (fast, slow):
        array = parsed.request["source_landmarks"]["positions"]
        assert array.shape == (3, 21, 3) and np.isnan(array[1]).all()
        np.testing.assert_array_equal(array[[0, 2]], np.array([positions[0], positions[2]]))
        assert parsed.json_request()["source_landmarks"]["positions"] == positions
        assert "source_rig" not in parsed.request and "motion" not in parsed.request


async def test_landmarks_retarget_as_json_glb_and_job(alice: httpx.AsyncClient) -> None:
    target = await register(alice, "webxr-generic-hand/left.glb")
    positions = to_layout(godot_hand_positions("left")).tolist()
    positions[2] = None
    body = {
        "target_rig": target,
        "mode": "tbs_copy",
        "source_landmarks": {**landmarks(np.zeros(1)), "positions": positions},
    }
    response = await alice.post("/v1/retarget", json=body)
    assert response.status_code == 200, response.text
    result = response.json()
    assert result["frames"] == 12 and len(result["rotations"]) == 15 and "translations" in result
    assert any("without landmarks (null)" in w and ": 2" in w for w in result["warnings"])
    assert set(result["scores"]) == {"left"}
    glb = await alice.post("/v1/retarget", json=body, headers={"Accept": "model/gltf-binary"})
    assert glb.status_code == 200 and glb.content[:4] == b"glTF"
    assert "without landmarks" in glb.headers["S2H-Warnings"]
    job = await alice.post("/v1/jobs", json=body)
    assert job.status_code == 202, job.text
    for _ in range(200):
        state = (await alice.get(job.headers["location"])).json()
        if state["status"] in ("succeeded", "failed"):
            break
        await asyncio.sleep(0.05)
    assert state["status"] == "succeeded", state
    stored = (await alice.get(f"{job.headers['location']}/result")).json()
    assert stored["rotations"] == result["rotations"] and stored["warnings"] == result["warnings"]


@pytest.mark.parametrize(
    ("change", "field", "says"),
    [
        ({"source_rig": "x"}, "body", "not both"),
        ({"source_landmarks": None}, "body", "needs a source"),
        ({"positions": [[[0, 0, 0]] * 20]}, "source_landmarks", "21 points per frame; positions[0] has 20"),
        ({"layout": "webxr-25"}, "source_landmarks", "25 points per frame"),
        ({"layout": "leap"}, "source_landmarks.layout", ""),
        ({"fps": 0}, "source_landmarks.fps", ""),
    ],
)
async def test_invalid_landmark_bodies_name_the_fix(
    alice: httpx.AsyncClient, change: dict[str, Any], field: str, says: str
) -> None:
    source = landmarks(to_layout(godot_hand_positions("left")[:2]))
    if "source_rig" in change or "source_landmarks" in change:
        body = {"target_rig": "t", "source_landmarks": source, **change}
        body = {k: v for k, v in body.items() if v is not None}
    else:
        body = {"target_rig": "t", "source_landmarks": {**source, **change}}
    problem = assert_problem(await alice.post("/v1/retarget", json=body), 422)
    assert any(e["field"] == field and says in e["message"] for e in problem["errors"]), problem


async def test_landmark_clips_the_worker_refuses_say_why(alice: httpx.AsyncClient) -> None:
    target = await register(alice, "webxr-generic-hand/left.glb")
    frames = to_layout(godot_hand_positions("left")[:3]).tolist()
    cases = [
        ({"positions": [None, None, frames[0]]}, {}, "2 of 3 frames have no landmarks"),
        ({"positions": [[[0.0, 0.0, 0.0]] * 21, frames[1]]}, {}, "positions[0]: the wrist and the index"),
        ({}, {"hands": {"right": "left"}}, "'hands' maps 'left' only"),
    ]
    for change, extra, says in cases:
        body = {
            "target_rig": target,
            "mode": "tbs_copy",
            "source_landmarks": {**landmarks(np.zeros(1)), "positions": frames, **change},
            **extra,
        }
        problem = assert_problem(await alice.post("/v1/retarget", json=body), 422)
        assert says in str(problem["detail"]), problem


# -- quality, with the shipped model ------------------------------------------------------------------------
@pytest.fixture(scope="module")
async def real(tmp_path_factory: pytest.TempPathFactory) -> AsyncIterator[FastAPI]:
    settings = Settings(data_dir=tmp_path_factory.mktemp("data"), model=REPO / "models" / "asrn.onnx")
    app = create_app(settings)
    async with app.router.lifespan_context(app):
        yield app


@pytest.fixture(scope="module")
async def ids(real: FastAPI) -> dict[str, str]:
    async with client_for(real, None) as client:
        return {rel: await register(client, rel) for rel in sorted({GODOT_L, *TARGETS})}


async def test_godot_landmarks_score_as_the_same_poses_sent_as_rotations(
    real: FastAPI, ids: dict[str, str]
) -> None:
    """The 12 left godot poses held 4 frames each, posed by the service's FK on the godot hand, as
    MediaPipe-21 landmarks (moved, turned and scaled) onto the Quaternius body: the response's scores are
    those of the same poses sent as rotations of the godot rig, within 0.05 contact F1 and 0.01 S_finger
    off-diagonal (measured: rotations F1 0.925, S_off 0.919; landmarks 0.997, 0.942 — filtered, the clip's
    marginal thumb contacts at 0.24 σ fall out of its source; unfiltered 0.952, 0.944 with exactly the rig
    source's contacts); the same landmarks moved again give the same rotations."""
    rng = np.random.default_rng(11)
    x = np.repeat(to_layout(godot_hand_positions("left")), 4, axis=0)
    async with client_for(real, None) as client:
        rotations = await client.post(
            "/v1/retarget",
            json={"source_rig": ids[GODOT_L], "target_rig": ids[QUATERNIUS], "motion": godot_poses(hold=4)},
        )
        answers = [
            await client.post(
                "/v1/retarget",
                json={
                    "target_rig": ids[QUATERNIUS],
                    "source_landmarks": landmarks(similarity(rng, x), **extra),
                },
            )
            for extra in ({}, {}, {"smoothing": False})
        ]
    assert rotations.status_code == 200 and all(a.status_code == 200 for a in answers), answers[0].text
    rig, lm, exact = rotations.json()["scores"]["left"], *(a.json()["scores"]["left"] for a in answers[::2])
    assert lm["contact_f1"] >= rig["contact_f1"] - 0.05
    assert lm["s_finger_offdiag"] >= rig["s_finger_offdiag"] - 0.01
    # unfiltered, the synthetic source has exactly the rig source's skin contacts
    assert [(c["pair"], c["frames"]) for c in exact["contacts"]] == [
        (c["pair"], c["frames"]) for c in rig["contacts"]
    ]
    a, b = (answer.json()["rotations"] for answer in answers[:2])
    assert max(float(np.abs(np.array(a[n]) - np.array(b[n])).max()) for n in a) < 1e-6


@pytest.mark.parametrize("target", TARGETS)
async def test_the_iwer_webxr_pinch_stays_a_pinch(real: FastAPI, ids: dict[str, str], target: str) -> None:
    """A real WebXR left-hand pinch (the translations of its 25 joint matrices) onto every fixture target:
    the response's contacts keep the index–thumb pinch, in every frame."""
    async with client_for(real, None) as client:
        response = await client.post(
            "/v1/retarget",
            json={
                "target_rig": ids[target],
                "source_landmarks": landmarks(iwer_positions("pinch"), "webxr-25"),
            },
        )
    assert response.status_code == 200, response.text
    ((side, scores),) = response.json()["scores"].items()
    pinch = {c["pair"]: c for c in scores["contacts"]}["index-thumb"]
    assert pinch["kept"] == 1.0 and pinch["result"] < scores["contact_threshold"], (side, pinch)


def test_task_arguments_of_a_stored_landmark_job() -> None:
    """A job's stored request holds JSON lists (null for a lost frame): the task gets the positions as one
    array, no source rig is read, and every option is carried."""
    from service.app.retarget import task_arguments
    from tests.api.test_fast_body import _Store

    frame = [[0.0, 0.0, 0.0]] * 21
    request = {
        "target_rig": "t",
        "mode": "direction_copy",
        "source_landmarks": {
            "layout": "mediapipe-21",
            "side": "right",
            "fps": 60.0,
            "positions": [frame, None],
        },
    }
    task, source, target, source_file, target_file = task_arguments(
        _Store(),  # type: ignore[arg-type]
        "x",
        request,
        outputs=("json", "glb"),
        max_frames=10,
        sync=False,
    )
    assert task.source is None and task.motion is None and source is None and source_file is None
    assert target.key == ("record", "t", "e") and target_file is not None and task.mode == "direction_copy"
    positions = task.source_landmarks["positions"]
    assert (
        positions.shape == (2, 21, 3)
        and np.isnan(positions[1]).all()
        and task.source_landmarks["side"] == "right"
    )
