"""Issue 22, parts 2 and 3, over HTTP on the real app (spawned worker, SQLite): hands with fewer fingers, a
zero-length thumb bone and the VRM humanoid maps, each uploaded as a file and retargeted onto.

* a four- and a three-finger godot hand (its pinky, its ring and pinky chains moved out of the hand,
  tests/rigs/rig_edits.py) register with 4 and 3 fingers, name the ones they lack and are retargeted onto:
  those fingers' motion is dropped with a warning, their nodes are not in the answer;
* the four-finger hand with every bone renamed ``Bone.NNN`` (a cartoon rig's names) is found by its
  topology and retargeted onto the same way;
* as a source, the same hand leaves the target's finger it lacks at rest, with a warning;
* the godot hand and the Ultraleap hand with a zero-length thumb bone (Leap-style: the metacarpal on the
  proximal) register with five fingers and are retargeted onto, the merged node in the answer at rest;
* the two VRM examples (fixtures/examples, made by ``make examples``) map as their humanoid maps say: every
  mapped finger bone in its slot, the deliberate gap from the hierarchy. The maps are read here from the
  files' own JSON, not through the service's reader.
"""

from __future__ import annotations

import json
from typing import Any

import httpx
import numpy as np
import pytest

from service.api.schemas import RetargetResponse, Rig
from tests.conftest import FIXTURES
from tests.rigs.gltf_factory import split_glb
from tests.rigs.rig_edits import move_onto, move_out, rename

pytestmark = pytest.mark.anyio

GODOT_L = FIXTURES / "rigs" / "godot-xr-hand" / "hand_l.gltf"
LEAP_R = FIXTURES / "rigs" / "ultraleap-lopoly-hand" / "LoPoly_Rigged_Hand_Right.assimp.glb"
EXAMPLES = FIXTURES / "examples"
FINGERS = ("middle", "ring", "pinky", "index", "thumb")
#: the root of each finger's chain in the godot hand (its metacarpal) and the three rotated joints below it
_WORD = {"middle": "Middle", "ring": "Ring", "pinky": "Little", "index": "Index", "thumb": "Thumb"}
GODOT_ROOT = {f: f"{_WORD[f]}_Metacarpal_L" for f in FINGERS}
GODOT_JOINTS = {f: [f"{_WORD[f]}_{j}_L" for j in ("Proximal", "Intermediate", "Distal")] for f in FINGERS[:4]}
GODOT_JOINTS["thumb"] = ["Thumb_Metacarpal_L", "Thumb_Proximal_L", "Thumb_Distal_L"]


def pinch_clip(frames: int = 4) -> dict[str, Any]:
    """'Default pose' then 'Pinch Tight' of the godot left hand (real poses, node-local xyzw)."""
    poses = json.loads((FIXTURES / "motions/godot-xr-hand-poses/poses.json").read_text())["poses"]["left"]
    a, b = poses["Default pose"], poses["Pinch Tight"]
    half = frames // 2
    names = sorted(set(a) & set(b))
    return {"fps": 30, "rotations": {n: [a[n]] * half + [b[n]] * (frames - half) for n in names}}


async def upload(client: httpx.AsyncClient, data: bytes, name: str) -> dict[str, Any]:
    response = await client.post("/v1/rigs", files={"file": (name, data)})
    assert response.status_code in (200, 201), response.text
    rig: dict[str, Any] = response.json()
    Rig.model_validate(rig)  # the published schema holds for a partial hand too
    return rig


async def retarget(client: httpx.AsyncClient, source: str, target: str, mode: str) -> dict[str, Any]:
    body = {"source_rig": source, "target_rig": target, "motion": pinch_clip(), "mode": mode}
    response = await client.post("/v1/retarget", json=body)
    assert response.status_code == 200, response.text
    result: dict[str, Any] = response.json()
    RetargetResponse.model_validate(result)
    return result


def without(*fingers: str) -> bytes:
    return move_out(GODOT_L.read_bytes(), [GODOT_ROOT[f] for f in fingers])


def rest_rotations(data: bytes) -> dict[str, list[float]]:
    """Node name → rest rotation (xyzw) from a glTF/GLB's own JSON."""
    gltf = split_glb(data)[0] if data[:4] == b"glTF" else json.loads(data)
    return {n["name"]: n.get("rotation", [0, 0, 0, 1]) for n in gltf["nodes"] if "name" in n}


def at_rest(track: list[list[float]], rest: list[float]) -> bool:
    return bool(np.allclose(np.abs(np.asarray(track) @ np.asarray(rest)), 1.0, atol=1e-6))


# ------------------------------------------------------------------------------------------- fewer fingers
@pytest.mark.parametrize("mode", ["tbs_copy", "asrn"])
@pytest.mark.parametrize("gone", [("pinky",), ("ring", "pinky"), ("middle",)])
async def test_a_four_and_a_three_finger_hand_register_and_are_retargeted_onto(
    alice: httpx.AsyncClient, gone: tuple[str, ...], mode: str
) -> None:
    target = await upload(alice, without(*gone), "hand_l.gltf")
    hand = target["hands"]["left"]
    assert target["hands"]["right"] is None
    assert len(hand["fingers"]) == 5 - len(gone)
    assert set(hand["fingers"]) == set(FINGERS) - set(gone)
    assert hand["missing_fingers"] == [f for f in FINGERS if f in gone]
    for f, chain in hand["fingers"].items():
        assert chain[:3] == GODOT_JOINTS[f], f
    assert any(f"no {f}" in w for f in gone for w in target["warnings"]), target["warnings"]

    source = await upload(alice, GODOT_L.read_bytes(), "hand_l.gltf")
    result = await retarget(alice, source["id"], target["id"], mode)
    dropped = {n for f in gone for n in GODOT_JOINTS[f]}
    kept = {n for f in FINGERS if f not in gone for n in GODOT_JOINTS[f]}
    assert kept <= set(result["rotations"]) and not dropped & set(result["rotations"])
    for f in gone:
        assert any(f"target's left hand has no {f}" in w for w in result["warnings"]), result["warnings"]
    scores = result["scores"]["left"]
    for f in FINGERS:
        assert (scores[f"s_finger_{f}"] is None) == (f in gone), (f, scores)
    for contact in scores["contacts"]:
        assert not set(gone) & set(contact["pair"].replace(" phalanx", "").split("-")), contact
    assert 0.0 < scores["s_finger_offdiag"] <= 1.0


async def test_an_unnamed_four_digit_hand_registers_by_topology_and_is_retargeted_onto(
    alice: httpx.AsyncClient,
) -> None:
    """A cartoon hand: four digits, bones named ``Bone.NNN`` (no name table), found by its topology."""
    data = without("pinky")
    gltf = json.loads(data)
    renamed = {n["name"]: f"Bone.{i:03d}" for i, n in enumerate(gltf["nodes"]) if n.get("name")}
    target = await upload(alice, rename(data, renamed), "cartoon.gltf")
    hand = target["hands"]["left"]
    assert hand["missing_fingers"] == ["pinky"] and len(hand["fingers"]) == 4
    for f, chain in hand["fingers"].items():
        assert chain[:3] == [renamed[n] for n in GODOT_JOINTS[f]], f
    source = await upload(alice, GODOT_L.read_bytes(), "hand_l.gltf")
    result = await retarget(alice, source["id"], target["id"], "tbs_copy")
    assert {renamed[n] for f in ("middle", "ring", "index", "thumb") for n in GODOT_JOINTS[f]} <= set(
        result["rotations"]
    )
    assert any("target's left hand has no pinky" in w for w in result["warnings"]), result["warnings"]


@pytest.mark.parametrize("mode", ["tbs_copy", "asrn"])
async def test_from_a_hand_without_a_pinky_the_targets_pinky_stays_at_rest(
    alice: httpx.AsyncClient, mode: str
) -> None:
    source = await upload(alice, without("pinky"), "hand_l.gltf")
    target = await upload(alice, GODOT_L.read_bytes(), "hand_l.gltf")
    result = await retarget(alice, source["id"], target["id"], mode)
    rest = rest_rotations(GODOT_L.read_bytes())
    for node in GODOT_JOINTS["pinky"]:
        assert at_rest(result["rotations"][node], rest[node]), node
    stays = "source's left hand has no pinky: the target's pinky stays at rest"
    assert any(stays in w for w in result["warnings"]), result["warnings"]
    assert result["scores"]["left"]["s_finger_pinky"] is None


# ---------------------------------------------------------------------------------------- zero-length bones
ZERO_THUMBS = {
    "godot": (GODOT_L, "hand_l.gltf", "left", "Thumb_Metacarpal_L", "Thumb_Proximal_L"),
    "leap": (LEAP_R, "right.glb", "right", "R_thumb_meta", "R_thumb_a"),
}


@pytest.mark.parametrize("rig", sorted(ZERO_THUMBS))
async def test_a_zero_length_thumb_bone_registers_and_is_retargeted_onto(
    alice: httpx.AsyncClient, rig: str
) -> None:
    path, name, side, merged, onto = ZERO_THUMBS[rig]
    data = move_onto(path.read_bytes(), merged, onto)
    target = await upload(alice, data, name)
    hand = target["hands"][side]
    assert set(hand["fingers"]) == set(FINGERS) and hand["missing_fingers"] == []
    assert merged not in hand["fingers"]["thumb"] and hand["fingers"]["thumb"][0] == onto
    assert any("zero-length bone" in w for w in target["warnings"]), target["warnings"]

    source = await upload(alice, GODOT_L.read_bytes(), "hand_l.gltf")
    body = {
        "source_rig": source["id"],
        "target_rig": target["id"],
        "motion": pinch_clip(),
        "mode": "tbs_copy",
        "hands": {"left": side},
    }
    response = await alice.post("/v1/retarget", json=body)
    assert response.status_code == 200, response.text
    result = response.json()
    assert at_rest(result["rotations"][merged], rest_rotations(data)[merged])  # kept for output, at rest
    assert result["scores"][side]["s_finger_thumb"] is not None


# ----------------------------------------------------------------------------------------------- VRM maps
#: file → (the map's version, the bone the map lacks, its slot's finger and index)
VRM_FILES = {
    "superhero-vrm0.vrm": ("0.x", "leftMiddleDistal", "middle", 2),
    "superhero-vrm1-gap.vrm": ("1.0", "leftThumbDistal", "thumb", 2),
}
_WORDS = {"Middle": "middle", "Ring": "ring", "Little": "pinky", "Index": "index", "Thumb": "thumb"}
_SLOTS = {
    "long": {"Proximal": 0, "Intermediate": 1, "Distal": 2},
    "1.0": {"Metacarpal": 0, "Proximal": 1, "Distal": 2},
    "0.x": {"Proximal": 0, "Intermediate": 1, "Distal": 2},
}


def humanoid_map(gltf: dict[str, Any]) -> tuple[str, dict[str, int]]:
    """The file's humanoid map as bone → node: 0.x ``VRM.humanoid.humanBones`` (a list of {bone, node}),
    1.0 ``VRMC_vrm.humanoid.humanBones`` (name → {node})."""
    ext = gltf["extensions"]
    if "VRMC_vrm" in ext:
        return "1.0", {b: int(v["node"]) for b, v in ext["VRMC_vrm"]["humanoid"]["humanBones"].items()}
    return "0.x", {v["bone"]: int(v["node"]) for v in ext["VRM"]["humanoid"]["humanBones"]}


def finger_slots(version: str, bones: dict[str, int]) -> dict[tuple[str, str, int], int]:
    """(side, finger, slot) → node of every finger bone in the map (slot 0..2: the rotated joints)."""
    out = {}
    for bone, node in bones.items():
        for side in ("left", "right"):
            for word, finger in _WORDS.items():
                head = f"{side}{word}"
                if bone.startswith(head):
                    out[
                        (side, finger, _SLOTS["long" if finger != "thumb" else version][bone[len(head) :]])
                    ] = node
    return out


@pytest.mark.parametrize("name", sorted(VRM_FILES))
async def test_vrm_examples_map_as_their_humanoid_maps_say(alice: httpx.AsyncClient, name: str) -> None:
    data = (EXAMPLES / name).read_bytes()
    gltf = split_glb(data)[0]
    version, bones = humanoid_map(gltf)
    want_version, gap, gap_finger, gap_slot = VRM_FILES[name]
    assert version == want_version and gap not in bones
    names = [n.get("name") for n in gltf["nodes"]]
    slots = finger_slots(version, bones)
    assert len(slots) == 29  # 30 finger bones, one left out

    rig = await upload(alice, data, name)
    assert rig["format"] == "vrm"
    for side in ("left", "right"):
        hand = rig["hands"][side]
        assert hand is not None and hand["missing_fingers"] == [] and set(hand["fingers"]) == set(FINGERS)
        assert hand["wrist"] == names[bones[f"{side}Hand"]]
        for finger, chain in hand["fingers"].items():
            for k, joint in enumerate(chain[:3]):
                if (side, finger, k) in slots:
                    assert joint == names[slots[(side, finger, k)]], (side, finger, k)
                else:  # the gap: the child of the slot before it in the file's own hierarchy
                    assert (side, finger, k) == ("left", gap_finger, gap_slot)
                    parent = gltf["nodes"][slots[(side, finger, k - 1)]]
                    assert joint in [names[c] for c in parent.get("children", [])]
    assert any(gap in w and "from the hierarchy" in w for w in rig["warnings"]), rig["warnings"]

    source = await upload(alice, GODOT_L.read_bytes(), "hand_l.gltf")
    result = await retarget(alice, source["id"], rig["id"], "tbs_copy")
    left = {j for chain in rig["hands"]["left"]["fingers"].values() for j in chain[:3]}
    assert left <= set(result["rotations"]) and set(result["scores"]) == {"left"}
