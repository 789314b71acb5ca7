"""``/v1/stream`` on a real server (uvicorn, a real socket, the tiny model): the protocol, causality, the
answers against ``POST /v1/retarget``, landmark frames, the key, and each limit (streams per tenant, idle
time, message size, frames behind)."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

from tests.conftest import FIXTURES
from tests.retarget.landmark_support import godot_hand_positions, to_layout
from tests.servers import keyed_server

KEYS = {"alice": "alice-key", "bob": "bob-key"}
MAX_PER_TENANT = 2
IDLE_S = 3
MAX_MESSAGE_KB = 16
POSES = json.loads((FIXTURES / "motions/godot-xr-hand-poses/poses.json").read_text())["poses"]["left"]
GODOT_L = FIXTURES / "rigs/godot-xr-hand/hand_l.gltf"
SUPERHERO = FIXTURES / "rigs/quaternius-superhero-male/Superhero_Male_FullBody.glb"
WEBXR_R = FIXTURES / "rigs/webxr-generic-hand/right.glb"


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory, tiny_model: Path) -> Iterator[str]:
    with keyed_server(
        tmp_path_factory,
        tiny_model,
        ",".join(f"{t}:{k}" for t, k in KEYS.items()),
        S2H_STREAM_MAX_BEHIND="1",
        S2H_STREAM_MAX_PER_TENANT=str(MAX_PER_TENANT),
        S2H_STREAM_IDLE_S=str(IDLE_S),
        S2H_STREAM_MAX_MESSAGE_KB=str(MAX_MESSAGE_KB),
    ) as url:
        yield url


def auth(tenant: str = "alice") -> dict[str, str]:
    return {"Authorization": f"Bearer {KEYS[tenant]}"}


@pytest.fixture(scope="module")
def rigs(server: str) -> dict[str, str]:
    out = {}
    for name, path in (("godot", GODOT_L), ("superhero", SUPERHERO), ("webxr", WEBXR_R)):
        r = httpx.post(f"{server}/v1/rigs", files={"file": (path.name, path.read_bytes())}, headers=auth())
        assert r.status_code in (200, 201), r.text
        out[name] = r.json()["id"]
    return out


def ws_url(server: str) -> str:
    return server.replace("http://", "ws://") + "/v1/stream"


def open_stream(server: str, start: dict[str, Any], tenant: str | None = "alice") -> ClientConnection:
    ws = connect(ws_url(server), additional_headers=auth(tenant) if tenant else {}, open_timeout=30)
    ws.send(json.dumps(start))
    return ws


def ready(ws: ClientConnection) -> dict[str, Any]:
    message = json.loads(ws.recv(30))
    assert message["type"] == "ready", message
    return message


def closed(ws: ClientConnection) -> tuple[int | None, str, list[dict[str, Any]]]:
    """The close code and reason, and the messages before them."""
    messages = []
    with pytest.raises(ConnectionClosed) as info:
        while True:
            messages.append(json.loads(ws.recv(30)))
    close = info.value.rcvd
    return (close.code if close else None), (close.reason if close else ""), messages


def rig_start(rigs: dict[str, str], **extra: Any) -> dict[str, Any]:
    return {"target_rig": rigs["superhero"], "source": {"rig": rigs["godot"]}, "fps": 60, **extra}


def pose(name: str) -> dict[str, list[float]]:
    return POSES[name]


def test_each_answer_is_the_one_frame_retarget_of_its_frame(server: str, rigs: dict[str, str]) -> None:
    options = {"mode": "asrn", "semantic_refinement": False, "hands": {"left": "left"}}
    names = ["Pinch Tight", "OK", "Default pose", "Thumb"]
    with open_stream(server, rig_start(rigs, score_every=2, **options)) as ws:
        nodes = ready(ws)["target_nodes"]
        answers = []
        for seq, name in enumerate(names):
            ws.send(json.dumps({"seq": seq, "rotations": pose(name)}))
            answers.append(json.loads(ws.recv(30)))
    assert [a["seq"] for a in answers] == [0, 1, 2, 3]
    assert ["scores" in a for a in answers] == [True, False, True, False]
    for name, answer in zip(names, answers, strict=True):
        motion = {"fps": 60, "rotations": {n: [q] for n, q in pose(name).items()}}
        body = {"source_rig": rigs["godot"], "target_rig": rigs["superhero"], "motion": motion, **options}
        batch = httpx.post(f"{server}/v1/retarget", json=body, headers=auth(), timeout=60).json()
        assert list(answer["rotations"]) == nodes == list(batch["rotations"])
        for node, q in answer["rotations"].items():
            np.testing.assert_allclose(q, batch["rotations"][node][0], atol=1e-9)


def test_an_answer_uses_no_later_frame(server: str, rigs: dict[str, str]) -> None:
    """Causal: the same first frames answer the same whatever follows them (the default decode)."""
    runs = []
    for later in (["Thumb", "Sign_Point"], ["Grip", "Default pose"]):
        with open_stream(server, rig_start(rigs)) as ws:
            ready(ws)
            out = []
            for seq, name in enumerate(["Pinch Tight", "Pinch Tight", "OK", *later]):
                ws.send(json.dumps({"seq": seq, "rotations": pose(name)}))
                out.append(json.loads(ws.recv(30)))
            runs.append(out)
    assert runs[0][:3] == runs[1][:3]
    assert runs[0][3] != runs[1][3]


def test_landmark_frames_and_a_bad_frame_answered_with_the_fix(server: str, rigs: dict[str, str]) -> None:
    positions = to_layout(godot_hand_positions("left"))  # (T, 21, 3) the godot poses' joints
    start = {"target_rig": rigs["webxr"], "source": {"landmarks": {"layout": "mediapipe-21", "side": "left"}}}
    with open_stream(server, {**start, "fps": 30, "mode": "tbs_copy", "score_every": 1}) as ws:
        nodes = ready(ws)["target_nodes"]
        assert len(nodes) == 15
        frames = [positions[0], positions[1][:20], positions[1] * 7 + 3, positions[1]]  # short; moved, scaled
        answers = []
        for seq, frame in enumerate(frames):
            ws.send(json.dumps({"seq": seq, "positions": frame.tolist()}))
            answers.append(json.loads(ws.recv(30)))
    assert sorted(answers[0]["rotations"]) == sorted(nodes) and "right" in answers[0]["scores"]
    assert "translations" in answers[0]  # a flat WebXR hand
    assert "21 points" in answers[1]["error"]["detail"]
    for node in nodes:
        np.testing.assert_allclose(answers[2]["rotations"][node], answers[3]["rotations"][node], atol=1e-9)


def test_a_bad_key_closes_with_1008_and_the_first_message_may_carry_it(
    server: str, rigs: dict[str, str]
) -> None:
    with connect(ws_url(server), additional_headers={"Authorization": "Bearer nope"}) as ws:
        code, reason, _ = closed(ws)
    assert code == 1008 and "not valid" in reason
    with open_stream(server, rig_start(rigs), tenant=None) as ws:
        code, reason, messages = closed(ws)
    assert code == 1008 and '"api_key"' in reason and messages[0]["status"] == 401
    with open_stream(server, rig_start(rigs, api_key=KEYS["alice"]), tenant=None) as ws:
        ready(ws)
    with open_stream(server, rig_start(rigs), tenant="bob") as ws:  # alice's rigs are not bob's
        code, reason, messages = closed(ws)
    assert code == 4404 and "target_rig" in reason and messages[0]["status"] == 404


def test_a_bad_first_message_or_frame_closes_naming_the_fix(server: str, rigs: dict[str, str]) -> None:
    with open_stream(server, {"target_rig": rigs["superhero"], "source_rig": rigs["godot"], "fps": 60}) as ws:
        code, reason, _ = closed(ws)
    assert code == 4400 and '"source"' in reason
    with open_stream(server, rig_start(rigs, mode="fast")) as ws:
        code, reason, _ = closed(ws)
    assert code == 4400 and "mode" in reason
    with open_stream(server, rig_start(rigs, hands={"right": "left"})) as ws:
        code, reason, _ = closed(ws)
    assert code == 4422 and "no right hand" in reason
    with open_stream(server, rig_start(rigs)) as ws:
        ready(ws)
        ws.send(json.dumps({"rotations": pose("OK")}))
        code, reason, _ = closed(ws)
    assert code == 4400 and '"seq"' in reason


def test_streams_per_tenant_are_limited(server: str, rigs: dict[str, str]) -> None:
    held = [open_stream(server, rig_start(rigs)) for _ in range(MAX_PER_TENANT)]
    try:
        for ws in held:
            ready(ws)
        with open_stream(server, rig_start(rigs)) as ws:
            code, reason, _ = closed(ws)
        assert code == 4429 and "S2H_STREAM_MAX_PER_TENANT" in reason
        with open_stream(server, rig_start(rigs), tenant="bob") as ws:  # another tenant's count
            code, reason, _ = closed(ws)
        assert code == 4404  # bob got in (and has no such rig)
    finally:
        for ws in held:
            ws.close()
    # closed streams give their places back, once the server has seen them close (within a second)
    deadline = time.monotonic() + 1.0
    while True:
        with open_stream(server, rig_start(rigs)) as ws:
            message = json.loads(ws.recv(30))
        if message["type"] == "ready":
            break
        assert message.get("status") == 429 and time.monotonic() < deadline, message
        time.sleep(0.02)


def test_an_idle_stream_is_closed(server: str, rigs: dict[str, str]) -> None:
    with open_stream(server, rig_start(rigs)) as ws:
        ready(ws)
        code, reason, _ = closed(ws)  # sends nothing more
    assert code == 4408 and "S2H_STREAM_IDLE_S" in reason


def test_a_message_over_the_size_limit_closes_with_1009(server: str, rigs: dict[str, str]) -> None:
    with open_stream(server, rig_start(rigs)) as ws:
        ready(ws)
        ws.send(json.dumps({"seq": 0, "rotations": pose("OK"), "pad": "x" * (MAX_MESSAGE_KB * 1024)}))
        code, _, _ = closed(ws)
    assert code == 1009


def test_frames_beyond_max_behind_are_answered_dropped_in_order(server: str, rigs: dict[str, str]) -> None:
    """S2H_STREAM_MAX_BEHIND = 1: a burst of frames sent at once gets one answer each, in order, and all but
    those the worker reached are dropped; the stream answers normally afterwards."""
    frames = 40
    with open_stream(server, rig_start(rigs)) as ws:
        ready(ws)
        for seq in range(frames):
            ws.send(json.dumps({"seq": seq, "rotations": pose("OK" if seq % 2 else "Pinch Tight")}))
        answers = [json.loads(ws.recv(30)) for _ in range(frames)]
        ws.send(json.dumps({"seq": frames, "rotations": pose("OK")}))
        after = json.loads(ws.recv(30))
    assert [a["seq"] for a in answers] == list(range(frames))
    dropped = [a for a in answers if a.get("dropped")]
    assert dropped and all(a["reason"] == "behind" and "rotations" not in a for a in dropped)
    assert "rotations" in answers[0] and "rotations" in answers[-1]  # the first, and the newest waiting
    assert "rotations" in after


def test_the_http_api_answers_while_a_stream_runs(server: str, rigs: dict[str, str]) -> None:
    with open_stream(server, rig_start(rigs)) as ws:
        ready(ws)
        for seq in range(10):
            ws.send(json.dumps({"seq": seq, "rotations": pose("OK")}))
        r = httpx.get(f"{server}/v1/rigs", headers=auth(), timeout=30)
        assert r.status_code == 200 and r.json()["count"] == 3
        assert [json.loads(ws.recv(30))["seq"] for _ in range(10)] == list(range(10))


def test_a_plain_http_request_is_told_to_use_a_websocket(server: str) -> None:
    r = httpx.get(f"{server}/v1/stream", headers=auth())
    assert r.status_code == 426 and r.headers["content-type"] == "application/problem+json"
    assert r.headers["upgrade"] == "websocket" and "ws://" in r.json()["detail"]
