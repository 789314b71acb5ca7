"""An animated target made from a fixture rig (the Quaternius superhero, CC0): a stored animation ``Body``
with every kind of channel a game animation holds, the fingers scrambled, and a second animation ``Idle``;
and an independent reader of a GLB's animation channels to compare answers with it.

``Body`` (60 keys at 30 fps unless told otherwise) moves the spine (LINEAR rotation), the left upper arm
(CUBICSPLINE rotation, with tangents), the neck (a rotation stored as normalised int16), the left wrist (STEP
rotation), the pelvis (translation), the left clavicle (scale), the face's morph target (weights, on a target
added to its mesh), and every finger joint of both hands (scrambled rotations about the rest pose).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from tests.conftest import FIXTURES
from tests.rigs.gltf_factory import pack_glb, split_glb

QUATERNIUS = FIXTURES / "rigs/quaternius-superhero-male/Superhero_Male_FullBody.glb"
FINGERS = ("index", "middle", "pinky", "ring", "thumb")


def finger_joints(side: str) -> list[str]:
    """The 15 rotated finger joints of one Quaternius hand (``side`` "l" or "r")."""
    return [f"{f}_0{j}_{side}" for f in FINGERS for j in (1, 2, 3)]


#: Channel = (interpolation, times (K,), values (K or 3K, C) as stored: float32 values or raw integers)
Channel = tuple[str, np.ndarray, np.ndarray]


@dataclass
class AnimatedRig:
    glb: bytes
    body: dict[tuple[str, str], Channel]  # (node name, path) → channel, for every non-finger channel of Body
    fingers: dict[tuple[str, str], Channel]  # the finger joints' rotation channels of Body
    times: np.ndarray  # (K,) float32, Body's key times


class _Writer:
    def __init__(self, gltf: dict[str, Any], blob: bytes) -> None:
        self.gltf, self.blob = gltf, bytearray(blob)

    def accessor(
        self, values: np.ndarray, ctype: int, atype: str, normalized: bool = False, minmax: bool = False
    ) -> int:
        self.blob += b"\x00" * (-len(self.blob) % 4)
        raw = np.ascontiguousarray(values).tobytes()
        self.gltf["bufferViews"].append({"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(raw)})
        self.blob += raw
        acc: dict[str, Any] = {
            "bufferView": len(self.gltf["bufferViews"]) - 1,
            "componentType": ctype,
            "count": len(values),
            "type": atype,
        }
        if normalized:
            acc["normalized"] = True
        if minmax:
            flat = values.reshape(len(values), -1)
            acc["min"], acc["max"] = (
                [float(v) for v in flat.min(axis=0)],
                [float(v) for v in flat.max(axis=0)],
            )
        self.gltf["accessors"].append(acc)
        return len(self.gltf["accessors"]) - 1


def _turn(base: list[float], angle: np.ndarray, axis: int) -> np.ndarray:
    """(K, 4) xyzw: ``base`` then a turn of ``angle (K,)`` rad about a local axis."""
    from service.geometry.quat import quat_mul

    d = np.zeros((len(angle), 4))
    d[:, axis] = np.sin(angle / 2)
    d[:, 3] = np.cos(angle / 2)
    return quat_mul(np.asarray(base, np.float64), d)


def animated_quaternius(keys: int = 60, fps: float = 30.0) -> AnimatedRig:
    gltf, blob = split_glb(QUATERNIUS.read_bytes())
    w = _Writer(gltf, blob or b"")
    names = [n.get("name") for n in gltf["nodes"]]
    times = (np.arange(keys) / fps).astype(np.float32)
    t_in = w.accessor(times, 5126, "SCALAR", minmax=True)
    samplers: list[dict[str, Any]] = []
    channels: list[dict[str, Any]] = []
    body: dict[tuple[str, str], Channel] = {}
    fingers: dict[tuple[str, str], Channel] = {}

    def add(
        node: str, path: str, interp: str, values: np.ndarray, ctype: int = 5126, norm: bool = False
    ) -> None:
        atype = {1: "SCALAR", 3: "VEC3", 4: "VEC4"}[values.shape[1]]
        out = w.accessor(values if values.shape[1] > 1 else values[:, 0], ctype, atype, norm)
        samplers.append({"input": t_in, "output": out, "interpolation": interp})
        channels.append({"sampler": len(samplers) - 1, "target": {"node": names.index(node), "path": path}})
        kept = (interp, times.astype(np.float64), values.astype(np.float64))
        (fingers if node in finger_joints("l") and path == "rotation" else body)[(node, path)] = kept

    rest = {n: gltf["nodes"][names.index(n)] for n in names}
    phase = 2 * np.pi * times.astype(np.float64) / max(times[-1], 1e-6)
    add(
        "spine_02",
        "rotation",
        "LINEAR",
        _turn(rest["spine_02"].get("rotation", [0, 0, 0, 1]), 0.3 * np.sin(phase), 0).astype(np.float32),
    )
    value = _turn(rest["upperarm_l"].get("rotation", [0, 0, 0, 1]), 0.5 * np.sin(phase), 2)
    cubic = np.zeros((3 * keys, 4))
    cubic[1::3] = value
    cubic[0::3] = cubic[2::3] = 0.1 * np.cos(phase)[:, None]
    add("upperarm_l", "rotation", "CUBICSPLINE", cubic.astype(np.float32))
    neck = _turn(rest["neck_01"].get("rotation", [0, 0, 0, 1]), 0.2 * np.sin(2 * phase), 1)
    add("neck_01", "rotation", "LINEAR", np.round(neck * 32767).astype(np.int16), 5122, True)
    add(
        "hand_l",
        "rotation",
        "STEP",
        _turn(rest["hand_l"].get("rotation", [0, 0, 0, 1]), 0.4 * np.sign(np.sin(phase)), 0).astype(
            np.float32
        ),
    )
    pelvis = np.asarray(rest["pelvis"].get("translation", [0, 0, 0]), np.float64)
    add(
        "pelvis",
        "translation",
        "LINEAR",
        (pelvis + 0.05 * np.sin(phase)[:, None] * [0, 1, 0]).astype(np.float32),
    )
    add("clavicle_l", "scale", "LINEAR", (1 + 0.1 * np.sin(phase)[:, None] * np.ones(3)).astype(np.float32))
    rng = np.random.default_rng(22)
    for side in ("l", "r"):
        for node in finger_joints(side):
            q = _turn(
                rest[node].get("rotation", [0, 0, 0, 1]),
                0.8 * rng.standard_normal(keys),
                int(rng.integers(3)),
            )
            add(node, "rotation", "LINEAR", q.astype(np.float32))
    face = names.index("Eyebrows")  # a morph target on its mesh, and its weight animated
    mesh = gltf["meshes"][gltf["nodes"][face]["mesh"]]
    count = gltf["accessors"][mesh["primitives"][0]["attributes"]["POSITION"]]["count"]
    delta = np.zeros((count, 3), np.float32)
    delta[:, 1] = 0.01
    mesh["primitives"][0]["targets"] = [{"POSITION": w.accessor(delta, 5126, "VEC3", minmax=True)}]
    mesh["weights"] = [0.0]
    add("Eyebrows", "weights", "LINEAR", (0.5 + 0.5 * np.sin(phase)).astype(np.float32)[:, None])
    idle_in = w.accessor(np.array([0.0, 1.0], np.float32), 5126, "SCALAR", minmax=True)
    idle_out = w.accessor(
        np.tile(np.array(rest["spine_02"].get("rotation", [0, 0, 0, 1]), np.float32), (2, 1)), 5126, "VEC4"
    )
    gltf["animations"] = [
        {"name": "Body", "samplers": samplers, "channels": channels},
        {
            "name": "Idle",
            "samplers": [{"input": idle_in, "output": idle_out}],
            "channels": [{"sampler": 0, "target": {"node": names.index("spine_02"), "path": "rotation"}}],
        },
    ]
    gltf["buffers"][0]["byteLength"] = len(w.blob) + (-len(w.blob) % 4)
    return AnimatedRig(pack_glb(gltf, bytes(w.blob)), body, fingers, times.astype(np.float64))


_DTYPES = {5120: "i1", 5121: "u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}


def animations_of(glb: bytes) -> list[tuple[str | None, dict[tuple[str, str], Channel]]]:
    """Each animation of a GLB: its name and ``{(node name, path): (interpolation, times, values)}``, the
    values as stored (raw integers for a normalised accessor), decoded here from the bytes."""
    gltf, blob = split_glb(glb)
    data = blob or b""

    def read(i: int) -> np.ndarray:
        acc = gltf["accessors"][i]
        view = gltf["bufferViews"][acc["bufferView"]]
        dtype, width = np.dtype(_DTYPES[acc["componentType"]]), _WIDTH[acc["type"]]
        start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
        stride = view.get("byteStride", dtype.itemsize * width)
        rows = (
            [np.frombuffer(data, dtype, width, start + k * stride) for k in range(acc["count"])]
            if stride != dtype.itemsize * width
            else [np.frombuffer(data, dtype, acc["count"] * width, start)]
        )
        return np.concatenate(rows).reshape(acc["count"], width).astype(np.float64)

    names = [n.get("name") for n in gltf["nodes"]]
    out = []
    for an in gltf.get("animations", []):
        found: dict[tuple[str, str], Channel] = {}
        for ch in an["channels"]:
            s = an["samplers"][ch["sampler"]]
            key = (names[ch["target"]["node"]], ch["target"]["path"])
            found[key] = (s.get("interpolation", "LINEAR"), read(s["input"])[:, 0], read(s["output"]))
        out.append((an.get("name"), found))
    return out
