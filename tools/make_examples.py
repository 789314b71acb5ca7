"""Write the example files of ``fixtures/examples/`` from the fixtures they derive from (all CC0-1.0).

Run with ``.venv/bin/python tools/make_examples.py``; the outputs are committed, and
``tests/test_fixtures.py`` checks that this script still writes the same bytes.

* ``ok-pinch.clip.json``: a 2 s clip at 30 fps on ``rigs/godot-xr-hand/hand_l.gltf`` (rest → OK → rest →
  Pinch Tight → rest, each pose of ``motions/godot-xr-hand-poses`` held briefly, slerped in between), in the
  wire format of ``POST /v1/retarget``'s ``motion`` (``{"fps", "rotations": {node: [[x, y, z, w], ...]}}``).
* ``hand_l_ok_pinch.glb``: the same hand with that clip stored in the file as the animation ``OkPinch``
  (for ``--animation`` / ``"motion": {"animation": ...}``).
* ``superhero.vrm``: the Quaternius superhero (``rigs/quaternius-superhero-male``) as a VRM 1.0 avatar: the
  same GLB with a ``VRMC_vrm`` extension mapping the VRM humanoid bones (fingers included) onto its nodes.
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


def vrm() -> bytes:
    """The Quaternius GLB with a VRM 1.0 humanoid map (and the ``meta`` VRM 1.0 requires)."""
    data = SUPERHERO.read_bytes()
    (json_len,) = struct.unpack_from("<I", data, 12)
    gltf = json.loads(data[20 : 20 + json_len])
    bin_start = 20 + json_len
    (bin_len,) = struct.unpack_from("<I", data, bin_start)
    bin_data = data[bin_start + 8 : bin_start + 8 + bin_len]
    index = {node.get("name"): i for i, node in enumerate(gltf["nodes"])}
    bones: dict[str, str] = dict(BODY)
    for side, s in (("left", "l"), ("right", "r")):
        for bone, node in LIMBS.items():
            bones[f"{side}{bone}"] = f"{node}_{s}"
        for finger, node in FINGERS.items():
            joints = THUMB_JOINTS if finger == "Thumb" else FINGER_JOINTS
            for j, joint in enumerate(joints, start=1):
                bones[f"{side}{finger}{joint}"] = f"{node}_0{j}_{s}"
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


def outputs() -> dict[str, bytes]:
    motion = clip()
    return {
        "ok-pinch.clip.json": (json.dumps(motion, separators=(",", ":")) + "\n").encode(),
        "hand_l_ok_pinch.glb": animated_hand(motion),
        "superhero.vrm": vrm(),
    }


def main() -> None:
    OUT.mkdir(exist_ok=True)
    for name, data in outputs().items():
        (OUT / name).write_bytes(data)
        print(f"{OUT.relative_to(FIXTURES.parent) / name}: {len(data):,} bytes")  # noqa: T201


if __name__ == "__main__":
    main()
