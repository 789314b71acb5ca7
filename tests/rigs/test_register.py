"""Registration of every fixture rig and of procedural rigs: record contents, invariance, JSON, overrides."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from models.procedural import generate_hand
from service.geometry.tbs import palm_normal
from service.rigs.annotate import dorsal_reference
from service.rigs.errors import HandNotFoundError, RigError
from service.rigs.register import SCHEMA_VERSION, RigRecord, apply_override, register_rig, register_scene

FIXTURES = Path(__file__).resolve().parents[2] / "fixtures" / "rigs"

FIXTURE_SIDES = {
    "godot-xr-hand/hand_l.gltf": {"left"},
    "godot-xr-hand/hand_r.gltf": {"right"},
    "webxr-generic-hand/left.glb": {"left"},
    "webxr-generic-hand/right.glb": {"right"},
    "quaternius-superhero-male/Superhero_Male_FullBody.glb": {"left", "right"},
    "rocketbox-male-adult-01/Male_Adult_01.assimp.glb": {"left", "right"},
    "rocketbox-male-adult-01/Male_Adult_01.fbx": {"left", "right"},
    "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Left.assimp.glb": {"left"},
    "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Right.assimp.glb": {"right"},
    "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Left.fbx": {"left"},
    "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Right.fbx": {"right"},
}

_CACHE: dict[str, RigRecord] = {}


def _record(rel: str) -> RigRecord:
    if rel not in _CACHE:
        path = FIXTURES / rel
        _CACHE[rel] = register_rig(path.read_bytes(), path.name)
    return _CACHE[rel]


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1.0, 1.0))))


@pytest.mark.parametrize("rel", sorted(FIXTURE_SIDES))
def test_fixture_registers(rel: str) -> None:
    rec = _record(rel)
    assert set(rec.hands) == FIXTURE_SIDES[rel]
    for side, h in rec.hands.items():
        assert h.side == side
        names = h.joint_names()
        assert len(names) == 21 and all(n is not None for n in names[:4])
        assert sum(n is not None for i, n in enumerate(names) if i % 4 != 0) == 15  # 15 rotated joints
        assert np.all(np.isfinite(h.rest_pos)) and h.rest_pos.shape == (21, 3)  # + 5 tips
        assert set(h.tip_source) <= {"joint", "mesh", "extrapolated"}
        M = h.tbs_frames.reshape(20, 3, 3)
        np.testing.assert_allclose(
            np.einsum("kji,kjl->kil", M, M), np.broadcast_to(np.eye(3), (20, 3, 3)), atol=1e-9
        )
        np.testing.assert_allclose(np.linalg.det(M), 1.0, atol=1e-9)
        n = palm_normal(h.rest_pos, side)
        for f in range(5):
            t, b, s = M[4 * f + 2].T
            assert s @ dorsal_reference(h.rest_pos, n, f) > 0, (side, f)  # splay dorsal
            if f < 4:
                assert s @ n > 0
                assert _angle(b, np.cross(n, t)) < 25.0, (side, f)  # bend ⊥ bone and palm normal
        assert h.hand_size > 0 and h.shape.shape == (63,) and h.static_input.shape == (243,)
        model = rec.hand_model(side)
        np.testing.assert_allclose(model.M.reshape(5, 4, 3, 3), h.tbs_frames, atol=1e-12)


def test_fixture_details() -> None:
    rb = _record("rocketbox-male-adult-01/Male_Adult_01.assimp.glb")
    assert rb.hands["left"].tip_source == ["mesh"] * 5  # Rocketbox has no fingertip joints
    assert rb.hands["left"].convention == "biped"
    wx = _record("webxr-generic-hand/left.glb")
    assert wx.hands["left"].flat
    q = _record("quaternius-superhero-male/Superhero_Male_FullBody.glb")
    assert q.hands["right"].tip_source == ["joint"] * 5
    assert q.hands["right"].annotation == "mesh"


def test_left_and_right_fixture_hands_agree_after_mirroring() -> None:
    left = _record("godot-xr-hand/hand_l.gltf").hands["left"]
    right = _record("godot-xr-hand/hand_r.gltf").hands["right"]
    np.testing.assert_allclose(left.static_input, right.static_input, atol=0.05)


def test_json_round_trip_and_version() -> None:
    rec = _record("ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Left.assimp.glb")
    text = rec.dumps()
    data = json.loads(text)
    assert data["schema_version"] == SCHEMA_VERSION
    back = RigRecord.from_json(text)
    assert RigRecord.from_json(rec.to_json()).dumps() == text
    assert back.dumps() == text
    np.testing.assert_allclose(back.hand_model("left").M, rec.hand_model("left").M, atol=1e-11)
    assert back.nodes.names == rec.nodes.names
    assert back.nodes.world.shape == (len(rec.nodes.names), 4, 4)
    data["schema_version"] = 999
    with pytest.raises(ValueError, match="schema version"):
        RigRecord.from_json(data)
    with pytest.raises(KeyError, match="right"):
        rec.hand_model("right")


def test_override() -> None:
    rec = _record("godot-xr-hand/hand_r.gltf")
    h = rec.hands["right"]
    new = apply_override(rec, "right", "thumb", 30.0)
    nh = new.hands["right"]
    assert nh.annotation == "override" and nh.fingers[4].annotation["mode"] == "override"
    t2 = h.tbs_frames[4, 2, :, 0]
    assert _angle(nh.tbs_frames[4, 2, :, 1], h.tbs_frames[4, 2, :, 1]) == pytest.approx(30.0, abs=1e-6)
    np.testing.assert_allclose(nh.tbs_frames[4, 2, :, 0], t2)
    np.testing.assert_allclose(nh.tbs_frames[:4], h.tbs_frames[:4])
    assert rec.hands["right"].annotation == h.annotation  # the input record is unchanged
    again = apply_override(new, "right", "thumb", 30.0)  # absolute, not cumulative
    np.testing.assert_allclose(again.hands["right"].tbs_frames, nh.tbs_frames, atol=1e-12)
    back = apply_override(new, "right", 4, 0.0)
    np.testing.assert_allclose(back.hands["right"].tbs_frames, h.tbs_frames, atol=1e-12)
    assert back.hands["right"].annotation == h.annotation
    RigRecord.from_json(new.dumps())
    with pytest.raises(ValueError):
        apply_override(rec, "right", "toe", 1.0)


@pytest.mark.parametrize("seed", [3, 14, 15])
def test_units_and_up_axis_do_not_matter(seed: int) -> None:
    """The same hand in cm Z-up vs m Y-up: frames equal up to the global rotation; canonical inputs equal."""
    a = generate_hand(seed, unit="m", up="y", pose="t", wrist_jitter_deg=0.0)
    b = generate_hand(seed, unit="cm", up="z", pose="a", wrist_jitter_deg=0.0)
    ra = register_rig(a.to_glb(), "a.glb")  # through the service's own writer and reader
    rb = register_rig(b.to_glb(), "b.glb")
    side = a.side
    ha, hb = ra.hands[side], rb.hands[side]
    Ga = a.transform[:3, :3] / np.cbrt(np.linalg.det(a.transform[:3, :3]))
    Gb = b.transform[:3, :3] / np.cbrt(np.linalg.det(b.transform[:3, :3]))
    Q = Gb @ Ga.T
    np.testing.assert_allclose(hb.tbs_frames, np.einsum("ij,fkjl->fkil", Q, ha.tbs_frames), atol=1e-6)
    np.testing.assert_allclose(hb.static_input, ha.static_input, atol=1e-6)
    assert hb.hand_size == pytest.approx(100 * ha.hand_size)


def test_procedural_naming_variants_register() -> None:
    for naming in ("ue5", "mixamo", "godot", "anonymous"):
        h = generate_hand(9, naming=naming, tips=naming != "godot")
        rec = register_scene(h.to_scene())
        assert set(rec.hands) == {h.side}
        assert rec.hands[h.side].annotation == "mesh"


def test_no_hand_and_broken_files_are_typed_errors() -> None:
    with pytest.raises(RigError):
        register_rig(b"glTF\x02\x00\x00\x00garbage", "x.glb")
    h = generate_hand(2)
    scene = h.to_scene()
    scene.names = [f"n{i}" for i in range(len(scene.names))]
    scene.parents = np.where(np.arange(len(scene.names)) > 0, 0, -1).astype(np.int64)
    with pytest.raises(HandNotFoundError):
        register_scene(scene)


@pytest.mark.parametrize("seed", [0, 1])
def test_glb_round_trip_matches_in_memory(seed: int) -> None:
    h = generate_hand(seed, joint_orient="bone", metacarpals=seed == 1, tips=seed == 0, unit="cm")
    via_file = register_rig(h.to_glb(), "hand.glb").hands[h.side]
    direct = register_scene(h.to_scene()).hands[h.side]
    np.testing.assert_allclose(via_file.tbs_frames, direct.tbs_frames, atol=1e-5)  # float32 vertices
    np.testing.assert_allclose(via_file.rest_pos, direct.rest_pos, atol=1e-5 * direct.hand_size)
    np.testing.assert_allclose(via_file.rest_pos[:4], h.rest_pos[:4], atol=1e-9 * direct.hand_size)
    assert via_file.tip_source == (["joint"] * 5 if seed == 0 else ["mesh"] * 5)


def test_cli_rig_inspect(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    from service.cli.main import main

    rc = main(["rig", "inspect", str(FIXTURES / "webxr-generic-hand/right.glb")])
    out = capsys.readouterr().out
    assert rc == 0
    rec = RigRecord.from_json(out)
    assert set(rec.hands) == {"right"} and rec.hands["right"].flat
    bad = tmp_path / "bad.glb"
    bad.write_bytes(b"not a rig")
    assert main(["rig", "inspect", str(bad)]) == 2
    assert "Error" in capsys.readouterr().err


def test_degenerate_skeleton_is_a_typed_error() -> None:
    h = generate_hand(5)
    scene = h.to_scene()
    world = scene.world_rest.copy()
    world[:-1, :3, 3] = world[0, :3, 3]  # every joint on the wrist
    scene.world_rest = world
    with pytest.raises(HandNotFoundError):
        register_scene(scene)


def test_mixamo_tip_is_the_4_bone_not_its_end() -> None:
    import dataclasses

    h = generate_hand(6, naming="mixamo", side="left")
    scene = h.to_scene()
    tip = scene.names.index("mixamorig:LeftHandIndex4")
    n = len(scene.names)
    end_world = scene.world_rest[tip].copy()
    end_world[:3, 3] += 0.1 * (scene.world_rest[tip, :3, 3] - scene.world_rest[tip - 1, :3, 3])
    scene = dataclasses.replace(
        scene,
        names=[*scene.names, "mixamorig:LeftHandIndex4_end"],
        parents=np.append(scene.parents, tip),
        rest_translation=np.vstack([scene.rest_translation, np.zeros(3)]),
        rest_rotation=np.vstack([scene.rest_rotation, [0.0, 0.0, 0.0, 1.0]]),
        rest_scale=np.vstack([scene.rest_scale, np.ones(3)]),
        world_rest=np.concatenate([scene.world_rest, end_world[None]]),
    )
    rec = register_scene(scene)
    assert rec.hands["left"].fingers[3].tip == "mixamorig:LeftHandIndex4"
    assert n + 1 == len(rec.nodes.names)
