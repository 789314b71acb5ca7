"""``s2h retarget`` as users run it: the real CLI in a subprocess, on fixture rigs, offline and against a
real uvicorn on loopback (sync, via jobs, with API keys), with its exit codes (0 ok, 1 input, 2 usage,
3 server)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from service.rigs.readers import read_rig
from tests.conftest import FIXTURES, REPO
from tests.rigs.animated_rigs import animated_quaternius, animations_of
from tests.servers import free_port, keyed_server

HAND_L = FIXTURES / "rigs/godot-xr-hand/hand_l.gltf"
LOPOLY_L = FIXTURES / "rigs/ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Left.assimp.glb"
SUPERHERO = FIXTURES / "rigs/quaternius-superhero-male/Superhero_Male_FullBody.glb"
POSES = json.loads((FIXTURES / "motions/godot-xr-hand-poses/poses.json").read_text())["poses"]["left"]
KEY = "cli-test-key-0123456789"

pytestmark = pytest.mark.timeout(300)


def clip(*names: str, fps: float = 10) -> dict[str, object]:
    """The named left-hand fixture poses as consecutive frames."""
    nodes = sorted({n for name in names for n in POSES[name]})
    rest = [0.0, 0.0, 0.0, 1.0]
    return {"fps": fps, "rotations": {n: [POSES[name].get(n, rest) for name in names] for n in nodes}}


@pytest.fixture(scope="module")
def motion_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("motion") / "ok.json"
    path.write_text(json.dumps(clip("Default pose", "OK", "Pinch Tight")))
    return path


def s2h(
    *args: object, env: dict[str, str] | None = None, timeout: float = 240
) -> subprocess.CompletedProcess[str]:
    full_env = {k: v for k, v in os.environ.items() if not k.startswith("S2H_")}
    full_env.update(env or {})
    return subprocess.run(
        [sys.executable, "-m", "service", "retarget", *map(str, args)],
        cwd=REPO,
        env=full_env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def animation_rotations(glb: Path) -> dict[str, int]:
    scene = read_rig(glb.read_bytes(), glb.name)
    assert len(scene.animations) == 1
    (animation,) = scene.animations.values()
    return {scene.names[node]: len(track.times) for node, track in animation.rotations.items()}


# -- offline -----------------------------------------------------------------------------------------------
def test_offline_glb_onto_a_full_body(tmp_path: Path, motion_file: Path) -> None:
    out = tmp_path / "out.glb"
    r = s2h(HAND_L, SUPERHERO, "--motion", motion_file, "-o", out, "--mode", "tbs_copy")
    assert r.returncode == 0, r.stderr
    assert out.read_bytes()[:4] == b"glTF"
    tracks = animation_rotations(out)
    assert {"index_01_l", "thumb_03_l", "pinky_02_l"} <= set(tracks)
    assert set(tracks.values()) == {3}
    assert "3 frames" in r.stderr and "S_palm" in r.stderr and "left:" in r.stderr


def test_offline_json_every_mode(tmp_path: Path, motion_file: Path, tiny_model: Path) -> None:
    bodies = {}
    for mode in ("copy", "tbs_copy", "asrn"):
        out = tmp_path / f"{mode}.json"
        policy = ["--frame-policy", "resample"] if mode == "asrn" else []
        r = s2h(HAND_L, LOPOLY_L, "--motion", motion_file, "-o", out, "--mode", mode, "-q", *policy,
                env={"S2H_MODEL": str(tiny_model)})  # fmt: skip
        assert r.returncode == 0, r.stderr
        assert r.stderr == ""  # -q
        body = json.loads(out.read_text())
        assert body["mode"] == mode and body["frames"] == 3 and body["fps"] == 10
        assert len(body["rotations"]) == 15
        assert all(len(track) == 3 for track in body["rotations"].values())
        assert set(body["scores"]) == {"left"}
        bodies[mode] = body
    assert bodies["copy"]["rotations"] != bodies["tbs_copy"]["rotations"]


def test_offline_decode_switches(tmp_path: Path, motion_file: Path) -> None:
    """--no-clamp / --no-contacts / --fast reach the pipeline: each output differs from the default."""
    rotations = {}
    variants = {"default": [], "raw": ["--no-clamp", "--no-contacts"], "semantic": ["--fast"]}
    for name, flags in variants.items():
        out = tmp_path / f"{name}.json"
        r = s2h(HAND_L, SUPERHERO, "--motion", motion_file, "-o", out, "-q", *flags)
        assert r.returncode == 0, r.stderr
        rotations[name] = json.loads(out.read_text())["rotations"]
    assert rotations["default"].keys() == rotations["raw"].keys() == rotations["semantic"].keys()
    assert rotations["default"] != rotations["raw"]
    assert rotations["default"] != rotations["semantic"]


def test_offline_direction_copy(tmp_path: Path, motion_file: Path) -> None:
    out = tmp_path / "out.json"
    r = s2h(HAND_L, SUPERHERO, "--motion", motion_file, "-o", out, "--mode", "direction_copy", "-q")
    assert r.returncode == 0, r.stderr
    body = json.loads(out.read_text())
    assert body["mode"] == "direction_copy" and {"index_01_l", "thumb_03_l"} <= set(body["rotations"])


def test_offline_mirrored_hands_and_stdout(tmp_path: Path, motion_file: Path) -> None:
    r = s2h(HAND_L, SUPERHERO, "--motion", motion_file, "-o", "-", "--format", "json", "--mode", "copy",
            "--hands", "left:right")  # fmt: skip
    assert r.returncode == 0, r.stderr
    body = json.loads(r.stdout)
    assert set(body["scores"]) == {"right"}
    assert all(name.endswith("_r") for name in body["rotations"])


def test_offline_stored_animation(tmp_path: Path, motion_file: Path) -> None:
    animated = tmp_path / "animated.glb"
    assert s2h(HAND_L, HAND_L, "--motion", motion_file, "-o", animated, "--mode", "copy").returncode == 0
    out = tmp_path / "from-animation.json"
    r = s2h(animated, LOPOLY_L, "--animation", "0", "-o", out, "--mode", "copy")
    assert r.returncode == 0, r.stderr
    assert json.loads(out.read_text())["frames"] == 3


def test_offline_target_animation(tmp_path: Path, motion_file: Path) -> None:
    """--target-animation: the stored animation comes back with the fingers retargeted, the body as it was."""
    rig = animated_quaternius(keys=20)
    animated = tmp_path / "animated.glb"
    animated.write_bytes(rig.glb)
    out = tmp_path / "fixed.glb"
    r = s2h(
        HAND_L, animated, "--motion", motion_file, "--target-animation", "Body", "-o", out, "--mode", "copy"
    )
    assert r.returncode == 0, r.stderr
    assert "20 keys of the target animation, to 0.633 s" in r.stderr
    [(name, channels)] = animations_of(out.read_bytes())
    assert name == "Body" and channels[("pelvis", "translation")][2].tolist() == (
        rig.body[("pelvis", "translation")][2].tolist()
    )
    as_json = tmp_path / "fixed.json"
    r = s2h(
        HAND_L, animated, "--motion", motion_file, "--target-animation", "0", "-o", as_json, "--mode", "copy"
    )
    assert r.returncode == 0, r.stderr
    body = json.loads(as_json.read_text())
    assert body["frames"] == 20 and len(body["times"]) == 20
    r = s2h(HAND_L, animated, "--motion", motion_file, "--target-animation", "Walk", "-o", as_json)
    assert r.returncode == 1 and "send a name or an index of 0: 'Body', 1: 'Idle'" in r.stderr, r.stderr


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--motion", "missing.json"], "no such file"),
        (["--animation", "walk"], "no animation named 'walk'"),
    ],
)
def test_offline_bad_input_is_exit_1(tmp_path: Path, args: list[str], message: str) -> None:
    r = s2h(HAND_L, LOPOLY_L, *args, "-o", tmp_path / "x.json", "--mode", "copy")
    assert r.returncode == 1, r.stderr
    assert message in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "x.json").exists()


def test_offline_bad_motion_and_rig(tmp_path: Path) -> None:
    unknown = tmp_path / "unknown.json"
    unknown.write_text(json.dumps({"fps": 30, "rotations": {"NoSuchBone": [[0, 0, 0, 1]]}}))
    r = s2h(HAND_L, LOPOLY_L, "--motion", unknown, "-o", tmp_path / "x.json", "--mode", "copy")
    assert r.returncode == 1 and "NoSuchBone" in r.stderr, r.stderr

    nan = tmp_path / "nan.json"
    nan.write_text('{"fps": 30, "rotations": {"Wrist_L": [[0, 0, 0, NaN]]}}')
    r = s2h(HAND_L, LOPOLY_L, "--motion", nan, "-o", tmp_path / "x.json", "--mode", "copy")
    assert r.returncode == 1 and "NaN" in r.stderr, r.stderr

    junk = tmp_path / "junk.glb"
    junk.write_bytes(b"glTF" + os.urandom(200))
    r = s2h(junk, LOPOLY_L, "--motion", unknown, "-o", tmp_path / "x.json", "--mode", "copy")
    assert r.returncode == 1 and "source rig junk.glb" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize(
    "args",
    [
        ["-o", "out.txt"],  # no format from the suffix
        ["-o", "out.json", "--hands", "left:middle"],
        ["-o", "out.json", "--mode", "fast"],
        [],  # -o missing
    ],
)
def test_usage_errors_are_exit_2(motion_file: Path, args: list[str]) -> None:
    r = s2h(HAND_L, LOPOLY_L, "--motion", motion_file, *args)
    assert r.returncode == 2, r.stderr
    assert "usage:" in r.stderr


def test_asrn_without_a_model_is_exit_3(tmp_path: Path, motion_file: Path) -> None:
    r = s2h(HAND_L, LOPOLY_L, "--motion", motion_file, "-o", tmp_path / "x.json",
            env={"S2H_MODEL": str(tmp_path / "absent.onnx")})  # fmt: skip
    assert r.returncode == 3, r.stderr
    assert "tbs_copy" in r.stderr  # says what works instead


# -- remote ------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory, tiny_model: Path) -> Iterator[str]:
    """A real uvicorn (``python -m service serve``) with API keys and a 2-frame synchronous limit."""
    with keyed_server(tmp_path_factory, tiny_model, f"cli:{KEY}", S2H_SYNC_MAX_FRAMES="2") as url:
        yield url


def test_remote_json_and_glb(server: str, tmp_path: Path) -> None:
    one = tmp_path / "one.json"
    one.write_text(json.dumps(clip("OK")))
    out = tmp_path / "out.json"
    r = s2h(HAND_L, LOPOLY_L, "--motion", one, "-o", out, "--server", server, "--api-key", KEY,
            "--frame-policy", "native")  # fmt: skip
    assert r.returncode == 0, r.stderr
    body = json.loads(out.read_text())
    assert body["mode"] == "asrn" and body["frames"] == 1 and len(body["rotations"]) == 15
    glb = tmp_path / "out.glb"
    r = s2h(HAND_L, LOPOLY_L, "--motion", one, "-o", glb, "--server", server, "--mode", "copy",
            env={"S2H_API_KEY": KEY})  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert set(animation_rotations(glb).values()) == {1}


def test_remote_target_animation(server: str, tmp_path: Path, motion_file: Path) -> None:
    animated = tmp_path / "animated.glb"
    animated.write_bytes(animated_quaternius(keys=12).glb)
    out = tmp_path / "fixed.json"
    r = s2h(HAND_L, animated, "--motion", motion_file, "--target-animation", "Body", "-o", out,
            "--server", server, "--api-key", KEY, "--mode", "copy")  # fmt: skip
    assert r.returncode == 0, r.stderr  # 3 frames: through a job, the option with it
    assert json.loads(out.read_text())["frames"] == 12 and "12 keys of the target animation" in r.stderr


def test_remote_long_clip_goes_through_a_job(server: str, tmp_path: Path, motion_file: Path) -> None:
    out = tmp_path / "job.json"
    r = s2h(HAND_L, LOPOLY_L, "--motion", motion_file, "-o", out, "--server", server, "--api-key", KEY,
            "--mode", "tbs_copy")  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert json.loads(out.read_text())["frames"] == 3  # over the 2-frame synchronous limit


def test_remote_errors(server: str, tmp_path: Path, motion_file: Path) -> None:
    unknown = tmp_path / "unknown.json"
    unknown.write_text(json.dumps({"fps": 30, "rotations": {"NoSuchBone": [[0, 0, 0, 1]]}}))
    r = s2h(HAND_L, LOPOLY_L, "--motion", unknown, "-o", tmp_path / "x.json", "--server", server,
            "--api-key", KEY, "--mode", "copy")  # fmt: skip
    assert r.returncode == 1 and "NoSuchBone" in r.stderr, r.stderr
    r = s2h(HAND_L, LOPOLY_L, "--motion", motion_file, "-o", tmp_path / "x.json", "--server", server)
    assert r.returncode == 1 and "Unauthorized" in r.stderr, r.stderr
    r = s2h(HAND_L, LOPOLY_L, "--motion", motion_file, "-o", tmp_path / "x.json",
            "--server", f"http://127.0.0.1:{free_port()}", "--api-key", KEY)  # fmt: skip
    assert r.returncode == 3 and "cannot reach" in r.stderr, r.stderr
    assert not (tmp_path / "x.json").exists()


def test_offline_fixture_pose_file(tmp_path: Path) -> None:
    poses = FIXTURES / "motions/godot-xr-hand-poses/poses.json"
    out = tmp_path / "ok.json"
    r = s2h(HAND_L, LOPOLY_L, "--motion", poses, "--pose", "left/OK", "-o", out, "--mode", "copy")
    assert r.returncode == 0, r.stderr
    assert json.loads(out.read_text())["frames"] == 1
    r = s2h(HAND_L, LOPOLY_L, "--motion", poses, "-o", out, "--mode", "copy")
    assert r.returncode == 1 and "--pose" in r.stderr and "left/OK" in r.stderr, r.stderr
