"""The Python client with tracked landmarks as the source (``Landmarks``, ``source_landmarks`` on the wire),
sync through FastAPI's ``TestClient`` and async through ``httpx.ASGITransport``, on the real app."""

from __future__ import annotations

import warnings
from collections.abc import AsyncIterator, Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
from fastapi import FastAPI
from s2h_client import AsyncS2HClient, Landmarks, MotionTracks, S2HClient, Unprocessable
from s2h_client._calls import retarget_body
from starlette.exceptions import StarletteDeprecationWarning

from service.main import create_app
from service.settings import Settings
from tests.retarget.landmark_support import godot_hand_positions, iwer_positions, to_layout

with warnings.catch_warnings():  # starlette asks for httpx2; with httpx it is still an httpx.Client
    warnings.simplefilter("ignore", StarletteDeprecationWarning)
    from fastapi.testclient import TestClient

WEBXR_LEFT = Path(__file__).resolve().parents[2] / "fixtures" / "rigs" / "webxr-generic-hand" / "left.glb"


@pytest.fixture(scope="module")
def app(tmp_path_factory: pytest.TempPathFactory, tiny_model: Path) -> FastAPI:
    return create_app(Settings(data_dir=tmp_path_factory.mktemp("data"), model=tiny_model, workers=1))


@pytest.fixture(scope="module")
def s2h(app: FastAPI) -> Iterator[S2HClient]:
    with TestClient(app) as http, S2HClient(http=http) as client:
        yield client


def godot_frames() -> list[list[list[float]] | None]:
    frames: list[list[list[float]] | None] = to_layout(godot_hand_positions("left")).tolist()
    frames[3] = None
    return frames


def test_the_body_carries_source_landmarks_and_no_motion() -> None:
    landmarks = Landmarks.mediapipe(np.zeros((2, 21, 3)), "left", fps=60)
    body = retarget_body(landmarks, "t", None, None, {"mode": "tbs_copy"})
    assert set(body) == {"target_rig", "source_landmarks", "mode"}
    assert body["source_landmarks"] == {
        "layout": "mediapipe-21",
        "side": "left",
        "fps": 60.0,
        "positions": [[[0.0, 0.0, 0.0]] * 21] * 2,
    }
    assert (
        retarget_body(landmarks.model_copy(update={"smoothing": False}), "t", None, None, {})[
            "source_landmarks"
        ]["smoothing"]
        is False
    )
    with pytest.raises(TypeError, match="without a motion"):
        retarget_body(landmarks, "t", MotionTracks(fps=30, rotations={}), None, {})
    with pytest.raises(TypeError, match="needs a motion"):
        retarget_body("s", "t", None, None, {})


def test_retarget_landmarks_json_glb_and_job(s2h: S2HClient) -> None:
    target = s2h.register_rig(WEBXR_LEFT)
    landmarks = Landmarks.mediapipe(godot_frames(), "left")
    result = s2h.retarget(landmarks, target, mode="tbs_copy")
    assert result.frames == 12 and len(result.rotations) == 15 and set(result.scores) == {"left"}
    assert any("bridged" in w for w in result.warnings)
    assert s2h.retarget(landmarks, target, mode="tbs_copy", accept="glb")[:4] == b"glTF"
    job = s2h.wait_job(s2h.submit_job(landmarks, target, mode="tbs_copy"), timeout=120, poll_interval=0.05)
    assert s2h.job_result(job).rotations == result.rotations
    pinch = s2h.retarget(Landmarks.webxr(iwer_positions("pinch"), "left"), target, mode="direction_copy")
    assert {c.pair: c.kept for c in pinch.scores["left"].contacts}["index-thumb"] == 1.0


def test_a_refused_landmark_clip_raises_unprocessable_with_the_fix(s2h: S2HClient) -> None:
    target = s2h.register_rig(WEBXR_LEFT)
    lost = Landmarks.mediapipe([None, None, godot_frames()[0]], "left")
    with pytest.raises(Unprocessable, match="at most half may be missing"):
        s2h.retarget(lost, target, mode="tbs_copy")


@pytest.fixture
async def async_s2h(tmp_path: Path, tiny_model: Path) -> AsyncIterator[AsyncS2HClient]:
    app = create_app(Settings(data_dir=tmp_path / "data", model=tiny_model, workers=1))  # its own lifespan
    async with app.router.lifespan_context(app):
        transport = httpx.ASGITransport(app=app)
        async with AsyncS2HClient("http://test", transport=transport) as client:
            yield client


@pytest.mark.anyio
async def test_async_client_takes_landmarks_too(async_s2h: AsyncS2HClient) -> None:
    target = await async_s2h.register_rig(WEBXR_LEFT)
    result = await async_s2h.retarget(Landmarks.mediapipe(godot_frames(), "left"), target, mode="copy")
    assert result.frames == 12 and result.mode == "copy"
