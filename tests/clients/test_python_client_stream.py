"""``S2HClient.stream`` and ``AsyncS2HClient.stream`` on a real server (uvicorn, a real socket, the tiny
model): frames in, answers in order, landmarks, and the service's problems as typed errors."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import pytest
from s2h_client import AsyncS2HClient, NotFound, S2HClient, StreamClosed, Unauthorized, Unprocessable

from tests.conftest import FIXTURES
from tests.retarget.landmark_support import godot_hand_positions, to_layout
from tests.servers import keyed_server

KEY = "client-key"
POSES = json.loads((FIXTURES / "motions/godot-xr-hand-poses/poses.json").read_text())["poses"]["left"]


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory, tiny_model: Path) -> Iterator[str]:
    with keyed_server(tmp_path_factory, tiny_model, f"client:{KEY}", S2H_STREAM_IDLE_S="2") as url:
        yield url


@pytest.fixture(scope="module")
def rigs(server: str) -> dict[str, str]:
    with S2HClient(server, api_key=KEY) as s2h:
        return {
            "godot": s2h.register_rig(FIXTURES / "rigs/godot-xr-hand/hand_l.gltf").id,
            "webxr": s2h.register_rig(FIXTURES / "rigs/webxr-generic-hand/left.glb").id,
        }


def test_sync_stream_answers_each_frame_in_order(server: str, rigs: dict[str, str]) -> None:
    names = ["Pinch Tight", "OK", "Grip"]
    with (
        S2HClient(server, api_key=KEY) as s2h,
        s2h.stream(rigs["webxr"], source_rig=rigs["godot"], score_every=3) as live,
    ):
        assert len(live.target_nodes) == 15
        answers = [live.frame(POSES[name]) for name in names]
        live.send(POSES["OK"], seq=10)
        last = live.recv()
    assert [a.seq for a in answers] == [0, 1, 2] and last.seq == 10
    assert all(sorted(a.rotations) == sorted(live.target_nodes) for a in answers)
    assert answers[0].scores is not None and "left" in answers[0].scores and answers[1].scores is None
    assert answers[0].translations  # a flat WebXR hand
    assert answers[0].rotations != answers[1].rotations


def test_sync_stream_of_landmarks_and_a_frame_it_cannot_take(server: str, rigs: dict[str, str]) -> None:
    positions = to_layout(godot_hand_positions("left"))
    with (
        S2HClient(server, api_key=KEY) as s2h,
        s2h.stream(rigs["webxr"], landmarks=("mediapipe-21", "left"), mode="tbs_copy") as live,
    ):
        good = live.frame(positions=positions[0].tolist())
        bad = live.frame(positions=positions[1][:5].tolist())
    assert good.rotations and good.error is None
    assert bad.error is not None and "21 points" in bad.error["detail"] and not bad.rotations


def test_the_services_problems_are_typed_errors(server: str, rigs: dict[str, str]) -> None:
    with S2HClient(server, api_key="wrong") as s2h, pytest.raises(Unauthorized):
        s2h.stream(rigs["webxr"], source_rig=rigs["godot"])
    with S2HClient(server, api_key=KEY) as s2h:
        with pytest.raises(NotFound, match="target_rig"):
            s2h.stream("0" * 64, source_rig=rigs["godot"])
        with pytest.raises(Unprocessable, match="no right hand"):
            s2h.stream(rigs["webxr"], source_rig=rigs["godot"], hands={"right": "left"})
        with pytest.raises(ValueError, match="exactly one"):
            s2h.stream(rigs["webxr"])
        with s2h.stream(rigs["webxr"], source_rig=rigs["godot"]) as live, pytest.raises(StreamClosed) as info:
            live.recv()  # nothing sent: the stream goes idle and is closed
    assert info.value.code == 4408


@pytest.mark.anyio
async def test_async_stream_iterates_over_the_answers(server: str, rigs: dict[str, str]) -> None:
    async with AsyncS2HClient(server, api_key=KEY) as s2h:
        live = await s2h.stream(rigs["webxr"], source_rig=rigs["godot"], mode="direction_copy")
        async with live:
            for name in ("Pinch Tight", "OK"):
                await live.send(POSES[name])
            seen = []
            async for answer in live:
                seen.append(answer.seq)
                if len(seen) == 2:
                    break
            assert (await live.frame(POSES["Grip"])).seq == 2
    assert seen == [0, 1]
