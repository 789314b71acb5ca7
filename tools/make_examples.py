"""Write the example files of ``fixtures/examples/`` from the fixtures they derive from (all CC0-1.0).

Run with ``make examples`` (``.venv/bin/python tools/make_examples.py``); the outputs are committed, and
``tests/test_fixtures.py`` checks that this script still writes the same bytes.

* ``ok-pinch.clip.json``: a 2 s clip at 30 fps on ``rigs/godot-xr-hand/hand_l.gltf`` (rest → OK → rest →
  Pinch Tight → rest, each pose of ``motions/godot-xr-hand-poses`` held briefly, slerped in between), in the
  wire format of ``POST /v1/retarget``'s ``motion`` (``{"fps", "rotations": {node: [[x, y, z, w], ...]}}``).
* ``hand_l_ok_pinch.glb``: the same hand with that clip stored in the file as the animation ``OkPinch``
  (for ``--animation`` / ``"motion": {"animation": ...}``).
* ``superhero.vrm``: the Quaternius superhero (``rigs/quaternius-superhero-male``) as a VRM 1.0 avatar: the
  same GLB with a ``VRMC_vrm`` extension mapping the VRM humanoid bones (fingers included) onto its nodes.
* ``superhero-vrm1-gap.vrm``: the same VRM 1.0 avatar whose humanoid map lacks ``leftThumbDistal`` (a
  deliberate gap, filled from the hierarchy at registration).
* ``superhero-vrm0.vrm``: the superhero as a VRM 0.x avatar the way VRoid-style exports name it: the mapped
  bones renamed ``J_Bip_C_Hips`` … ``J_Bip_L_Middle1..3`` (names no table of ``service.rigs.names`` knows),
  each fingertip leaf ``J_Bip_L_Middle3_end``, a ``VRM`` extension (0.x list of ``humanBones``, thumb
  ``Proximal/Intermediate/Distal``) that lacks ``leftMiddleDistal`` (a deliberate gap).
"""

from __future__ import annotations

import json
import struct
from pathlib import Path
from typing import Any

import numpy as np

from service.geometry.quat import quat_slerp
from service.rigs.readers import read_rig
from service.rigs.writer import pack_glb, write_animated_glb

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
OUT = FIXTURES / "examples"
HAND_L = FIXTURES / "rigs" / "godot-xr-hand" / "hand_l.gltf"
POSES = FIXTURES / "motions" / "godot-xr-hand-poses" / "poses.json"
SUPERHERO = FIXTURES / "rigs" / "quaternius-superhero-male" / "Superhero_Male_FullBody.glb"
FPS = 30
#: (pose or None for rest, frames to reach it, frames to hold it)
SCRIPT: list[tuple[str | None, int, int]] = [
    (None, 0, 3),
    ("OK", 9, 9),
    (None, 9, 3),
    ("Pinch Tight", 9, 9),
    (None, 9, 0),
]

#: VRM 1.0 humanoid bone → node of the UE5-mannequin naming of the Quaternius rig
BODY = {
    "hips": "pelvis",
    "spine": "spine_01",
    "chest": "spine_02",
    "upperChest": "spine_03",
    "neck": "neck_01",
    "head": "Head",
}
LIMBS = {
    "Shoulder": "clavicle",
    "UpperArm": "upperarm",
    "LowerArm": "lowerarm",
    "Hand": "hand",
    "UpperLeg": "thigh",
    "LowerLeg": "calf",
    "Foot": "foot",
    "Toes": "ball",
}
FINGERS = {"Thumb": "thumb", "Index": "index", "Middle": "middle", "Ring": "ring", "Little": "pinky"}
FINGER_JOINTS = ("Proximal", "Intermediate", "Distal")
THUMB_JOINTS = ("Metacarpal", "Proximal", "Distal")


def clip() -> dict[str, Any]:
    """The example clip as the wire motion (node-local xyzw of hand_l.gltf's nodes)."""
    scene = read_rig(HAND_L.read_bytes(), HAND_L.name)
    poses = json.loads(POSES.read_text())["poses"]["left"]
    nodes = sorted({node for name, _, _ in SCRIPT if name for node in poses[name]})
    rest = {node: scene.rest_rotation[scene.node_index(node)] for node in nodes}

    def key(name: str | None) -> np.ndarray:
        return np.array([poses[name].get(n, rest[n]) if name else rest[n] for n in nodes], dtype=np.float64)

    frames: list[np.ndarray] = []
    current = key(None)
    for name, reach, hold in SCRIPT:
        target = key(name)
        for k in range(1, reach + 1):
            frames.append(quat_slerp(current, target, np.full(len(nodes), k / reach)))
        frames.extend([target] * hold)
        current = target
    arr = np.stack(frames, axis=1)  # (nodes, T, 4)
    arr /= np.linalg.norm(arr, axis=-1, keepdims=True)
    rotations = {n: [[round(float(v), 6) for v in q] for q in arr[i]] for i, n in enumerate(nodes)}
    return {"fps": FPS, "rotations": rotations}


def animated_hand(motion: dict[str, Any]) -> bytes:
    """hand_l.gltf as a GLB with ``motion`` stored as its animation ``OkPinch``."""
    data = HAND_L.read_bytes()
    scene = read_rig(data, HAND_L.name)
    rotations = {scene.node_index(n): np.array(q, dtype=np.float64) for n, q in motion["rotations"].items()}
    glb, _ = write_animated_glb(data, scene.format, scene, rotations, None, motion["fps"], name="OkPinch")
    return glb


def _superhero() -> tuple[dict[str, Any], bytes]:
    data = SUPERHERO.read_bytes()
    (json_len,) = struct.unpack_from("<I", data, 12)
    gltf = json.loads(data[20 : 20 + json_len])
    bin_start = 20 + json_len
    (bin_len,) = struct.unpack_from("<I", data, bin_start)
    return gltf, data[bin_start + 8 : bin_start + 8 + bin_len]


def humanoid_bones(version: str) -> dict[str, str]:
    """VRM humanoid bone → node name of the Quaternius rig (``version`` "1.0" or "0.x": the thumb's names)."""
    bones: dict[str, str] = dict(BODY)
    thumb = THUMB_JOINTS if version == "1.0" else ("Proximal", "Intermediate", "Distal")
    for side, s in (("left", "l"), ("right", "r")):
        for bone, node in LIMBS.items():
            bones[f"{side}{bone}"] = f"{node}_{s}"
        for finger, node in FINGERS.items():
            joints = thumb if finger == "Thumb" else FINGER_JOINTS
            for j, joint in enumerate(joints, start=1):
                bones[f"{side}{finger}{joint}"] = f"{node}_0{j}_{s}"
    return bones


def vrm(gap: str | None = None) -> bytes:
    """The Quaternius GLB with a VRM 1.0 humanoid map (and the ``meta`` VRM 1.0 requires); ``gap``: a bone
    left out of the map."""
    gltf, bin_data = _superhero()
    index = {node.get("name"): i for i, node in enumerate(gltf["nodes"])}
    bones = {b: n for b, n in humanoid_bones("1.0").items() if b != gap}
    gltf.setdefault("extensionsUsed", []).append("VRMC_vrm")
    gltf.setdefault("extensions", {})["VRMC_vrm"] = {
        "specVersion": "1.0",
        "meta": {
            "name": "Superhero Male (Quaternius, Universal Base Characters)",
            "version": "s2h example",
            "authors": ["Quaternius"],
            "licenseUrl": "https://creativecommons.org/publicdomain/zero/1.0/",
            "copyrightInformation": "CC0-1.0 (fixtures/rigs/quaternius-superhero-male/License_Standard.txt)",
            "avatarPermission": "everyone",
            "commercialUsage": "corporation",
            "allowRedistribution": True,
            "modification": "allowModificationRedistribution",
        },
        "humanoid": {"humanBones": {bone: {"node": index[node]} for bone, node in sorted(bones.items())}},
    }
    return pack_glb(gltf, bin_data)


#: VRoid-style node names of the VRM 0.x example, by VRM 0.x bone (``J_Bip_<C|L|R>_<Part>``)
VROID_PARTS = {
    "hips": "C_Hips",
    "spine": "C_Spine",
    "chest": "C_Chest",
    "upperChest": "C_UpperChest",
    "neck": "C_Neck",
    "head": "C_Head",
}
VROID_LIMBS = {
    "Shoulder": "Shoulder",
    "UpperArm": "UpperArm",
    "LowerArm": "LowerArm",
    "Hand": "Hand",
    "UpperLeg": "UpperLeg",
    "LowerLeg": "LowerLeg",
    "Foot": "Foot",
    "Toes": "ToeBase",
}
VRM0_GAP = "leftMiddleDistal"
VRM1_GAP = "leftThumbDistal"


def vroid_name(bone: str) -> str:
    """``leftMiddleIntermediate`` → ``J_Bip_L_Middle2``, ``hips`` → ``J_Bip_C_Hips``."""
    if bone in VROID_PARTS:
        return f"J_Bip_{VROID_PARTS[bone]}"
    side = "L" if bone.startswith("left") else "R"
    rest = bone.removeprefix("left").removeprefix("right")
    if rest in VROID_LIMBS:
        return f"J_Bip_{side}_{VROID_LIMBS[rest]}"
    for finger in FINGERS:
        if rest.startswith(finger):
            part = rest[len(finger) :]
            k = ("Proximal", "Intermediate", "Distal").index(part) + 1
            return f"J_Bip_{side}_{finger}{k}"
    raise ValueError(bone)


def vrm0() -> bytes:
    """The Quaternius GLB as a VRoid-style VRM 0.x avatar (module docstring), its map lacking
    :data:`VRM0_GAP`."""
    gltf, bin_data = _superhero()
    index = {node.get("name"): i for i, node in enumerate(gltf["nodes"])}
    bones = humanoid_bones("0.x")
    for bone, node in bones.items():
        gltf["nodes"][index[node]]["name"] = vroid_name(bone)
        if bone.endswith("Distal"):  # its fingertip leaf: "<distal>_end"
            leaf = node.replace("_03_", "_04_leaf_")
            gltf["nodes"][index[leaf]]["name"] = f"{vroid_name(bone)}_end"
    gltf.setdefault("extensionsUsed", []).append("VRM")
    gltf.setdefault("extensions", {})["VRM"] = {
        "exporterVersion": "s2h tools/make_examples.py",
        "specVersion": "0.0",
        "meta": {
            "title": "Superhero Male (Quaternius, Universal Base Characters)",
            "version": "s2h example",
            "author": "Quaternius",
            "allowedUserName": "Everyone",
            "violentUssageName": "Allow",
            "sexualUssageName": "Disallow",
            "commercialUssageName": "Allow",
            "licenseName": "CC0",
            "otherLicenseUrl": "https://creativecommons.org/publicdomain/zero/1.0/",
        },
        "humanoid": {
            "humanBones": [
                {"bone": bone, "node": index[node], "useDefaultValues": True}
                for bone, node in sorted(bones.items())
                if bone != VRM0_GAP
            ],
            "armStretch": 0.05,
            "legStretch": 0.05,
            "upperArmTwist": 0.5,
            "lowerArmTwist": 0.5,
            "upperLegTwist": 0.5,
            "lowerLegTwist": 0.5,
            "feetSpacing": 0.0,
            "hasTranslationDoF": False,
        },
        "blendShapeMaster": {"blendShapeGroups": []},
        "secondaryAnimation": {"boneGroups": [], "colliderGroups": []},
        "materialProperties": [],
    }
    return pack_glb(gltf, bin_data)


def outputs() -> dict[str, bytes]:
    motion = clip()
    return {
        "ok-pinch.clip.json": (json.dumps(motion, separators=(",", ":")) + "\n").encode(),
        "hand_l_ok_pinch.glb": animated_hand(motion),
        "superhero.vrm": vrm(),
        "superhero-vrm1-gap.vrm": vrm(VRM1_GAP),
        "superhero-vrm0.vrm": vrm0(),
    }


def main() -> None:
    OUT.mkdir(exist_ok=True)
    for name, data in outputs().items():
        (OUT / name).write_bytes(data)
        print(f"{OUT.relative_to(FIXTURES.parent) / name}: {len(data):,} bytes")  # noqa: T201


if __name__ == "__main__":
    main()
