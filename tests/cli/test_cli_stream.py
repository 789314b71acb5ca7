"""``s2h stream`` on a real server: JSON lines of frames on stdin, one answer line each on stdout, in order;
a bad line and an unreachable server named with their exit codes."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.conftest import FIXTURES, REPO
from tests.retarget.landmark_support import godot_hand_positions, to_layout
from tests.servers import free_port, keyed_server

KEY = "cli-stream-key"
GODOT_L = FIXTURES / "rigs/godot-xr-hand/hand_l.gltf"
WEBXR_L = FIXTURES / "rigs/webxr-generic-hand/left.glb"
POSES = json.loads((FIXTURES / "motions/godot-xr-hand-poses/poses.json").read_text())["poses"]["left"]


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory, tiny_model: Path) -> Iterator[str]:
    with keyed_server(tmp_path_factory, tiny_model, f"cli:{KEY}", S2H_STREAM_MAX_BEHIND="0") as url:
        yield url


def s2h_stream(stdin: str, *args: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "service", "stream", *map(str, args)],
        input=stdin,
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=120,
    )


def test_rotation_frames_in_answers_out_in_order(server: str) -> None:
    names = ["Pinch Tight", "OK", "Grip", "Default pose", "Pistol"] * 4
    lines = "".join(json.dumps({"rotations": POSES[n]}) + "\n" for n in names)
    # rig files, registered by the command; S2H_STREAM_MAX_BEHIND = 0: the window keeps every frame answered
    r = s2h_stream(
        lines, WEBXR_L, "--source-rig", GODOT_L, "--server", server, "--api-key", KEY, "--window", 4
    )
    assert r.returncode == 0, r.stderr
    answers = [json.loads(line) for line in r.stdout.splitlines()]
    assert [a["seq"] for a in answers] == list(range(len(names)))
    assert all(len(a["rotations"]) == 15 and not a.get("dropped") for a in answers)


def test_landmark_frames_with_scores(server: str) -> None:
    frames = to_layout(godot_hand_positions("left"))[:3]
    lines = "".join(json.dumps({"seq": 5 + i, "positions": f.tolist()}) + "\n" for i, f in enumerate(frames))
    remote = ("--server", server, "--api-key", KEY, "--landmarks", "mediapipe-21", "--side", "left")
    r = s2h_stream(lines, WEBXR_L, *remote, "--score-every", "2", "--mode", "tbs_copy")
    assert r.returncode == 0, r.stderr
    answers = [json.loads(line) for line in r.stdout.splitlines()]
    assert [a["seq"] for a in answers] == [5, 6, 7]
    assert ["scores" in a for a in answers] == [True, False, True]


def test_bad_input_and_an_unreachable_server_exit_with_their_codes(server: str) -> None:
    remote = ("--server", server, "--api-key", KEY, "--source-rig", GODOT_L)
    bad = s2h_stream(json.dumps({"rotations": POSES["OK"]}) + "\nnot json\n", WEBXR_L, *remote)
    assert bad.returncode == 1 and "stdin line 2" in bad.stderr
    assert len(bad.stdout.splitlines()) == 1  # the frame before it was answered
    wrong_key = s2h_stream("", WEBXR_L, "--server", server, "--api-key", "nope", "--source-rig", "x" * 64)
    assert wrong_key.returncode == 1 and "not valid" in wrong_key.stderr
    gone = s2h_stream("", "x" * 64, "--source-rig", "y" * 64, "--server", f"http://127.0.0.1:{free_port()}")
    assert gone.returncode == 3 and "cannot" in gone.stderr
    usage = s2h_stream("", "x" * 64, "--landmarks", "mediapipe-21", "--server", server)
    assert usage.returncode == 2 and "--side" in usage.stderr
