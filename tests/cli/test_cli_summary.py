"""``s2h retarget``: the same summary offline and on a server (GLB answers included), and pose files that
are not what ``--pose`` takes are named as such."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.cli.test_cli_retarget import HAND_L, LOPOLY_L, s2h
from tests.conftest import FIXTURES
from tests.servers import pool_ready, service_env, serving

pytestmark = pytest.mark.timeout(300)

POSES = FIXTURES / "motions/godot-xr-hand-poses/poses.json"
IWER = FIXTURES / "motions/iwer-webxr-hand-poses/poses.json"


def _summary(stdout: str) -> list[str]:
    """The summary without its first line's path and size."""
    lines = stdout.strip().splitlines()
    return [lines[0].split("): ", 1)[1], *lines[1:]]


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory, tiny_model: Path) -> Iterator[str]:
    env = service_env(
        S2H_DATA_DIR=str(tmp_path_factory.mktemp("data")), S2H_MODEL=str(tiny_model), S2H_WORKERS="1"
    )
    log = tmp_path_factory.mktemp("log") / "serve.log"
    with serving(env, log, ready=pool_ready, poll_s=0.3) as url:
        yield url


def test_glb_and_json_print_the_same_summary_offline_and_online(server: str, tmp_path: Path) -> None:
    pose = ["--motion", POSES, "--pose", "left/OK", "--mode", "copy"]
    runs = {}
    for where in ("offline", "online"):
        for fmt in ("json", "glb"):
            extra = ["--server", server] if where == "online" else []
            r = s2h(HAND_L, LOPOLY_L, *pose, "-o", tmp_path / f"{where}.{fmt}", *extra)
            assert r.returncode == 0, r.stderr
            runs[where, fmt] = _summary(r.stdout + r.stderr)
    first = runs["offline", "json"]
    assert first[0] == "1 frames at 30.0 fps, mode copy", first
    assert any("S_finger" in line and "contact precision" in line for line in first), first
    assert any("0.95 is its ceiling" in line for line in first), first
    assert runs["online", "json"] == first
    glb = runs["offline", "glb"]
    assert runs["online", "glb"] == glb
    assert glb[: len(first)] == first  # and what the GLB writer repaired
    assert all(line.startswith("  warning: ") for line in glb[len(first) :]), glb
    assert len(set(glb)) == len(glb), glb  # no warning twice


def test_a_joint_matrix_pose_file_is_named_as_such(tmp_path: Path) -> None:
    r = s2h(HAND_L, LOPOLY_L, "--motion", IWER, "--pose", "pinch", "-o", tmp_path / "x.json")
    assert r.returncode == 1
    assert "joint matrices" in r.stderr and "godot-xr-hand-poses" in r.stderr, r.stderr


def test_the_other_hands_pose_is_named_as_such(tmp_path: Path) -> None:
    r = s2h(
        HAND_L, LOPOLY_L, "--motion", POSES, "--pose", "right/OK", "-o", tmp_path / "x.json", "--mode", "copy"
    )
    assert r.returncode == 1
    assert "other hand" in r.stderr and "left hand" in r.stderr, r.stderr


def test_rig_inspect_lists_the_files_animations() -> None:
    path = FIXTURES / "examples/hand_l_ok_pinch.glb"
    out = subprocess.run(
        [sys.executable, "-m", "service", "rig", "inspect", str(path)],
        capture_output=True,
        text=True,
        check=True,
    )
    (anim,) = json.loads(out.stdout)["animations"]
    assert (anim["name"], anim["frames"], anim["fps"], anim["hands"]) == ("OkPinch", 60, 30.0, ["left"])
