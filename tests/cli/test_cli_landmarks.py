"""``s2h retarget TARGET --landmarks FILE``: tracked joint positions as the source, offline and on a real
uvicorn, in a subprocess as users run it; the usage and input errors (exit 2 and 1)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.cli.test_cli_retarget import KEY, SUPERHERO, animation_rotations, s2h
from tests.conftest import FIXTURES
from tests.retarget.landmark_support import godot_hand_positions, to_layout
from tests.servers import keyed_server

IWER = FIXTURES / "motions/iwer-webxr-hand-poses/poses.json"
WEBXR_L = FIXTURES / "rigs/webxr-generic-hand/left.glb"

pytestmark = pytest.mark.timeout(300)


@pytest.fixture(scope="module")
def landmark_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The godot left poses as a MediaPipe-21 clip, one frame lost."""
    positions = to_layout(godot_hand_positions("left")).tolist()
    positions[4] = None
    path = tmp_path_factory.mktemp("landmarks") / "hand.json"
    path.write_text(json.dumps({"layout": "mediapipe-21", "side": "left", "fps": 30, "positions": positions}))
    return path


def test_offline_iwer_pinch_as_json(tmp_path: Path) -> None:
    out = tmp_path / "pinch.json"
    r = s2h(SUPERHERO, "--landmarks", IWER, "--pose", "pinch", "--side", "left", "-o", out)
    assert r.returncode == 0, r.stderr
    body = json.loads(out.read_text())
    assert body["frames"] == 1 and "thumb_03_l" in body["rotations"]
    pinch = {c["pair"]: c for c in body["scores"]["left"]["contacts"]}["index-thumb"]
    assert pinch["kept"] == 1.0
    assert "1 frames" in r.stderr and "left:" in r.stderr


def test_offline_landmark_clip_as_glb(tmp_path: Path, landmark_file: Path, tiny_model: Path) -> None:
    out = tmp_path / "clip.glb"
    r = s2h(SUPERHERO, "--landmarks", landmark_file, "-o", out, "--mode", "tbs_copy", "--no-smoothing")
    assert r.returncode == 0, r.stderr
    tracks = animation_rotations(out)
    assert {"index_01_l", "thumb_03_l"} <= set(tracks) and set(tracks.values()) == {12}
    assert "bridged" in r.stderr  # the lost frame, a warning


def test_usage_and_input_errors(tmp_path: Path, landmark_file: Path) -> None:
    out = tmp_path / "x.json"
    both = s2h(SUPERHERO, SUPERHERO, "--landmarks", landmark_file, "-o", out)
    assert both.returncode == 2 and "give only TARGET_RIG" in both.stderr
    side = s2h(SUPERHERO, SUPERHERO, "--motion", landmark_file, "--side", "left", "-o", out)
    assert side.returncode == 2 and "go with --landmarks" in side.stderr
    no_side = s2h(SUPERHERO, "--landmarks", IWER, "--pose", "pinch", "-o", out)
    assert no_side.returncode == 1 and "pass --side" in no_side.stderr
    bad = tmp_path / "bad.json"
    bad.write_text(
        json.dumps({"layout": "mediapipe-21", "side": "left", "fps": 30, "positions": [[[0, 0, 0]]]})
    )
    wrong = s2h(SUPERHERO, "--landmarks", bad, "-o", out)
    assert wrong.returncode == 1 and "21 points per frame" in wrong.stderr
    matrices = s2h(SUPERHERO, SUPERHERO, "--motion", IWER, "--pose", "pinch", "-o", out)
    assert matrices.returncode == 1 and "--landmarks" in matrices.stderr  # the fix is named


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory, tiny_model: Path) -> Iterator[str]:
    """A real uvicorn with an API key and a 4-frame synchronous limit."""
    with keyed_server(tmp_path_factory, tiny_model, f"cli:{KEY}", S2H_SYNC_MAX_FRAMES="4") as url:
        yield url


def test_remote_pinch_and_a_long_clip_through_a_job(server: str, tmp_path: Path, landmark_file: Path) -> None:
    remote = ("--server", server, "--api-key", KEY, "--mode", "direction_copy")
    out = tmp_path / "pinch.json"
    r = s2h(WEBXR_L, "--landmarks", IWER, "--pose", "pinch", "--side", "left", "-o", out, *remote)
    assert r.returncode == 0, r.stderr
    pinch = {c["pair"]: c for c in json.loads(out.read_text())["scores"]["left"]["contacts"]}["index-thumb"]
    assert pinch["kept"] == 1.0
    glb = tmp_path / "clip.glb"  # 12 frames, over the 4-frame synchronous limit: a job
    r = s2h(WEBXR_L, "--landmarks", landmark_file, "-o", glb, *remote)
    assert r.returncode == 0, r.stderr
    assert glb.read_bytes()[:4] == b"glTF" and "12 frames" in r.stderr
