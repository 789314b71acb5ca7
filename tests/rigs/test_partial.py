"""Partial and degenerate hands made from real rigs (tests/rigs/rig_edits.py): four- and three-finger hands
register with the fingers they have and a stand-in for each they lack (service.rigs.partial); a zero-length
thumb bone is merged (GLB, glTF and FBX)."""

from __future__ import annotations

import json
import shutil
import subprocess
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from service.api.views import _hand
from service.geometry.hand import FINGERS
from service.rigs.partial import complete_bend, complete_positions
from service.rigs.register import RigRecord, apply_override, register_rig
from tests.conftest import FIXTURES
from tests.rigs.gltf_factory import split_glb
from tests.rigs.rig_edits import insert_above, move_onto, move_out, rename

GODOT_L = FIXTURES / "rigs" / "godot-xr-hand" / "hand_l.gltf"
LEAP_R = FIXTURES / "rigs" / "ultraleap-lopoly-hand" / "LoPoly_Rigged_Hand_Right.assimp.glb"
QUATERNIUS = FIXTURES / "rigs" / "quaternius-superhero-male" / "Superhero_Male_FullBody.glb"
#: the root of each finger's chain in the godot hand (its metacarpal)
GODOT_ROOT = {
    "middle": "Middle_Metacarpal_L",
    "ring": "Ring_Metacarpal_L",
    "pinky": "Little_Metacarpal_L",
    "index": "Index_Metacarpal_L",
    "thumb": "Thumb_Metacarpal_L",
}


@cache
def _full() -> RigRecord:
    return register_rig(GODOT_L.read_bytes(), GODOT_L.name)


@cache
def _without(*fingers: str) -> RigRecord:
    return register_rig(move_out(GODOT_L.read_bytes(), [GODOT_ROOT[f] for f in fingers]), GODOT_L.name)


def _chain(pos: np.ndarray, f: str) -> np.ndarray:
    k = FINGERS.index(f)
    return pos[1 + 4 * k : 5 + 4 * k]


@pytest.mark.parametrize("gone", [("pinky",), ("ring", "pinky")])
def test_a_hand_with_chains_moved_out_registers_with_the_fingers_it_has(gone: tuple[str, ...]) -> None:
    full, rec = _full().hands["left"], _without(*gone).hands["left"]
    assert set(_without(*gone).hands) == {"left"}
    assert rec.absent == [f for f in FINGERS if f in gone]
    for f_full, f in zip(full.fingers, rec.fingers, strict=True):
        if f.name in gone:
            assert f.absent and f.joints == [None, None, None] and f.tip is None and f.tip_source == "absent"
            assert f.annotation["mode"] == "absent"
            assert any(n.startswith(f"no {f.name} (") for n in rec.notes), rec.notes
            assert any("not below the wrist 'Wrist_L'" in n for n in rec.notes)
        else:  # the fingers it has: the same joints and rest positions as on the whole hand
            assert f.joints == f_full.joints and f.tip == f_full.tip
    present = [i for i in range(21) if i == 0 or FINGERS[(i - 1) // 4] not in gone]
    np.testing.assert_allclose(rec.rest_pos[present], full.rest_pos[present], atol=1e-9)
    assert rec.hand_size == pytest.approx(full.hand_size)
    # the stand-ins: the nearest finger's chain shifted by one knuckle spacing per place across the palm
    pos = rec.rest_pos
    step = _chain(pos, "middle")[0] - _chain(pos, "index")[0] if gone == ("ring", "pinky") else None
    if gone == ("pinky",):
        step = _chain(pos, "ring")[0] - _chain(pos, "middle")[0]
        np.testing.assert_allclose(_chain(pos, "pinky"), _chain(pos, "ring") + step, atol=1e-9)
    else:
        assert step is not None
        np.testing.assert_allclose(_chain(pos, "ring"), _chain(pos, "middle") + step, atol=1e-9)
        np.testing.assert_allclose(_chain(pos, "pinky"), _chain(pos, "middle") + 2 * step, atol=1e-9)
    assert np.all(np.isfinite(rec.static_input)) and np.all(np.isfinite(rec.tbs_frames))
    model = _without(*gone).hand_model("left")
    assert model.sigma == pytest.approx(full.hand_size)
    again = RigRecord.from_json(_without(*gone).dumps())
    assert again.hands["left"].absent == rec.absent
    assert again.to_dict() == _without(*gone).to_dict()


def test_the_wire_lists_the_fingers_a_hand_has_and_names_those_it_lacks() -> None:
    wire = _hand(_without("ring", "pinky").to_dict()["hands"]["left"])
    assert wire is not None
    assert sorted(wire["fingers"]) == ["index", "middle", "thumb"]
    assert set(wire["tip_source"]) == set(wire["tbs_frames"]) == {"index", "middle", "thumb"}
    assert wire["missing_fingers"] == ["ring", "pinky"]
    whole = _hand(_full().to_dict()["hands"]["left"])
    assert whole is not None and whole["missing_fingers"] == [] and len(whole["fingers"]) == 5


@pytest.mark.parametrize("finger", ["middle", "index", "thumb"])
def test_any_finger_may_be_missing(finger: str) -> None:
    rec = _without(finger).hands["left"]
    assert rec.absent == [finger]
    pos = rec.rest_pos
    assert np.all(np.isfinite(pos))
    if finger == "middle":  # between index and ring: their chains interpolated
        np.testing.assert_allclose(
            _chain(pos, "middle"), (_chain(pos, "index") + _chain(pos, "ring")) / 2, atol=1e-9
        )
        assert rec.hand_size == pytest.approx(float(np.linalg.norm(pos[1] - pos[0])))
    _without(finger).hand_model("left")  # a valid HandModel: σ, frames, flattening


def test_stand_ins_from_positions_and_bend_axes() -> None:
    pos = _full().hands["left"].rest_pos
    bend = _full().hands["left"].bend_axes
    for absent in [(2,), (1, 2), (0,), (3,), (4,), (0, 4)]:
        gap = pos.copy()
        for f in absent:
            gap[1 + 4 * f : 5 + 4 * f] = np.nan
        out = complete_positions(gap, absent)
        assert np.all(np.isfinite(out))
        keep = [i for i in range(21) if i == 0 or (i - 1) // 4 not in absent]
        np.testing.assert_array_equal(out[keep], pos[keep])
        axes = complete_bend(bend, absent)
        np.testing.assert_allclose(np.linalg.norm(axes, axis=1), 1.0, atol=1e-9)
    with pytest.raises(ValueError, match="two present long fingers"):
        complete_positions(pos, (0, 1, 2))  # index alone cannot set the spacing


def test_an_absent_finger_cannot_be_overridden() -> None:
    with pytest.raises(ValueError, match="no pinky"):
        apply_override(_without("pinky"), "left", "pinky", 10.0)
    assert apply_override(_without("pinky"), "left", "ring", 10.0).hands["left"].annotation == "override"


# ----------------------------------------------------------------------------------- unnamed (cartoon) hands
def _unnamed(data: bytes) -> dict[str, str]:
    """Every named node of a glTF → ``Bone.NNN`` (names no table knows, as a cartoon rig's)."""
    nodes = split_glb(data)[0]["nodes"] if data[:4] == b"glTF" else json.loads(data)["nodes"]
    return {n["name"]: f"Bone.{i:03d}" for i, n in enumerate(nodes) if n.get("name")}


@pytest.mark.parametrize("gone", [("pinky",), ("ring", "pinky")])
def test_an_unnamed_hand_of_four_or_three_digits_is_found_by_topology(gone: tuple[str, ...]) -> None:
    """A cartoon hand (thumb and three or two fingers, bones named ``Bone.NNN``): the wrist with 3 or 4
    unbranched digit chains, read from the thumb side as index, middle, ring; the rest absent."""
    data = move_out(GODOT_L.read_bytes(), [GODOT_ROOT[f] for f in gone])
    renamed = _unnamed(data)
    rec = register_rig(rename(data, renamed), GODOT_L.name)
    assert set(rec.hands) == {"left"}  # the side from the geometry
    hand, full = rec.hands["left"], _full().hands["left"]
    assert hand.absent == [f for f in FINGERS if f in gone]
    for f, f_full in zip(hand.fingers, full.fingers, strict=True):
        if f.name in gone:
            assert f.absent and any(
                n.startswith(f"no {f.name} (a hand of {5 - len(gone)} digit") for n in hand.notes
            )
        else:
            assert f.joints == [renamed[str(j)] for j in f_full.joints], f.name
    assert any("found by topology" in n for n in hand.notes)
    present = [i for i in range(21) if i == 0 or FINGERS[(i - 1) // 4] not in gone]
    np.testing.assert_allclose(hand.rest_pos[present], full.rest_pos[present], atol=1e-9)


def test_a_body_without_fingers_is_still_no_hand() -> None:
    """The three- and four-chain reading never takes a limb for a digit: the Quaternius body, every bone
    renamed and every finger chain moved out, has no hand (its hips, chest and wrists are no digit hands)."""
    from service.rigs.errors import HandNotFoundError

    data = QUATERNIUS.read_bytes()
    roots = [f"{f}_01_{s}" for f in ("thumb", "index", "middle", "ring", "pinky") for s in "lr"]
    data = move_out(data, roots)
    with pytest.raises(HandNotFoundError, match="three or four unbranched"):
        register_rig(rename(data, _unnamed(data)), QUATERNIUS.name)


# ------------------------------------------------------------------------------------------------ zero length
def _zero_thumb_godot() -> bytes:
    return move_onto(GODOT_L.read_bytes(), "Thumb_Metacarpal_L", "Thumb_Proximal_L")


def _zero_thumb_leap() -> bytes:
    return move_onto(LEAP_R.read_bytes(), "R_thumb_meta", "R_thumb_a")


@pytest.mark.parametrize(
    ("make", "filename", "side", "merged", "joints"),
    [
        (
            _zero_thumb_godot,
            "hand_l.gltf",
            "left",
            "Thumb_Metacarpal_L",
            ["Thumb_Proximal_L", "Thumb_Distal_L"],
        ),
        (_zero_thumb_leap, "right.glb", "right", "R_thumb_meta", ["R_thumb_a", "R_thumb_b"]),
    ],
)
def test_a_zero_length_thumb_bone_is_merged(
    make: object, filename: str, side: str, merged: str, joints: list[str]
) -> None:
    assert callable(make)
    rec = register_rig(make(), filename)
    hand = rec.hands[side]
    thumb = hand.fingers[FINGERS.index("thumb")]
    assert not hand.absent and thumb.merged == [merged]
    assert thumb.joints == [*joints, None]  # the third a virtual joint halfway along the last bone
    assert any("zero-length bone" in n for n in hand.notes) and any("virtual" in n for n in hand.notes)
    ip, distal, tip = hand.rest_pos[18], hand.rest_pos[19], hand.rest_pos[20]
    np.testing.assert_allclose(distal, (ip + tip) / 2, atol=1e-9)
    assert np.all(np.isfinite(hand.static_input))
    rec.hand_model(side)


@pytest.mark.skipif(shutil.which("assimp") is None, reason="assimp (FBX) not installed")
def test_a_zero_length_thumb_bone_as_fbx(tmp_path: Path) -> None:
    """The Leap-style hand as FBX (assimp's ASCII FBX export of the edited conversion) registers the same."""
    (tmp_path / "r.glb").write_bytes(_zero_thumb_leap())
    subprocess.run(
        ["assimp", "export", "r.glb", "r.fbx", "-ffbxa"], cwd=tmp_path, check=True, capture_output=True
    )
    rec = register_rig((tmp_path / "r.fbx").read_bytes(), "r.fbx")
    thumb = rec.hands["right"].fingers[FINGERS.index("thumb")]
    assert thumb.merged == ["R_thumb_meta"] and thumb.joints == ["R_thumb_a", "R_thumb_b", None]


def test_a_four_joint_thumb_with_a_zero_length_metacarpal_keeps_three_real_joints() -> None:
    """Leap's model: thumb metacarpal, proximal, intermediate, distal, the metacarpal of zero length at the
    CMC; the merge leaves three joints, nothing virtual."""
    data = insert_above(LEAP_R.read_bytes(), "R_thumb_meta", "R_thumb_cmc")
    data = rename(
        data,
        {
            "R_thumb_cmc": "R_thumb_meta",
            "R_thumb_meta": "R_thumb_a",
            "R_thumb_a": "R_thumb_b",
            "R_thumb_b": "R_thumb_c",
        },
    )
    full = register_rig(LEAP_R.read_bytes(), LEAP_R.name).hands["right"]
    hand = register_rig(data, "right.glb").hands["right"]
    thumb = hand.fingers[FINGERS.index("thumb")]
    assert thumb.joints == ["R_thumb_a", "R_thumb_b", "R_thumb_c"] and thumb.merged == ["R_thumb_meta"]
    np.testing.assert_allclose(hand.rest_pos, full.rest_pos, atol=1e-5 * full.hand_size)
