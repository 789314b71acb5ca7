"""Hand finding: name tables for every convention, VRM thumbs by position, topology, flat hands, sides."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from models.procedural import FINGERS, ProceduralHand, generate_hand
from service.rigs.errors import HandNotFoundError
from service.rigs.handfind import HandMapping, find_hands, geometric_side
from service.rigs.names import parse_bone

FIXTURES = Path(__file__).resolve().parents[2] / "fixtures" / "rigs"


# --------------------------------------------------------------------------------------------------- tables
@pytest.mark.parametrize(
    ("name", "convention", "side", "finger", "role"),
    [
        ("mixamorig:LeftHand", "mixamo", "left", None, "wrist"),
        ("mixamorig:LeftHandIndex1", "mixamo", "left", "index", "joint"),
        ("mixamorig1:RightHandPinky3", "mixamo", "right", "pinky", "joint"),
        ("mixamorigRightHandThumb1", "mixamo", "right", "thumb", "joint"),
        ("mixamorig:LeftHandMiddle4", "mixamo", "left", "middle", "tip"),
        ("LeftHandRing4_end", "mixamo", "left", "ring", "tip"),
        ("hand_r", "ue", "right", None, "wrist"),
        ("index_01_l", "ue", "left", "index", "joint"),
        ("thumb_03_r", "ue", "right", "thumb", "joint"),
        ("ring_metacarpal_l", "ue", "left", "ring", "meta"),
        ("pinky_04_leaf_l", "ue", "left", "pinky", "tip"),
        ("DEF-f_index.01.L", "rigify", "left", "index", "joint"),
        ("DEF-thumb.03.R", "rigify", "right", "thumb", "joint"),
        ("DEF-palm.04.L", "rigify", "left", "pinky", "meta"),
        ("DEF-hand.R", "rigify", "right", None, "wrist"),
        ("finger2-1.L", "makehuman", "left", "index", "joint"),
        ("finger1-3.R", "makehuman", "right", "thumb", "joint"),
        ("metacarpal4.R", "makehuman", "right", "pinky", "meta"),
        ("wrist.L", "makehuman", "left", None, "wrist"),
        ("index-finger-phalanx-proximal", "webxr", None, "index", "joint"),
        ("pinky-finger-metacarpal", "webxr", None, "pinky", "meta"),
        ("thumb-metacarpal", "webxr", None, "thumb", "joint"),
        ("thumb-tip", "webxr", None, "thumb", "tip"),
        ("wrist", "webxr", None, None, "wrist"),
        ("Index_Proximal_L", "openxr", "left", "index", "joint"),
        ("Thumb_Metacarpal_L", "openxr", "left", "thumb", "joint"),
        ("Little_Metacarpal_R", "openxr", "right", "pinky", "meta"),
        ("Little_Tip_R", "openxr", "right", "pinky", "tip"),
        ("XR_HAND_JOINT_MIDDLE_DISTAL_EXT", "openxr", None, "middle", "joint"),
        ("Wrist_R", "openxr", "right", None, "wrist"),
        ("L_index_a", "ultraleap", "left", "index", "joint"),
        ("R_thumb_meta", "ultraleap", "right", "thumb", "joint"),
        ("L_pinky_meta", "ultraleap", "left", "pinky", "meta"),
        ("R_middle_end", "ultraleap", "right", "middle", "tip"),
        ("L_Wrist", "ultraleap", "left", None, "wrist"),
        ("Bip01 L Finger0", "biped", "left", "thumb", "joint"),
        ("Bip01 R Finger42", "biped", "right", "pinky", "joint"),
        ("Bip01 L Finger21", "biped", "left", "middle", "joint"),
        ("Bip01 R Finger1Nub", "biped", "right", "index", "tip"),
        ("Bip01 L Hand", "biped", "left", None, "wrist"),
        ("Left Index Proximal", "humanoid", "left", "index", "joint"),
        ("rightLittleDistal", "humanoid", "right", "pinky", "joint"),
        ("leftThumbMetacarpal", "humanoid", "left", "thumb", "joint"),
        ("leftThumbProximal", "humanoid", "left", "thumb", "joint"),
        ("RightMiddleIntermediate", "humanoid", "right", "middle", "joint"),
    ],
)
def test_name_tables(name: str, convention: str, side: str | None, finger: str | None, role: str) -> None:
    hit = parse_bone(name)
    assert hit is not None, name
    assert (hit.convention, hit.side, hit.finger, hit.role) == (convention, side, finger, role)


@pytest.mark.parametrize(
    "name", ["ORG-f_index.01.L", "MCH-thumb.01.L", "Spine", "Bip01_$AssimpFbx$_Rotation", ""]
)
def test_non_hand_names(name: str) -> None:
    assert parse_bone(name) is None


# --------------------------------------------------------------------------------------------------- renaming
def _names(conv: str, side: str) -> dict[str, str | None]:
    """Generic procedural keys → node names of a convention (None: the convention has no such node)."""
    L = side == "left"
    out: dict[str, str | None] = {}
    cap = {"pinky": "Pinky", "index": "Index", "middle": "Middle", "ring": "Ring", "thumb": "Thumb"}
    for f in FINGERS:
        for j in range(4):
            out[f"{f}{j}"] = None
        out[f"{f}_meta"] = None
    if conv == "rigify":
        s = "L" if L else "R"
        out["wrist"] = f"DEF-hand.{s}"
        for f in FINGERS:
            base = "thumb" if f == "thumb" else f"f_{f}"
            for j in range(3):
                out[f"{f}{j}"] = f"DEF-{base}.0{j + 1}.{s}"
        for k, f in enumerate(("index", "middle", "ring", "pinky")):
            out[f"{f}_meta"] = f"DEF-palm.0{k + 1}.{s}"
    elif conv == "makehuman":
        s = "L" if L else "R"
        out["wrist"] = f"wrist.{s}"
        for k, f in enumerate(("thumb", "index", "middle", "ring", "pinky")):
            for j in range(3):
                out[f"{f}{j}"] = f"finger{k + 1}-{j + 1}.{s}"
            if k:
                out[f"{f}_meta"] = f"metacarpal{k}.{s}"
    elif conv == "webxr":
        out["wrist"] = "wrist"
        for f in FINGERS:
            pre = "thumb" if f == "thumb" else f"{f}-finger"
            parts = (
                ("metacarpal", "phalanx-proximal", "phalanx-distal", "tip")
                if f == "thumb"
                else ("phalanx-proximal", "phalanx-intermediate", "phalanx-distal", "tip")
            )
            for j in range(4):
                out[f"{f}{j}"] = f"{pre}-{parts[j]}"
            out[f"{f}_meta"] = f"{pre}-metacarpal"
    elif conv == "ultraleap":
        s = "L" if L else "R"
        out["wrist"] = f"{s}_Wrist"
        for f in FINGERS:
            parts = ("meta", "a", "b", "end") if f == "thumb" else ("a", "b", "c", "end")
            for j in range(4):
                out[f"{f}{j}"] = f"{s}_{f}_{parts[j]}"
            out[f"{f}_meta"] = f"{s}_{f}_meta"
    elif conv == "biped":
        s = "L" if L else "R"
        out["wrist"] = f"Bip01 {s} Hand"
        for k, f in enumerate(("thumb", "index", "middle", "ring", "pinky")):
            out[f"{f}0"] = f"Bip01 {s} Finger{k}"
            out[f"{f}1"] = f"Bip01 {s} Finger{k}1"
            out[f"{f}2"] = f"Bip01 {s} Finger{k}2"
            out[f"{f}3"] = f"Bip01 {s} Finger{k}Nub"
    elif conv == "humanoid":
        s = "Left" if L else "Right"
        out["wrist"] = f"{s}Hand"
        for f in FINGERS:
            word = "Little" if f == "pinky" else cap[f]
            parts = ("Proximal", "Intermediate", "Distal")
            for j in range(3):
                out[f"{f}{j}"] = f"{s} {word} {parts[j]}"
    elif conv in ("mixamo1", "mixamo_nocolon"):
        pre = "mixamorig1:" if conv == "mixamo1" else "mixamorig"
        s = "Left" if L else "Right"
        out["wrist"] = f"{pre}{s}Hand"
        for f in FINGERS:
            for j in range(4):
                out[f"{f}{j}"] = f"{pre}{s}Hand{cap[f]}{j + 1}"
    else:
        raise AssertionError(conv)
    return out


def _renamed(h: ProceduralHand, conv: str) -> object:
    keys = _generic_keys(h)
    table = _names(conv, h.side)
    scene = h.to_scene()
    names = list(scene.names)
    for i, k in enumerate(keys):
        new = table.get(k)
        names[i] = new if new is not None else f"helper{i}"
    return dataclasses.replace(scene, names=names)


def _generic_keys(h: ProceduralHand) -> list[str]:
    keys = [""] * len(h.names)
    keys[0] = "wrist"
    for f_i, f in enumerate(FINGERS):
        for j in range(4):
            idx = int(h.hand_joint[1 + 4 * f_i + j])
            if idx >= 0:
                keys[idx] = f"{f}{j}"
        if h.metacarpal[f_i] >= 0:
            keys[int(h.metacarpal[f_i])] = f"{f}_meta"
    return keys


def _check(h: ProceduralHand, hands: dict, side: str) -> None:
    m = hands[side]
    for f_i, fm in enumerate(m.fingers):
        assert fm.name == FINGERS[f_i]
        assert list(fm.joints) == [int(h.hand_joint[1 + 4 * f_i + j]) for j in range(3)]
        tip = int(h.hand_joint[4 + 4 * f_i])
        assert fm.tip == (tip if tip >= 0 else None)
        meta = int(h.metacarpal[f_i])
        if meta >= 0 and fm.metacarpal is not None:
            assert fm.metacarpal == meta
    assert m.wrist == 0


def _check_present(h: ProceduralHand, m: HandMapping) -> None:
    """As :func:`_check` for the fingers ``m`` has."""
    for f_i, fm in enumerate(m.fingers):
        if not fm.absent:
            assert list(fm.joints) == [int(h.hand_joint[1 + 4 * f_i + j]) for j in range(3)]
    assert m.wrist == 0


CONVENTIONS = {
    # convention: (metacarpals, tips)
    "rigify": (True, False),
    "makehuman": (True, False),
    "webxr": (True, True),
    "ultraleap": (True, True),
    "biped": (False, True),
    "humanoid": (False, False),
    "mixamo1": (False, True),
    "mixamo_nocolon": (False, True),
}


@pytest.mark.parametrize("conv", sorted(CONVENTIONS))
@pytest.mark.parametrize("side", ["left", "right"])
def test_every_convention_end_to_end(conv: str, side: str) -> None:
    metas, tips = CONVENTIONS[conv]
    h = generate_hand(21, side=side, metacarpals=metas, tips=tips)
    hands = find_hands(_renamed(h, conv))
    assert set(hands) == {side}
    _check(h, hands, side)
    expected = "mixamo" if conv.startswith("mixamo") else conv
    assert hands[side].convention == expected


@pytest.mark.parametrize("naming", ["ue5", "mixamo", "godot"])
def test_generator_namings(naming: str) -> None:
    h = generate_hand(5, side="left", naming=naming, metacarpals=naming != "mixamo")
    hands = find_hands(h.to_scene())
    _check(h, hands, "left")


@pytest.mark.parametrize("seed", range(6))
def test_topological_fallback(seed: int) -> None:
    h = generate_hand(seed, naming="anonymous", metacarpals=seed % 2 == 0, tips=seed % 3 != 0)
    hands = find_hands(h.to_scene())
    assert set(hands) == {h.side}
    _check(h, hands, h.side)
    assert hands[h.side].convention == "topology"


def test_vrm_thumb_by_position_not_string() -> None:
    h = generate_hand(3, side="right", naming="anonymous", tips=False)
    scene = h.to_scene()
    hj = h.hand_joint
    words = {"middle": "Middle", "ring": "Ring", "pinky": "Little", "index": "Index"}
    base = {"rightHand": 0}
    for f_i, f in enumerate(FINGERS[:4]):
        for j, part in enumerate(("Proximal", "Intermediate", "Distal")):
            base[f"right{words[f]}{part}"] = int(hj[1 + 4 * f_i + j])
    thumb = [int(hj[17]), int(hj[18]), int(hj[19])]
    v0 = dict(base, rightThumbProximal=thumb[0], rightThumbIntermediate=thumb[1], rightThumbDistal=thumb[2])
    v1 = dict(base, rightThumbMetacarpal=thumb[0], rightThumbProximal=thumb[1], rightThumbDistal=thumb[2])
    for hum, version in ((v0, "0.x"), (v1, "1.0")):
        sc = dataclasses.replace(scene, vrm_humanoid=hum, vrm_version=version, format="vrm")
        hands = find_hands(sc)
        assert hands["right"].convention == "vrm"
        assert list(hands["right"].finger("thumb").joints) == thumb


def test_names_and_geometry_disagree() -> None:
    h = generate_hand(8, side="right", naming="ue5")
    scene = h.to_scene()
    names = [n.replace("_r", "_l") if n.endswith("_r") else n for n in scene.names]
    hands = find_hands(dataclasses.replace(scene, names=names))
    assert set(hands) == {"right"}
    m = hands["right"]
    assert m.name_side == "left" and m.geometric_side == "right"
    assert any("geometry says right" in n for n in m.notes)


def test_geometric_side_of_procedural_hands() -> None:
    for seed in range(30):
        for side in ("left", "right"):
            h = generate_hand(seed, side=side, pose="a" if seed % 2 else "t", up="z" if seed % 3 else "y")
            got, conf = geometric_side(h.rest_pos)
            assert got == side, (seed, side, conf)


def test_a_finger_with_a_cut_chain_is_absent_and_named() -> None:
    h = generate_hand(4, side="left", naming="ue5", tips=False)
    scene = h.to_scene()
    ring2 = scene.names.index("ring_02_l")
    names = list(scene.names)
    names[ring2] = "bone"
    parents = scene.parents.copy()
    parents[ring2] = 0  # the ring chain is cut: 1 + 2 joints, so it is no finger
    hands = find_hands(dataclasses.replace(scene, names=names, parents=parents))
    m = hands["left"]
    assert m.absent == (FINGERS.index("ring"),)
    assert m.finger("ring").joints == (-1, -1, -1)
    assert any(n.startswith("no ring (") for n in m.notes), m.notes
    _check_present(h, m)


def test_fewer_than_three_fingers_is_no_hand_and_names_what_is_missing() -> None:
    h = generate_hand(4, side="left", naming="ue5", tips=False)
    scene = h.to_scene()
    gone = [i for i, n in enumerate(scene.names) if n.startswith(("ring", "pinky", "middle"))]
    names, parents = list(scene.names), scene.parents.copy()
    for i in gone:  # unnamed, and each a child of the wrist: no chains left for the topology either
        names[i], parents[i] = f"bone{i}", 0
    with pytest.raises(HandNotFoundError, match="ring") as err:
        find_hands(dataclasses.replace(scene, names=names, parents=parents))
    assert "pinky" in str(err.value) and "middle" in str(err.value)


def test_no_hand_at_all() -> None:
    h = generate_hand(4)
    scene = h.to_scene()
    n = len(scene.names)
    flat = dataclasses.replace(
        scene, names=[f"n{i}" for i in range(n)], parents=np.where(np.arange(n) > 0, 0, -1).astype(np.int64)
    )
    with pytest.raises(HandNotFoundError):
        find_hands(flat)


# --------------------------------------------------------------------------------------------------- fixtures
def _read(rel: str):  # type: ignore[no-untyped-def]
    from service.rigs.readers import read_rig

    path = FIXTURES / rel
    return read_rig(path.read_bytes(), path.name)


FIXTURE_HANDS = {
    "godot-xr-hand/hand_l.gltf": ("openxr", {"left"}, False),
    "godot-xr-hand/hand_r.gltf": ("openxr", {"right"}, False),
    "webxr-generic-hand/left.glb": ("webxr", {"left"}, True),
    "webxr-generic-hand/right.glb": ("webxr", {"right"}, True),
    "quaternius-superhero-male/Superhero_Male_FullBody.glb": ("ue", {"left", "right"}, False),
    "rocketbox-male-adult-01/Male_Adult_01.assimp.glb": ("biped", {"left", "right"}, False),
    "rocketbox-male-adult-01/Male_Adult_01.fbx": ("biped", {"left", "right"}, False),
    "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Left.assimp.glb": ("ultraleap", {"left"}, False),
    "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Right.assimp.glb": ("ultraleap", {"right"}, False),
    "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Left.fbx": ("ultraleap", {"left"}, False),
    "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Right.fbx": ("ultraleap", {"right"}, False),
}


@pytest.mark.parametrize("rel", sorted(FIXTURE_HANDS))
def test_fixture_hands(rel: str) -> None:
    convention, sides, flat = FIXTURE_HANDS[rel]
    scene = _read(rel)
    hands = find_hands(scene)
    assert set(hands) == sides
    for side, m in hands.items():
        assert m.convention == convention
        assert m.flat == flat
        assert m.geometric_side == side
        assert len({j for f in m.fingers for j in f.joints}) == 15
        thumb = [scene.names[j].lower() for j in m.finger("thumb").joints]
        assert all("thumb" in n or "finger0" in n for n in thumb)
        for fm in m.fingers[:4]:
            assert fm.joints[0] not in (fm.metacarpal,)
            assert "meta" not in scene.names[fm.joints[0]].lower()


@pytest.mark.parametrize(
    "rel",
    [
        "godot-xr-hand/hand_r.gltf",
        "quaternius-superhero-male/Superhero_Male_FullBody.glb",
        "rocketbox-male-adult-01/Male_Adult_01.assimp.glb",
        "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Left.assimp.glb",
    ],
)
def test_fixture_topology_matches_names(rel: str) -> None:
    """With every node renamed, the topological fallback finds the same 15 joints on each side."""
    scene = _read(rel)
    by_names = find_hands(scene)
    anon = dataclasses.replace(scene, names=[f"n{i}" for i in range(len(scene.names))])
    by_shape = find_hands(anon)
    assert set(by_shape) == set(by_names)
    for side, m in by_names.items():
        assert [f.joints for f in by_shape[side].fingers] == [f.joints for f in m.fingers]


# --------------------------------------------------------------------------------------------------- VRM
EXAMPLES = FIXTURES.parent / "examples"
#: example file → (the bone its humanoid map lacks, the node the hierarchy gives for it)
VRM_EXAMPLES = {
    "superhero.vrm": (None, None),
    "superhero-vrm1-gap.vrm": ("leftThumbDistal", "thumb_03_l"),
    "superhero-vrm0.vrm": ("leftMiddleDistal", "J_Bip_L_Middle3"),
}
_SLOT_NAMES = {
    "1.0": {"Metacarpal": 0, "Proximal": 1, "Distal": 2},
    "0.x": {"Proximal": 0, "Intermediate": 1, "Distal": 2},
    "long": {"Proximal": 0, "Intermediate": 1, "Distal": 2},
}


def _vrm_slots(scene) -> dict[tuple[str, str, int], int]:  # type: ignore[no-untyped-def]
    """(side, finger, slot) → node of every finger bone in the scene's VRM map."""
    words = {"Thumb": "thumb", "Index": "index", "Middle": "middle", "Ring": "ring", "Little": "pinky"}
    out = {}
    for bone, node in scene.vrm_humanoid.items():
        for side in ("left", "right"):
            for word, finger in words.items():
                if bone.startswith(f"{side}{word}"):
                    part = bone[len(side) + len(word) :]
                    table = _SLOT_NAMES["long" if finger != "thumb" else scene.vrm_version]
                    out[(side, finger, table[part])] = node
    return out


@pytest.mark.parametrize("name", sorted(VRM_EXAMPLES))
def test_vrm_examples_map_as_their_humanoid_maps_say(name: str) -> None:
    from service.rigs.readers import read_rig

    path = EXAMPLES / name
    scene = read_rig(path.read_bytes(), path.name)
    hands = find_hands(scene)
    assert set(hands) == {"left", "right"}
    slots = _vrm_slots(scene)
    gap, filled = VRM_EXAMPLES[name]
    assert len(slots) == 30 - (gap is not None)
    for side, m in hands.items():
        assert m.convention == "vrm" and m.geometric_side == side and not m.absent
        assert m.wrist == scene.vrm_humanoid[f"{side}Hand"]
        for fm in m.fingers:
            for k, node in enumerate(fm.joints):
                if (side, fm.name, k) in slots:
                    assert node == slots[(side, fm.name, k)], (side, fm.name, k)
                else:  # the gap, from the hierarchy
                    assert gap is not None and scene.names[node] == filled
                    assert any(gap in n and "from the hierarchy" in n for n in m.notes), m.notes
            assert fm.tip is not None and fm.tip in scene.children(fm.joints[2])


def test_vrm_map_comes_before_the_names_and_names_fill_a_finger_it_lacks() -> None:
    from service.rigs.readers import read_rig

    scene = read_rig((EXAMPLES / "superhero.vrm").read_bytes(), "superhero.vrm")
    hum = dict(scene.vrm_humanoid)
    for part in ("Proximal", "Intermediate", "Distal"):  # the map says index is ring and ring is index
        hum[f"leftIndex{part}"], hum[f"leftRing{part}"] = hum[f"leftRing{part}"], hum[f"leftIndex{part}"]
        del hum[f"rightLittle{part}"]  # and has no right pinky: the names give it
    m = find_hands(dataclasses.replace(scene, vrm_humanoid=hum))
    names = scene.names
    assert [names[j] for j in m["left"].finger("index").joints] == ["ring_01_l", "ring_02_l", "ring_03_l"]
    assert [names[j] for j in m["right"].finger("pinky").joints] == ["pinky_01_r", "pinky_02_r", "pinky_03_r"]
    assert any("pinky: not in the VRM humanoid map; found by its ue names" in n for n in m["right"].notes)


def test_vrm_finger_neither_mapped_nor_named_is_absent() -> None:
    from service.rigs.readers import read_rig

    scene = read_rig((EXAMPLES / "superhero-vrm0.vrm").read_bytes(), "superhero-vrm0.vrm")
    hum = {b: n for b, n in scene.vrm_humanoid.items() if not b.startswith("leftRing")}
    m = find_hands(dataclasses.replace(scene, vrm_humanoid=hum))["left"]
    assert m.absent == (FINGERS.index("ring"),)


def test_topology_ends_a_chain_at_its_end_bone() -> None:
    """Without its map the VRoid-named avatar is found by topology; the ``_end`` leaves are tips, so no
    finger shifts by one joint (a chain of four is not a metacarpal + three joints)."""
    from service.rigs.readers import read_rig

    scene = read_rig((EXAMPLES / "superhero-vrm0.vrm").read_bytes(), "superhero-vrm0.vrm")
    by_map = find_hands(scene)
    by_shape = find_hands(dataclasses.replace(scene, vrm_humanoid={}, vrm_version=None))
    assert {m.convention for m in by_shape.values()} == {"topology"}
    for side, m in by_map.items():
        assert [(f.joints, f.tip) for f in by_shape[side].fingers] == [(f.joints, f.tip) for f in m.fingers]
        assert all(scene.names[f.tip].endswith("_end") for f in by_shape[side].fingers)
